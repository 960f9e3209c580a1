"""The paper's six figures, drawn from the runner's tidy tables.

Every function returns a :class:`matplotlib.figure.Figure` built with the object API
(``Figure()``, never ``pyplot``), so no global state is touched and no backend has to be
chosen by the caller; :func:`save_figure` renders it with the Agg (PNG) and PDF canvases.

The tables, one per figure (keys of the ``data`` mapping of :func:`plot_all`):

``fig1_single_track`` (alias ``fig1``)
    ``cpi``, ``x_true``, ``y_true``, ``x_est``, ``y_est`` (NaN where the node holds no
    track), ``flag`` (bool); ``attrs`` may hold ``target_id``, ``node``, ``variance``.
``fig2_capacity_ecdf``
    ``capacity``, ``threshold`` (m), ``fraction`` (0–1), ``ci_low``, ``ci_high``.
``fig3_policy_ecdf``
    ``policy``, ``threshold``, ``fraction``, ``ci_low``, ``ci_high``.
``fig4_peak_age``
    ``policy``, ``mean_peak_age``, ``ci_low``, ``ci_high``.
``fig5_mean_age``
    ``capacity``, ``t`` (update period), ``mean_age``.
``fig6_targets``
    ``capacity``, ``t``, ``n_targets``, ``n_missed``, ``unobservable``.

:func:`ecdf_figure` and :func:`age_figure` are the generic forms behind Figs. 2, 3 and 5;
they take any grouping column, so a parameter sweep can reuse them.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Hashable, Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from crnsim.errors import ConfigError

#: Display names of the selection policies, in the paper's order.
POLICY_LABELS: dict[str, str] = {
    "aoi": "AoI",
    "ucb": "UCB",
    "random": "Random",
    "round_robin": "Round-robin",
    "full": "Full feedback",
}

#: Legend label of the dashed unobservable-target floor of Fig. 6, N̄(1 − p_o)^M.
FLOOR_LABEL = r"$\overline{N}(1 - p_o)^M$"

ECDF_XLABEL = "Error threshold (m)"
ECDF_YLABEL = "Percent of active tracks under threshold"
AGE_XLABEL = "Update period"
MEAN_AGE_YLABEL = "Mean age (update periods)"
PEAK_AGE_YLABEL = "Mean peak age (update periods)"

#: Resolution of the PNG files.
PNG_DPI = 150

_FIGSIZE = (6.4, 4.4)
_BAND_ALPHA = 0.2
_COLORS = [f"C{i}" for i in range(10)]


def capacity_label(capacity: int, n_nodes: int | None = None) -> str:
    """Legend label of a capacity: ``"C = 5"``, or ``"C = 15 (full feedback)"`` if C = M.

    Parameters
    ----------
    capacity
        C, nodes polled per update period.
    n_nodes
        M, nodes in the network; ``None`` never marks full feedback.
    """
    c = int(capacity)
    return f"C = {c} (full feedback)" if n_nodes is not None and c == n_nodes else f"C = {c}"


def policy_label(policy: str) -> str:
    """Display name of a policy (``"aoi"`` → ``"AoI"``); unknown names are capitalised."""
    return POLICY_LABELS.get(policy, policy.replace("_", " ").capitalize())


def _require(df: pd.DataFrame, columns: Iterable[str], what: str) -> None:
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise ConfigError(f"{what}: missing column(s) {', '.join(missing)}")


def _new_axes() -> tuple[Figure, Axes]:
    fig = Figure(figsize=_FIGSIZE, layout="constrained")
    ax = fig.add_subplot()
    ax.grid(True, alpha=0.3)
    return fig, ax


def _group_order(values: Iterable[Hashable], labels: Mapping[Any, str] | None) -> list[Any]:
    """Groups in the order of ``labels`` first, then the rest: sorted if all are numbers,
    else in order of first appearance (e.g. a sweep's grid order)."""
    present = list(pd.unique(pd.Series(list(values))))
    first = [k for k in (labels or {}) if k in present]
    rest = [v for v in present if v not in first]
    if all(isinstance(v, int | float | np.number) and not isinstance(v, bool) for v in rest):
        rest = sorted(rest)
    return first + rest


def _label(group: Any, group_col: str, labels: Mapping[Any, str] | None) -> str:
    """A group's legend label: from ``labels``, else a string value itself, else
    ``"<group_col> = <value>"``."""
    if labels and group in labels:
        return labels[group]
    return group if isinstance(group, str) else f"{group_col} = {group}"


def _capacity_labels(capacities: Iterable[Any], n_nodes: int | None) -> dict[Any, str]:
    """Capacity labels, largest capacity first (the paper's order 15, 10, 5, 2)."""
    caps = sorted(pd.unique(pd.Series(list(capacities))), reverse=True)
    return {c: capacity_label(c, n_nodes) for c in caps}


def ecdf_figure(
    df: pd.DataFrame,
    group_col: str,
    labels: Mapping[Any, str] | None = None,
    *,
    title: str | None = None,
    xlabel: str = ECDF_XLABEL,
    ylabel: str = ECDF_YLABEL,
) -> Figure:
    """Time-averaged empirical CDF of track error, one line per group, with its CI band.

    Parameters
    ----------
    df
        Tidy table with ``group_col``, ``threshold`` (m), ``fraction`` (0–1) and, optionally,
        ``ci_low`` and ``ci_high`` (0–1, the 95% interval across runs), drawn as a band.
    group_col
        The column that splits the lines (``"capacity"``, ``"policy"``, a swept parameter).
    labels
        Legend label of each group value; its order is the drawing order. Groups missing
        from it are drawn after it (sorted if numeric, else in order of appearance) and
        labelled by their value if it is a string, else ``"<group_col> = <value>"``.
    title, xlabel, ylabel
        Axis texts; the y axis is in percent.

    Returns
    -------
    Figure
        One line per group and one legend entry per line.
    """
    _require(df, [group_col, "threshold", "fraction"], "ECDF table")
    fig, ax = _new_axes()
    has_ci = {"ci_low", "ci_high"} <= set(df.columns)
    for i, group in enumerate(_group_order(df[group_col], labels)):
        sub = df[df[group_col] == group].sort_values("threshold")
        label = _label(group, group_col, labels)
        color = _COLORS[i % len(_COLORS)]
        x = sub["threshold"].to_numpy(float)
        ax.plot(x, 100.0 * sub["fraction"].to_numpy(float), color=color, label=label)
        if has_ci:
            ax.fill_between(
                x,
                100.0 * sub["ci_low"].to_numpy(float),
                100.0 * sub["ci_high"].to_numpy(float),
                color=color,
                alpha=_BAND_ALPHA,
                linewidth=0,
            )
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_ylim(0, 100)
    if len(df):
        ax.set_xlim(float(df["threshold"].min()), float(df["threshold"].max()))
    if title:
        ax.set_title(title)
    ax.legend(loc="lower right")
    return fig


def age_figure(
    df: pd.DataFrame,
    group_col: str,
    labels: Mapping[Any, str] | None = None,
    *,
    x_col: str = "t",
    y_col: str = "mean_age",
    title: str | None = None,
    xlabel: str = AGE_XLABEL,
    ylabel: str = MEAN_AGE_YLABEL,
) -> Figure:
    """A per-update-period quantity (by default the mean age), one line per group.

    Parameters
    ----------
    df
        Tidy table with ``group_col``, ``x_col``, ``y_col`` and, optionally, ``ci_low`` and
        ``ci_high`` (same units as ``y_col``), drawn as a band.
    group_col
        The column that splits the lines.
    labels
        Legend label of each group value, in drawing order (as in :func:`ecdf_figure`).
    x_col, y_col
        Columns of the x axis (update period ``t``) and of the plotted value.
    title, xlabel, ylabel
        Axis texts.

    Returns
    -------
    Figure
        One line per group and one legend entry per line.
    """
    _require(df, [group_col, x_col, y_col], "age table")
    fig, ax = _new_axes()
    has_ci = {"ci_low", "ci_high"} <= set(df.columns)
    for i, group in enumerate(_group_order(df[group_col], labels)):
        sub = df[df[group_col] == group].sort_values(x_col)
        label = _label(group, group_col, labels)
        color = _COLORS[i % len(_COLORS)]
        x = sub[x_col].to_numpy(float)
        ax.plot(x, sub[y_col].to_numpy(float), color=color, label=label)
        if has_ci:
            ax.fill_between(
                x,
                sub["ci_low"].to_numpy(float),
                sub["ci_high"].to_numpy(float),
                color=color,
                alpha=_BAND_ALPHA,
                linewidth=0,
            )
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_ylim(bottom=0)
    if title:
        ax.set_title(title)
    ax.legend(loc="best")
    return fig


def fig1_single_track(
    df: pd.DataFrame,
    *,
    target_id: int | None = None,
    node: int | None = None,
    variance: float | None = None,
) -> Figure:
    """Fig. 1: a target's ground track, one node's estimate of it, and that node's flags.

    Parameters
    ----------
    df
        ``cpi``, ``x_true``, ``y_true``, ``x_est``, ``y_est`` (NaN where the node holds no
        track) and ``flag`` (bool: the node's CPI was interesting for this track).
    target_id, node, variance
        Shown in the title; each defaults to ``df.attrs`` of the same name. ``variance`` is
        σ_kj, the node's per-axis measurement variance of the target (m²).

    Notes
    -----
    A flag is drawn as a hollow circle at the node's estimate, or at the true position when
    the node holds no estimate in that CPI (e.g. the CPI its track is retired).
    """
    _require(df, ["cpi", "x_true", "y_true", "x_est", "y_est", "flag"], "Fig. 1 table")
    target_id = df.attrs.get("target_id") if target_id is None else target_id
    node = df.attrs.get("node") if node is None else node
    variance = df.attrs.get("variance") if variance is None else variance
    d = df.sort_values("cpi")
    fig, ax = _new_axes()
    ax.plot(d["x_true"], d["y_true"], color="k", linewidth=1.2, label="Ground truth")
    ax.plot(
        d["x_est"],
        d["y_est"],
        color="C0",
        linestyle="--",
        linewidth=1.0,
        marker=".",
        markersize=3,
        label="Node estimate",
    )
    flags = d[d["flag"].astype(bool)]
    fx = flags["x_est"].where(flags["x_est"].notna(), flags["x_true"])
    fy = flags["y_est"].where(flags["y_est"].notna(), flags["y_true"])
    ax.plot(
        fx,
        fy,
        linestyle="none",
        marker="o",
        markersize=9,
        markerfacecolor="none",
        markeredgecolor="C3",
        markeredgewidth=1.3,
        label="Flag",
    )
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    parts = []
    if target_id is not None:
        parts.append(f"target {target_id}")
    if node is not None:
        parts.append(f"node {node}")
    if variance is not None:
        parts.append(f"σ² = {float(variance):.3g} m²")
    if parts:
        ax.set_title("Single-node track: " + ", ".join(parts))
    ax.legend(loc="best")
    return fig


def fig2_capacity_ecdf(df: pd.DataFrame, n_nodes: int | None = None) -> Figure:
    """Fig. 2: percent of active tracks under an error threshold, per capacity C.

    Parameters
    ----------
    df
        ``capacity``, ``threshold``, ``fraction``, ``ci_low``, ``ci_high``.
    n_nodes
        M; the line with C = M is labelled "(full feedback)".
    """
    _require(df, ["capacity"], "Fig. 2 table")
    labels = _capacity_labels(df["capacity"], n_nodes)
    return ecdf_figure(df, "capacity", labels)


def fig3_policy_ecdf(df: pd.DataFrame) -> Figure:
    """Fig. 3: percent of active tracks under an error threshold, per policy (AoI, UCB, Random).

    Parameters
    ----------
    df
        ``policy``, ``threshold``, ``fraction``, ``ci_low``, ``ci_high``.
    """
    _require(df, ["policy"], "Fig. 3 table")
    labels = {p: policy_label(p) for p in _group_order(df["policy"], POLICY_LABELS)}
    return ecdf_figure(df, "policy", labels)


def fig4_peak_age(df: pd.DataFrame) -> Figure:
    """Fig. 4: mean peak age per policy, bars with their 95% CI as error bars.

    Parameters
    ----------
    df
        ``policy``, ``mean_peak_age``, ``ci_low``, ``ci_high`` (update periods).
    """
    _require(df, ["policy", "mean_peak_age", "ci_low", "ci_high"], "Fig. 4 table")
    order = _group_order(df["policy"], POLICY_LABELS)
    d = df.set_index("policy").loc[order]
    mean = d["mean_peak_age"].to_numpy(float)
    yerr = np.vstack(
        (mean - d["ci_low"].to_numpy(float), d["ci_high"].to_numpy(float) - mean)
    ).clip(min=0)
    fig, ax = _new_axes()
    ax.grid(True, axis="y", alpha=0.3)
    ax.grid(False, axis="x")
    x = np.arange(len(order))
    ax.bar(
        x,
        mean,
        yerr=yerr,
        capsize=6,
        color=[_COLORS[i % len(_COLORS)] for i in range(len(order))],
        edgecolor="k",
        linewidth=0.6,
    )
    ax.set_xticks(x, [policy_label(str(p)) for p in order])
    ax.set_xlabel("Selection policy")
    ax.set_ylabel(PEAK_AGE_YLABEL)
    ax.set_ylim(bottom=0)
    return fig


def fig5_mean_age(df: pd.DataFrame, n_nodes: int | None = None) -> Figure:
    """Fig. 5: mean age of the FC's active tracks vs update period, one line per capacity.

    Parameters
    ----------
    df
        ``capacity``, ``t``, ``mean_age`` (mean over runs).
    n_nodes
        M; the line with C = M is labelled "(full feedback)".
    """
    _require(df, ["capacity"], "Fig. 5 table")
    return age_figure(df, "capacity", _capacity_labels(df["capacity"], n_nodes))


def fig6_targets(df: pd.DataFrame, n_nodes: int | None = None) -> Figure:
    """Fig. 6: live targets and missed tracks vs update period, per capacity.

    Missed tracks get one line per capacity. Live targets get one line per capacity too,
    unless all capacities share one series (which common random numbers make the usual
    case), in which case a single "Live targets" line is drawn. The unobservable floor
    N̄(1 − p_o)^M is a dashed horizontal line.

    Parameters
    ----------
    df
        ``capacity``, ``t``, ``n_targets``, ``n_missed`` and optionally ``unobservable``.
    n_nodes
        M; the line with C = M is labelled "(full feedback)".
    """
    _require(df, ["capacity", "t", "n_targets", "n_missed"], "Fig. 6 table")
    labels = _capacity_labels(df["capacity"], n_nodes)
    fig, ax = _new_axes()
    live = df.pivot_table(index="t", columns="capacity", values="n_targets", aggfunc="mean")
    shared = live.shape[1] <= 1 or bool(
        np.allclose(live.to_numpy(float), live.iloc[:, [0]].to_numpy(float), equal_nan=True)
    )
    if shared:
        ax.plot(
            live.index.to_numpy(float),
            live.iloc[:, 0].to_numpy(float),
            color="k",
            linewidth=1.2,
            label="Live targets",
        )
    for i, cap in enumerate(labels):
        sub = df[df["capacity"] == cap].sort_values("t")
        color = _COLORS[i % len(_COLORS)]
        t = sub["t"].to_numpy(float)
        if not shared:
            ax.plot(t, sub["n_targets"].to_numpy(float), color=color, label=f"Live, {labels[cap]}")
        ax.plot(
            t,
            sub["n_missed"].to_numpy(float),
            color=color,
            linestyle=":" if not shared else "-",
            label=f"Missed, {labels[cap]}",
        )
    if "unobservable" in df.columns and df["unobservable"].notna().any():
        ax.axhline(
            float(df["unobservable"].mean()),
            color="0.3",
            linestyle="--",
            linewidth=1.2,
            label=FLOOR_LABEL,
        )
    ax.set_xlabel(AGE_XLABEL)
    ax.set_ylabel("Number of targets")
    ax.set_ylim(bottom=0)
    ax.legend(loc="best", fontsize="small")
    return fig


def _atomic_savefig(fig: Figure, path: Path, fmt: str, dpi: int) -> None:
    from crnsim.io import write_atomic  # one atomic write, with the umask's file mode

    write_atomic(path, lambda tmp: fig.savefig(tmp, format=fmt, dpi=dpi))


def save_figure(fig: Figure, out_dir: str | os.PathLike[str], stem: str) -> tuple[Path, Path]:
    """Write ``<out_dir>/<stem>.png`` (150 dpi) and ``<out_dir>/<stem>.pdf`` atomically.

    Each file is rendered to a temporary file in ``out_dir`` and moved into place with
    :func:`os.replace`, so a reader never sees a half-written figure. ``out_dir`` is created
    if needed.

    Returns
    -------
    tuple of Path
        The PNG and the PDF path.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    png, pdf = out / f"{stem}.png", out / f"{stem}.pdf"
    _atomic_savefig(fig, png, "png", PNG_DPI)
    _atomic_savefig(fig, pdf, "pdf", PNG_DPI)
    return png, pdf


#: Figure stems, in the paper's order, and how each is drawn from its table and M.
FIGURES: dict[str, Callable[[pd.DataFrame, int], Figure]] = {
    "fig1_single_track": lambda df, m: fig1_single_track(df),
    "fig2_capacity_ecdf": fig2_capacity_ecdf,
    "fig3_policy_ecdf": lambda df, m: fig3_policy_ecdf(df),
    "fig4_peak_age": lambda df, m: fig4_peak_age(df),
    "fig5_mean_age": fig5_mean_age,
    "fig6_targets": fig6_targets,
}

_ALIASES = {"fig1": "fig1_single_track"}


def plot_all(
    data: Mapping[str, pd.DataFrame], out_dir: str | os.PathLike[str], n_nodes: int
) -> list[str]:
    """Draw and save every figure whose table is present and non-empty.

    Parameters
    ----------
    data
        Tables keyed by figure stem (see :data:`FIGURES`; ``"fig1"`` is accepted for
        ``"fig1_single_track"``). Other keys (e.g. ``"runs"``) are ignored.
    out_dir
        Directory of the output files, created if needed.
    n_nodes
        M, for the "(full feedback)" label.

    Returns
    -------
    list of str
        The paths written, PNG then PDF for each figure, in the paper's order.
    """
    tables = {_ALIASES.get(k, k): v for k, v in data.items()}
    written: list[str] = []
    for stem, draw in FIGURES.items():
        df = tables.get(stem)
        if df is None or df.empty:
            continue
        fig = draw(df, n_nodes)
        written.extend(str(p) for p in save_figure(fig, out_dir, stem))
    return written
