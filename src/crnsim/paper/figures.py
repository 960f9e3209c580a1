"""The paper's six figures, drawn from the reproduction's tidy tables.

Every function returns a :class:`matplotlib.figure.Figure` built with the object API
(``Figure()``, never ``pyplot``), so no global state is touched; :func:`plot_all` draws and
saves them in one style of :data:`crnsim.plots.STYLES` (by default ``"ieee"``: one IEEE
column, 3.5 in wide, 8 pt text, TrueType fonts in the PDF). Each figure says in itself what
it shows: the policy, the capacity C and the number of runs.

The tables (keys of the ``data`` mapping of :func:`plot_all`):

``fig1_single_track`` (alias ``fig1``)
    ``cpi``, ``x_true``, ``y_true``, ``x_est``, ``y_est`` (NaN where the node holds no
    track), ``flag`` (bool), optionally ``cause`` (birth, turn, retirement, innovation) and
    ``turn`` (bool, a true turn); ``attrs`` may hold ``target_id``, ``node``, ``variance``.
``fig2_capacity_ecdf``
    ``capacity``, ``threshold`` (m), ``fraction`` (0–1), ``ci_low``, ``ci_high``.
``fig3_policy_ecdf``
    ``policy``, ``threshold``, ``fraction``, ``ci_low``, ``ci_high``.
``fig4_peak_age``
    ``policy``, ``mean_peak_age``, ``ci_low``, ``ci_high``; with ``runs`` (per-run mean
    peak ages) and ``fig4_peak_age_dist`` (``policy``, ``peak_age``, ``count``) when given.
``fig5_mean_age``
    ``capacity``, ``t`` (update period), ``mean_age``.
``fig6_targets``
    ``capacity``, ``t``, ``n_targets``, ``n_missed``, ``unobservable``.

The generic forms behind Figs. 2, 3 and 5 (:func:`crnsim.plots.ecdf_figure`,
:func:`crnsim.plots.age_figure`) live in :mod:`crnsim.plots`, below the paper layer.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import matplotlib as mpl
import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from crnsim.linestyles import BY_AXIS, line_style
from crnsim.paper.track_figure import fig1_single_track
from crnsim.plots import (
    AGE_XLABEL,
    COLORS,
    POLICY_LABELS,
    age_figure,
    capacity_labels,
    ecdf_figure,
    group_order,
    log_axis,
    policy_label,
    require_columns,
    save_figure,
    style,
)

#: Legend label of the dashed unobservable-target floor of Fig. 6, N̄(1 − p_o)^M.
FLOOR_LABEL = r"$\overline{N}(1 - p_o)^M$"

#: The policy and capacity of the paper's figures (AoI sweeps C; policies at C = 5).
REFERENCE_POLICY, POLICY_CAPACITY = "aoi", 5


@dataclass(frozen=True)
class Context:
    """What every figure needs besides its table: M, runs per curve, the error axis."""

    n_nodes: int | None = None
    runs: int | None = None
    log_error: bool = True
    #: The policy swept over the capacities (Figs. 2, 5 and 6), for their titles.
    policy: str = REFERENCE_POLICY

    def runs_text(self, what: str = "curve") -> str:
        return f", {self.runs} runs per {what}" if self.runs else ""


def fig2_capacity_ecdf(
    df: pd.DataFrame, n_nodes: int | None = None, ctx: Context | None = None
) -> Figure:
    """Fig. 2: percent of active tracks under an error threshold, per capacity C (AoI).

    Parameters
    ----------
    df
        ``capacity``, ``threshold``, ``fraction``, ``ci_low``, ``ci_high``.
    n_nodes
        M; the line with C = M is labelled "(full feedback)".
    ctx
        Runs per curve and the error axis (linear by default).
    """
    ctx = ctx or Context(n_nodes=n_nodes)
    require_columns(df, ["capacity"], "Fig. 2 table")
    labels = capacity_labels(df["capacity"], n_nodes if n_nodes is not None else ctx.n_nodes)
    title = f"{policy_label(ctx.policy)}{ctx.runs_text()}"
    return ecdf_figure(df, "capacity", labels, title=title, log_x=ctx.log_error)


def fig3_policy_ecdf(df: pd.DataFrame, ctx: Context | None = None) -> Figure:
    """Fig. 3: percent of active tracks under an error threshold, per policy, at C = 5.

    Parameters
    ----------
    df
        ``policy``, ``threshold``, ``fraction``, ``ci_low``, ``ci_high``.
    ctx
        Runs per curve and the error axis (linear by default).
    """
    ctx = ctx or Context()
    require_columns(df, ["policy"], "Fig. 3 table")
    labels = {p: policy_label(p) for p in group_order(df["policy"], POLICY_LABELS)}
    title = f"C = {POLICY_CAPACITY}{ctx.runs_text()}"
    return ecdf_figure(df, "policy", labels, title=title, log_x=ctx.log_error)


def fig4_peak_age(
    df: pd.DataFrame,
    *,
    per_run: pd.DataFrame | None = None,
    dist: pd.DataFrame | None = None,
    ctx: Context | None = None,
) -> Figure:
    """Fig. 4: the distribution of peak ages per policy at C = 5.

    Top: the mean peak age of each run, a box (quartiles, whiskers to 1.5 IQR) over the
    runs' points, with the mean and its 95% CI as a bar; the axis spans the data, not 0.
    Bottom (with ``dist``): the share of age resets whose peak age is at least k, for each
    k, on a log axis, pooled over the sampled runs.

    Parameters
    ----------
    df
        ``policy``, ``mean_peak_age``, ``ci_low``, ``ci_high`` (update periods).
    per_run
        The runs table (``policy``, ``capacity``, ``mean_peak_age``); its rows at C = 5
        make the boxes.
    dist
        ``policy``, ``peak_age``, ``count``: age resets by peak age, pooled.
    ctx
        Runs per policy, for the title.
    """
    ctx = ctx or Context()
    require_columns(df, ["policy", "mean_peak_age", "ci_low", "ci_high"], "Fig. 4 table")
    order = group_order(df["policy"], POLICY_LABELS)
    has_dist = dist is not None and not dist.empty
    w, h = mpl.rcParams["figure.figsize"]
    fig = Figure(figsize=(w, h * (1.75 if has_dist else 1.0)), layout="constrained")
    axes = fig.subplots(2 if has_dist else 1, 1, squeeze=False).ravel()
    ax = axes[0]
    summary = df.set_index("policy")
    pos = np.arange(len(order))
    if per_run is not None and {"policy", "capacity", "mean_peak_age"} <= set(per_run.columns):
        at_c = per_run[per_run["capacity"] == POLICY_CAPACITY]
        values = [at_c.loc[at_c["policy"] == p, "mean_peak_age"].to_numpy(float) for p in order]
        if all(len(v) for v in values):
            ax.boxplot(
                values,
                positions=pos,
                widths=0.55,
                showfliers=False,
                medianprops={"color": "k"},
                whiskerprops={"color": "0.4"},
                capprops={"color": "0.4"},
                boxprops={"color": "0.4"},
            )
            rng = np.random.default_rng(0)  # jitter only, for the eye
            for i, v in enumerate(values):
                ax.plot(
                    i + rng.uniform(-0.18, 0.18, v.size),
                    v,
                    linestyle="none",
                    marker=".",
                    color=COLORS[i % len(COLORS)],
                    alpha=0.45,
                    zorder=1,
                    gid=BY_AXIS,  # one run each, over its policy's tick label
                )
    mean = summary.loc[order, "mean_peak_age"].to_numpy(float)
    lo = summary.loc[order, "ci_low"].to_numpy(float)
    hi = summary.loc[order, "ci_high"].to_numpy(float)
    ax.errorbar(
        pos + 0.36,
        mean,
        yerr=np.vstack((mean - lo, hi - mean)).clip(min=0),
        fmt="o",
        color="k",
        markersize=3,
        capsize=2,
        label="Mean, 95% CI",
    )
    ax.set_xticks(pos, [policy_label(str(p)) for p in order])
    ax.set_xlim(-0.6, len(order) - 0.3)
    ax.set_ylabel("Mean peak age\nof a run (periods)")
    ax.grid(False, axis="x")
    ax.legend(loc="upper left", handletextpad=0.2)
    top = ax.get_ylim()
    ax.set_ylim(top[0], top[1] + 0.12 * (top[1] - top[0]))
    if has_dist:
        assert dist is not None
        bx = axes[1]
        for i, p in enumerate(order):
            sub = dist[dist["policy"] == p].sort_values("peak_age")
            if sub.empty:
                continue
            k = sub["peak_age"].to_numpy(float)
            share = sub["count"].to_numpy(float)[::-1].cumsum()[::-1] / sub["count"].sum()
            kw = line_style(i, len(order), color=COLORS[i % len(COLORS)])
            bx.plot(k, share, markersize=2.5, label=policy_label(str(p)), **kw)
        bx.set_yscale("log")
        bx.xaxis.set_major_locator(MaxNLocator(integer=True, nbins=6))
        bx.set_xlabel("Peak age k (update periods)")
        bx.set_ylabel("Share of resets\nwith peak age ≥ k")
        bx.legend(loc="upper right")
    fig.suptitle(f"C = {POLICY_CAPACITY}{ctx.runs_text('policy')}")
    return fig


def fig5_mean_age(
    df: pd.DataFrame, n_nodes: int | None = None, ctx: Context | None = None
) -> Figure:
    """Fig. 5: mean age of the FC's active tracks vs update period, one line per capacity.

    Parameters
    ----------
    df
        ``capacity``, ``t``, ``mean_age`` (mean over runs).
    n_nodes
        M; the line with C = M is labelled "(full feedback)".
    ctx
        Runs per curve, for the title.
    """
    ctx = ctx or Context(n_nodes=n_nodes)
    require_columns(df, ["capacity"], "Fig. 5 table")
    labels = capacity_labels(df["capacity"], n_nodes if n_nodes is not None else ctx.n_nodes)
    title = f"{policy_label(ctx.policy)}{ctx.runs_text()}"
    return age_figure(df, "capacity", labels, title=title)


def fig6_targets(
    df: pd.DataFrame, n_nodes: int | None = None, ctx: Context | None = None
) -> Figure:
    """Fig. 6: live targets (top) and missed targets (bottom) vs update period, per capacity.

    Each panel has its own scale: live targets on a linear axis with integer ticks; missed
    targets on a log axis (ticks 1, 2, 5, ...), so curves near the floor stay apart. Live
    targets get one line per capacity, unless all capacities share one series (which common
    random numbers make the usual case). The unobservable floor N̄(1 − p_o)^M is a grey
    dashed line without markers, labelled with its value in the legend.

    Parameters
    ----------
    df
        ``capacity``, ``t``, ``n_targets``, ``n_missed`` and optionally ``unobservable``.
    n_nodes
        M; the line with C = M is labelled "(full feedback)".
    ctx
        Runs per curve, for the title.
    """
    ctx = ctx or Context(n_nodes=n_nodes)
    require_columns(df, ["capacity", "t", "n_targets", "n_missed"], "Fig. 6 table")
    labels = capacity_labels(df["capacity"], n_nodes if n_nodes is not None else ctx.n_nodes)
    w, h = mpl.rcParams["figure.figsize"]
    fig = Figure(figsize=(w, 1.75 * h), layout="constrained")
    top, ax = fig.subplots(2, 1, sharex=True, height_ratios=(1, 1.6))
    live = df.pivot_table(index="t", columns="capacity", values="n_targets", aggfunc="mean")
    shared = live.shape[1] <= 1 or bool(
        np.allclose(live.to_numpy(float), live.iloc[:, [0]].to_numpy(float), equal_nan=True)
    )
    if shared:
        top.plot(
            live.index.to_numpy(float),
            live.iloc[:, 0].to_numpy(float),
            color="k",
            label="Live targets",
        )
    for i, cap in enumerate(labels):
        sub = df[df["capacity"] == cap].sort_values("t")
        t = sub["t"].to_numpy(float)
        # Dashes and offset markers as well as colours: lines that coincide (C = 15 under
        # C = 10 once both reach the floor) still show both, and greyscale keeps them apart.
        kw = line_style(i, len(labels), color=COLORS[i % len(COLORS)])
        if not shared:
            top.plot(t, sub["n_targets"].to_numpy(float), label=f"Live, {labels[cap]}", **kw)
        ax.plot(t, sub["n_missed"].to_numpy(float), label=f"Missed, {labels[cap]}", **kw)
    lo_live, hi_live = top.get_ylim()
    top.set_ylim(np.floor(lo_live), np.ceil(hi_live))  # at least two integer ticks
    top.yaxis.set_major_locator(MaxNLocator(integer=True, nbins=4))
    top.set_ylabel("Live targets")
    if not shared:
        top.legend(loc="lower right")
    missed = df["n_missed"].to_numpy(float)
    floor = float(df["unobservable"].mean()) if "unobservable" in df.columns else float("nan")
    pos = missed[np.isfinite(missed) & (missed > 0)]
    lo = min(float(pos.min()) if pos.size else 1.0, floor if floor > 0 else np.inf) / 1.4
    hi = float(pos.max()) * 1.3 if pos.size else 10.0
    log_axis(ax, "y", lo, hi, mantissas=(1, 2, 5))
    if np.isfinite(floor) and floor > 0:
        ax.axhline(
            floor, color="0.3", linestyle="--", linewidth=1.0, label=f"{FLOOR_LABEL} = {floor:.2f}"
        )
    ax.set_ylabel("Missed targets (log)")
    ax.set_xlabel(AGE_XLABEL)
    if len(df):
        ax.set_xlim(float(df["t"].min()), float(df["t"].max()))
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncols=2)
    fig.suptitle(f"{policy_label(ctx.policy)}{ctx.runs_text()}")
    return fig


#: Figure stems, in the paper's order, and how each is drawn from the tables and context.
FIGURES: dict[str, Callable[[Mapping[str, pd.DataFrame], Context], Figure]] = {
    "fig1_single_track": lambda d, c: fig1_single_track(d["fig1_single_track"]),
    "fig2_capacity_ecdf": lambda d, c: fig2_capacity_ecdf(d["fig2_capacity_ecdf"], ctx=c),
    "fig3_policy_ecdf": lambda d, c: fig3_policy_ecdf(d["fig3_policy_ecdf"], ctx=c),
    "fig4_peak_age": lambda d, c: fig4_peak_age(
        d["fig4_peak_age"], per_run=d.get("runs"), dist=d.get("fig4_peak_age_dist"), ctx=c
    ),
    "fig5_mean_age": lambda d, c: fig5_mean_age(d["fig5_mean_age"], ctx=c),
    "fig6_targets": lambda d, c: fig6_targets(d["fig6_targets"], ctx=c),
}

_ALIASES = {"fig1": "fig1_single_track"}


def runs_per_curve(runs: pd.DataFrame | None) -> int | None:
    """The fewest runs of any (policy, capacity) of a runs table, or None without one."""
    if runs is None or runs.empty or not {"policy", "capacity"} <= set(runs.columns):
        return None
    return int(runs.groupby(["policy", "capacity"]).size().min())


def plot_all(
    data: Mapping[str, pd.DataFrame],
    out_dir: str | os.PathLike[str],
    n_nodes: int,
    *,
    style: str = "ieee",
    log_error: bool = True,
    reference: str = REFERENCE_POLICY,
) -> list[str]:
    """Draw and save every figure whose table is present and non-empty.

    Parameters
    ----------
    data
        Tables keyed by figure stem (see :data:`FIGURES`; ``"fig1"`` is accepted for
        ``"fig1_single_track"``), plus optional ``runs`` (runs per curve, Fig. 4's boxes)
        and ``fig4_peak_age_dist``.
    out_dir
        Directory of the output files, created if needed.
    n_nodes
        M, for the "(full feedback)" label.
    style
        A style of :data:`crnsim.plots.STYLES`: ``"ieee"`` (default) or ``"slides"``.
    log_error
        Draw the ECDFs (Figs. 2 and 3) on a logarithmic error axis (the default: on the
        paper's linear axis, the tracks of C ≥ 10 are squeezed into its first 5 m).
    reference
        The policy swept over the capacities (Figs. 2, 5 and 6; AoI in the paper), named
        in their titles.

    Returns
    -------
    list of str
        The paths written, PNG then PDF for each figure, in the paper's order.
    """
    tables = {_ALIASES.get(k, k): v for k, v in data.items()}
    runs = runs_per_curve(tables.get("runs"))
    ctx = Context(n_nodes=n_nodes, runs=runs, log_error=log_error, policy=reference)
    written: list[str] = []
    with _style(style):
        for stem, draw in FIGURES.items():
            df = tables.get(stem)
            if df is None or df.empty:
                continue
            fig = draw(tables, ctx)
            written.extend(str(p) for p in save_figure(fig, out_dir, stem))
    return written


_style = style
