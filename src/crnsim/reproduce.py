"""The paper's results, reproduced: its grid, the data behind each figure, and the report.

Figures 2, 5 and 6 sweep the capacity C ∈ {15, 10, 5, 2} under track-sensitive AoI; Figures 3
and 4 compare AoI, UCB and random selection at C = 5; Figure 1 is one node's track of one
target from a traced run. Every curve is a mean over runs with a 95% confidence interval of
that mean (Student's t across runs).
"""

from __future__ import annotations

import platform
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from crnsim import __version__
from crnsim.experiments import BLOCK_SECONDS, METRICS, THRESHOLDS, Grid, run_grid, run_seed
from crnsim.limits import check_seed
from crnsim.scenario import Scenario
from crnsim.simulation import simulate

PAPER_CAPACITIES = (15, 10, 5, 2)
PAPER_POLICIES = ("aoi", "ucb", "random")
POLICY_CAPACITY = 5

#: --quick: few, short runs, to check the whole pipeline in seconds (not for conclusions).
QUICK = {"runs": 4, "n_cpi": 600}


def paper_grid(base: Scenario, runs: int, seed: int) -> Grid:
    """AoI at every capacity, plus UCB and random at C = 5 (AoI at C = 5 is shared)."""
    points = [{"capacity": c} for c in PAPER_CAPACITIES]
    five = PAPER_CAPACITIES.index(POLICY_CAPACITY)
    pairs = [(i, "aoi") for i in range(len(points))] + [(five, p) for p in PAPER_POLICIES[1:]]
    return Grid(
        base=base, points=points, policies=list(PAPER_POLICIES), runs=runs, seed=seed, pairs=pairs
    )


def mean_ci(values: np.ndarray, axis: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over ``axis`` and its 95% confidence interval (t distribution); NaNs ignored."""
    v = np.asarray(values, dtype=np.float64)
    n = np.sum(~np.isnan(v), axis=axis)
    mean = np.nanmean(v, axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        sem = np.nanstd(v, axis=axis, ddof=1) / np.sqrt(n)
        half = np.where(n > 1, stats.t.ppf(0.975, np.maximum(n - 1, 1)) * sem, 0.0)
    return mean, mean - half, mean + half


def ecdf_table(rows: pd.DataFrame, by: str) -> pd.DataFrame:
    """Mean ECDF with its CI per value of ``by``: ``by``, threshold, fraction, ci_low, ci_high."""
    parts = []
    for key, g in rows.groupby(by, sort=False):
        curves = np.array(g["ecdf"].tolist(), dtype=np.float64)
        mean, lo, hi = mean_ci(curves)
        parts.append(
            pd.DataFrame(
                {
                    by: key,
                    "threshold": THRESHOLDS,
                    "fraction": mean,
                    "ci_low": np.clip(lo, 0.0, 1.0),
                    "ci_high": np.clip(hi, 0.0, 1.0),
                }
            )
        )
    return pd.concat(parts, ignore_index=True)


def series_table(rows: pd.DataFrame, by: str, columns: dict[str, str]) -> pd.DataFrame:
    """Per-period means over runs, up to the shortest run: ``by``, t, then ``columns``."""
    parts = []
    for key, g in rows.groupby(by, sort=False):
        n = int(g["n_periods"].min())
        table = {by: key, "t": np.arange(1, n + 1)}
        for src, dst in columns.items():
            table[dst] = np.nanmean(np.array([s[:n] for s in g[src]], dtype=np.float64), axis=0)
        parts.append(pd.DataFrame(table))
    return pd.concat(parts, ignore_index=True)


def figure_tables(runs: pd.DataFrame, scenario: Scenario) -> dict[str, pd.DataFrame]:
    """The data behind Figures 2–6, and ``runs`` (one row per run, summaries only)."""
    aoi = runs[runs["policy"] == "aoi"]
    at_c = runs[runs["capacity"] == POLICY_CAPACITY]
    peak = []
    for policy, g in at_c.groupby("policy", sort=False):
        mean, lo, hi = mean_ci(g["mean_peak_age"].to_numpy())
        peak.append(
            {
                "policy": policy,
                "mean_peak_age": float(mean),
                "ci_low": float(lo),
                "ci_high": float(hi),
            }
        )
    targets = series_table(aoi, "capacity", {"n_targets_t": "n_targets", "n_missed_t": "n_missed"})
    targets["unobservable"] = scenario.unobservable_floor
    summary_cols = ["policy", "capacity", "run", "seed", *METRICS]
    return {
        "fig2_capacity_ecdf": ecdf_table(aoi, "capacity"),
        "fig3_policy_ecdf": ecdf_table(at_c, "policy"),
        "fig4_peak_age": pd.DataFrame(peak),
        "fig5_mean_age": series_table(aoi, "capacity", {"mean_age_t": "mean_age"}),
        "fig6_targets": targets,
        "runs": runs[summary_cols].reset_index(drop=True),
    }


def turn_flags(trace: dict[str, pd.DataFrame], scenario: Scenario) -> pd.DataFrame:
    """Whether each node flags each turn of a target it tracks, for all tracks of a run.

    A turn is a CPI c after whose scene step a target's velocity differs from the CPI
    before. It is counted for every node that measures the target in CPI c + 1, and it
    is *flagged* when that node's track of the target has an innovation ≥ d_I in one of
    CPIs c + 1 … c + FLAG_WINDOW_CPI. Returns one row per (turn, node): ``target_id``,
    ``node``, ``cpi``, ``dv`` (|Δv|, m/CPI), ``big`` (|Δv|·dt ≥ d_I: a turn the threshold
    can see in one CPI) and ``flagged``.
    """
    from crnsim.claims import FLAG_WINDOW_CPI

    truth = trace["truth"].sort_values(["target_id", "cpi"], kind="stable")
    same = truth["target_id"].to_numpy()[1:] == truth["target_id"].to_numpy()[:-1]
    dvel = np.diff(truth[["vx", "vy"]].to_numpy(), axis=0)
    changed = same & (np.abs(dvel).max(axis=1) > 0)
    turns = pd.DataFrame(
        {
            "target_id": truth["target_id"].to_numpy()[1:][changed],
            "cpi": truth["cpi"].to_numpy()[1:][changed],
            "dv": np.hypot(dvel[changed, 0], dvel[changed, 1]),
        }
    )
    meas = trace["measurements"][["cpi", "node", "target_id"]]
    seen = turns.assign(next_cpi=turns["cpi"] + 1).merge(
        meas.rename(columns={"cpi": "next_cpi"}), on=["target_id", "next_cpi"]
    )
    tracks = trace["node_tracks"]
    events = tracks[tracks["innovation"] >= scenario.flag_threshold]
    # One sorted key per large-innovation event, (node, target, cpi); a turn is flagged
    # when the first event of its (node, target) after CPI c comes within the window.
    n_ids = int(truth["target_id"].max()) + 1 if len(truth) else 1
    span = scenario.n_cpi + FLAG_WINDOW_CPI + 2

    def key(node: np.ndarray, target: np.ndarray, cpi: np.ndarray) -> np.ndarray:
        return (node.astype(np.int64) * n_ids + target) * span + cpi

    keys = np.sort(key(events["node"].to_numpy(), events["target_id"].to_numpy(),
                       events["cpi"].to_numpy()))  # fmt: skip
    lo = key(seen["node"].to_numpy(), seen["target_id"].to_numpy(), seen["cpi"].to_numpy() + 1)
    first = np.searchsorted(keys, lo, side="left")
    nxt = keys[np.minimum(first, max(keys.size - 1, 0))] if keys.size else np.full(lo.size, -1)
    flagged = (first < keys.size) & (nxt < lo + FLAG_WINDOW_CPI)
    return pd.DataFrame(
        {
            "target_id": seen["target_id"].to_numpy(),
            "node": seen["node"].to_numpy(),
            "cpi": seen["cpi"].to_numpy(),
            "dv": seen["dv"].to_numpy(),
            "big": seen["dv"].to_numpy() * scenario.dt >= scenario.flag_threshold,
            "flagged": flagged,
        }
    )


def traced_run(scenario: Scenario, seed: int) -> dict[str, pd.DataFrame]:
    """The per-CPI tables of one AoI run (Figure 1 and the turn statistics use it)."""
    result = simulate(scenario, "aoi", seed=seed, trace=True)
    assert result.trace is not None
    return result.trace


def single_track(
    scenario: Scenario, seed: int, trace: dict[str, pd.DataFrame] | None = None
) -> tuple[pd.DataFrame, dict[str, Any]]:
    """Figure 1's data: one node's track of one target that turned and retired.

    Among (node, target) pairs whose target turned at least once, retired within the run
    and lived at least 100 CPIs, the one with the lowest σ_kj ("relatively low variance").
    Returns rows ``cpi, x_true, y_true, x_est, y_est, flag`` and the choice made.
    """
    trace = trace if trace is not None else traced_run(scenario, seed)
    truth, tracks, meas = (trace[k] for k in ("truth", "node_tracks", "measurements"))
    by_target = truth.groupby("target_id")
    life = by_target["cpi"].agg(["min", "max", "size"])
    turned = by_target[["vx", "vy"]].agg(_changes).any(axis=1)
    ok = life.index[(life["size"] >= 100) & (life["max"] < scenario.n_cpi - 1) & turned]
    cands = meas[meas["target_id"].isin(ok)].drop_duplicates(["node", "target_id"])
    if cands.empty:  # a very short run: take the longest-lived pair
        cands = meas.drop_duplicates(["node", "target_id"])
    best = cands.sort_values(["variance", "target_id", "node"]).iloc[0]
    node, target = int(best["node"]), int(best["target_id"])
    est = tracks[(tracks["node"] == node) & (tracks["target_id"] == target)]
    tru = truth[truth["target_id"] == target]
    df = (
        est[["cpi", "x", "y", "innovation"]]
        .merge(tru[["cpi", "x", "y"]], on="cpi", how="outer", suffixes=("_est", "_true"))
        .sort_values("cpi", ignore_index=True)
    )
    flag = (df["innovation"] >= scenario.flag_threshold).to_numpy().copy()
    flag[0] = True  # initiation
    retired = int(tru["cpi"].max()) < scenario.n_cpi - 1
    if retired:  # the node's last CPI with the track: it retires it (τ after the last fix)
        flag[int(np.flatnonzero(df["x_est"].notna())[-1])] = True
    df["flag"] = flag
    info = {"target_id": target, "node": node, "variance": float(best["variance"]), "seed": seed}
    return df[["cpi", "x_true", "y_true", "x_est", "y_est", "flag"]], info


def _changes(values: pd.Series) -> bool:
    """Whether a series ever changes value (a turn, for a velocity column)."""
    return bool(values.diff().abs().gt(0).any())


def provenance(
    *, root_seed: int, runs: int, wall_time: float, workers: int | str, quick: bool
) -> dict[str, Any]:
    """Version, seed, runs, wall time and the machine, for the report."""
    return {
        "version": __version__,
        "root_seed": root_seed,
        "runs": runs,
        "wall_time": round(wall_time, 1),
        "machine": machine(),
        "workers": workers,
        "quick mode": quick,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
    }


def machine() -> str:
    """A one-line description of this machine."""
    import os

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return f"{platform.machine()}, {cores} cores, {platform.system()} {platform.release()}"


def scenario_rows(sc: Scenario) -> dict[str, object]:
    """The scenario as {field (symbol): value}, for the report."""
    out: dict[str, object] = {}
    for name, info in Scenario.model_fields.items():
        symbol = (info.description or "").split(",")[0]
        label = f"{name} ({symbol})" if len(symbol) <= 12 else name
        out[label] = getattr(sc, name)
    return out


def run_reproduce(
    out: Path,
    *,
    runs: int = 100,
    workers: int | None = None,
    resume: bool = False,
    quick: bool = False,
    seed: int = 0,
    backend: str | None = None,
    scheduler: str | None = None,
    block_seconds: float = BLOCK_SECONDS,
    progress: bool = True,
    force: bool = False,
) -> dict[str, Any]:
    """Reproduce every figure of the paper into ``out``; return a summary for the console.

    Writes each figure as PNG and PDF with its data as Parquet, ``runs.parquet``,
    ``report.md`` and ``report.html``. Finished runs are kept in ``out/.store`` as they
    complete, so ``resume=True`` continues an interrupted reproduction. ``workers``,
    ``backend``, ``scheduler``, ``block_seconds`` and ``force`` are those of
    :func:`crnsim.experiments.run_grid`. ``out`` is locked while it runs, and the new files
    replace the old ones in one step at the end (never a mix of two reproductions).
    """
    from crnsim.errors import ConfigError
    from crnsim.experiments.runner import grid_folder

    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise ConfigError(f"--runs must be at least 1, got {runs}")
    check_seed(seed, "--seed")
    base = Scenario(n_cpi=QUICK["n_cpi"]) if quick else Scenario()
    grid = paper_grid(base, min(runs, QUICK["runs"]) if quick else runs, seed)
    with grid_folder(
        grid,
        out,
        resume=resume,
        force=force,
        workers=workers,
        backend=backend,
        scheduler=scheduler,
        block_seconds=block_seconds,
    ) as folder:
        res = _reproduce(folder, runs=runs, workers=workers, resume=resume, quick=quick,
                         seed=seed, backend=backend, scheduler=scheduler,
                         block_seconds=block_seconds, progress=progress)  # fmt: skip
    res["out"] = folder.path
    res["report"] = tuple(folder.path / Path(p).name for p in res["report"])
    return res


def _reproduce(
    folder: Any,
    *,
    runs: int,
    workers: int | None,
    resume: bool,
    quick: bool,
    seed: int,
    backend: str | None,
    scheduler: str | None,
    block_seconds: float,
    progress: bool,
) -> dict[str, Any]:
    """:func:`run_reproduce` in a locked results folder; files go to ``folder.stage()``."""
    from crnsim.claims import evaluate_claims
    from crnsim.errors import ConfigError
    from crnsim.experiments import default_workers, resolve_backend
    from crnsim.figures import plot_all
    from crnsim.io import write_parquet
    from crnsim.report import write_report

    if runs < 1:
        raise ConfigError(f"--runs must be at least 1, got {runs}")
    backend = resolve_backend(backend, scheduler, workers=workers)
    if quick:
        runs = min(runs, QUICK["runs"])
    base = Scenario(n_cpi=QUICK["n_cpi"]) if quick else Scenario()
    n_workers = None if scheduler is not None else min(workers or 10**9, default_workers())
    if scheduler is not None:
        where = f"the Dask cluster at {scheduler}"
    elif backend == "dask":
        where = f"{n_workers} Dask workers"
    else:
        where = f"{n_workers} workers"
    t0 = time.perf_counter()
    table = run_grid(
        paper_grid(base, runs, seed),
        out=folder,
        workers=n_workers,
        resume=resume,
        backend=backend,
        scheduler=scheduler,
        block_seconds=block_seconds,
        progress=progress,
    )
    data = figure_tables(table, base)
    trace = traced_run(base, run_seed(seed, 0))
    track, info = single_track(base, run_seed(seed, 0), trace)
    track.attrs.update(info)
    data = {"fig1_single_track": track, **data, "turn_flags": turn_flags(trace, base)}
    out = folder.stage()
    for stem, df in data.items():
        write_parquet(df, out / f"{stem}.parquet")
    figures = plot_all(data, out, base.n_nodes)
    claims = evaluate_claims(
        data,
        base.n_nodes,
        base.mean_targets,
        base.observe_prob,
        empty_start=None,  # judged on the data: the FC starts empty even in a steady scene
    )
    wall = time.perf_counter() - t0
    notes = [
        f"Fig. 1 shows node {info['node']}'s track of target {info['target_id']} "
        f"(σ = {info['variance']:.3f} m²) in run 0 (seed {info['seed']}).",
        "Curves are means over runs; bands and error bars are 95% confidence intervals of "
        "the mean across runs (Student's t). Every policy and capacity of a run faces the "
        "same targets and measurements (common random numbers).",
        "The start-up spike of Fig. 6 is judged on the data: the scene starts near steady "
        "state, but the FC starts with no tracks.",
    ]
    if quick:
        notes.insert(
            0,
            f"QUICK MODE: {runs} runs of {base.n_cpi} CPIs per curve, to check the "
            "pipeline. Verdicts at this size are not conclusions.",
        )
    md, html = write_report(
        out,
        scenario_table=scenario_rows(base),
        claims=claims,
        provenance=provenance(
            root_seed=seed, runs=runs, wall_time=wall, workers=where, quick=quick
        ),
        figures=figures,
        notes=notes,
    )
    return {
        "out": out,
        "runs": runs,
        "wall_time": wall,
        "claims": claims,
        "table": table,
        "report": (md, html),
        "workers": n_workers,
        "where": where,
    }
