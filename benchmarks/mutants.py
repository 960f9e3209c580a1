"""Planted faults: each is a one-line change to the model's code that a test must catch.

For each fault the script writes the changed line into the source, runs the tests named for
it (``pytest -x``), and restores the file byte for byte (also on Ctrl-C). A fault is
*killed* when the tests fail with it in place. The tests named must pass on the unchanged
code (checked first, with ``--check``), so a kill is the fault's doing.

    .venv/bin/python benchmarks/mutants.py            # every fault; exit 1 if one survives
    .venv/bin/python benchmarks/mutants.py --list     # the faults and their tests
    .venv/bin/python benchmarks/mutants.py cap-order  # one fault by name

The faults are the ones that once passed the whole suite: AoII's push rule without its
dither U; the run's streams from ``SeedSequence(seed + i)`` instead of spawned children;
``cap`` keeping the lowest-index pushes; a target live in the CPI it retires; and one planted
when the oracle was redefined: its exhaustive search keeping the highest GOSPA.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "crnsim"


@dataclass(frozen=True)
class Fault:
    name: str
    path: str  # under src/crnsim
    old: str  # must occur exactly once
    new: str
    tests: tuple[str, ...]
    what: str


FAULTS = (
    Fault(
        "aoii-no-dither",
        "policies/distributed.py",
        "percentile(state[k], worst[k] + u[k]) >= state[k, LEVEL]",
        "percentile(state[k], worst[k]) >= state[k, LEVEL]",
        ("tests/policies/test_distributed.py::test_the_dither_decides_at_the_level",),
        "AoII's push rule without the dither U",
    ),
    Fault(
        "streams-seed-plus-i",
        "simulation.py",
        "return dict(zip(STREAMS, ss.spawn(len(STREAMS)), strict=True))",
        "return dict(zip(STREAMS, [np.random.SeedSequence(ss.entropy + i) "
        "for i in range(len(STREAMS))], strict=True))",
        ("tests/test_simulation.py::test_streams_are_independent_children_of_one_seed",),
        "streams from SeedSequence(seed + i) instead of spawned children",
    ),
    Fault(
        "cap-order",
        "policies/distributed.py",
        "key[k] = u[k] if pushed[k] else 1.0 + u[k]",
        "key[k] = 0.0 if pushed[k] else 1.0 + u[k]",
        (
            "tests/policies/test_distributed.py::"
            "test_cap_keeps_the_pushers_of_the_smallest_uniforms_and_fills_the_shortfall",
        ),
        "cap keeping the lowest-index pushes",
    ),
    Fault(
        "oracle-maximise",
        "policies/oracle.py",
        "        if v < best_cost:",
        "        if v > best_cost or best_cost == math.inf:",
        (
            "tests/policies/test_oracle.py::"
            "test_exact_mode_reaches_the_minimum_of_an_exhaustive_search",
        ),
        "the oracle's exhaustive search keeping the highest GOSPA instead of the lowest",
    ),
    Fault(
        "live-at-retirement",
        "targets.py",
        "last = np.minimum(retire_cpi - 1, n_cpi - 1)",
        "last = np.minimum(retire_cpi, n_cpi - 1)",
        (
            "tests/test_targets.py::test_a_target_is_not_live_in_the_cpi_it_retires",
            "tests/test_targets.py::test_the_target_process_equals_a_literal_cpi_by_cpi_reference",
        ),
        "a target live in the CPI it retires",
    ),
)


def run_tests(tests: tuple[str, ...]) -> tuple[bool, float]:
    """Whether the tests pass, and the seconds they took."""
    t0 = time.perf_counter()
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *tests]
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=False)
    return done.returncode == 0, time.perf_counter() - t0


def planted(fault: Fault) -> tuple[bool, float]:
    """Run the fault's tests with the fault in place; (killed, seconds)."""
    path = SRC / fault.path
    original = path.read_bytes()
    stat = path.stat()
    text = original.decode("utf-8")
    if text.count(fault.old) != 1:
        raise SystemExit(f"{fault.name}: {fault.path} holds the line {text.count(fault.old)} times")
    try:
        path.write_text(text.replace(fault.old, fault.new), encoding="utf-8")
        passed, seconds = run_tests(fault.tests)
    finally:
        path.write_bytes(original)
        os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns))
    return not passed, seconds


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="faults to plant (default: all)")
    parser.add_argument("--list", action="store_true", help="list the faults and exit")
    parser.add_argument(
        "--check", action="store_true", help="first run each fault's tests on the clean code"
    )
    args = parser.parse_args(argv)
    known = {f.name: f for f in FAULTS}
    unknown = [n for n in args.names if n not in known]
    if unknown:
        print(f"unknown fault {unknown[0]!r} (choose from {', '.join(known)})", file=sys.stderr)
        return 2
    faults = [known[n] for n in args.names] or list(FAULTS)
    if args.list:
        for f in faults:
            print(f"{f.name}: {f.what} ({f.path}); tests: {', '.join(f.tests)}")
        return 0
    if args.check:
        for f in faults:
            ok, seconds = run_tests(f.tests)
            print(f"clean  {f.name:22} tests {'pass' if ok else 'FAIL'} ({seconds:.0f} s)")
            if not ok:
                return 1
    killed = 0
    for f in faults:
        dead, seconds = planted(f)
        killed += dead
        print(f"{'killed ' if dead else 'SURVIVED'} {f.name:22} {f.what} ({seconds:.0f} s)")
    print(f"mutation score: {killed} of {len(faults)} planted faults killed")
    return 0 if killed == len(faults) else 1


if __name__ == "__main__":
    sys.exit(main())
