"""crnsim benchmarks: one command, everything measured side by side in one process.

    python benchmarks/run.py            # full measurement (about 3–4 minutes on 2 cores)
    python benchmarks/run.py --quick    # small sizes, few repeats: checks that it works (CI)
    make bench                          # installs the extra 'bench', then the full run

Measured, in order, and printed as tables; also written to benchmarks/results/latest.json
(machine, versions, date, commit, load average) — see docs/performance.md for how to read
them:

1. Node tracking, per filter step. The measurements of one default run (15 nodes, ~20
   targets, 2000 CPIs, seed 0) go through crnsim's engine, Stone Soup
   (KalmanPredictor/KalmanUpdater, one Track per (node, target)), filterpy (one
   KalmanFilter per track) and a textbook per-object 4×4 numpy filter. Every one must
   reproduce crnsim's node-track estimates to 1e-8. crnsim's time is the whole
   ``simulate_nodes`` call (drawing the measurements included) divided by the filter steps
   (rows of the ``node_tracks`` trace); the per-object filters are timed on the same rows,
   over a prefix of the run when the whole would take too long (said in the output).
2. A default ``crnsim.simulate`` run, stage by stage (targets, nodes, fusion center), and
   ``crnsim reproduce`` (100 runs per curve, all cores) in a subprocess; the latter is
   skipped with --quick.
3. Scaling: time per CPI of the network stage (``simulate_network``) as nodes × targets grow
   from 15 × 20 to 240 × 320 (targets through birth_rate = N̄ · retire_prob).
4. The AoI solver (``crnsim.policies.aoi.solve``): time per decision of every method as M and
   the number of FC tracks J grow, for C = 5 and C = ⌊M/3⌋; the exact ``coverage`` only until
   a decision takes more than a second.
5. The targets of issue 8: a default run ≤ 15 ms (median over seeds); a run 16× as long
   ≤ 18× its time; peak memory of long and large runs, each in a fresh subprocess; a trivial
   Python policy ≤ 2× the built-in round-robin. --quick runs fewer seeds and smaller memory
   runs, and says so.
6. The targets of issue 9: a default run of every built-in policy (and of a few notable
   variants) ≤ 2× the default ``aoi`` run, all timed interleaved in the same rounds, with
   each policy's mean load |K[t]|; and the cost of GOSPA, a default run with it against one
   with ``crnsim.metrics.gospa_per_period`` replaced by a no-op (interleaved), ≤ 1.30×.
   --quick runs fewer seeds and repeats.

crnsim has one engine (numba-compiled steps); its deprecated ``engine=`` argument runs the
same code whatever the value, so there is no engine column. Stone Soup and
filterpy are optional (``pip install -e '.[bench]'``); when absent their rows are skipped with
a note. Timings are medians of repeats (time.perf_counter); nothing here passes or fails on a
time or a memory size: each target is printed with its goal and "met" or "NOT met". The
command exits 1 only if an estimate or a result disagrees with what it must equal, or if a
subprocess (``crnsim reproduce``, a memory run) fails.
"""

from __future__ import annotations

import argparse
import bisect
import datetime as dt_mod
import importlib.metadata
import json
import os
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from collections import namedtuple
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba
import numpy as np

import crnsim
from crnsim import kalman
from crnsim import metrics as crn_metrics
from crnsim.node_history import simulate_nodes
from crnsim.nodes import NodeStage
from crnsim.policies import AoI, KernelPolicy
from crnsim.policies.aoi import METHODS, solve
from crnsim.policies.compiled import Kernels
from crnsim.policies.round_robin import RoundRobin
from crnsim.simulation import run_fusion_center, simulate_network, streams
from crnsim.targets import simulate_targets

ROOT = Path(__file__).resolve().parent.parent
#: Goals: issue 4 (per-step ratios, reproduce) and issue 8 item 6 (the rest).
GOALS = {
    "stonesoup": 300.0,
    "filterpy": 30.0,
    "reproduce_s": 30.0,
    "default_run_s": 0.015,
    "long_run_ratio": 18.0,
    "long_run_factor": 16,
    "memory_long_mib": 1024.0,
    "memory_large_mib": 1536.0,
    "python_policy_ratio": 2.0,
    "policy_ratio": 2.0,
    "gospa_ratio": 1.30,
    "compiled_user_ratio": 1.2,
    "coverage_ratio": 2.0,
}
#: Issue 9's notable variants, timed beside every name of ``crnsim.policies.available()``.
POLICY_VARIANTS = [
    "aoi:hungarian",
    "aoi:coverage",
    "aoi:coverage-greedy",
    "aoi:additive",
    "aoi:index=whittle",
    "aoii:overflow=cap",
]


# --- helpers ------------------------------------------------------------------------------
def median_time(fn: Callable[..., Any], repeat: int, setup: Callable[[], Any] | None = None):
    """Median wall time of ``fn()`` (or ``fn(setup())``, setup untimed) over ``repeat`` runs."""
    times = []
    for _ in range(repeat):
        arg = setup() if setup is not None else None
        t0 = time.perf_counter()
        fn() if setup is None else fn(arg)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def timed(fn: Callable[[], Any], repeat: int) -> tuple[float, float]:
    """Median wall time and median CPU time of this process (all threads) over ``repeat``."""
    wall, cpu = [], []
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        fn()
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
    return statistics.median(wall), statistics.median(cpu)


def version(dist: str) -> str | None:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None


def machine_info() -> dict[str, Any]:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:
        cores = os.cpu_count() or 1
    try:
        commit = subprocess.run(
            ["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(ROOT), "status", "--porcelain", "src"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        commit += " (src modified)" if dirty else ""
    except (OSError, subprocess.CalledProcessError):
        commit = None
    mem = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                mem = f"{int(line.split()[1]) / 2**20:.0f} GiB"
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": cores,
        "memory": mem,
        "platform": platform.platform(),
        "date": dt_mod.datetime.now().astimezone().isoformat(timespec="seconds"),
        "load_average_1min_at_start": load_average(),
        "commit": commit,
        "versions": {
            "python": platform.python_version(),
            "crnsim": crnsim.__version__,
            **{
                d: version(d)
                for d in ("numpy", "scipy", "pandas", "numba", "stonesoup", "filterpy")
            },
        },
    }


def load_average() -> float | None:
    """The 1-minute load average, where the OS reports one."""
    try:
        return round(os.getloadavg()[0], 2)
    except (AttributeError, OSError):
        return None


def print_table(title: str, headers: list[str], rows: list[list[Any]]) -> None:
    cells = [[h for h in headers]] + [["" if c is None else str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    print(f"\n{title}")
    for i, r in enumerate(cells):
        print(
            "  "
            + "  ".join(
                c.rjust(w) if j else c.ljust(w)
                for j, (c, w) in enumerate(zip(r, widths, strict=True))
            )
        )
        if i == 0:
            print("  " + "  ".join("-" * w for w in widths))


def fmt(x: float | None, digits: int = 3) -> str | None:
    return None if x is None else f"{x:.{digits}f}"


# --- 1. node tracking, per filter step ----------------------------------------------------
def work_rows(hist: Any) -> tuple[list[tuple[int, tuple[int, int], Any, float]], np.ndarray]:
    """One row per filter step of the trace: (cpi, (node, target), z or None, σ), and the
    reference estimates (n, 4) in the same order."""
    nt = hist.trace["node_tracks"]
    meas = hist.trace["measurements"]
    keys = ["cpi", "node", "target_id"]
    joined = nt[keys].merge(meas, on=keys, how="left", validate="one_to_one")
    var_of = meas.groupby(["node", "target_id"])["variance"].first()
    variance = var_of.reindex(list(zip(nt.node, nt.target_id, strict=True))).to_numpy()
    rows = []
    for c, k, j, zx, zy, v in zip(
        nt.cpi.tolist(),
        nt.node.tolist(),
        nt.target_id.tolist(),
        joined.zx.tolist(),
        joined.zy.tolist(),
        variance.tolist(),
        strict=True,
    ):
        z = None if zx != zx else (zx, zy)  # NaN: predicted only
        rows.append((c, (k, j), z, v))
    return rows, nt[["x", "y", "vx", "vy"]].to_numpy()


class TextbookTrack:
    """The per-object numpy baseline: one 4×4 Kalman filter object per track."""

    def __init__(self, z0, variance, f, q, h, speed_max):
        self.f, self.q, self.h = f, q, h
        self.r = variance * np.eye(2)
        self.x = np.array([z0[0], z0[1], 0.0, 0.0])
        self.p = np.diag([variance, variance, speed_max**2, speed_max**2])

    def step(self, z):
        self.x = self.f @ self.x
        self.p = self.f @ self.p @ self.f.T + self.q
        if z is not None:
            s = self.h @ self.p @ self.h.T + self.r
            k = self.p @ self.h.T @ np.linalg.inv(s)
            self.x = self.x + k @ (np.asarray(z) - self.h @ self.x)
            self.p = (np.eye(4) - k @ self.h) @ self.p


def model_matrices(sc: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """F, Q = q·G·Gᵀ and H of docs/model.md, state [x, y, vx, vy]."""
    f = kalman.transition(sc.dt)
    g = np.vstack((sc.dt**2 / 2 * np.eye(2), sc.dt * np.eye(2)))
    q = sc.process_noise * g @ g.T
    h = np.hstack((np.eye(2), np.zeros((2, 2))))
    return f, q, h


def textbook_runner(sc: Any) -> Callable[[list], list]:
    f, q, h = model_matrices(sc)

    def run(rows):
        objs: dict[tuple[int, int], TextbookTrack] = {}
        out = []
        for _, key, z, var in rows:
            obj = objs.get(key)
            if obj is None:
                obj = objs[key] = TextbookTrack(z, var, f, q, h, sc.speed_max)
            else:
                obj.step(z)
            out.append(obj.x)
        return out

    return run


def filterpy_runner(sc: Any) -> Callable[[list], list] | None:
    try:
        from filterpy.kalman import KalmanFilter
    except ImportError:
        return None
    f, q, h = model_matrices(sc)
    v2 = sc.speed_max**2

    def run(rows):
        kfs: dict[tuple[int, int], KalmanFilter] = {}
        out = []
        for _, key, z, var in rows:
            kf = kfs.get(key)
            if kf is None:
                kf = kfs[key] = KalmanFilter(dim_x=4, dim_z=2)
                kf.F, kf.Q, kf.H = f, q, h
                kf.R = var * np.eye(2)
                kf.x = np.array([[z[0]], [z[1]], [0.0], [0.0]])
                kf.P = np.diag([var, var, v2, v2])
            else:
                kf.predict()
                if z is not None:
                    kf.update(np.array([[z[0]], [z[1]]]))
            out.append(kf.x)  # filterpy rebinds x on every step, so this is a snapshot
        return out

    return run


def stonesoup_runner(sc: Any) -> Callable[[list], list] | None:
    """Stone Soup with crnsim's exact model (docs/model.md); its state order is [x, vx, y, vy]."""
    try:
        from stonesoup.models.measurement.linear import LinearGaussian
        from stonesoup.models.transition.linear import (
            CombinedLinearGaussianTransitionModel,
            ConstantVelocity,
        )
        from stonesoup.predictor.kalman import KalmanPredictor
        from stonesoup.types.array import CovarianceMatrix, StateVector
        from stonesoup.types.detection import Detection
        from stonesoup.types.hypothesis import SingleHypothesis
        from stonesoup.types.state import GaussianState
        from stonesoup.types.track import Track
        from stonesoup.updater.kalman import KalmanUpdater
    except ImportError:
        return None

    class DiscreteWhiteAccelerationCV(ConstantVelocity):
        """Stone Soup's 1-D constant velocity with crnsim's noise, Q = q·G·Gᵀ.

        ``ConstantVelocity`` itself has the continuous white-noise Q = q·[[dt³/3, dt²/2],
        [dt²/2, dt]]; crnsim's piecewise-constant acceleration has q·[[dt⁴/4, dt³/2],
        [dt³/2, dt²]]. F is unchanged.
        """

        def covar(self, time_interval, **kwargs):
            d = time_interval.total_seconds()
            qd = self.noise_diff_coeff
            return CovarianceMatrix(qd * np.array([[d**4 / 4, d**3 / 2], [d**3 / 2, d**2]]))

    axis = DiscreteWhiteAccelerationCV(noise_diff_coeff=sc.process_noise)
    transition = CombinedLinearGaussianTransitionModel([axis, axis])
    v2 = sc.speed_max**2
    start = dt_mod.datetime(2000, 1, 1)
    stamps = [start + dt_mod.timedelta(seconds=n * sc.dt) for n in range(sc.n_cpi)]

    def run(rows):
        predictor = KalmanPredictor(transition)
        updater = KalmanUpdater(measurement_model=None)  # each Detection carries its σ
        tracks: dict[tuple[int, int], Track] = {}
        models: dict[tuple[int, int], LinearGaussian] = {}
        out = []
        for cpi, key, z, var in rows:
            ts = stamps[cpi]
            track = tracks.get(key)
            if track is None:
                models[key] = LinearGaussian(
                    ndim_state=4, mapping=(0, 2), noise_covar=CovarianceMatrix(var * np.eye(2))
                )
                prior = GaussianState(
                    StateVector([z[0], 0.0, z[1], 0.0]),
                    CovarianceMatrix(np.diag([var, v2, var, v2])),
                    timestamp=ts,
                )
                track = tracks[key] = Track([prior])
            else:
                prediction = predictor.predict(track.state, timestamp=ts)
                if z is None:
                    track.append(prediction)
                else:
                    det = Detection(
                        StateVector([z[0], z[1]]), timestamp=ts, measurement_model=models[key]
                    )
                    track.append(updater.update(SingleHypothesis(prediction, det)))
            out.append(track.state.state_vector)
        return out

    return run


def bench_tracking(quick: bool, problems: list[str]) -> dict[str, Any]:
    sc = crnsim.Scenario()
    seed = 0
    truth, hist = simulate_network(sc, streams(seed), trace=True)
    is_update = np.zeros(sc.n_cpi, dtype=bool)
    is_update[hist.update_cpis] = True
    rows, ref = work_rows(hist)
    n_steps = len(rows)
    n_meas = len(hist.trace["measurements"])
    res: dict[str, Any] = {
        "workload": f"Scenario(), seed {seed}, {sc.n_nodes} nodes, "
        f"N̄ = {sc.mean_targets:g} targets, {sc.n_cpi} CPIs",
        "filter_steps": n_steps,
        "measurements": n_meas,
        "tracks": int(hist.node.size),
    }

    # crnsim: the whole simulate_nodes call, untraced, from a fresh noise stream each time.
    repeat = 3 if quick else 15
    out = simulate_nodes(sc, truth, is_update, streams(seed)["noise"])  # also the warm-up
    t = median_time(
        lambda rng: simulate_nodes(sc, truth, is_update, rng),
        repeat,
        setup=lambda: streams(seed)["noise"],
    )
    same = all(
        np.array_equal(getattr(out, a), getattr(hist, a))
        for a in ("snap_track", "snap_pos", "snap_vel", "snap_cov", "interesting", "retired")
    )
    crn = {"run_s": t, "us_per_step": 1e6 * t / n_steps, "equals_traced_reference": same}
    if not same:
        problems.append("an untraced simulate_nodes run differs from the traced one")
    res["crnsim"] = crn

    # Per-object filters on the same rows; a prefix of CPIs where the whole takes too long.
    cpis = [r[0] for r in rows]
    plans = {
        "textbook-numpy": (textbook_runner(sc), 300 if quick else sc.n_cpi, 2 if quick else 3),
        "filterpy": (filterpy_runner(sc), 300 if quick else sc.n_cpi, 2 if quick else 3),
        "stonesoup": (stonesoup_runner(sc), 30 if quick else 400, 2 if quick else 3),
    }
    base: dict[str, Any] = {}
    for name, (runner, n_cpi, rep) in plans.items():
        if runner is None:
            base[name] = {"skipped": f"{name} not installed (pip install -e '.[bench]')"}
            continue
        n = bisect.bisect_left(cpis, n_cpi)
        part = rows[:n]
        runner(rows[: bisect.bisect_left(cpis, 5)])  # warm-up: imports, caches
        times, est = [], None
        for _ in range(rep):
            t0 = time.perf_counter()
            est = runner(part)
            times.append(time.perf_counter() - t0)
        t = statistics.median(times)
        got = np.array([np.asarray(x, dtype=float).ravel() for x in est])
        if name == "stonesoup":
            got = got[:, [0, 2, 1, 3]]  # [x, vx, y, vy] → [x, y, vx, vy]
        err = float(np.abs(got - ref[:n]).max())
        base[name] = {
            "cpis": n_cpi,
            "steps": n,
            "prefix": n_cpi < sc.n_cpi,
            "run_s": t,
            "us_per_step": 1e6 * t / n,
            "max_abs_diff": err,
            "repeats": rep,
            "ratio": (1e6 * t / n) / crn["us_per_step"],
        }
        if err > 1e-8:
            problems.append(f"{name} estimates differ from crnsim's by {err:.2e} (> 1e-8)")
    res["baselines"] = base
    goals = {}
    for name in ("stonesoup", "filterpy"):
        if "skipped" not in base[name]:
            ratio = base[name]["ratio"]
            goals[name] = {"goal": GOALS[name], "ratio": ratio, "met": ratio >= GOALS[name]}
    res["goals"] = goals

    table = [
        [
            "crnsim",
            n_steps,
            fmt(crn["us_per_step"]),
            "1.00×",
            "untraced = traced" if same else "untraced ≠ traced",
        ]
    ]
    for name, b in base.items():
        if "skipped" in b:
            table.append([name, None, None, None, b["skipped"]])
            continue
        scope = f"{b['steps']} (first {b['cpis']} CPIs)" if b["prefix"] else b["steps"]
        table.append(
            [name, scope, fmt(b["us_per_step"]), f"{b['ratio']:.0f}×", f"{b['max_abs_diff']:.1e}"]
        )
    print_table(
        f"1. Node tracking, per filter step. {res['workload']}:\n"
        f"   {n_meas} measurements, {n_steps} filter steps",
        ["tracker", "steps timed", "µs/step", "÷ crnsim", "max |Δ|"],
        table,
    )
    print(
        "  crnsim's time is the whole simulate_nodes call (drawing all measurements,\n"
        "  filters, snapshots, flags) ÷ filter steps (rows of the node_tracks trace); the\n"
        "  others run only the filters on the same measurements. Stone Soup's state\n"
        "  [x, vx, y, vy] is mapped to [x, y, vx, vy]; its ConstantVelocity Q is replaced\n"
        "  by crnsim's q·G·Gᵀ."
    )
    for name in ("stonesoup", "filterpy"):
        if name not in goals:
            print(f"  goal ≥ {GOALS[name]:.0f}× {name}: not measured ({name} not installed)")
    for name, g in goals.items():
        verdict = "met" if g["met"] else "NOT met"
        print(f"  goal ≥ {g['goal']:.0f}× {name}: {g['ratio']:.0f}×, {verdict}")
    return res


# --- 2. a default run, stage by stage, and crnsim reproduce --------------------------------
def consume(stage: NodeStage) -> None:
    """Run the node stage block by block, keeping nothing (as a run consumes it)."""
    for _ in stage:
        pass


def bench_default_run(quick: bool, problems: list[str]) -> dict[str, Any]:
    sc = crnsim.Scenario()
    repeat = 3 if quick else 15
    res: dict[str, Any] = {"seed": 0, "repeats": repeat}
    run = crnsim.simulate(sc, "aoi", seed=0)  # warm-up
    truth, hist = simulate_network(sc, streams(0))
    is_update = streams(0)["schedule"].random(sc.n_cpi) < sc.update_prob
    whole = run_fusion_center(sc, truth, hist, AoI(), streams(0)["policy"])  # warm-up
    # Each from its own fresh stream (making the streams, ~0.05 ms, is inside the time).
    stages = {
        "simulate": lambda: crnsim.simulate(sc, "aoi", seed=0),
        "targets": lambda: simulate_targets(sc, streams(0)["scene"]),
        "nodes": lambda: consume(NodeStage(sc, truth, is_update, streams(0)["noise"])),
        "network_stage": lambda: simulate_network(sc, streams(0)),
        "fc_stage": lambda: run_fusion_center(sc, truth, hist, AoI(), streams(0)["policy"]),
    }
    for name, fn in stages.items():
        res[f"{name}_s"], res[f"{name}_cpu_s"] = timed(fn, repeat)
    # The FC over the joined history must give the very run simulate gave, block by block.
    same = all(
        getattr(run, name).equals(getattr(whole, name))
        for name in ("periods", "errors", "peaks", "nodes")
    )
    res["fc_stage_equals_simulate"] = same
    if not same:
        problems.append("run_fusion_center over the joined network differs from simulate")
    labels = {
        "simulate": "crnsim.simulate(Scenario(), 'aoi', seed=0)",
        "targets": "  targets (simulate_targets)",
        "nodes": "  nodes (NodeStage, block by block)",
        "network_stage": "  network stage joined (simulate_network)",
        "fc_stage": "  fusion center + AoI + tables (run_fusion_center)",
    }
    rows = [
        [label, fmt(1e3 * res[f"{k}_s"], 1), fmt(1e3 * res[f"{k}_cpu_s"], 1)]
        for k, label in labels.items()
    ]
    print_table(
        f"2. A default run (15 nodes, C = 5, AoI, 2000 CPIs, seed 0), median of {repeat}",
        ["", "wall ms", "CPU ms"],
        rows,
    )
    print(
        "  Each stage is timed alone, from its own fresh stream; simulate interleaves\n"
        "  them block by block. run_fusion_center's tables equal simulate's: "
        + ("yes" if same else "NO")
        + ".\n  The goal (≤ 15 ms) is judged in section 5, over several seeds."
    )
    return res


def bench_coverage(quick: bool) -> dict[str, Any]:
    """Default runs of the paper's network with node positions, disk coverage and range
    noise, and of the ``journal`` preset (issue 20's goal: ≤ 2× the paper's), against the
    paper's default run, interleaved in this process, per seed."""
    paper = crnsim.Scenario()
    disk = crnsim.Scenario(
        **{"layout.kind": "uniform", "sensing.kind": "disk", "noise.kind": "range"}
    )
    journal = crnsim.Scenario.preset("journal")
    for sc in (paper, disk, journal):  # warm-up
        crnsim.simulate(sc, "aoi", seed=0)
    repeat = 3 if quick else 15
    times: dict[str, list[float]] = {"paper": [], "coverage": [], "journal": []}
    for i in range(repeat):
        for name, sc in (("paper", paper), ("coverage", disk), ("journal", journal)):
            times[name].append(timed(lambda i=i, sc=sc: crnsim.simulate(sc, "aoi", seed=i), 1)[0])
    paper_t = np.array(times["paper"])
    ratio = float(np.median(np.array(times["coverage"]) / paper_t))
    journal_ratio = float(np.median(np.array(times["journal"]) / paper_t))
    goal = GOALS["coverage_ratio"]
    res = {
        "repeats": repeat,
        "paper_ms": 1e3 * float(np.median(paper_t)),
        "coverage_ms": 1e3 * float(np.median(times["coverage"])),
        "journal_ms": 1e3 * float(np.median(times["journal"])),
        "ratio": ratio,
        "journal_ratio": journal_ratio,
        "goal_ratio": goal,
        "goal_met": ratio <= goal,
        "journal_goal_met": journal_ratio <= goal,
    }
    print_table(
        f"2b. Node positions, disks, range noise; the journal preset, median of {repeat} seeds",
        ["", "wall ms", "÷ paper"],
        [
            ["the paper's default run (aoi)", fmt(res["paper_ms"], 1), "1.00×"],
            [
                "  with layout uniform, sensing disk, noise range",
                fmt(res["coverage_ms"], 1),
                f"{ratio:.2f}×",
            ],
            [
                "  the journal preset (2,000 update periods)",
                fmt(res["journal_ms"], 1),
                f"{journal_ratio:.2f}×",
            ],
        ],
    )
    for what, r in (("coverage", ratio), ("journal", journal_ratio)):
        verdict = "met" if r <= goal else "NOT met"
        print(f"  {what}: {r:.2f}× the paper's (per seed, interleaved); goal ≤ {goal:.0f}×: "
              f"{verdict}")  # fmt: skip
    print(
        "  The journal preset has 5× the paper's update periods (every CPI) and 20 nodes;\n"
        "  its FC steps run in each of them."
    )
    return res


def bench_reproduce(quick: bool, problems: list[str]) -> dict[str, Any]:
    if quick:
        print("\n   crnsim reproduce: skipped with --quick")
        return {"skipped": "--quick"}
    with tempfile.TemporaryDirectory(prefix="crnsim-bench-") as tmp:
        cmd = [sys.executable, "-m", "crnsim", "reproduce", "--out", str(Path(tmp) / "paper")]
        env = {**os.environ, "COLUMNS": "200"}
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
        wall = time.perf_counter() - t0
    res: dict[str, Any] = {"command": "crnsim reproduce --out <tmp>", "wall_s": wall}
    found = re.search(r"\(([\d.]+) s on (\d+) workers\)", proc.stdout)
    if found:
        res["reported_s"], res["workers"] = float(found.group(1)), int(found.group(2))
    if proc.returncode != 0:
        res["error"] = proc.stderr[-2000:]
        problems.append(f"crnsim reproduce failed (exit {proc.returncode})")
    res["goal_s"] = GOALS["reproduce_s"]
    res["goal_met"] = proc.returncode == 0 and wall < GOALS["reproduce_s"]
    inner = f", {res['reported_s']:.1f} s reported by it" if found else ""
    workers = f" on {res['workers']} workers" if found else ""
    verdict = "met" if res["goal_met"] else "NOT met"
    print(
        f"\n   crnsim reproduce (100 runs per curve{workers}): {wall:.1f} s wall in a\n"
        f"   subprocess{inner}; goal < {GOALS['reproduce_s']:.0f} s: {verdict}"
    )
    return res


# --- 3. scaling of the network stage --------------------------------------------------------
def bench_scaling(quick: bool) -> dict[str, Any]:
    sizes = [(15, 20), (30, 40), (60, 80), (120, 160), (240, 320)]
    if quick:
        sizes = sizes[:2]
    n_cpi = 500 if quick else 1000
    retire = crnsim.Scenario().retire_prob
    out = []
    for m, n_targets in sizes:
        sc = crnsim.Scenario(n_nodes=m, birth_rate=n_targets * retire, n_cpi=n_cpi)
        repeat = 2 if quick else (5 if m <= 60 else 2)
        _, hist = simulate_network(sc, streams(1))  # warm-up
        t = median_time(lambda s=sc: simulate_network(s, streams(1)), repeat)
        steps = int((hist.retired - hist.started).sum())
        out.append(
            {
                "nodes": m,
                "targets": n_targets,
                "n_cpi": n_cpi,
                "repeats": repeat,
                "filter_steps": steps,
                "steps_per_cpi": steps / n_cpi,
                "ms_per_cpi": 1e3 * t / n_cpi,
                "us_per_step": 1e6 * t / steps,
            }
        )
    table = [
        [
            f"{r['nodes']} × {r['targets']}",
            f"{r['steps_per_cpi']:.0f}",
            fmt(r["ms_per_cpi"]),
            fmt(r["us_per_step"]),
        ]
        for r in out
    ]
    print_table(
        f"3. Network stage (truth + schedule + nodes, joined), {n_cpi} CPIs, seed 1",
        ["nodes × targets", "steps/CPI", "ms/CPI", "µs/step"],
        table,
    )
    print("  Memory of large runs: section 5 (each in a fresh process).")
    return {"n_cpi": n_cpi, "rows": out}


# --- 4. the AoI solver ----------------------------------------------------------------------
def aoi_weights_like(rng: np.random.Generator, m: int, j: int, sc: Any):
    """W like an FC's: ~20 % Δ/σ (Δ ~ 1…20 update periods, σ ~ InvGamma(2, 1)), ~70 % γ and
    ~10 % β; rows scaled by α̃ (half the nodes available: 1, else α)."""
    u = rng.random((m, j))
    age = rng.integers(1, 21, (m, j)).astype(np.float64)
    sigma = sc.variance_scale / rng.gamma(sc.variance_shape, 1.0, (m, j))
    f = np.where(u < 0.2, age / sigma, np.where(u < 0.9, sc.gamma, sc.beta))
    node_weight = np.where(rng.random(m) < 0.5, 1.0, sc.alpha)
    return node_weight[:, None] * f, node_weight


def bench_aoi(quick: bool) -> dict[str, Any]:
    sc = crnsim.Scenario()
    rng = np.random.default_rng(4)
    capacities = {"C = 5": lambda m: 5, "C = M/3": lambda m: max(1, m // 3)}
    poly = [(15, 20), (30, 60), (60, 120), (125, 250), (250, 500), (500, 1000), (1000, 2000)]
    exact = [(15, 20), (20, 40), (30, 60), (45, 90), (60, 120), (90, 180), (125, 250), (180, 360)]
    exact += [(250, 500), (360, 720), (500, 1000), (1000, 2000)]
    if quick:
        poly, exact = poly[:2], exact[:3]
    w0, nw0 = aoi_weights_like(rng, 15, 20, sc)
    for method in METHODS:
        solve(w0, 5, method, nw0)  # warm-up: imports, cached subsets
    rows: list[dict[str, Any]] = []

    def measure(method, m, j, c, draws):
        times = []
        for _ in range(draws):
            w, nw = aoi_weights_like(rng, m, j, sc)
            t0 = time.perf_counter()
            solve(w, c, method, nw)
            times.append(time.perf_counter() - t0)
            if method == "coverage" and times[-1] > 1.0:
                break  # one slow decision is enough to know
        return statistics.median(times), len(times)

    for rule, cap in capacities.items():
        for method in METHODS:
            grid = exact if method == "coverage" else poly
            for m, j in grid:
                draws = 3 if quick or m >= 500 else 7
                t, n = measure(method, m, j, cap(m), draws)
                rows.append(
                    {"method": method, "capacity": rule, "M": m, "J": j, "C": cap(m)}
                    | {"ms_per_decision": 1e3 * t, "draws": n}
                )
                if method == "coverage" and t > 1.0:
                    break
    sizes = sorted({(r["M"], r["J"]) for r in rows})
    for rule in capacities:
        table = []
        for m, j in sizes:
            cells = [f"{m} × {j}", capacities[rule](m)]
            for method in METHODS:
                hit = [
                    r
                    for r in rows
                    if (r["M"], r["J"], r["method"], r["capacity"]) == (m, j, method, rule)
                ]
                cells.append(fmt(hit[0]["ms_per_decision"]) if hit else None)
            table.append(cells)
        print_table(
            f"4. AoI solver, ms per decision, {rule} (median over random W)",
            ["M × J", "C", *METHODS],
            table,
        )
    print(
        "  W: ~20 % Δ/σ, ~70 % γ = −1, ~10 % β = 1, rows × α̃; exact coverage stops\n"
        "  growing once a decision takes > 1 s (blank: not run)."
    )
    return {
        "weights": "20% Δ/σ (Δ~U{1..20}, σ~InvGamma(2,1)), 70% γ=-1, 10% β=1; rows × α̃ "
        "(half available, else α=0.01)",
        "rows": rows,
    }


# --- 5. the targets of issue 8 ---------------------------------------------------------------
class FirstAvailable:
    """Issue 8's trivial Python policy: the first C available nodes (lowest index first),
    filled up with the lowest-index unavailable ones."""

    name = "first-available"

    def select(self, view: Any, rng: np.random.Generator) -> np.ndarray:
        return np.argsort(~view.available, kind="stable")[: view.capacity]


class PythonRoundRobin(RoundRobin):
    """crnsim's round-robin through the Python driver: a subclass that overrides ``select``
    (with the same answers) runs as Python. Its run must equal the built-in's."""

    def select(self, view: Any, rng: np.random.Generator) -> np.ndarray:
        return super().select(view, rng)


UserCycle = namedtuple("UserCycle", "next_node")


@numba.njit
def user_cycle_select(state, fc, prm, sn, p, t, available, out):  # type: ignore[no-untyped-def]
    m = available.shape[0]
    for c in range(out.shape[0]):
        out[c] = (state.next_node[0] + c) % m
    return out.shape[0]


@numba.njit
def user_cycle_observe(state, selected, reports):  # type: ignore[no-untyped-def]
    if selected.shape[0] > 0:
        state.next_node[0] = selected[selected.shape[0] - 1] + 1


class CompiledUserRoundRobin(KernelPolicy):
    """Round-robin as a user writes it with ``numba.njit`` (docs/custom-policies.md): the
    engine compiles its loop around these kernels once per process. Goal: ≤ 1.2× the
    built-in round-robin, with the same run."""

    def kernels(self, setting: Any) -> Kernels:
        state = UserCycle(np.zeros(1, dtype=np.intp))
        return Kernels(user_cycle_select, user_cycle_observe, state, setting.scenario.n_selected)


def over_seeds(sc: Any, policy: Callable[[], Any], seeds: list[int], repeat: int):
    """Per seed, the median (wall, CPU) of ``repeat`` runs of ``simulate(sc, policy(), s)``."""
    return {s: timed(lambda s=s: crnsim.simulate(sc, policy(), seed=s), repeat) for s in seeds}


def median_of(times: dict[int, tuple[float, float]], seeds: list[int] | None = None):
    keys = list(times) if seeds is None else seeds
    return (
        statistics.median(times[s][0] for s in keys),
        statistics.median(times[s][1] for s in keys),
    )


def stage_times(sc: Any, seed: int, repeat: int) -> dict[str, float]:
    """Median wall and CPU time of a run's targets, of its node stage (consumed block by
    block) and of the whole ``simulate``; what is left (FC, policy, tables) is the
    difference."""
    rng = streams(seed)
    truth = simulate_targets(sc, rng["scene"])
    is_update = rng["schedule"].random(sc.n_cpi) < sc.update_prob
    fns = {
        "targets": lambda: simulate_targets(sc, streams(seed)["scene"]),
        "nodes": lambda: consume(NodeStage(sc, truth, is_update, streams(seed)["noise"])),
        "simulate": lambda: crnsim.simulate(sc, "aoi", seed=seed),
    }
    out: dict[str, float] = {}
    for name, fn in fns.items():
        out[f"{name}_s"], out[f"{name}_cpu_s"] = timed(fn, repeat)
    for kind in ("_s", "_cpu_s"):
        out[f"rest{kind}"] = out[f"simulate{kind}"] - out[f"targets{kind}"] - out[f"nodes{kind}"]
    return out


#: Run in a fresh interpreter: import, warm up with a default run, then the measured run.
#: Peak RSS is the kernel's high-water mark of this process's own memory (VmHWM, Linux) and
#: ru_maxrss. On Linux a child's ru_maxrss starts at its parent's RSS at the fork (the
#: counter survives exec), so where VmHWM exists it is the number judged.
MEMORY_SCRIPT = """
import json, resource, sys, time
def peak():
    kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    maxrss = kib / (2**20 if sys.platform == "darwin" else 2**10)
    try:
        with open("/proc/self/status") as f:
            hwm = next(int(l.split()[1]) for l in f if l.startswith("VmHWM:")) / 2**10
    except (OSError, StopIteration):
        hwm = None
    return {"hwm": hwm, "maxrss": maxrss, "peak": maxrss if hwm is None else hwm}
def reset_peak():  # Linux ≥ 4.0: VmHWM := current RSS
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False
import crnsim
after_import = peak()
t0 = time.perf_counter()
crnsim.simulate(crnsim.Scenario(), "aoi", seed=0)
warmup = time.perf_counter() - t0
after_warmup = peak()
sc = crnsim.Scenario(**json.loads(sys.argv[1]))
reset = after_warmup["hwm"] is not None and reset_peak()
t0 = time.perf_counter()
run = crnsim.simulate(sc, "aoi", seed=0)
wall = time.perf_counter() - t0
end = peak()
peak_mib = max(end["peak"], after_warmup["peak"])
print(json.dumps({"after_import_mib": after_import["peak"],
                  "after_warmup_mib": after_warmup["peak"], "peak_mib": peak_mib,
                  "run_peak_mib": end["hwm"] if reset else None,
                  "measure": "ru_maxrss" if end["hwm"] is None else "VmHWM",
                  "ru_maxrss_mib": end["maxrss"], "warmup_s": warmup, "run_s": wall,
                  "periods": len(run.periods), "error_rows": len(run.errors)}))
"""


def memory_run(fields: dict[str, Any]) -> dict[str, Any]:
    """Peak RSS of a fresh process that imports crnsim, warms up, and runs ``fields``."""
    proc = subprocess.run(
        [sys.executable, "-c", MEMORY_SCRIPT, json.dumps(fields)],
        capture_output=True,
        text=True,
    )
    if proc.returncode != 0 or not proc.stdout.strip():
        return {"error": proc.stderr[-2000:], "returncode": proc.returncode}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def expected_first_available(available: list[int], capacity: int, m: int) -> list[int]:
    others = [k for k in range(m) if k not in set(available)]
    return sorted((list(available) + others)[:capacity])


def bench_targets(quick: bool, problems: list[str]) -> dict[str, Any]:
    sc = crnsim.Scenario()
    retire = sc.retire_prob
    seeds = list(range(3 if quick else 10))
    long_seeds = seeds[: 2 if quick else 5]
    repeat = 1 if quick else 3
    factor = int(GOALS["long_run_factor"])
    long_sc = sc.replace(n_cpi=factor * sc.n_cpi)
    res: dict[str, Any] = {"seeds": seeds, "long_run_seeds": long_seeds, "repeats": repeat}

    # (a) a default run, and (b) one 16× as long: per seed the median of `repeat` runs.
    crnsim.simulate(sc, "aoi", seed=0)  # warm-up
    default = over_seeds(sc, lambda: "aoi", seeds, repeat)
    crnsim.simulate(long_sc, "aoi", seed=0)  # warm-up
    long = over_seeds(long_sc, lambda: "aoi", long_seeds, max(1, repeat - 1))
    d_wall, d_cpu = median_of(default)
    ratio = median_of(long)[0] / median_of(default, long_seeds)[0]
    cpu_ratio = median_of(long)[1] / median_of(default, long_seeds)[1]
    res["default_run"] = {
        "per_seed_wall_s": {s: w for s, (w, _) in default.items()},
        "wall_s": d_wall,
        "cpu_s": d_cpu,
        "goal_s": GOALS["default_run_s"],
        "met": d_wall <= GOALS["default_run_s"],
    }
    res["long_run"] = {
        "n_cpi": long_sc.n_cpi,
        "per_seed_wall_s": {s: w for s, (w, _) in long.items()},
        "wall_s": median_of(long)[0],
        "cpu_s": median_of(long)[1],
        "ratio": ratio,
        "cpu_ratio": cpu_ratio,
        "goal_ratio": GOALS["long_run_ratio"],
        "met": ratio <= GOALS["long_run_ratio"],
    }
    stages = {
        "default": stage_times(sc, 0, 3 if quick else 9),
        "long": stage_times(long_sc, 0, 1 if quick else 3),
    }
    res["stages_seed0"] = stages

    # (c) peak memory, each in a fresh subprocess.
    mem_cases = {
        "long": (
            {"n_cpi": 8_000 if quick else 80_000},
            GOALS["memory_long_mib"],
            "80,000",
        ),
        "large": (
            {"n_nodes": 240, "birth_rate": 320 * retire, "n_cpi": 500 if quick else 2_000},
            GOALS["memory_large_mib"],
            "2,000",
        ),
    }
    # Fill numba's cache for the source as it is now (a fresh process looks it up by a hash
    # of the source), so that the measured processes load the steps instead of compiling.
    subprocess.run(
        [sys.executable, "-c", "import crnsim; crnsim.simulate(crnsim.Scenario(), seed=0)"],
        capture_output=True,
    )
    memory: dict[str, Any] = {}
    for name, (fields, goal, full_cpis) in mem_cases.items():
        got = memory_run(fields)
        got.update({"scenario": fields, "goal_mib": goal, "reduced": quick})
        if "error" in got:
            problems.append(f"the {name} memory run failed (exit {got['returncode']})")
        else:
            got["met"] = None if quick else got["peak_mib"] <= goal
        got["full_cpis"] = full_cpis
        memory[name] = got
    res["memory"] = memory

    # (d) a trivial Python policy against the built-in round-robin, same scenario and seeds.
    for make in (lambda: "round-robin", FirstAvailable, PythonRoundRobin):
        crnsim.simulate(sc, make(), seed=0)  # warm-up
    builtin = over_seeds(sc, lambda: "round-robin", seeds, repeat)
    trivial = over_seeds(sc, FirstAvailable, seeds, repeat)
    py_rr = over_seeds(sc, PythonRoundRobin, seeds, repeat)
    rr_wall = median_of(builtin)[0]
    res["python_policy"] = {
        "round_robin_s": rr_wall,
        "first_available_s": median_of(trivial)[0],
        "python_round_robin_s": median_of(py_rr)[0],
        "ratio": median_of(trivial)[0] / rr_wall,
        "python_round_robin_ratio": median_of(py_rr)[0] / rr_wall,
        "goal_ratio": GOALS["python_policy_ratio"],
    }
    res["python_policy"]["met"] = res["python_policy"]["ratio"] <= GOALS["python_policy_ratio"]
    # (e) the same round-robin compiled by a user (issue 17: within 1.2× of the built-in).
    crnsim.simulate(sc, CompiledUserRoundRobin(), seed=0)  # warm-up: compiles its loop
    user = over_seeds(sc, CompiledUserRoundRobin, seeds, repeat)
    ratio = median_of(user)[0] / rr_wall
    u = crnsim.simulate(sc, CompiledUserRoundRobin(), seed=0)
    r = crnsim.simulate(sc, "round-robin", seed=0)
    same_user = all(getattr(u, n).equals(getattr(r, n)) for n in ("periods", "errors", "peaks"))
    res["compiled_user_policy"] = {
        "round_robin_s": rr_wall,
        "user_round_robin_s": median_of(user)[0],
        "ratio": ratio,
        "goal_ratio": GOALS["compiled_user_ratio"],
        "met": ratio <= GOALS["compiled_user_ratio"],
        "equals_builtin": same_user,
    }
    if not same_user:
        problems.append("the user's compiled round-robin differs from the built-in's run")
    # The Python-driven round-robin must be the built-in's run, and the trivial policy must
    # have selected what it says.
    a, b = (
        crnsim.simulate(sc, "round-robin", seed=0),
        crnsim.simulate(sc, PythonRoundRobin(), seed=0),
    )
    same = all(getattr(a, n).equals(getattr(b, n)) for n in ("periods", "errors", "peaks"))
    res["python_policy"]["python_round_robin_equals_builtin"] = same
    if not same:
        problems.append("round-robin run through the Python driver differs from the built-in")
    fa = crnsim.simulate(sc, FirstAvailable(), seed=0).periods
    wrong = sum(
        sorted(sel) != expected_first_available(av, sc.n_selected, sc.n_nodes)
        for sel, av in zip(fa["selected"], fa["available"], strict=True)
    )
    res["python_policy"]["first_available_wrong_periods"] = int(wrong)
    if wrong:
        problems.append(f"FirstAvailable's selection is not what it returns in {wrong} periods")

    print_report_targets(quick, res, stages)
    return res


def verdict(met: bool | None) -> str:
    return "not judged" if met is None else ("met" if met else "NOT met")


def print_report_targets(quick: bool, res: dict[str, Any], stages: dict[str, Any]) -> None:
    d, lg, pp, mem = res["default_run"], res["long_run"], res["python_policy"], res["memory"]
    n, nl = len(res["seeds"]), len(res["long_run_seeds"])
    factor = int(GOALS["long_run_factor"])
    rows = [
        [
            "default run, 2000 CPIs",
            f"≤ {1e3 * d['goal_s']:.0f} ms",
            f"{1e3 * d['wall_s']:.1f} ms",
            verdict(d["met"]),
        ],
        [
            f"{factor}× as long ({lg['n_cpi']} CPIs)",
            f"≤ {lg['goal_ratio']:.0f}×",
            f"{lg['ratio']:.1f}×",
            verdict(lg["met"]),
        ],
    ]
    for name, label in (("long", "memory, {} CPIs"), ("large", "memory, 240×320, {} CPIs")):
        m = mem[name]
        cpis = m["scenario"]["n_cpi"]
        if "error" in m:
            rows.append([label.format(cpis), f"≤ {m['goal_mib']:.0f} MiB", "failed", "-"])
            continue
        rows.append(
            [
                label.format(f"{cpis:,}"),
                f"≤ {m['goal_mib']:.0f} MiB",
                f"{m['peak_mib']:.0f} MiB",
                verdict(m["met"]),
            ]
        )
    rows.append(
        [
            "Python policy ÷ round-robin",
            f"≤ {pp['goal_ratio']:.0f}×",
            f"{pp['ratio']:.2f}×",
            verdict(pp["met"]),
        ]
    )
    cu = res["compiled_user_policy"]
    rows.append(
        [
            "user's compiled round-robin ÷ built-in",
            f"≤ {cu['goal_ratio']:.1f}×",
            f"{cu['ratio']:.2f}×",
            verdict(cu["met"]),
        ]
    )
    print_table(
        "5. Targets of issues 8 and 17" + (" — reduced with --quick" if quick else ""),
        ["target", "goal", "measured", ""],
        rows,
    )
    print(
        f"  crnsim.simulate(sc, policy, seed=s), AoI unless said. Wall time: median over\n"
        f"  seeds 0…{n - 1} ({nl} for the long run) of each seed's median of "
        f"{res['repeats']}, after a\n  warm-up; one process, single-threaded. CPU time: "
        f"default run {1e3 * d['cpu_s']:.1f} ms, {factor}× run\n  {1e3 * lg['cpu_s']:.0f} ms "
        f"({1e3 * lg['wall_s']:.0f} ms wall), a ratio of {lg['cpu_ratio']:.1f}× in CPU time."
    )
    sd, sl = stages["default"], stages["long"]
    print(f"  Seed 0 by stage, {lg['n_cpi'] // factor} → {lg['n_cpi']} CPIs (CPU ms, median):")
    for k, label in (
        ("targets_cpu_s", "targets"),
        ("nodes_cpu_s", "nodes (NodeStage)"),
        ("rest_cpu_s", "the rest: FC, policy, tables"),
        ("simulate_cpu_s", "simulate"),
    ):
        grow = f" ({sl[k] / sd[k]:.1f}×)" if sd[k] > 0 else ""
        print(f"    {label:<30} {1e3 * sd[k]:7.1f} → {1e3 * sl[k]:7.1f}{grow}")
    print("    (the rest is simulate − targets − nodes)")
    for name in ("long", "large"):
        m = mem[name]
        if "error" in m:
            continue
        during = "" if m["run_peak_mib"] is None else f" ({m['run_peak_mib']:.0f} during the run)"
        print(
            f"  memory, {name}: a fresh process; {m['measure']} {m['after_import_mib']:.0f} MiB "
            f"after import,\n    {m['after_warmup_mib']:.0f} after a warm-up default run "
            f"({m['warmup_s']:.1f} s), peak {m['peak_mib']:.0f}{during};\n"
            f"    the run took {m['run_s']:.1f} s."
        )
        if m["warmup_s"] > 2.0:
            print(
                "    (a slow warm-up means the numba cache was cold and the steps were compiled\n"
                "    in this process: the peak then includes the compiler's memory)"
            )
    if quick:
        print(
            "  --quick: memory runs at 8,000 CPIs (not 80,000) and 240×320 for 500 CPIs (not\n"
            f"  2,000), so not judged; {n} seeds, {res['repeats']} run each."
        )
    print(
        f"  Python policy: FirstAvailable {1e3 * pp['first_available_s']:.1f} ms, built-in "
        f"round-robin {1e3 * pp['round_robin_s']:.1f} ms;\n"
        f"    round-robin driven from Python {1e3 * pp['python_round_robin_s']:.1f} ms "
        f"({pp['python_round_robin_ratio']:.2f}×),\n    its run "
        + ("equal to" if pp["python_round_robin_equals_builtin"] else "DIFFERENT from")
        + " the built-in's."
    )
    print(
        f"  Compiled user policy: round-robin written with numba.njit "
        f"{1e3 * cu['user_round_robin_s']:.1f} ms\n    ({cu['ratio']:.2f}× the built-in), its run "
        + ("equal to" if cu["equals_builtin"] else "DIFFERENT from")
        + " the built-in's."
    )


# --- 6. the targets of issue 9 ---------------------------------------------------------------
GOSPA_COLUMNS = ["gospa", "gospa_localisation", "gospa_missed", "gospa_false"]


def bench_policies(quick: bool, problems: list[str]) -> dict[str, Any]:
    """Every built-in policy's default run against ``aoi``'s, and the cost of GOSPA."""
    sc = crnsim.Scenario()
    names = list(crnsim.policies.available()) + POLICY_VARIANTS
    seeds = list(range(2 if quick else 10))
    repeat = 1 if quick else 3
    res: dict[str, Any] = {"seeds": seeds, "repeats": repeat, "policies": names}

    # (a) Per round (a repeat of a seed), every policy once, the order rotated by one each
    # round: the policies share the load's drift instead of each meeting its own.
    for name in names:
        crnsim.simulate(sc, name, seed=0)  # warm-up: compiled steps, caches
    wall: dict[str, dict[int, list[float]]] = {n: {s: [] for s in seeds} for n in names}
    cpu: dict[str, dict[int, list[float]]] = {n: {s: [] for s in seeds} for n in names}
    load: dict[str, dict[int, float]] = {n: {} for n in names}
    rounds = [(r, s) for r in range(repeat) for s in seeds]
    for i, (_, s) in enumerate(rounds):
        k = i % len(names)
        for name in names[k:] + names[:k]:
            w0, c0 = time.perf_counter(), time.process_time()
            run = crnsim.simulate(sc, name, seed=s)
            cpu[name][s].append(time.process_time() - c0)
            wall[name][s].append(time.perf_counter() - w0)
            load[name][s] = float(run.periods["load"].mean())

    def med(t: dict[int, list[float]]) -> float:
        return statistics.median(statistics.median(v) for v in t.values())

    base_wall, base_cpu = med(wall["aoi"]), med(cpu["aoi"])
    rows = {}
    for name in names:
        w, c = med(wall[name]), med(cpu[name])
        rows[name] = {
            "wall_s": w,
            "cpu_s": c,
            "ratio": w / base_wall,
            "cpu_ratio": c / base_cpu,
            "mean_load": statistics.fmean(load[name].values()),
            "per_seed_wall_s": {s: statistics.median(v) for s, v in wall[name].items()},
            "builtin": name in crnsim.policies.available(),
        }
        rows[name]["met"] = rows[name]["ratio"] <= GOALS["policy_ratio"]
    res["runs"] = rows
    res["goal_ratio"] = GOALS["policy_ratio"]

    # (b) GOSPA: the same default aoi run with and without it, in pairs whose order
    # alternates (with, without / without, with) so that a drift in load cancels. Judged:
    # the median of the per-pair ratios (the two runs of a pair are adjacent in time).
    res["gospa"] = bench_gospa(sc, list(range(3 if quick else 10)), 3 if quick else 5)
    res["gospa"]["goal_ratio"] = GOALS["gospa_ratio"]
    res["gospa"]["met"] = res["gospa"]["ratio"] <= GOALS["gospa_ratio"]
    for p in res["gospa"]["problems"]:
        problems.append(p)
    print_report_policies(quick, res)
    return res


def no_gospa(*args: Any) -> None:
    """Stands in for ``crnsim.metrics.gospa_per_period``: leaves the output zeros."""


def bench_gospa(sc: Any, seeds: list[int], pairs: int) -> dict[str, Any]:
    real = crn_metrics.gospa_per_period
    spent: list[float] = []

    def timed_gospa(*args: Any) -> None:
        t0 = time.perf_counter()
        real(*args)
        spent.append(time.perf_counter() - t0)

    def run(with_gospa: bool, seed: int) -> tuple[tuple[float, float], Any]:
        crn_metrics.gospa_per_period = real if with_gospa else no_gospa
        try:
            w0, c0 = time.perf_counter(), time.process_time()
            out = crnsim.simulate(sc, "aoi", seed=seed)
            return (time.perf_counter() - w0, time.process_time() - c0), out
        finally:
            crn_metrics.gospa_per_period = real

    problems = []
    # The stand-in must be what the run calls (else this measures nothing), and must change
    # nothing but the GOSPA columns.
    _, with_run = run(True, 0)
    _, without_run = run(False, 0)
    if not (without_run.periods[GOSPA_COLUMNS] == 0).all().all():
        problems.append("replacing crnsim.metrics.gospa_per_period did not reach the run")
    if not (with_run.periods["gospa"] > 0).any():
        problems.append("a default run's gospa column is all zero")
    rest = [c for c in with_run.periods.columns if c not in GOSPA_COLUMNS]
    same = with_run.periods[rest].equals(without_run.periods[rest]) and all(
        getattr(with_run, n).equals(getattr(without_run, n)) for n in ("errors", "peaks", "nodes")
    )
    if not same:
        problems.append("a run without GOSPA differs from one with it beyond the GOSPA columns")

    with_t: dict[int, list[tuple[float, float]]] = {s: [] for s in seeds}
    without_t: dict[int, list[tuple[float, float]]] = {s: [] for s in seeds}
    for i in range(pairs):
        for s in seeds:
            order = (True, False) if (i + s) % 2 == 0 else (False, True)
            for flag in order:
                (with_t if flag else without_t)[s].append(run(flag, s)[0])
    # The GOSPA call alone, timed inside one run per seed.
    crn_metrics.gospa_per_period = timed_gospa
    try:
        for s in seeds:
            crnsim.simulate(sc, "aoi", seed=s)
    finally:
        crn_metrics.gospa_per_period = real

    def med(t: dict[int, list[tuple[float, float]]], i: int) -> float:
        return statistics.median(statistics.median(x[i] for x in v) for v in t.values())

    w, wo = med(with_t, 0), med(without_t, 0)
    return {
        "seeds": seeds,
        "pairs": pairs,
        "with_s": w,
        "without_s": wo,
        "with_cpu_s": med(with_t, 1),
        "without_cpu_s": med(without_t, 1),
        "ratio_of_medians": w / wo,
        "cpu_ratio_of_medians": med(with_t, 1) / med(without_t, 1),
        "ratio": statistics.median(
            a[0] / b[0] for s in seeds for a, b in zip(with_t[s], without_t[s], strict=True)
        ),
        "cpu_ratio": statistics.median(
            a[1] / b[1] for s in seeds for a, b in zip(with_t[s], without_t[s], strict=True)
        ),
        "gospa_call_s": statistics.median(spent),
        "without_equals_with_but_gospa": same,
        "problems": problems,
    }


def print_report_policies(quick: bool, res: dict[str, Any]) -> None:
    rows = []
    for name, r in res["runs"].items():
        rows.append(
            [
                name if r["builtin"] else f"  {name}",
                f"{r['mean_load']:.2f}",
                fmt(1e3 * r["wall_s"], 1),
                fmt(1e3 * r["cpu_s"], 1),
                f"{r['ratio']:.2f}×",
                f"{r['cpu_ratio']:.2f}×",
                verdict(r["met"]),
            ]
        )
    n, rep = len(res["seeds"]), res["repeats"]
    print_table(
        "6. Targets of issue 9 (item 6): each policy ≤ "
        f"{res['goal_ratio']:.0f}× aoi's" + (" — reduced with --quick" if quick else ""),
        ["policy", "load", "wall ms", "CPU ms", "÷ aoi", "CPU ÷", ""],
        rows,
    )
    print(
        f"  Scenario(), C = 5, 2000 CPIs. Median over seeds 0…{n - 1} of each seed's median\n"
        f"  of {rep}, after a warm-up; every policy runs once per round, the rounds\n"
        "  interleaving the policies (order rotated each round). ÷ aoi is judged (wall);\n"
        "  CPU ÷ is the same ratio in CPU time. load: mean |K[t]|, the reports polled or\n"
        "  pushed per update period (C for a central policy, M for full; a distributed\n"
        "  policy's varies). Indented: variants of a built-in."
    )
    g = res["gospa"]
    npairs = len(g["seeds"]) * g["pairs"]
    print(
        f"  GOSPA: a default aoi run with it ÷ with gospa_per_period a no-op, median of\n"
        f"    {npairs} interleaved pairs' ratios: {g['ratio']:.2f}× (goal ≤ "
        f"{g['goal_ratio']:.2f}×, {verdict(g['met'])}); in CPU time {g['cpu_ratio']:.2f}×.\n"
        f"    Medians {1e3 * g['with_s']:.1f} ms with, {1e3 * g['without_s']:.1f} ms without "
        f"({g['ratio_of_medians']:.2f}×; CPU {1e3 * g['with_cpu_s']:.1f} ÷ "
        f"{1e3 * g['without_cpu_s']:.1f} ms);\n"
        f"    the call itself {1e3 * g['gospa_call_s']:.2f} ms per run. Seeds 0…"
        f"{len(g['seeds']) - 1}, {g['pairs']} pairs each,\n"
        "    the order within a pair alternating. Without GOSPA the tables are otherwise\n"
        "    " + ("equal" if g["without_equals_with_but_gospa"] else "DIFFERENT") + " (checked)."
    )


# --- main -----------------------------------------------------------------------------------
def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--quick", action="store_true", help="small sizes, few repeats (CI)")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "latest.json")
    args = ap.parse_args()
    t_start = time.perf_counter()
    info = machine_info()
    v = info["versions"]
    print(
        f"crnsim {v['crnsim']} benchmarks{' (--quick)' if args.quick else ''}, {info['date']}\n"
        f"  {info['cpu']}, {info['cores']} cores, {info['memory']}; commit {info['commit']}\n"
        f"  python {v['python']}, numpy {v['numpy']}, numba {v['numba']}, "
        f"stonesoup {v['stonesoup']}, filterpy {v['filterpy']}\n"
        f"  1-minute load average at the start: {info['load_average_1min_at_start']}"
    )
    problems: list[str] = []
    report: dict[str, Any] = {"machine": info, "quick": args.quick}
    sections = {
        "tracking": lambda: bench_tracking(args.quick, problems),
        "default_run": lambda: bench_default_run(args.quick, problems),
        "coverage": lambda: bench_coverage(args.quick),
        "reproduce": lambda: bench_reproduce(args.quick, problems),
        "scaling": lambda: bench_scaling(args.quick),
        "aoi_solver": lambda: bench_aoi(args.quick),
        "targets": lambda: bench_targets(args.quick, problems),
        "policies": lambda: bench_policies(args.quick, problems),
    }
    busy = []
    for name, run in sections.items():
        before, t0 = load_average(), time.perf_counter()
        report[name] = run()
        report[name]["section_s"] = time.perf_counter() - t0
        report[name]["load_average_1min"] = [before, load_average()]
        if max(before or 0.0, report[name]["load_average_1min"][1] or 0.0) > 1.5:
            busy.append(name)
    report["total_s"] = time.perf_counter() - t_start
    if busy:
        # This process accounts for a load of about 1; more means others shared the cores.
        note = (
            f"the machine was busy (1-min load average above 1.5) during: {', '.join(busy)}; "
            "those timings include other processes' load"
        )
        report["note"] = note
        print("\n" + textwrap.fill(f"note: {note}", 80, subsequent_indent="  "))
    report["problems"] = problems

    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2, ensure_ascii=False) + "\n")
    print(f"\nwrote {args.out} ({report['total_s']:.0f} s in all)")
    if problems:
        for p in problems:
            print(f"error: {p}", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
