"""crnsim benchmarks: what they measured, on which machine, as ratios to a baseline.

    python benchmarks/run.py            # full measurement (about a minute)
    python benchmarks/run.py --quick    # a few repetitions: checks that it works (CI)

Measured, in one process:
- a default ``crnsim.simulate`` run (15 nodes, ~20 targets, 2000 CPIs, AoI at C = 5), split
  into the policy-independent network stage and the fusion-center stage;
- the cost per Kalman filter step of crnsim's stacked engine, against a per-object baseline
  in the same process: the textbook 4×4 numpy filter, one object per (node, target) track, on
  the same measurements (estimates checked equal to 1e-8);
- time per CPI of the network stage as nodes × targets grow.
Timings are medians of repeated runs (time.perf_counter); they are never pass/fail.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import crnsim
from crnsim import kalman
from crnsim.simulation import run_fusion_center, simulate_network, streams


def median_time(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


class TextbookTrack:
    """The per-object baseline: one 4×4 Kalman filter object per track."""

    def __init__(self, z0, variance, sc):
        self.f = kalman.transition(sc.dt)
        self.q = kalman.process_covariance(sc.dt, sc.process_noise)
        self.h = np.hstack((np.eye(2), np.zeros((2, 2))))
        self.r = variance * np.eye(2)
        self.x = np.array([z0[0], z0[1], 0.0, 0.0])
        self.p = np.diag([variance, variance, sc.speed_max**2, sc.speed_max**2])

    def step(self, z):
        self.x = self.f @ self.x
        self.p = self.f @ self.p @ self.f.T + self.q
        if z is not None:
            s = self.h @ self.p @ self.h.T + self.r
            k = self.p @ self.h.T @ np.linalg.inv(s)
            self.x = self.x + k @ (z - self.h @ self.x)
            self.p = (np.eye(4) - k @ self.h) @ self.p


def filter_steps(sc, seed):
    """Run crnsim's node stage with trace; return (time, n_steps, trace tables)."""
    rng = streams(seed)
    _, hist = simulate_network(sc, rng, trace=True)
    return hist


def baseline_filter(sc, hist, limit_steps):
    """Per-object filters over the same measurements, CPI by CPI; returns (seconds, steps, err)."""
    meas = hist.trace["measurements"]
    tracks = hist.trace["node_tracks"]
    by_cpi = {c: g for c, g in meas.groupby("cpi")}
    objs: dict[tuple[int, int], TextbookTrack] = {}
    held = {c: g for c, g in tracks.groupby("cpi")}
    steps = 0
    max_err = 0.0
    t0 = time.perf_counter()
    for cpi in range(sc.n_cpi):
        zs = {}
        if cpi in by_cpi:
            g = by_cpi[cpi]
            zs = dict(
                zip(zip(g.node, g.target_id, strict=False), g[["zx", "zy"]].to_numpy(), strict=True)
            )
        now = held.get(cpi)
        if now is None:
            continue
        for key, row in zip(
            zip(now.node, now.target_id, strict=False),
            now[["x", "y", "vx", "vy"]].to_numpy(),
            strict=True,
        ):
            obj = objs.get(key)
            if obj is None:
                obj = objs[key] = TextbookTrack(
                    zs[key],
                    float(hist.variance[(hist.node == key[0]) & (hist.target == key[1])][0]),
                    sc,
                )
            else:
                obj.step(zs.get(key))
            steps += 1
            max_err = max(max_err, float(np.abs(obj.x - row).max()))
        if steps >= limit_steps:
            break
    return time.perf_counter() - t0, steps, max_err


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--quick", action="store_true", help="few repetitions, small sizes")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "latest.json")
    args = ap.parse_args()
    repeat = 2 if args.quick else 7
    sc = crnsim.Scenario()
    report: dict[str, object] = {
        "machine": f"{platform.machine()}, {platform.processor() or 'cpu'}, "
        f"{len(__import__('os').sched_getaffinity(0))} cores",
        "python": platform.python_version(),
        "numpy": np.__version__,
        "crnsim": crnsim.__version__,
        "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
    }

    # 1. A default run, and its two stages.
    crnsim.simulate(sc, seed=0)  # warm-up
    report["default_run_s"] = median_time(lambda: crnsim.simulate(sc, seed=0), repeat)
    report["network_stage_s"] = median_time(lambda: simulate_network(sc, streams(0)), repeat)
    truth, hist = simulate_network(sc, streams(0))
    report["fc_stage_s"] = median_time(
        lambda: run_fusion_center(sc, truth, hist, crnsim.policies.AoI(), streams(0)["policy"]),
        repeat,
    )

    # 2. Cost per filter step: crnsim versus the per-object baseline, same measurements.
    traced = filter_steps(sc, 0)
    n_steps = len(traced.trace["node_tracks"])
    t_engine = report["network_stage_s"]
    limit = 5_000 if args.quick else 40_000
    t_base, base_steps, max_err = baseline_filter(sc, traced, limit)
    per_engine = t_engine / n_steps
    per_base = t_base / base_steps
    report["filter_steps_per_run"] = n_steps
    report["engine_us_per_step"] = per_engine * 1e6
    report["baseline_us_per_step"] = per_base * 1e6
    report["speedup_vs_per_object_numpy"] = per_base / per_engine
    report["baseline_max_abs_diff"] = max_err
    if max_err > 1e-8:
        print(f"estimates differ from the baseline by {max_err:.2e}", file=sys.stderr)
        sys.exit(1)

    # 3. Scaling of the network stage with nodes × targets.
    sizes = [(15, 20), (60, 80), (240, 320)] if not args.quick else [(15, 20), (30, 40)]
    scaling = []
    for m, n_targets in sizes:
        big = crnsim.Scenario(
            n_nodes=m, birth_rate=n_targets * 0.005, n_cpi=500 if args.quick else 2000
        )
        t = median_time(lambda big=big: simulate_network(big, streams(1)), 1 if m > 60 else repeat)
        scaling.append({"nodes": m, "targets": n_targets, "ms_per_cpi": 1e3 * t / big.n_cpi})
    report["scaling"] = scaling

    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(
        f"crnsim benchmarks on {report['machine']} "
        f"(python {report['python']}, numpy {report['numpy']})"
    )
    print(
        f"  default run            {1e3 * report['default_run_s']:8.1f} ms "
        f"(network {1e3 * report['network_stage_s']:.1f} ms, "
        f"FC + policy {1e3 * report['fc_stage_s']:.1f} ms)"
    )
    print(
        f"  filter step, crnsim    {per_engine * 1e6:8.3f} µs  ({n_steps} steps per run, "
        "stage time / steps)"
    )
    print(
        f"  filter step, baseline  {per_base * 1e6:8.3f} µs  "
        "(per-object 4×4 numpy, same measurements;"
        f" max |Δ| = {max_err:.1e})"
    )
    print(f"  ratio                  {per_base / per_engine:8.1f}×")
    for row in scaling:
        print(
            f"  network {row['nodes']:4d} nodes × {row['targets']:4d} targets: "
            f"{row['ms_per_cpi']:.3f} ms/CPI"
        )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
