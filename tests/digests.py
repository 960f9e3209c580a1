"""Stored digests of the paper preset's tables: what a refactor of the engine must not move.

Each case is a (policy spec, Scenario options, seed); its digest is a SHA-256 over every
column (name, dtype and bytes) of the run's ``periods``, ``errors``, ``peaks`` and
``nodes`` tables, each table's digest kept apart so that a failure names the table.
A second copy of the same policy as a plain Python subclass runs through the Python driver,
so both drivers are pinned.

Regenerate the stored file only when a change of results is intended, and say which cases
moved and why in the commit message::

    .venv/bin/python -m tests.digests --write
"""

from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

import crnsim
from crnsim.policies import resolve

STORED = Path(__file__).with_name("data") / "paper_digests.json"
TABLES = ("periods", "errors", "peaks", "nodes")
N_CPI = 400

#: Policy specs: every built-in policy, each option of each.
POLICIES = (
    "aoi",
    "aoi:hungarian",
    "aoi:coverage",
    "aoi:coverage-greedy",
    "aoi:additive",
    "aoi:age=incremented",
    "aoi:index=age-squared",
    "aoi:index=max-weight",
    "aoi:index=whittle",
    "aoi:quality=0.5,alpha=0.1",
    "aoi-journal",
    "ucb",
    "ucb:c=0",
    "ucb:c=2,reward=mean",
    "random",
    "round-robin",
    "full",
    "info-gain",
    "oracle",
    "oracle:exact_max=5000",
    "dist-random",
    "dist-random:overflow=cap",
    "aoii",
    "aoii:overflow=cap",
)

#: Scenario options, each run with a few policies: every branch of the FC and the nodes.
OPTIONS: tuple[dict[str, Any], ...] = (
    {"fusion": "information"},
    {"fusion": "covariance-intersection"},
    {"between_updates": "predict"},
    {"age_unit": "cpi"},
    {"timeout_unit": "update"},
    {"report_variance": "filter"},
    {"initial_scene": "empty", "retire_on_exit": True},
    {"capacity": 2, "n_nodes": 9},
)
OPTION_POLICIES = ("aoi", "ucb", "info-gain", "aoii")


def cases() -> list[tuple[str, dict[str, Any], int, bool]]:
    """(spec, scenario options, seed, through the Python driver) of every stored case."""
    out = [(spec, {}, seed, False) for spec in POLICIES for seed in (0, 1)]
    out += [(spec, opts, 3, False) for opts in OPTIONS for spec in OPTION_POLICIES]
    out += [(spec, {}, 0, True) for spec in ("aoi", "aoi:hungarian", "ucb", "random",
                                              "round-robin", "info-gain")]  # fmt: skip
    return out


def key(spec: str, options: dict[str, Any], seed: int, python: bool) -> str:
    opts = ",".join(f"{k}={v}" for k, v in sorted(options.items()))
    return f"{spec} | {opts or 'paper'} | seed {seed}" + (" | python driver" if python else "")


def as_python_policy(policy: Any) -> Any:
    """The same policy as an instance of a subclass that overrides ``select`` (with the
    same answers), which the engine therefore runs through the Python driver."""

    def select(self: Any, view: Any, rng: Any) -> Any:
        return super(sub, self).select(view, rng)

    sub = type(f"Py{type(policy).__name__}", (type(policy),), {"select": select})
    clone = sub.__new__(sub)
    clone.__dict__.update(policy.__dict__)
    return clone


def table_digest(df: pd.DataFrame) -> str:
    """SHA-256 of a table: its column names, dtypes and values, in order."""
    h = hashlib.sha256()
    h.update(str(len(df)).encode())
    for name in df.columns:
        col = df[name]
        h.update(f"{name}:{col.dtype}".encode())
        if col.dtype == object:  # lists of node indices
            for v in col:
                h.update(np.asarray(v, dtype=np.int64).tobytes() + b";")
        else:
            h.update(np.ascontiguousarray(col.to_numpy()).tobytes())
    return h.hexdigest()[:20]


def run_digests(spec: str, options: dict[str, Any], seed: int, python: bool) -> dict[str, str]:
    sc = crnsim.Scenario(n_cpi=N_CPI, **options)
    policy = resolve(spec)
    if python:
        policy = as_python_policy(policy)
    res = crnsim.simulate(sc, policy, seed=seed)
    return {name: table_digest(getattr(res, name)) for name in TABLES}


def compute() -> dict[str, dict[str, str]]:
    return {key(*case): run_digests(*case) for case in cases()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help="store the digests")
    args = parser.parse_args()
    digests = compute()
    if args.write:
        STORED.parent.mkdir(exist_ok=True)
        STORED.write_text(json.dumps(digests, indent=1, sort_keys=True) + "\n")
        print(f"wrote {len(digests)} cases to {STORED}")
        return
    stored = json.loads(STORED.read_text())
    moved = [k for k in digests if stored.get(k) != digests[k]]
    print(f"{len(digests) - len(moved)} of {len(digests)} cases unchanged")
    for k in moved:
        print("  moved:", k)


if __name__ == "__main__":
    main()
