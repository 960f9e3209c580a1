"""Figures for every reader: every figure crnsim draws, rendered, and checked for what a
reader in greyscale, in print or without colour vision needs.

- No two labelled lines of one axes share their dash pattern and marker, so the lines stay
  apart without colour (and their greyscale luminances are not all one).
- Every marker drawn is explained by a legend entry (or by the axis labels it sits on).
- A legend inside an axes covers none of its lines' points.
- No text is cut: every text's bounding box lies inside the figure.
- The report's captions name the panels as they are laid out (top/bottom, left/right).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pandas as pd
import pytest
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PathCollection
from matplotlib.colors import to_rgb
from matplotlib.container import ErrorbarContainer
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from crnsim import plots
from crnsim.linestyles import BY_AXIS
from crnsim.paper import figures as fg
from crnsim.paper.report import FIGURE_CAPTIONS
from tests.test_claims import make_data

NO_MARKER = (None, "None", "none", "", " ")


def render(fig: Figure) -> Figure:
    FigureCanvasAgg(fig)
    fig.canvas.draw()
    return fig


def legend_labels(fig: Figure) -> set[str]:
    legends = [*fig.legends, *(ax.get_legend() for ax in fig.axes)]
    return {t.get_text() for lg in legends if lg is not None for t in lg.get_texts()}


def identity(line: Line2D) -> tuple[str, str, str, int]:
    """What tells a line apart without colour: dashes, marker, fill, and its width (lines
    count as apart by width when one is at least twice as wide as the other)."""
    marker = line.get_marker()
    marker = "" if marker in NO_MARKER else str(marker)
    hollow = line.get_fillstyle() == "none" or str(line.get_markerfacecolor()) == "none"
    fill = ("hollow" if hollow else "filled") if marker else ""
    width = round(math.log2(max(float(line.get_linewidth()), 1e-3)))
    return (str(line.get_linestyle()), marker, fill, width)


def luminance(color) -> float:
    r, g, b = to_rgb(color)
    return 0.299 * r + 0.587 * g + 0.114 * b


def inside(ext, box) -> bool:
    """``ext`` lies within ``box`` (display units), give or take a pixel."""
    return (
        ext.x0 >= box.x0 - 1
        and ext.y0 >= box.y0 - 1
        and ext.x1 <= box.x1 + 1
        and ext.y1 <= box.y1 + 1
    )


def labelled_lines(ax: Axes) -> list[Line2D]:
    return [ln for ln in ax.get_lines() if not ln.get_label().startswith("_")]


def problems(fig: Figure) -> list[str]:
    """Everything wrong with a rendered figure, one line each."""
    render(fig)
    out: list[str] = []
    legend = legend_labels(fig)
    renderer = fig.canvas.get_renderer()
    for n, ax in enumerate(fig.axes):
        lines = labelled_lines(ax)
        seen: dict[tuple[str, str, str, int], str] = {}
        for ln in lines:
            key = identity(ln)
            if key in seen and seen[key] != ln.get_label():
                out.append(f"axes {n}: {ln.get_label()!r} and {seen[key]!r} share {key}")
            seen.setdefault(key, ln.get_label())
        if len(lines) > 1 and len({round(luminance(ln.get_color()), 3) for ln in lines}) == 1:
            out.append(f"axes {n}: every line has the same greyscale luminance")
        bars = [ct for ct in ax.containers if isinstance(ct, ErrorbarContainer)]
        caps = {id(c) for ct in bars for c in ct[1]}
        # An error bar's data line is labelled by its container (what the legend shows).
        label_of = {id(ct[0]): ct.get_label() for ct in bars if ct[0] is not None}
        for ln in ax.get_lines():
            if id(ln) in caps or ln.get_marker() in NO_MARKER or not ln.get_visible():
                continue
            explained = ln.get_gid() == BY_AXIS or label_of.get(id(ln), ln.get_label()) in legend
            if len(ln.get_xdata()) and not explained:
                out.append(
                    f"axes {n}: marker {ln.get_marker()!r} ({ln.get_label()!r}) in no legend"
                )
        legend_box = ax.get_legend().get_window_extent() if ax.get_legend() else None
        for ln in ax.get_lines() if legend_box else []:
            xy = ln.get_transform().transform(np.column_stack([ln.get_xdata(), ln.get_ydata()]))
            if ln.get_visible() and legend_box.count_contains(xy):
                out.append(f"axes {n}: the legend covers data of {ln.get_label()!r}")
                break
        for coll in ax.collections:
            drawn = isinstance(coll, PathCollection) and len(coll.get_offsets()) > 0
            explained = coll.get_gid() == BY_AXIS or coll.get_label() in legend
            if drawn and coll.get_visible() and not explained:
                out.append(f"axes {n}: scatter {coll.get_label()!r} in no legend")
    box = fig.bbox
    texts = [*fig.texts, *(t for lg in fig.legends for t in lg.get_texts())]
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        # The axes with what it draws around itself: tick labels, axis labels, title.
        ext = ax.get_tightbbox(renderer)
        if ext is not None and not inside(ext, box):
            out.append(f"axes {fig.axes.index(ax)}: its labels are cut (outside the figure)")
        texts += [*ax.texts, *(t for t in (ax.get_legend().get_texts() if ax.get_legend() else []))]
    for text in texts:
        shown = text.get_visible() and str(text.get_text()).strip()
        if shown and not inside(text.get_window_extent(renderer), box):
            out.append(f"text {text.get_text()!r} is cut (outside the figure)")
    return out


@pytest.fixture(scope="module")
def data() -> dict[str, pd.DataFrame]:
    data = make_data(n_periods=60)
    # Fig. 4's bottom panel: resets by peak age, pooled (geometric tails per policy).
    k = np.arange(1, 30)
    data["fig4_peak_age_dist"] = pd.DataFrame(
        [
            {"policy": p, "peak_age": int(a), "count": int(1e5 * q ** (a - 1))}
            for p, q in (("aoi", 0.5), ("ucb", 0.6), ("random", 0.7))
            for a in k
        ]
    )
    return data


def ecdf_table(groups: list, col: str = "policy") -> pd.DataFrame:
    th = np.linspace(0, 30, 61)
    rows = []
    for i, g in enumerate(groups):
        f = 1 - np.exp(-th / (2.0 + 0.7 * i))
        rows.append(
            pd.DataFrame({col: g, "threshold": th, "fraction": f, "ci_low": f - 0.02, "ci_high": f})
        )
    return pd.concat(rows, ignore_index=True)


def age_table(groups: list, col: str = "policy") -> pd.DataFrame:
    t = np.arange(1, 80)
    return pd.concat(
        [
            pd.DataFrame({col: g, "t": t, "mean_age": 1.2 + 0.3 * i + 0 * t})
            for i, g in enumerate(groups)
        ],
        ignore_index=True,
    )


def leaderboard_figure() -> Figure:
    from crnsim.experiments.compare import COMPARE_METRICS, leaderboard, policy_notes
    from crnsim.experiments.leaderboard import metric_figure

    rng = np.random.default_rng(0)
    policies = ["aoi", "ucb", "random", "round-robin", "full", "info-gain", "oracle", "aoii"]
    rows = [
        {"scenario": s, "policy": p, "run": r, **{m: rng.uniform(1, 2) for m in COMPARE_METRICS}}
        for s in ("paper", "tight")
        for p in policies
        for r in range(5)
    ]
    board = leaderboard(pd.DataFrame(rows), notes=policy_notes(policies))
    return metric_figure(board, "mean_gospa", runs=5, quick=False)


def animation_frame() -> Figure:
    import crnsim
    from crnsim.animation import animation_figure

    res = crnsim.simulate(crnsim.Scenario(n_cpi=120), "aoi", seed=1, trace=True)
    fig, anim = animation_figure(res, max_frames=8)
    anim._init_draw()  # as saving does: no "deleted without rendering" warning
    anim._func(5)
    return fig


def paper_figure(stem: str) -> Callable[[dict], Figure]:
    def draw(data: dict) -> Figure:
        ctx = fg.Context(n_nodes=15, runs=fg.runs_per_curve(data.get("runs")))
        return fg.FIGURES[stem](data, ctx)

    return draw


FIGURES: dict[str, Callable[[dict], Figure]] = {
    **{stem: paper_figure(stem) for stem in fg.FIGURES},
    "ecdf, 3 policies": lambda d: plots.ecdf_figure(ecdf_table(["aoi", "ucb", "random"]), "policy"),
    "ecdf, 12 groups": lambda d: plots.ecdf_figure(ecdf_table(list(range(12)), "c"), "c"),
    "ecdf, log axis": lambda d: plots.ecdf_figure(ecdf_table(["a", "b"]), "policy", log_x=True),
    "age, 5 policies": lambda d: plots.age_figure(age_table(list("abcde")), "policy"),
    "facet ecdf": lambda d: plots.facet_figure(
        ecdf_table(["x", "y", "z"]).assign(capacity=2), "capacity", "policy", kind="ecdf"
    ),
    "facet age": lambda d: plots.facet_figure(
        age_table(list("abcdefghi")), None, "policy", kind="age"
    ),
    "compare metric": lambda d: leaderboard_figure(),
    "animation frame": lambda d: animation_frame(),
}


@pytest.mark.parametrize("name", list(FIGURES))
@pytest.mark.parametrize("style", ["ieee", "slides"])
def test_every_figure_reads_without_colour(name: str, style: str, data):
    with plots.style(style):
        fig = FIGURES[name](data)
        assert not problems(fig), problems(fig)


def test_the_checks_find_what_they_look_for():
    """A colour-only pair of lines, a marker without a legend entry, a legend over data and
    a cut label are each reported."""
    fig = Figure(figsize=(3, 2))
    ax = fig.add_subplot()
    ax.plot([0, 1], [0, 1], color="C0", label="a")
    ax.plot([0, 1], [1, 0], color="C1", label="b")
    ax.scatter([0.5], [0.5], marker="x")
    ax.plot(np.linspace(0, 1, 50), np.full(50, 0.98), color="C2", marker="o", label="c")
    ax.legend(loc="upper left")
    ax.set_ylabel("a y label far too long to fit in a figure this small, so it is cut")
    found = "\n".join(problems(fig))
    for what in ("share", "in no legend", "covers data", "cut"):
        assert what in found, (what, found)


def panel_layout(fig: Figure) -> str | None:
    """``"stacked"``, ``"side by side"`` or None (one panel) of a figure's main axes."""
    axes = [ax for ax in fig.axes if ax.get_visible() and ax.get_label() != "<colorbar>"]
    if len(axes) < 2:
        return None
    render(fig)
    xs = {round(ax.get_position().x0, 2) for ax in axes}
    ys = {round(ax.get_position().y0, 2) for ax in axes}
    return "stacked" if len(xs) == 1 else "side by side" if len(ys) == 1 else "grid"


@pytest.mark.parametrize("stem", list(fg.FIGURES))
def test_captions_name_the_panels_as_they_are_laid_out(stem: str, data):
    with plots.style("ieee"):
        layout = panel_layout(paper_figure(stem)(data))
    caption = FIGURE_CAPTIONS[stem].lower()
    says_rows = "top" in caption or "bottom" in caption
    says_cols = "left" in caption or "right" in caption
    if layout == "stacked":
        assert says_rows and not says_cols, (stem, caption)
    elif layout == "side by side":
        assert says_cols and not says_rows, (stem, caption)
    else:
        assert not says_rows and not says_cols, (stem, caption)
