"""crnsim benchmarks: one command, everything measured side by side in one process.

    python benchmarks/run.py            # full measurement (about 2–3 minutes on 2 cores)
    python benchmarks/run.py --quick    # small sizes, few repeats: checks that it works (CI, ~15 s)
    make bench                          # installs the extra 'bench', then the full run

Measured, in order, and printed as tables; also written to benchmarks/results/latest.json
(machine, versions, date, commit) — see docs/performance.md for how to read them:

1. Node tracking, per filter step. The measurements of one default run (15 nodes, ~20
   targets, 2000 CPIs, seed 0) go through crnsim's engine (numpy and numba), Stone Soup
   (KalmanPredictor/KalmanUpdater, one Track per (node, target)), filterpy (one
   KalmanFilter per track) and a textbook per-object 4×4 numpy filter. Every one must
   reproduce crnsim's node-track estimates to 1e-8. crnsim's time is the whole
   ``simulate_nodes`` call (drawing the measurements included) divided by the filter steps
   (rows of the ``node_tracks`` trace); the per-object filters are timed on the same rows,
   over a prefix of the run when the whole would take too long (said in the output).
2. A default ``crnsim.simulate`` run (numpy and auto engine), and ``crnsim reproduce``
   (100 runs per curve, all cores) in a subprocess; the latter is skipped with --quick.
3. Scaling: time per CPI of the network stage (``simulate_network``) as nodes × targets grow
   from 15 × 20 to 240 × 320 (targets through birth_rate = N̄ · retire_prob), both engines.
4. The AoI solver (``crnsim.policies.aoi.solve``): time per decision of every method as M and
   the number of FC tracks J grow, for C = 5 and C = ⌊M/3⌋; the exact ``coverage`` only until
   a decision takes more than a second.

Stone Soup and filterpy are optional (``pip install -e '.[bench]'``); when absent their rows
are skipped with a note. Timings are medians of repeats (time.perf_counter); nothing here
passes or fails on a time. The command exits 1 only if an estimate or engine disagrees, or if
``crnsim reproduce`` fails.
"""

from __future__ import annotations

import argparse
import bisect
import datetime as dt_mod
import importlib.metadata
import inspect
import json
import os
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

import crnsim
from crnsim import kalman
from crnsim.nodes import simulate_nodes
from crnsim.policies import AoI
from crnsim.policies.aoi import METHODS, solve
from crnsim.simulation import run_fusion_center, simulate_network, streams

try:
    from crnsim import _kernels

    HAVE_NUMBA = bool(_kernels.AVAILABLE)
except ImportError:  # pragma: no cover - an older crnsim without the kernel
    HAVE_NUMBA = False

ROOT = Path(__file__).resolve().parent.parent
GOALS = {"stonesoup": 300.0, "filterpy": 30.0, "default_run_s": 0.020, "reproduce_s": 30.0}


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


def peak_rss_mib() -> float | None:
    """Peak resident memory of this process so far (MiB), where the OS reports it."""
    try:
        import resource
    except ImportError:  # pragma: no cover - not POSIX
        return None
    kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    return kib / (2**20 if sys.platform == "darwin" else 2**10)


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
    """F, Q = q·G·Gᵀ and H of MODEL.md, state [x, y, vx, vy]."""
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
    """Stone Soup with MODEL.md's exact model; its state order is [x, vx, y, vy]."""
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
        """Stone Soup's 1-D constant velocity with MODEL.md's noise, Q = q·G·Gᵀ.

        ``ConstantVelocity`` itself has the continuous white-noise Q = q·[[dt³/3, dt²/2],
        [dt²/2, dt]]; MODEL.md's piecewise-constant acceleration has q·[[dt⁴/4, dt³/2],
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
    truth, hist = simulate_network(sc, streams(seed), trace=True, engine="numpy")
    is_update = np.zeros(sc.n_cpi, dtype=bool)
    is_update[hist.update_cpis] = True
    rows, ref = work_rows(hist)
    n_steps = len(rows)
    n_meas = len(hist.trace["measurements"])
    res: dict[str, Any] = {
        "workload": f"default Scenario, seed {seed}: {sc.n_nodes} nodes, "
        f"N̄ = {sc.mean_targets:g} targets, {sc.n_cpi} CPIs",
        "filter_steps": n_steps,
        "measurements": n_meas,
        "tracks": int(hist.node.size),
    }

    # crnsim: the whole simulate_nodes call, untraced, from a fresh noise stream each time.
    repeat = 3 if quick else 15
    engines = ["numpy"] + (["numba"] if HAVE_NUMBA else [])
    crn: dict[str, Any] = {}
    outs = {}
    for engine in engines:
        outs[engine] = simulate_nodes(sc, truth, is_update, streams(seed)["noise"], engine=engine)
        t = median_time(
            lambda rng, e=engine: simulate_nodes(sc, truth, is_update, rng, engine=e),
            repeat,
            setup=lambda: streams(seed)["noise"],
        )
        crn[engine] = {"run_s": t, "us_per_step": 1e6 * t / n_steps}
    for engine, out in outs.items():
        same = all(
            np.array_equal(getattr(out, a), getattr(hist, a))
            for a in ("snap_pos", "snap_vel", "snap_cov", "interesting", "retired")
        )
        crn[engine]["equals_traced_reference"] = same
        if not same:
            problems.append(f"crnsim engine {engine!r} differs from the traced numpy run")
    res["crnsim"] = crn
    if not HAVE_NUMBA:
        res["crnsim_note"] = "numba not installed: no compiled engine (pip install -e '.[fast]')"
    default_engine = "numba" if HAVE_NUMBA else "numpy"
    res["default_engine"] = default_engine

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
        }
        for engine in engines:
            base[name][f"ratio_vs_{engine}"] = (1e6 * t / n) / crn[engine]["us_per_step"]
        if err > 1e-8:
            problems.append(f"{name} estimates differ from crnsim's by {err:.2e} (> 1e-8)")
    res["baselines"] = base
    goals = {}
    for name in ("stonesoup", "filterpy"):
        if "skipped" not in base[name]:
            ratio = base[name][f"ratio_vs_{default_engine}"]
            goals[name] = {"goal": GOALS[name], "ratio": ratio, "met": ratio >= GOALS[name]}
    res["goals"] = goals

    table = []
    ratio_cols = [e for e in engines]
    for engine in engines:
        us = crn[engine]["us_per_step"]
        table.append(
            [f"crnsim ({engine})", n_steps, fmt(us)]
            + [f"{us / crn[e]['us_per_step']:.2f}×" for e in ratio_cols]
            + ["0 (reference)" if engine == "numpy" else "bit-identical"]
        )
    for name, b in base.items():
        if "skipped" in b:
            table.append([name, None, None, *[None] * len(ratio_cols), b["skipped"]])
            continue
        scope = f"{b['steps']} (first {b['cpis']} CPIs)" if b["prefix"] else b["steps"]
        table.append(
            [name, scope, fmt(b["us_per_step"])]
            + [f"{b[f'ratio_vs_{e}']:.0f}×" for e in ratio_cols]
            + [f"{b['max_abs_diff']:.1e}"]
        )
    print_table(
        f"1. Node tracking, {res['workload']}: {n_meas} measurements, {n_steps} filter steps",
        ["engine", "steps timed", "µs/step", *[f"÷ crnsim {e}" for e in ratio_cols], "max |Δ|"],
        table,
    )
    print(
        "  crnsim's time is the whole simulate_nodes call (drawing all measurements, sorting,\n"
        "  filters, snapshots, flags) ÷ filter steps (rows of the node_tracks trace); the others\n"
        "  run only the filters on the same measurements. Stone Soup's state [x, vx, y, vy] is\n"
        "  mapped to [x, y, vx, vy]; its ConstantVelocity Q is replaced by MODEL.md's q·G·Gᵀ."
    )
    for name in ("stonesoup", "filterpy"):
        if name not in goals:
            print(f"  goal ≥ {GOALS[name]:.0f}× {name}: not measured ({name} not installed)")
    for name, g in goals.items():
        verdict = "met" if g["met"] else "NOT met"
        print(
            f"  goal ≥ {g['goal']:.0f}× {name} (crnsim default engine, {default_engine}): "
            f"{g['ratio']:.0f}×, {verdict}"
        )
    return res


# --- 2. a default run, and crnsim reproduce -------------------------------------------------
def bench_default_run(quick: bool) -> dict[str, Any]:
    sc = crnsim.Scenario()
    repeat = 3 if quick else 15
    res: dict[str, Any] = {}
    for engine in ("numpy", "auto"):
        crnsim.simulate(sc, seed=0, engine=engine)  # warm-up
        res[f"simulate_{engine}_s"] = median_time(
            lambda e=engine: crnsim.simulate(sc, seed=0, engine=e), repeat
        )
    res["auto_engine"] = "numba" if HAVE_NUMBA else "numpy"
    res["network_stage_auto_s"] = median_time(lambda: simulate_network(sc, streams(0)), repeat)
    res["network_stage_numpy_s"] = median_time(
        lambda: simulate_network(sc, streams(0), engine="numpy"), repeat
    )
    truth, hist = simulate_network(sc, streams(0))
    fc_engines = (
        ("numpy", "auto")
        if "engine" in inspect.signature(run_fusion_center).parameters
        else (None,)
    )
    for engine in fc_engines:
        kw = {} if engine is None else {"engine": engine}
        run_fusion_center(sc, truth, hist, AoI(), streams(0)["policy"], **kw)  # warm-up
        res[f"fc_stage_{engine or 'auto'}_s"] = median_time(
            lambda rng, kw=kw: run_fusion_center(sc, truth, hist, AoI(), rng, **kw),
            repeat,
            setup=lambda: streams(0)["policy"],
        )
    res["goal_s"] = GOALS["default_run_s"]
    res["goal_met"] = res["simulate_auto_s"] <= GOALS["default_run_s"]
    rows = [
        ["simulate, engine numpy", fmt(1e3 * res["simulate_numpy_s"], 1)],
        [f"simulate, engine auto ({res['auto_engine']})", fmt(1e3 * res["simulate_auto_s"], 1)],
        ["  network stage (auto)", fmt(1e3 * res["network_stage_auto_s"], 1)],
        ["  network stage (numpy)", fmt(1e3 * res["network_stage_numpy_s"], 1)],
        ["  fusion center + AoI policy (auto)", fmt(1e3 * res["fc_stage_auto_s"], 1)],
    ]
    if "fc_stage_numpy_s" in res:
        rows.append(["  fusion center + AoI policy (numpy)", fmt(1e3 * res["fc_stage_numpy_s"], 1)])
    print_table("2. A default run (15 nodes, C = 5, AoI, 2000 CPIs, seed 0)", ["", "ms"], rows)
    verdict = "met" if res["goal_met"] else "NOT met"
    print(
        f"  goal ≤ {1e3 * GOALS['default_run_s']:.0f} ms on one core (one process, "
        f"single-threaded): {1e3 * res['simulate_auto_s']:.1f} ms, {verdict}"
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
        f"\n   crnsim reproduce (100 runs per curve{workers}): {wall:.1f} s wall in a "
        f"subprocess{inner}; goal < {GOALS['reproduce_s']:.0f} s: {verdict}"
    )
    return res


# --- 3. scaling of the network stage --------------------------------------------------------
def bench_scaling(quick: bool) -> dict[str, Any]:
    sizes = [(15, 20), (30, 40), (60, 80), (120, 160), (240, 320)]
    if quick:
        sizes = sizes[:2]
    n_cpi = 500 if quick else 1000
    engines = ["numpy"] + (["numba"] if HAVE_NUMBA else [])
    retire = crnsim.Scenario().retire_prob
    out = []
    for m, n_targets in sizes:
        sc = crnsim.Scenario(n_nodes=m, birth_rate=n_targets * retire, n_cpi=n_cpi)
        repeat = 2 if quick else (5 if m <= 60 else 2)
        row: dict[str, Any] = {"nodes": m, "targets": n_targets, "n_cpi": n_cpi}
        for engine in engines:
            _, hist = simulate_network(sc, streams(1), engine=engine)  # warm-up
            t = median_time(
                lambda s=sc, e=engine: simulate_network(s, streams(1), engine=e), repeat
            )
            steps = int((hist.retired - hist.started).sum())
            begun = int((sc.n_cpi - 1 - hist.started).sum())
            row.update(
                {
                    "filter_steps": steps,
                    "steps_per_cpi": steps / n_cpi,
                    "begun_over_held": begun / steps,
                    f"{engine}_ms_per_cpi": 1e3 * t / n_cpi,
                    f"{engine}_us_per_step": 1e6 * t / steps,
                }
            )
        row["peak_rss_mib"] = peak_rss_mib()
        out.append(row)
    table = [
        [
            f"{r['nodes']} × {r['targets']}",
            f"{r['steps_per_cpi']:.0f}",
            *[fmt(r[f"{e}_ms_per_cpi"]) for e in engines],
            *[fmt(r[f"{e}_us_per_step"]) for e in engines],
            None if r["peak_rss_mib"] is None else f"{r['peak_rss_mib']:.0f}",
        ]
        for r in out
    ]
    print_table(
        f"3. Network stage (truth + schedule + nodes), {n_cpi} CPIs, seed 1",
        [
            "nodes × targets",
            "steps/CPI",
            *[f"ms/CPI {e}" for e in engines],
            *[f"µs/step {e}" for e in engines],
            "peak RSS MiB",
        ],
        table,
    )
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
        "  W: ~20 % Δ/σ, ~70 % γ = −1, ~10 % β = 1, rows × α̃; exact coverage stops growing once\n"
        "  a decision takes > 1 s (blank: not run)."
    )
    return {
        "weights": "20% Δ/σ (Δ~U{1..20}, σ~InvGamma(2,1)), 70% γ=-1, 10% β=1; rows × α̃ "
        "(half available, else α=0.01)",
        "rows": rows,
    }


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
        f"  {info['cpu']}, {info['cores']} cores, {info['memory']}; python {v['python']}, "
        f"numpy {v['numpy']}, numba {v['numba']}, stonesoup {v['stonesoup']}, "
        f"filterpy {v['filterpy']}; commit {info['commit']}; "
        f"load average {info['load_average_1min_at_start']}"
    )
    problems: list[str] = []
    report: dict[str, Any] = {"machine": info, "quick": args.quick}
    sections = {
        "tracking": lambda: bench_tracking(args.quick, problems),
        "default_run": lambda: bench_default_run(args.quick),
        "reproduce": lambda: bench_reproduce(args.quick, problems),
        "scaling": lambda: bench_scaling(args.quick),
        "aoi_solver": lambda: bench_aoi(args.quick),
    }
    busy = []
    for name, run in sections.items():
        before = load_average()
        report[name] = run()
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
        print(f"\nnote: {note}")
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
