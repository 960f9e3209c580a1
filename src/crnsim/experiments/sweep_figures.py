"""A sweep's summaries with 95% intervals: the table, and each metric against each grid variable.

:func:`summary_table` gives, per grid point and policy, every metric's mean across runs and
its 95% Student-t interval (:func:`crnsim.experiments.ranking.mean_interval`).
:func:`metric_figure` draws one metric against each grid variable: one panel per variable,
its values on the x axis, one line per policy and value of the other grid variables, each
point the mean with its 95% interval as an error bar. Lines keep one colour, dash pattern
and marker in every panel (:mod:`crnsim.linestyles`), their points are spread a little
sideways so no interval hides another, and the legend sits under the panels.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Sequence
from typing import Any

import matplotlib as mpl
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from crnsim.experiments.grid import METRICS
from crnsim.experiments.ranking import COMPARE_METRICS, mean_interval
from crnsim.linestyles import line_style
from crnsim.plots import distinct_colors, group_order

#: Axis names of the metrics (those of ``crnsim compare`` and the two of the polling load).
METRIC_NAMES: dict[str, str] = {
    **{k: name for k, (name, _) in COMPARE_METRICS.items()},
    "frac_under_5m": "tracks under 5 m (%)",
    "mean_load": "mean load (nodes polled)",
    "load_sd": "SD of the load (nodes polled)",
}

#: The metrics in drawing order: GOSPA first, then the rest of :data:`METRICS`.
METRIC_ORDER: tuple[str, ...] = ("mean_gospa", *(m for m in METRICS if m != "mean_gospa"))

#: Share of the spacing between two grid values by which the lines' points are spread.
DODGE = 0.12


def summary_table(table: pd.DataFrame, fields: Sequence[str]) -> pd.DataFrame:
    """Per grid point, policy and metric: ``mean``, ``ci_low``, ``ci_high`` (95%) and ``n``.

    Parameters
    ----------
    table
        A sweep's per-run table: the grid variables ``fields``, ``policy`` and the metrics.
    fields
        The grid variables, in the table's column order.
    """
    keys = [*fields, "policy"]
    rows = []
    for key, g in table.groupby(keys, sort=False):
        values = dict(zip(keys, key if isinstance(key, tuple) else (key,), strict=True))
        for metric in METRIC_ORDER:
            if metric in g:
                n, mean, lo, hi = mean_interval(g[metric].to_numpy(float))
                rows.append(
                    {**values, "metric": metric, "mean": mean, "ci_low": lo, "ci_high": hi, "n": n}
                )
    return pd.DataFrame(rows, columns=[*keys, "metric", "mean", "ci_low", "ci_high", "n"])


def summary_rows(summary: pd.DataFrame, fields: Sequence[str]) -> list[dict[str, Any]]:
    """The rows of a terminal table (:func:`crnsim.console.summary_table`): per grid point and
    policy, each metric's mean and, as ``<metric>_half``, its interval's half-width."""
    keys = [*fields, "policy"]
    out = []
    for key, g in summary.groupby(keys, sort=False):
        row: dict[str, Any] = dict(
            zip(keys, key if isinstance(key, tuple) else (key,), strict=True)
        )
        for metric, mean, lo, hi in zip(
            g["metric"], g["mean"], g["ci_low"], g["ci_high"], strict=True
        ):
            row[str(metric)] = float(mean)
            row[f"{metric}_half"] = (float(hi) - float(lo)) / 2
        out.append(row)
    return out


def _line_label(values: dict[str, Any]) -> str:
    """'update_prob=0.25, aoi': the other grid values, then the policy."""
    rest = [f"{k}={v}" for k, v in values.items() if k != "policy"]
    return ", ".join([*rest, str(values["policy"])])


def _panel_lines(
    d: pd.DataFrame, field: str, fields: Sequence[str]
) -> list[tuple[str, pd.DataFrame]]:
    """The lines of the panel of ``field``: one per policy and values of the other fields."""
    keys = [*(f for f in fields if f != field), "policy"] if field != "policy" else ["policy"]
    out = []
    for key, g in d.groupby(keys, sort=False):
        values = dict(zip(keys, key if isinstance(key, tuple) else (key,), strict=True))
        out.append((_line_label(values), g))
    return out


def metric_figure(
    summary: pd.DataFrame, metric: str, fields: Sequence[str], *, runs: int
) -> Figure:
    """``metric`` against each grid variable of ``fields``, with 95% intervals.

    Parameters
    ----------
    summary
        :func:`summary_table` of the sweep.
    metric
        One of its metrics (``"mean_gospa"``, ...).
    fields
        The grid variables: one panel each, the variable on the x axis (evenly spaced
        categories when its values are not all numbers). Without any, one panel with the
        policies on the x axis.
    runs
        Runs per point, for the title.

    Returns
    -------
    Figure
        Each line its own colour, dash pattern and marker, one legend entry per line.
    """
    d = summary[summary["metric"] == metric]
    scale = 100.0 if metric == "frac_under_5m" else 1.0
    panels: list[str] = list(fields) or ["policy"]
    drawn = [_panel_lines(d, field, fields) for field in panels]
    labels = list(dict.fromkeys(label for lines in drawn for label, _ in lines))
    colors = distinct_colors(len(labels))
    styles = {lb: line_style(i, len(labels), color=colors[i]) for i, lb in enumerate(labels)}
    ncols = min(len(panels), 2)
    nrows = math.ceil(len(panels) / ncols)
    w, h = mpl.rcParams["figure.figsize"]
    font = float(mpl.rcParams["font.size"])
    legend_in = (0.45 + 0.23 * math.ceil(len(labels) / 2)) * font / 8
    fig = Figure(figsize=(w * ncols, h * 0.85 * nrows + legend_in), layout="constrained")
    axes = fig.subplots(nrows, ncols, sharey=True, squeeze=False).ravel()
    handles: dict[str, Any] = {}
    for n, (ax, field, lines) in enumerate(zip(axes, panels, drawn, strict=False)):
        xs = group_order(d[field], None)
        numeric = all(
            isinstance(v, int | float | np.number) and not isinstance(v, bool) for v in xs
        )
        pos = {v: (float(v) if numeric else float(i)) for i, v in enumerate(xs)}
        gap = float(np.diff(sorted(pos.values())).min()) if len(pos) > 1 else 1.0
        for k, (label, g) in enumerate(lines):
            g = g.assign(_x=g[field].map(pos)).sort_values("_x")
            # Spread sideways by a little each, so no point or interval hides another.
            shift = DODGE * gap * (k - (len(lines) - 1) / 2) / max(len(lines) - 1, 1)
            m = scale * g["mean"].to_numpy(float)
            err = np.vstack((m - scale * g["ci_low"], scale * g["ci_high"] - m))
            style = {key: v for key, v in styles[label].items() if key != "markevery"}
            handles[label] = ax.errorbar(
                g["_x"].to_numpy(float) + shift,
                m,
                yerr=np.where(np.isfinite(err), err, 0.0).clip(min=0),
                capsize=2,
                label=label,
                **style,
            )
        ax.set_xticks(list(pos.values()), [f"{v:g}" if numeric else str(v) for v in xs])
        ax.set_xlabel(field)
        if n % ncols == 0:  # the panels of a row share their y axis
            ax.set_ylabel(METRIC_NAMES.get(metric, metric))
    for ax in axes[len(panels) :]:
        ax.set_visible(False)
    title = f"{METRIC_NAMES.get(metric, metric)}: mean and 95% interval over {runs} runs per point"
    chars = int(fig.get_figwidth() * 72 / (0.6 * font))
    fig.suptitle(textwrap.fill(title, max(chars, 30)))
    fig.legend(list(handles.values()), list(handles), loc="outside lower center", ncols=2)
    return fig
