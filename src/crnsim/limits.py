"""What crnsim can run on this machine: seeds, memory and worker counts, checked up front.

Every Scenario field has a static range (in :mod:`crnsim.scenario`) that keeps the arithmetic
finite; what remains is the *size* of a run, which only the product of fields tells. A run's
memory grows with the live target-CPIs (ground truth), the target ids × nodes, the update
periods × live targets (the fusion center's record), one block of the node stage, CPIs ×
nodes (flags) and, traced, with every measurement row. :func:`estimate_bytes` adds these up
with per-row costs measured with tracemalloc (rounded up), and :func:`check_memory` refuses
a run that would need more memory than the machine has available, before any work starts
(``docs/reliability.md``).
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from crnsim.errors import ConfigError

if TYPE_CHECKING:
    from crnsim.scenario import Scenario

#: Seeds are integers in [0, MAX_SEED] (NumPy's SeedSequence takes any non-negative integer;
#: this bound keeps a seed one unsigned 64-bit word, as stored in the result tables).
MAX_SEED = 2**64 - 1

#: Bytes per live target-CPI of ground truth (positions, velocities, turns, ids).
BYTES_PER_TARGET_CPI = 100.0
#: Bytes per (target id, node): visibility, variance and per-track state drawn at birth.
BYTES_PER_ID_NODE = 64.0
#: Bytes per (update period, live target) of the fusion center's record (errors, ages).
BYTES_PER_PERIOD_TARGET = 320.0
#: Bytes per measurement row of one block of the node stage (it runs block by block).
BYTES_PER_BLOCK_ROW = 100.0
#: Bytes per (CPI, node): interesting-CPI flags and the last-event index.
BYTES_PER_CPI_NODE = 16.0
#: Extra bytes with ``trace=True``: per measurement row, per target-CPI, per (CPI, node).
BYTES_PER_TRACE_ROW = 500.0
BYTES_PER_TRACE_TARGET_CPI = 150.0
BYTES_PER_TRACE_CPI_NODE = 30.0
#: Fixed overhead of a run.
BYTES_BASE = 4 * 2**20
#: Each further fusion center of a network group (members sharing one node stage): its
#: fixed state (policy, filters, buffers; measured ~35 KiB) and, per (target id, node), its
#: track state (measured ~12 bytes); its record counts per (update period, live target).
BYTES_PER_MEMBER = 64 * 2**10
BYTES_PER_MEMBER_ID_NODE = 16.0

GIB = 2**30


def check_seed(seed: Any, name: str = "seed") -> int:
    """``seed`` as an int; ConfigError naming ``name`` unless an integer in [0, MAX_SEED].

    A bool is not an integer here, and None is refused: a run without a seed could not be
    reproduced.
    """
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise ConfigError(
            f"{name}: must be an integer from 0 to 2**64 - 1, got {type(seed).__name__} "
            f"{_short(seed)}"
        )
    value = int(seed)
    if not 0 <= value <= MAX_SEED:
        raise ConfigError(f"{name}: must be an integer from 0 to 2**64 - 1, got {_short(value)}")
    return value


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def expected_sizes(sc: Scenario) -> dict[str, float]:
    """Expected counts that set a run's cost: live target-CPIs, target ids, update periods,
    and measurement rows (live target-CPIs × nodes × p_o)."""
    live, ids = sc.components.targets.expected_sizes(sc.n_cpi, sc.dt)
    target_cpis = live * sc.n_cpi
    return {
        "target_cpis": target_cpis,
        "target_ids": ids,
        "update_periods": sc.update_prob * sc.n_cpi,
        "measurements": target_cpis * sc.n_nodes * sc.components.sensing.share,
    }


def estimate_bytes(sc: Scenario, *, trace: bool = False) -> float:
    """About how many bytes one run of ``sc`` needs at its peak (an upper estimate)."""
    from crnsim.nodes import BLOCK_ROWS

    n = expected_sizes(sc)
    live = n["target_cpis"] / sc.n_cpi
    per_cpi = sc.n_nodes * live * sc.components.sensing.share
    block_rows = min(n["measurements"], max(BLOCK_ROWS, 8 * per_cpi))
    total = (
        BYTES_BASE
        + BYTES_PER_TARGET_CPI * n["target_cpis"]
        + BYTES_PER_ID_NODE * n["target_ids"] * sc.n_nodes
        + BYTES_PER_PERIOD_TARGET * n["update_periods"] * live
        + BYTES_PER_BLOCK_ROW * block_rows
        + BYTES_PER_CPI_NODE * sc.n_cpi * sc.n_nodes
    )
    if trace:
        total += (
            BYTES_PER_TRACE_ROW * n["measurements"]
            + BYTES_PER_TRACE_TARGET_CPI * n["target_cpis"]
            + BYTES_PER_TRACE_CPI_NODE * sc.n_cpi * sc.n_nodes
        )
    return float(total)


def member_bytes(sc: Scenario) -> float:
    """About how many bytes one more fusion center on a shared network needs (an upper
    estimate): a group of K members costs one run's :func:`estimate_bytes` plus K − 1 times
    this."""
    n = expected_sizes(sc)
    live = n["target_cpis"] / sc.n_cpi
    return float(
        BYTES_PER_MEMBER
        + BYTES_PER_PERIOD_TARGET * n["update_periods"] * live
        + BYTES_PER_MEMBER_ID_NODE * n["target_ids"] * sc.n_nodes
    )


#: How long a reading of the available memory is reused (s): reading /proc took 5% of a
#: default run; a second is far shorter than memory changes that matter here.
MEMORY_READ_SECONDS = 1.0

_last_read: list[float] = []  # [time.monotonic(), bytes] of the last reading


def available_memory() -> int:
    """Bytes of memory this process can still get: MemAvailable, or the cgroup's limit
    (read at most once per :data:`MEMORY_READ_SECONDS`)."""
    now = time.monotonic()
    if _last_read and now - _last_read[0] < MEMORY_READ_SECONDS:
        return int(_last_read[1])
    found = _read_available_memory()
    _last_read[:] = [now, found]
    return found


def _read_available_memory() -> int:
    found = []
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    found.append(int(line.split()[1]) * 1024)
    except (OSError, ValueError, IndexError):
        pass
    try:
        with open("/sys/fs/cgroup/memory.max", encoding="ascii") as fh:
            limit = fh.read().strip()
        with open("/sys/fs/cgroup/memory.current", encoding="ascii") as fh:
            used = int(fh.read().strip())
        if limit != "max":
            found.append(max(int(limit) - used, 0))
    except (OSError, ValueError):
        pass
    if not found:
        try:
            found.append(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        except (ValueError, OSError):  # pragma: no cover - no sysconf
            return 2**62
    return min(found)


def check_memory(
    sc: Scenario,
    *,
    trace: bool = False,
    copies: int = 1,
    what: str = "this scenario",
    members: Sequence[Scenario] = (),
    extra: float = 0.0,
) -> float:
    """Refuse (ConfigError) a run whose estimate × ``copies`` exceeds the available memory.

    ``copies`` is the number of runs held at once (one per worker of a sweep); ``members``
    the other fusion centers sharing the run's network (a grid task's group), each counted
    by :func:`member_bytes`; ``extra`` bytes more per copy (an environment's observation
    buffers). Returns the estimate of one copy, in bytes.
    """
    need = estimate_bytes(sc, trace=trace) + sum(member_bytes(m) for m in members) + extra
    have = available_memory()
    if need * copies > have:
        live = expected_sizes(sc)["target_cpis"] / sc.n_cpi
        shown = f"{live:,.0f}" if live >= 10 else f"{live:.2g}"
        per = f" × {copies} workers" if copies > 1 else ""
        raise ConfigError(
            f"{what} needs about {_gib(need * copies)} of memory{per} "
            f"({sc.n_nodes} nodes × ~{shown} live targets × "
            f"{sc.n_cpi} CPIs{', traced' if trace else ''}"
            f"{f', {len(members) + 1} fusion centers' if members else ''}), this machine has "
            f"{_gib(have)} available; see docs/reliability.md"
        )
    return need


def _gib(n: float) -> str:
    return f"{n / GIB:.3g} GiB" if n >= 0.1 * GIB else f"{n / 2**20:.3g} MiB"


def usable_cores() -> int:
    """All cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def cap_workers(workers: int | None, *, note: Any = None) -> int:
    """Worker processes to start on this machine: ``workers``, at most the usable cores.

    A request above the cores is capped and ``note(message)`` is called with a one-line
    explanation (more processes than cores only share them, at the cost of their memory).
    """
    cores = usable_cores()
    if workers is None:
        return cores
    if isinstance(workers, bool) or not isinstance(workers, int | np.integer) or workers < 1:
        raise ConfigError(f"--workers must be an integer of at least 1, got {workers!r}")
    if workers > cores:
        if note is not None:
            note(f"--workers {workers}: this machine has {cores} usable cores; using {cores}")
        return cores
    return int(workers)
