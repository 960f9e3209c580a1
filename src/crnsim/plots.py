"""Generic plots of runs tables: ECDFs and per-period curves by group, and figure files.

Every function returns a :class:`matplotlib.figure.Figure` built with the object API
(``Figure()``, never ``pyplot``), so no global state is touched and no backend has to be
chosen by the caller; :func:`save_figure` renders it with the Agg (PNG) and PDF canvases.

:func:`ecdf_figure` and :func:`age_figure` take any grouping column, so a parameter sweep
and the paper's figures (:mod:`crnsim.paper.figures`) draw with the same code.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Hashable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib as mpl
import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from crnsim.errors import ConfigError
from crnsim.linestyles import covers_data, line_style

#: Display names of the selection policies, in the paper's order.
POLICY_LABELS: dict[str, str] = {
    "aoi": "AoI",
    "ucb": "UCB",
    "random": "Random",
    "round_robin": "Round-robin",
    "full": "Full feedback",
}


ECDF_XLABEL = "Error threshold (m)"
ECDF_YLABEL = "Active tracks under threshold (%)"
AGE_XLABEL = "Update period"
MEAN_AGE_YLABEL = "Mean age (update periods)"
PEAK_AGE_YLABEL = "Mean peak age (update periods)"

#: Resolution of the PNG files (the PDFs are vector graphics).
PNG_DPI = 300

BAND_ALPHA = 0.2
#: The first ten line colours (matplotlib's tab10); :func:`distinct_colors` gives more.
COLORS = [f"C{i}" for i in range(10)]

_COMMON: dict[str, Any] = {
    # TrueType (Type 42) fonts in PDF and PS: IEEE PDF eXpress rejects Type 3 fonts.
    "pdf.fonttype": 42,
    "ps.fonttype": 42,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "legend.frameon": False,
    "axes.spines.top": False,
    "axes.spines.right": False,
}

#: Figure styles (matplotlib rc settings). ``"ieee"``: one column of an IEEE two-column
#: paper, 3.5 in wide with 8 pt text, so the figure is placed at 100% and no text shrinks;
#: ``"slides"``: 16:9 slides, 8 in wide with 14 pt text.
STYLES: dict[str, dict[str, Any]] = {
    "ieee": {
        **_COMMON,
        "figure.figsize": (3.5, 2.5),
        "font.family": "serif",
        "font.serif": ["DejaVu Serif"],
        "mathtext.fontset": "dejavuserif",
        "font.size": 8,
        "axes.titlesize": 8,
        "axes.labelsize": 8,
        "xtick.labelsize": 8,
        "ytick.labelsize": 8,
        "legend.fontsize": 8,
        "figure.titlesize": 8,
        "lines.linewidth": 1.0,
        "lines.markersize": 3.5,
        "axes.linewidth": 0.6,
        "grid.linewidth": 0.4,
        "xtick.major.width": 0.6,
        "ytick.major.width": 0.6,
        "legend.handlelength": 1.6,
        "legend.borderaxespad": 0.3,
        "legend.labelspacing": 0.25,
        "figure.constrained_layout.h_pad": 0.02,
        "figure.constrained_layout.w_pad": 0.02,
    },
    "slides": {
        **_COMMON,
        "figure.figsize": (8.0, 4.5),
        "font.family": "sans-serif",
        "font.sans-serif": ["DejaVu Sans"],
        "mathtext.fontset": "dejavusans",
        "font.size": 14,
        "axes.titlesize": 14,
        "axes.labelsize": 14,
        "xtick.labelsize": 12,
        "ytick.labelsize": 12,
        "legend.fontsize": 12,
        "figure.titlesize": 14,
        "lines.linewidth": 2.0,
        "lines.markersize": 6.0,
    },
}
DEFAULT_STYLE = "ieee"


@contextlib.contextmanager
def style(name: str = DEFAULT_STYLE) -> Iterator[dict[str, Any]]:
    """Draw (and save) figures in one of :data:`STYLES` inside this block.

    Figures take their size and fonts when they are created, so both the drawing and
    :func:`save_figure` belong in the block.

    Raises
    ------
    ConfigError
        If ``name`` is not a style.
    """
    if name not in STYLES:
        raise ConfigError(f"figure style: {name!r} is not one of {', '.join(STYLES)}")
    with mpl.rc_context(STYLES[name]):  # type: ignore[arg-type]
        yield STYLES[name]


def distinct_colors(n: int) -> list[Any]:
    """``n`` colours, all different: tab10 up to 10, tab20 up to 20, else a sampled turbo."""
    if n <= 10:
        return COLORS[: max(n, 0)]
    if n <= 20:
        cmap = mpl.colormaps["tab20"]
        return [cmap(i) for i in range(n)]
    cmap = mpl.colormaps["turbo"]
    return [cmap(x) for x in np.linspace(0.05, 0.95, n)]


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
    """Display name of a policy (``"aoi"`` → ``"AoI"``, ``"ucb:c=2"`` → ``"UCB:c=2"``);
    other plain names are capitalised, and a spec with options or an import path keeps its
    own spelling (``mymod.sub:MyPolicy``: case matters in it)."""
    if policy in POLICY_LABELS:
        return POLICY_LABELS[policy]
    head, sep, rest = policy.partition(":")
    if sep or "." in head:
        return POLICY_LABELS.get(head, head) + sep + rest
    return policy.replace("_", " ").capitalize()


def require_columns(df: pd.DataFrame, columns: Iterable[str], what: str) -> None:
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise ConfigError(f"{what}: missing column(s) {', '.join(missing)}")


def new_axes(*, height: float = 1.0) -> tuple[Figure, Axes]:
    """One axes on a figure of the current style's size (``height`` scales its height)."""
    w, h = mpl.rcParams["figure.figsize"]
    fig = Figure(figsize=(w, h * height), layout="constrained")
    ax = fig.add_subplot()
    return fig, ax


def note(ax: Axes, text: str, *, loc: str = "upper left") -> None:
    """What a panel shows (policy, C, runs), written inside it in small type."""
    x, ha = (0.02, "left") if "left" in loc else (0.98, "right")
    y, va = (0.97, "top") if "upper" in loc else (0.03, "bottom")
    ax.text(
        x,
        y,
        text,
        transform=ax.transAxes,
        ha=ha,
        va=va,
        fontsize="medium",
        bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "none", "alpha": 0.8},
    )


def group_order(values: Iterable[Hashable], labels: Mapping[Any, str] | None) -> list[Any]:
    """Groups in the order of ``labels`` first, then the rest: sorted if all are numbers,
    else in order of first appearance (e.g. a sweep's grid order)."""
    present = list(pd.unique(pd.Series(list(values))))
    first = [k for k in (labels or {}) if k in present]
    rest = [v for v in present if v not in first]
    if all(isinstance(v, int | float | np.number) and not isinstance(v, bool) for v in rest):
        rest = sorted(rest)
    return first + rest


def group_label(group: Any, group_col: str, labels: Mapping[Any, str] | None) -> str:
    """A group's legend label: from ``labels``, else a string value itself, else
    ``"<group_col> = <value>"``."""
    if labels and group in labels:
        return labels[group]
    return group if isinstance(group, str) else f"{group_col} = {group}"


def capacity_labels(capacities: Iterable[Any], n_nodes: int | None) -> dict[Any, str]:
    """Capacity labels, largest capacity first (the paper's order 15, 10, 5, 2)."""
    caps = sorted(pd.unique(pd.Series(list(capacities))), reverse=True)
    return {c: capacity_label(c, n_nodes) for c in caps}


def log_axis(
    ax: Axes, which: str, lo: float, hi: float, mantissas: Sequence[float] = (1, 3)
) -> None:
    """Make ``ax``'s x or y axis logarithmic on [lo, hi], with ticks 0.1, 0.3, 1, 3, 10, ...
    (for the given mantissas) written as plain numbers."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullFormatter, NullLocator

    axis = ax.xaxis if which == "x" else ax.yaxis
    (ax.set_xscale if which == "x" else ax.set_yscale)("log")
    (ax.set_xlim if which == "x" else ax.set_ylim)(lo, hi)
    ticks = [m * 10.0**e for e in range(-3, 5) for m in mantissas if lo <= m * 10.0**e <= hi]
    axis.set_major_locator(FixedLocator(ticks))
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_locator(NullLocator())
    axis.set_minor_formatter(NullFormatter())


def ecdf_xlim(df: pd.DataFrame, group_col: str, *, log: bool = False) -> tuple[float, float]:
    """Tight limits of an ECDF's error axis: up to where every curve reaches 99.5%.

    The tail beyond, where all curves sit at 100%, says nothing and would squeeze the part
    that differs into a corner. On a log axis the lower limit is the smallest positive
    threshold.
    """
    th = df["threshold"].to_numpy(float)
    pos = th[th > 0]
    lo = float(pos.min()) if log and pos.size else float(th.min())
    hi = float(th.max())
    ends = []
    for _, g in df.groupby(group_col, sort=False):
        g = g.sort_values("threshold")
        reach = g["threshold"].to_numpy(float)[g["fraction"].to_numpy(float) >= 0.995]
        ends.append(float(reach[0]) if reach.size else hi)
    if ends:
        end = max(ends)
        hi = min(hi, end * (2.0 if log else 1.15)) if end > 0 else hi
    return lo, max(hi, lo * 10 if log else lo + 1.0)


def _draw_lines(
    ax: Axes,
    df: pd.DataFrame,
    group_col: str,
    order: Sequence[Any],
    labels: Mapping[Any, str] | None,
    colors: Mapping[Any, Any],
    x_col: str,
    y_col: str,
    scale: float = 1.0,
) -> None:
    has_ci = {"ci_low", "ci_high"} <= set(df.columns)
    for i, group in enumerate(order):
        sub = df[df[group_col] == group].sort_values(x_col)
        if sub.empty:
            continue
        x = sub[x_col].to_numpy(float)
        color = colors[group]
        label = group_label(group, group_col, labels)
        # Colour, dashes and a marker: the lines stay apart in greyscale (crnsim.linestyles).
        kw = line_style(i, len(order), color=color)
        ax.plot(x, scale * sub[y_col].to_numpy(float), label=label, **kw)
        if has_ci:
            ax.fill_between(
                x,
                scale * sub["ci_low"].to_numpy(float),
                scale * sub["ci_high"].to_numpy(float),
                color=color,
                alpha=BAND_ALPHA,
                linewidth=0,
            )


def _legend(fig: Figure, ax: Axes, n: int, loc: str) -> None:
    """Inside the axes where it covers no line or band; else below the axes (and the figure
    grows by the legend's rows), so it hides no data."""
    if n <= 4:
        legend = ax.legend(loc=loc)  # type: ignore[call-overload]
        fig.draw_without_rendering()
        if not covers_data(ax, legend):
            return
        legend.remove()
    handles, labels = ax.get_legend_handles_labels()
    fig.set_figheight(fig.get_figheight() + 0.23 * mpl.rcParams["font.size"] / 8 * -(-n // 2))
    fig.legend(handles, labels, loc="outside lower center", ncols=2 if n > 1 else 1)


def ecdf_figure(
    df: pd.DataFrame,
    group_col: str,
    labels: Mapping[Any, str] | None = None,
    *,
    title: str | None = None,
    xlabel: str = ECDF_XLABEL,
    ylabel: str = ECDF_YLABEL,
    log_x: bool = False,
) -> Figure:
    """Time-averaged empirical CDF of track error, one line per group, with its 95% band.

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
        Axis texts; the y axis is in percent. The title should say what is shown (policy,
        C, runs).
    log_x
        A logarithmic error axis (threshold 0 is then left out); the default is linear, as
        in the paper, limited to where the curves differ (:func:`ecdf_xlim`).

    Returns
    -------
    Figure
        One line per group (each its own colour, dash pattern and marker) and one legend
        entry per line.
    """
    require_columns(df, [group_col, "threshold", "fraction"], "ECDF table")
    order = group_order(df[group_col], labels)
    fig, ax = new_axes()
    d = df[df["threshold"] > 0] if log_x else df
    colors = dict(zip(order, distinct_colors(len(order)), strict=True))
    _draw_lines(ax, d, group_col, order, labels, colors, "threshold", "fraction", 100.0)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_ylim(0, 100)
    if len(d) and log_x:
        log_axis(ax, "x", *ecdf_xlim(d, group_col, log=True))
    elif len(d):
        ax.set_xlim(*ecdf_xlim(d, group_col))
    if title:
        ax.set_title(title)
    _legend(fig, ax, len(order), "lower right")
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
        One line per group (each its own colour, dash pattern and marker) and one legend
        entry per line.
    """
    require_columns(df, [group_col, x_col, y_col], "age table")
    order = group_order(df[group_col], labels)
    fig, ax = new_axes()
    colors = dict(zip(order, distinct_colors(len(order)), strict=True))
    _draw_lines(ax, df, group_col, order, labels, colors, x_col, y_col)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_ylim(bottom=0)
    if len(df):
        ax.set_xlim(float(df[x_col].min()), float(df[x_col].max()))
    if title:
        ax.set_title(title)
    _legend(fig, ax, len(order), "best")
    return fig


def facet_figure(
    df: pd.DataFrame,
    facet_col: str | None,
    hue_col: str,
    *,
    kind: str,
    title: str | None = None,
    log_x: bool = False,
) -> Figure:
    """Small multiples of a sweep: one panel per value of ``facet_col``, lines by ``hue_col``.

    Every line identity (a value of ``hue_col``) has one colour, dash pattern and marker, the
    same in every panel, and no two identities share them (:func:`distinct_colors`,
    :mod:`crnsim.linestyles`); the legend sits below
    the panels, so it hides no data. Panels share their axes.

    Parameters
    ----------
    df
        An ECDF table (``kind="ecdf"``: ``threshold``, ``fraction``, optional CI) or a
        per-period table (``kind="age"``: ``t``, ``mean_age``), with both grouping columns.
    facet_col
        The grid variable of the panels (e.g. ``"capacity"``); ``None`` draws one panel.
    hue_col
        What the lines of a panel differ in (e.g. the policy and any other grid variable).
    kind
        ``"ecdf"`` or ``"age"``.
    title
        Figure title: what is shown and how many runs per line.
    log_x
        ECDFs only: a logarithmic error axis.
    """
    if kind not in ("ecdf", "age"):
        raise ConfigError(f"facet_figure: kind must be 'ecdf' or 'age', not {kind!r}")
    x_col, y_col, scale = (
        ("threshold", "fraction", 100.0) if kind == "ecdf" else ("t", "mean_age", 1.0)
    )
    require_columns(df, [hue_col, x_col, y_col, *([facet_col] if facet_col else [])], "sweep table")
    if kind == "ecdf" and log_x:
        df = df[df["threshold"] > 0]
    facets = group_order(df[facet_col], None) if facet_col else [None]
    hues = group_order(df[hue_col], None)
    colors = dict(zip(hues, distinct_colors(len(hues)), strict=True))
    ncols = min(len(facets), 3)
    nrows = -(-len(facets) // ncols)
    w, h = mpl.rcParams["figure.figsize"]
    legend_rows = -(-len(hues) // 2)
    fig = Figure(
        figsize=(w if ncols == 1 else 2 * w, h * (0.8 * nrows + 0.09 * legend_rows + 0.2)),
        layout="constrained",
    )
    axes = fig.subplots(nrows, ncols, sharex=True, sharey=True, squeeze=False).ravel()
    for ax, facet in zip(axes, facets, strict=False):
        sub = df if facet is None else df[df[facet_col] == facet]
        _draw_lines(ax, sub, hue_col, hues, None, colors, x_col, y_col, scale)
        if facet is not None:
            ax.set_title(group_label(facet, str(facet_col), None))
    for ax in axes[len(facets) :]:
        ax.set_visible(False)
    for i, ax in enumerate(axes[: len(facets)]):
        if i + ncols >= len(facets):  # no visible panel below it
            ax.set_xlabel(ECDF_XLABEL if kind == "ecdf" else AGE_XLABEL)
            ax.xaxis.set_tick_params(labelbottom=True)
        if i % ncols == 0:
            ax.set_ylabel(ECDF_YLABEL if kind == "ecdf" else MEAN_AGE_YLABEL)
    first = axes[0]
    if kind == "ecdf":
        first.set_ylim(0, 100)
        if len(df) and log_x:
            log_axis(first, "x", *ecdf_xlim(df, hue_col, log=True))
        elif len(df):
            first.set_xlim(*ecdf_xlim(df, hue_col))
    else:
        first.set_ylim(bottom=0)
    if title:
        fig.suptitle(title)
    seen: dict[str, Any] = {}
    for ax in axes[: len(facets)]:
        for hd, lb in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(lb, hd)
    fig.legend(list(seen.values()), list(seen), loc="outside lower center", ncols=2)
    return fig


def _atomic_savefig(fig: Figure, path: Path, fmt: str, dpi: int) -> None:
    from crnsim.io import write_atomic  # one atomic write, with the umask's file mode

    with mpl.rc_context({"pdf.fonttype": 42, "ps.fonttype": 42}):
        write_atomic(path, lambda tmp: fig.savefig(tmp, format=fmt, dpi=dpi))


def save_figure(fig: Figure, out_dir: str | os.PathLike[str], stem: str) -> tuple[Path, Path]:
    """Write ``<out_dir>/<stem>.png`` (300 dpi) and ``<out_dir>/<stem>.pdf`` atomically.

    The PDF embeds its fonts as TrueType (Type 42), never Type 3. Each file is rendered to a
    temporary file in ``out_dir`` and moved into place with :func:`os.replace`, so a reader
    never sees a half-written figure. ``out_dir`` is created if needed.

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
