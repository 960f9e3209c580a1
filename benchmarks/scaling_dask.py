"""Speed-up of a default-size sweep from 1 to 2 workers, locally and on a Dask cluster.

    python benchmarks/scaling_dask.py                 # the paper's grid, 100 runs, 3 repeats
    python benchmarks/scaling_dask.py --quick         # 4 short runs, 1 repeat: checks it works
    python benchmarks/scaling_dask.py --json out.json # also write the numbers

One grid (the paper's: AoI at C = 15, 10, 5, 2 plus UCB and random at C = 5, default
Scenario, so one task is one run of six fusion-center configurations sharing a network),
run by:
- ``local, 1 worker``: in this process (the reference);
- ``local, 2 workers``: a process pool;
- ``dask, 1 worker`` and ``dask, 2 workers``: a fresh ``LocalCluster`` of single-threaded
  worker processes. ``total`` runs from before the cluster starts until after it has closed
  (what ``crnsim sweep --backend dask`` costs); ``sweep`` is that first sweep alone (the
  workers import crnsim and warm up in it); ``warm`` is a second sweep on the same workers
  (what a long-lived cluster costs).
Times are medians over repeats (time.perf_counter), after one untimed task in this process
(the local pool's forked workers inherit that warm-up; Dask's spawned workers do not, and pay
it in their first task); every table is checked equal to the reference. Requires the extra
``crnsim[distributed]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

import crnsim
from crnsim.experiments import make_tasks, run_grid, run_task
from crnsim.paper.reproduce import paper_grid


def machine() -> dict[str, Any]:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import distributed

    return {
        "cpu": cpu,
        "cores": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "platform": platform.platform(),
        "load_average_1min_at_start": round(os.getloadavg()[0], 2),
        "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "versions": {
            "python": platform.python_version(),
            "crnsim": crnsim.__version__,
            "numpy": np.__version__,
            "pandas": pd.__version__,
            "distributed": distributed.__version__,
        },
    }


def timed(fn: Any) -> tuple[float, Any]:
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def dask_run(grid: Any, n_workers: int) -> tuple[float, float, float, pd.DataFrame]:
    """On a fresh LocalCluster: (start + sweep + close, that sweep, a second sweep, table).

    The first sweep is what ``crnsim sweep --backend dask`` costs (its workers import crnsim
    and warm up on their first tasks); the second, on the same warm workers, is what a
    long-lived cluster costs.
    """
    from distributed import LocalCluster

    t0 = time.perf_counter()
    with LocalCluster(
        n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=":0"
    ) as cluster:
        address = cluster.scheduler_address
        cold, table = timed(lambda: run_grid(grid, scheduler=address, progress=False))
        warm, again = timed(lambda: run_grid(grid, scheduler=address, progress=False))
        pd.testing.assert_frame_equal(table, again)
    return time.perf_counter() - t0 - warm, cold, warm, table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--runs", type=int, default=100, help="runs per curve (default 100, as crnsim reproduce)"
    )
    parser.add_argument("--repeat", type=int, default=3, help="repeats per setup (median)")
    parser.add_argument("--quick", action="store_true", help="4 short runs, 1 repeat")
    parser.add_argument("--json", type=Path, help="also write the results to this file")
    args = parser.parse_args()
    base = crnsim.Scenario(n_cpi=600) if args.quick else crnsim.Scenario()
    runs, repeat = (4, 1) if args.quick else (args.runs, args.repeat)
    grid = paper_grid(base, runs, seed=0)
    n_tasks = len(make_tasks(grid))
    info = machine()
    print(f"machine: {info['cpu']}, {info['cores']} cores, {info['platform']}")
    print(f"load average at start: {info['load_average_1min_at_start']}; date {info['date']}")
    print(
        f"grid: the paper's, {runs} runs per curve, {base.n_cpi} CPIs, {base.n_nodes} nodes: "
        f"{n_tasks} tasks of 6 fusion-center runs each; median of {repeat}"
    )

    run_task(make_tasks(grid)[0])  # warm this process up (lazy imports, compiled kernels)
    reference = None
    rows: list[dict[str, Any]] = []
    setups = [("local", 1), ("local", 2), ("dask", 1), ("dask", 2)]
    for backend, workers in setups:
        totals, sweeps, warms = [], [], []
        for _ in range(repeat):
            if backend == "local":
                total, table = timed(lambda w=workers: run_grid(grid, workers=w, progress=False))
                sweep = warm = total
            else:
                total, sweep, warm, table = dask_run(grid, workers)
            if reference is None:
                reference = table
            pd.testing.assert_frame_equal(table, reference)  # the same bits everywhere
            totals.append(total)
            sweeps.append(sweep)
            warms.append(warm)
        rows.append(
            {
                "backend": backend,
                "workers": workers,
                "total_s": statistics.median(totals),
                "sweep_s": statistics.median(sweeps),
                "warm_sweep_s": statistics.median(warms),
            }
        )

    ref = rows[0]["total_s"]
    print()
    print(f"{'setup':<20}{'total (s)':>10}{'sweep (s)':>11}{'warm (s)':>10}{'speed-up':>10}")
    for row in rows:
        row["speedup_total"] = ref / row["total_s"]
        row["speedup_warm"] = ref / row["warm_sweep_s"]
        print(
            f"{row['backend'] + ', ' + str(row['workers']) + ' worker(s)':<20}"
            f"{row['total_s']:>10.2f}{row['sweep_s']:>11.2f}{row['warm_sweep_s']:>10.2f}"
            f"{row['speedup_total']:>9.2f}×"
        )
    by = {(r["backend"], r["workers"]): r for r in rows}

    def gain(backend: str, key: str) -> float:
        return float(by[backend, 1][key] / by[backend, 2][key])

    print(
        f"\n1 → 2 workers: local {gain('local', 'total_s'):.2f}×; "
        f"dask {gain('dask', 'total_s'):.2f}× (warm cluster {gain('dask', 'warm_sweep_s'):.2f}×); "
        "all tables identical"
    )
    end_load = round(os.getloadavg()[0], 2)
    print(f"load average at the end: {end_load}")
    info["load_average_1min_at_end"] = end_load
    if args.json:
        doc = {"machine": info, "runs": runs, "n_cpi": base.n_cpi, "tasks": n_tasks, "rows": rows}
        args.json.write_text(json.dumps(doc, indent=2) + "\n")


if __name__ == "__main__":
    main()
