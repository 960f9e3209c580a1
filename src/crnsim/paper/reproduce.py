"""The paper's results, reproduced: its grid, the data behind each figure, and the report.

Figures 2, 5 and 6 sweep the capacity C ∈ {15, 10, 5, 2} under track-sensitive AoI; Figures 3
and 4 compare AoI, UCB and random selection at C = 5; Figure 1 is one node's track of one
target from a traced run. Every curve is a mean over runs with a 95% confidence interval of
that mean (Student's t across runs).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from crnsim.experiments import BLOCK_SECONDS, METRICS, Grid, run_grid, run_seed
from crnsim.experiments.grid import PolicyLike
from crnsim.paper.setting import (
    PAPER_CAPACITIES,
    PAPER_POLICIES,
    POLICY_CAPACITY,
    UNITS,
    capacities,
    changes_from_paper,
    scenario_table,
)
from crnsim.paper.tracks import retirements, single_track, traced_run, turn_flags
from crnsim.scenario import Scenario
from crnsim.simulation import simulate
from crnsim.tables import ecdf_table, mean_ci, provenance, series_table

__all__ = [  # the setting's names too, where they were defined before
    "PAPER_CAPACITIES",
    "PAPER_POLICIES",
    "POLICY_CAPACITY",
    "QUICK",
    "SAMPLE_RUNS",
    "UNITS",
    "figure_tables",
    "paper_grid",
    "run_reproduce",
    "sampled_runs",
    "scenario_table",
    "session_provenance",
]


#: --quick: few, short runs, to check the whole pipeline in seconds (not for conclusions).
QUICK = {"runs": 4, "n_cpi": 600}
#: Runs simulated again for per-period detail (Fig. 4's distribution, report counts).
SAMPLE_RUNS = 20


def paper_grid(
    base: Scenario,
    runs: int,
    seed: int,
    policies: Sequence[PolicyLike] = PAPER_POLICIES,
) -> Grid:
    """The first policy (AoI) at every capacity, the others (UCB, random) at C = 5 (the
    first policy's runs at C = 5 are shared)."""
    points = [{"capacity": c} for c in capacities(base.n_nodes)]
    if not any(p["capacity"] == POLICY_CAPACITY for p in points):
        from crnsim.errors import ConfigError

        raise ConfigError(
            f"reproduce: n_nodes must be at least {POLICY_CAPACITY} (the policies are compared "
            f"at C = {POLICY_CAPACITY}), got {base.n_nodes}"
        )
    five = [p["capacity"] for p in points].index(POLICY_CAPACITY)
    pairs = [(i, policies[0]) for i in range(len(points))] + [(five, p) for p in policies[1:]]
    return Grid(
        base=base, points=points, policies=list(policies), runs=runs, seed=seed, pairs=pairs
    )


def sampled_runs(
    base: Scenario, seed: int, runs: int, policies: Sequence[PolicyLike] = PAPER_POLICIES
) -> dict[str, pd.DataFrame]:
    """Per-period detail of the first :data:`SAMPLE_RUNS` runs, simulated again.

    The runs table keeps summaries and a few curves per run; Fig. 4's distribution of peak
    ages and the counts behind two claims need more. Run i here has the seed of run i of
    the grid, so it is the same run, bit for bit (``same_as_grid`` in ``period_counts``
    says whether its mean peak age matches the grid's).

    Returns
    -------
    dict of DataFrame
        ``fig4_peak_age_dist``: ``policy``, ``peak_age`` (update periods), ``count``,
        ``share`` (of the policy's age resets), pooled over the sampled runs at
        C = POLICY_CAPACITY, for every one of ``policies``; the first is also run at the
        smallest capacity. ``period_counts``: per (``policy``, ``capacity``, ``run``),
        ``mean_peak_age``, ``mean_reports`` (reports the FC hears per update period),
        ``max_reports``, ``mean_heard`` and ``max_heard`` (targets the FC hears about per
        update period: its tracks whose age is reset to one) and ``mean_unobservable`` (live
        targets no node can see, per update period).
    """
    from crnsim.experiments.grid import fresh_policy
    from crnsim.policies import label

    k = min(runs, SAMPLE_RUNS)
    pairs = [(p, POLICY_CAPACITY) for p in policies]
    pairs.append((policies[0], min(capacities(base.n_nodes))))
    peaks: dict[str, list[np.ndarray]] = {}
    counts = []
    for spec, cap in pairs:
        sc = base.replace(capacity=cap)
        policy = label(spec)
        for run in range(k):
            res = simulate(sc, fresh_policy(spec), seed=run_seed(seed, run))
            # Tracks the FC heard about in a period: their age is reset to one update period.
            heard = res.errors[res.errors["age"] <= 1.0].groupby("t").size()
            heard = heard.reindex(res.periods["t"], fill_value=0)
            if cap == POLICY_CAPACITY:
                peaks.setdefault(policy, []).append(res.peaks["peak_age"].to_numpy(float))
            counts.append(
                {
                    "policy": policy,
                    "capacity": cap,
                    "run": run,
                    "mean_peak_age": res.summary()["mean_peak_age"],
                    "mean_reports": float(res.periods["n_reports"].mean()),
                    "max_reports": int(res.periods["n_reports"].max()),
                    "mean_heard": float(heard.mean()),
                    "max_heard": int(heard.max()),
                    "mean_unobservable": float(res.periods["n_unobservable"].mean()),
                }
            )
    dist = []
    for policy, arrays in peaks.items():
        values, n = np.unique(np.concatenate(arrays), return_counts=True)
        dist.append(
            pd.DataFrame({"policy": policy, "peak_age": values, "count": n, "share": n / n.sum()})
        )
    return {
        "fig4_peak_age_dist": pd.concat(dist, ignore_index=True),
        "period_counts": pd.DataFrame(counts),
    }


def figure_tables(
    runs: pd.DataFrame,
    scenario: Scenario,
    samples: dict[str, pd.DataFrame] | None = None,
    *,
    reference: str = "aoi",
) -> dict[str, pd.DataFrame]:
    """The data behind Figures 2–6, and ``runs`` (one row per run, summaries only).

    ``samples`` (from :func:`sampled_runs`) adds Fig. 4's distribution and the per-period
    counts, with ``same_as_grid`` checked against ``runs``. ``reference`` is the label of
    the policy swept over the capacities (Figs. 2, 5 and 6).
    """
    aoi = runs[runs["policy"] == reference]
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
                "n_runs": len(g),
            }
        )
    targets = series_table(aoi, "capacity", {"n_targets_t": "n_targets", "n_missed_t": "n_missed"})
    targets["unobservable"] = scenario.unobservable_floor
    summary_cols = ["policy", "capacity", "run", "seed", *METRICS]
    out = {
        "fig2_capacity_ecdf": ecdf_table(aoi, "capacity"),
        "fig3_policy_ecdf": ecdf_table(at_c, "policy"),
        "fig4_peak_age": pd.DataFrame(peak),
        "fig5_mean_age": series_table(aoi, "capacity", {"mean_age_t": "mean_age"}),
        "fig6_targets": targets,
        "runs": runs[summary_cols].reset_index(drop=True),
    }
    if samples is not None:
        counts = samples["period_counts"].merge(
            runs[["policy", "capacity", "run", "mean_peak_age"]],
            on=["policy", "capacity", "run"],
            how="left",
            suffixes=("", "_grid"),
        )
        same = np.isclose(counts["mean_peak_age"], counts["mean_peak_age_grid"], equal_nan=True)
        counts["same_as_grid"] = same
        out["fig4_peak_age_dist"] = samples["fig4_peak_age_dist"]
        out["period_counts"] = counts.drop(columns="mean_peak_age_grid")
    return out


def session_provenance(
    previous: Path, out: Path, *, resume: bool, wall: float, runs_done: int
) -> dict[str, Any]:
    """This session's time added to the earlier ones of a resumed reproduction.

    ``provenance.json`` lists every session (a fresh start clears it): start date, wall
    time and whether it resumed. The earlier sessions are read from ``previous`` (the
    results folder), the file is written into ``out`` (its staging folder). Returns
    ``wall_time`` (total, s), ``sessions`` and ``resumed``, true after a resume.
    """
    import json

    from crnsim.io import write_json

    path = Path(previous) / "provenance.json"
    sessions: list[dict[str, Any]] = []
    if resume and path.is_file():
        try:
            sessions = list(json.loads(path.read_text(encoding="utf-8")).get("sessions", []))
        except (ValueError, AttributeError):
            sessions = []
    sessions.append(
        {
            "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
            "wall_time": round(wall, 1),
            "resumed": bool(resume),
            "runs_in_table": runs_done,
        }
    )
    write_json({"sessions": sessions}, Path(out) / "provenance.json")
    total = sum(float(s.get("wall_time", 0.0)) for s in sessions)
    return {
        "wall_time": total,
        "sessions": len(sessions),
        "resumed": len(sessions) > 1 or bool(resume),
        "this_session_s": round(wall, 1),
    }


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
    style: str = "ieee",
    log_error: bool = True,
    policies: Sequence[PolicyLike] | None = None,
    scenario: Scenario | None = None,
) -> dict[str, Any]:
    """Reproduce every figure of the paper into ``out``; return a summary for the console.

    Writes each figure as PNG and PDF with its data as Parquet, ``runs.parquet``,
    ``report.md`` and ``report.html``. Finished runs are kept in ``out/.store`` as they
    complete, so ``resume=True`` continues an interrupted reproduction. ``workers``,
    ``backend``, ``scheduler``, ``block_seconds`` and ``force`` are those of
    :func:`crnsim.experiments.run_grid`. ``out`` is locked while it runs, and the new files
    replace the old ones in one step at the end (never a mix of two reproductions).
    ``style`` is a figure style of :data:`crnsim.plots.STYLES` (``"ieee"``: one IEEE
    column; ``"slides"``) and ``log_error`` draws the ECDFs on a logarithmic error axis
    (default; ``False``: linear, as in the paper).

    ``policies`` (specs, objects, classes or factories; default :data:`PAPER_POLICIES`,
    AoI, UCB and random) redraws the figures with other policies: the first takes AoI's
    place, swept over the capacities (Figs. 1, 2, 5 and 6), and every one is compared at
    C = 5 (Figs. 3 and 4). ``scenario`` (default: the paper's, ``Scenario()``) is the
    setting of every run; its capacity is replaced by the swept ones, C = M, 10, 5 and 2
    (those ≤ M), and ``quick`` shortens its runs. The report then says what differs from
    the paper's setting.
    """
    from crnsim.errors import ConfigError
    from crnsim.experiments.runner import grid_folder
    from crnsim.limits import check_seed
    from crnsim.plots import STYLES
    from crnsim.policies import label

    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise ConfigError(f"--runs must be at least 1, got {runs}")
    if style not in STYLES:
        raise ConfigError(f"--style must be one of {', '.join(STYLES)}, got {style!r}")
    check_seed(seed, "--seed")
    started = time.perf_counter()
    chosen = tuple(policies) if policies else PAPER_POLICIES
    labels = [label(p) for p in chosen]
    twice = sorted({name for name in labels if labels.count(name) > 1})
    if twice:
        raise ConfigError(f"--policy {twice[0]} is given twice; give each policy once")
    base = scenario if scenario is not None else Scenario()
    if quick:
        base = base.replace(n_cpi=QUICK["n_cpi"])
    grid = paper_grid(base, min(runs, QUICK["runs"]) if quick else runs, seed, chosen)
    grid.validate()  # a bad or doubled policy: one line, before the results folder
    opts: dict[str, Any] = dict(
        workers=workers, backend=backend, scheduler=scheduler, block_seconds=block_seconds
    )
    with grid_folder(grid, out, resume=resume, force=force, **opts) as folder:
        res = _reproduce(
            folder,
            runs=runs,
            resume=resume,
            quick=quick,
            seed=seed,
            progress=progress,
            style=style,
            log_error=log_error,
            started=started,
            base=base,
            policies=chosen,
            **opts,
        )
    res["wall_time"] = time.perf_counter() - started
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
    style: str,
    log_error: bool,
    started: float,
    base: Scenario,
    policies: Sequence[PolicyLike],
) -> dict[str, Any]:
    """:func:`run_reproduce` in a locked results folder; files go to ``folder.stage()``.

    ``started`` is the ``time.perf_counter()`` of the call: wall times are the whole one's.
    """
    from crnsim.experiments import default_workers, resolve_backend
    from crnsim.experiments.grid import fresh_policy
    from crnsim.experiments.runner import where_it_runs
    from crnsim.io import write_parquet
    from crnsim.paper.claims import evaluate_claims
    from crnsim.paper.figures import plot_all
    from crnsim.paper.report import write_report
    from crnsim.policies import label
    from crnsim.provenance import code_provenance
    from crnsim.status import step

    backend = resolve_backend(backend, scheduler, workers=workers)
    if quick:
        runs = min(runs, QUICK["runs"])
    reference = label(policies[0])
    n_workers = None if scheduler is not None else min(workers or 10**9, default_workers())
    where = where_it_runs(backend, scheduler, n_workers)
    table = run_grid(
        paper_grid(base, runs, seed, policies),
        out=folder,
        workers=n_workers,
        resume=resume,
        backend=backend,
        scheduler=scheduler,
        block_seconds=block_seconds,
        progress=progress,
    )
    k = min(runs, SAMPLE_RUNS)
    with step(f"simulating {k} runs again for Fig. 4 and the report's counts", enabled=progress):
        samples = sampled_runs(base, seed, runs, policies)
        data = figure_tables(table, base, samples, reference=reference)
    with step("simulating the traced run of Fig. 1", enabled=progress):
        trace = traced_run(base, run_seed(seed, 0), fresh_policy(policies[0]))
    track, info = single_track(base, run_seed(seed, 0), trace)
    track.attrs.update(info)
    data = {
        "fig1_single_track": track,
        **data,
        "turn_flags": turn_flags(trace, base),
        "retirements": retirements(trace, base),
    }
    out = folder.stage()
    data["runs"].attrs["crnsim"] = code_provenance()  # in runs.parquet's metadata
    for stem, df in data.items():
        write_parquet(df, out / f"{stem}.parquet")
    with step("drawing the figures", enabled=progress):
        figures = plot_all(
            data, out, base.n_nodes, style=style, log_error=log_error, reference=reference
        )
    with step("judging the paper's claims", enabled=progress):
        claims = evaluate_claims(
            data,
            base.n_nodes,
            base.mean_targets,
            base.components.sensing.share,
            empty_start=None,  # judged on the data: the FC starts empty even in a steady scene
            reference=reference,
        )
    wall = time.perf_counter() - started
    counts = data["period_counts"]
    same = bool(counts["same_as_grid"].all())
    notes = [
        f"Fig. 1 shows node {info['node']}'s track of target {info['target_id']} "
        f"(σ_kj = {info['variance']:.3f} m²) in run 0 (seed {info['seed']}), chosen from the "
        f"data: {info['chosen']} (lowest σ_kj among such pairs).",
        f"Fig. 4's distribution and the counts of reports and unobservable targets come from "
        f"the first {int(counts['run'].max()) + 1} runs, simulated again with their seeds: "
        + (
            "the same runs as the grid's (their mean peak ages match)."
            if same
            else "WARNING: their mean peak ages differ from the grid's (a determinism bug)."
        ),
        "Curves are means over runs; bands and error bars are 95% confidence intervals of "
        "the mean across runs (Student's t). Every policy and capacity of a run faces the "
        "same targets and measurements (common random numbers).",
        "The start-up spike of Fig. 6 is judged on the data: the scene starts near steady "
        "state, but the FC starts with no tracks.",
    ]
    banners = []
    if quick:
        banners.append(
            f"Quick run: {runs} runs of {base.n_cpi} CPIs per curve (the paper's are 100 runs "
            f"of {Scenario().n_cpi} CPIs). It checks the pipeline; its verdicts are not "
            "conclusions."
        )
    changed = changes_from_paper([label(p) for p in policies], base, quick=quick)
    if changed:
        banners.append(changed)
        notes.insert(0, changed)
    banner = " ".join(banners) or None
    session = session_provenance(folder.path, out, resume=resume, wall=wall, runs_done=len(table))
    with step("writing the report", enabled=progress):
        md, html = write_report(
            out,
            scenario_table=scenario_table(base),
            claims=claims,
            provenance=provenance(
                root_seed=seed,
                runs=runs,
                wall_time=session["wall_time"],
                workers=where,
                resumed=session["resumed"],
                sessions=session["sessions"],
                this_session=f"{session['this_session_s']:.1f} s",
                **{"quick mode": quick},
            ),
            figures=figures,
            notes=notes,
            banner=banner,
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
