"""``crnsim sweep``: any grid a user declares, its per-run table and its plots."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from crnsim.experiments.grid import METRICS, Grid
from crnsim.experiments.runner import BLOCK_SECONDS, grid_folder, run_grid
from crnsim.experiments.sweep_figures import (
    METRIC_ORDER,
    metric_figure,
    summary_rows,
    summary_table,
)
from crnsim.io import write_json, write_parquet
from crnsim.plots import facet_figure, save_figure, style
from crnsim.provenance import code_provenance
from crnsim.status import step
from crnsim.tables import ecdf_table, series_table


def combo_label(row: pd.Series, fields: list[str]) -> str:
    """'capacity=2, aoi' for one row of a sweep table."""
    return ", ".join([*(f"{f}={row[f]}" for f in fields), str(row["policy"])])


def run_sweep(
    grid: Grid,
    out: Path,
    *,
    workers: int | None = None,
    resume: bool = False,
    backend: str | None = None,
    scheduler: str | None = None,
    block_seconds: float = BLOCK_SECONDS,
    progress: bool = True,
    force: bool = False,
    yes: bool = False,
    figures: bool = True,
) -> dict[str, Any]:
    """Run ``grid``; write its tables and figures into ``out``.

    ``runs.parquet`` (one row per run), ``summary.parquet`` and ``summary.csv`` (per grid
    point, policy and metric: the mean and its 95% interval), ``<metric>.{png,pdf}`` for
    every metric, GOSPA first (:func:`crnsim.experiments.sweep_figures.metric_figure`: the
    metric against each grid variable with 95% intervals), ``ecdf.{png,pdf,parquet}`` and
    ``age.*``. The result's ``rows`` are the terminal table's, with each metric's interval
    (:func:`crnsim.experiments.sweep_figures.summary_rows`). ``provenance.json`` records
    the code that ran (:func:`crnsim.provenance.code_provenance`). With ``figures=False``
    (``--no-figures``) no figure is drawn: every other file is written as usual.

    ``workers``, ``resume``, ``backend``, ``scheduler``, ``block_seconds``, ``force`` and
    ``yes`` are those of :func:`crnsim.experiments.run_grid`. ``out`` is locked while the
    sweep runs; the new files replace the old ones in one step, at the end.
    """
    opts: dict[str, Any] = dict(workers=workers, backend=backend, scheduler=scheduler)
    with grid_folder(
        grid, out, resume=resume, force=force, yes=yes, block_seconds=block_seconds, **opts
    ) as folder:
        table = run_grid(
            grid,
            out=folder,
            resume=resume,
            block_seconds=block_seconds,
            progress=progress,
            yes=yes,
            **opts,
        )
        fields = sorted({k for p in grid.points for k in p})
        table["combo"] = [combo_label(r, fields) for _, r in table.iterrows()]
        stage = folder.stage()
        runs = table[[*fields, "policy", "run", "seed", *METRICS]].copy()
        runs.attrs["crnsim"] = code_provenance()  # in runs.parquet's metadata
        write_parquet(runs, stage / "runs.parquet")
        about = {**code_provenance(), "root_seed": grid.seed, "runs": grid.runs}
        write_json(about, stage / "provenance.json")
        ecdf = ecdf_table(table, "combo")
        ages = series_table(table, "combo", {"mean_age_t": "mean_age"})
        write_parquet(ecdf, stage / "ecdf.parquet")
        write_parquet(ages, stage / "age.parquet")
        summary = summary_table(table, fields)
        write_parquet(summary, stage / "summary.parquet")
        summary.to_csv(stage / "summary.csv", index=False)
        if figures:
            # One panel per value of the first grid variable; lines by the rest and the policy.
            facet, rest = (fields[0], fields[1:]) if fields else (None, [])
            key = table.drop_duplicates("combo").set_index("combo")
            line = pd.Series([combo_label(r, rest) for _, r in key.iterrows()], index=key.index)
            for df in (ecdf, ages):
                df["line"] = df["combo"].map(line)
                if facet is not None:
                    df[facet] = df["combo"].map(key[facet])
            title = f"{grid.runs} runs per line"
            with step("drawing the plots", enabled=progress), style("ieee"):
                ecdf_fig = facet_figure(ecdf, facet, "line", kind="ecdf", title=title, log_x=True)
                save_figure(ecdf_fig, stage, "ecdf")
                save_figure(
                    facet_figure(ages, facet, "line", kind="age", title=title), stage, "age"
                )
                for metric in METRIC_ORDER:
                    fig = metric_figure(summary, metric, fields, runs=grid.runs)
                    save_figure(fig, stage, metric)
    means = {
        label: {k: float(g[k].mean()) for k in METRICS}
        for label, g in table.groupby("combo", sort=False)
    }
    return {
        "out": folder.path,
        "summary": means,
        "rows": summary_rows(summary, fields),
        "table": table,
    }
