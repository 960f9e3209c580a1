"""The figures: their lines and legends, and valid PNG and PDF files, from synthetic tables."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from matplotlib.figure import Figure

from crnsim import plots
from crnsim.errors import ConfigError
from crnsim.paper import figures as fg
from tests.test_claims import CAPS, N_NODES, make_data

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def data() -> dict[str, pd.DataFrame]:
    return make_data(n_periods=60)


def legend_texts(fig: Figure) -> list[str]:
    """The first axes' legend, or the figure's (under the axes, where one inside would
    cover data)."""
    legend = fig.axes[0].get_legend() or (fig.legends[0] if fig.legends else None)
    assert legend is not None
    return [t.get_text() for t in legend.get_texts()]


def figure_legend_texts(fig: Figure) -> list[str]:
    legend = fig.legends[0] if fig.legends else fig.axes[0].get_legend()
    assert legend is not None
    return [t.get_text() for t in legend.get_texts()]


def test_fig1_truth_under_estimate_start_and_hollow_flags(data):
    df = data["fig1_single_track"]
    fig = fg.fig1_single_track(df)
    ax = fig.axes[0]
    texts = figure_legend_texts(fig)
    assert texts[:3] == ["Ground truth", "Node 3's estimate", "Start (arrows: direction)"]
    assert texts[-1] == "Flag"
    truth, est, _start, flags = ax.get_lines()
    # The truth is drawn wide and below the estimate, so both stay visible.
    assert truth.get_zorder() < est.get_zorder()
    assert truth.get_linewidth() > 2 * est.get_linewidth()
    assert flags.get_marker() == "o" and flags.get_markerfacecolor() == "none"
    assert len(flags.get_xdata()) == int(df["flag"].sum())
    # The flag at CPI 82 has no truth but an estimate; none is NaN.
    assert np.isfinite(np.asarray(flags.get_xdata(), float)).all()
    assert len(ax.texts) == 3  # direction arrows along the truth
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("x (m)", "y (m)")
    assert "target 7" in ax.get_title() and "node 3" in ax.get_title()
    assert "m²" in ax.get_title() and "sigma_{kj}" in ax.get_title()
    # Equal aspect, limits tight around the track (a 6% margin).
    assert ax.get_aspect() == 1.0
    x = pd.concat([df["x_true"], df["x_est"]]).dropna()
    lo, hi = ax.get_xlim()
    assert x.min() - 0.1 * np.ptp(x) < lo < x.min() and x.max() < hi < x.max() + 0.1 * np.ptp(x)


def test_fig1_labels_each_flag_by_its_cause(data):
    df = data["fig1_single_track"].copy()
    cause = np.full(len(df), "", dtype=object)
    flag_rows = np.flatnonzero(df["flag"].to_numpy())
    cause[flag_rows] = ["birth", "innovation", "turn", "turn", "retirement"]
    df["cause"] = cause
    df["turn"] = df["cpi"] == 40
    fig = fg.fig1_single_track(df)
    texts = figure_legend_texts(fig)
    assert [t for t in texts if t.startswith("Flag")] == [
        "Flag: birth",
        "Flag: turn",
        "Flag: retirement",
        "Flag: innovation",
    ]
    assert "Turn (truth)" in texts


def test_fig2_one_line_per_capacity_full_feedback_label(data):
    ctx = fg.Context(n_nodes=N_NODES, runs=40, log_error=False)
    fig = fg.fig2_capacity_ecdf(data["fig2_capacity_ecdf"], N_NODES, ctx)
    ax = fig.axes[0]
    assert len(ax.get_lines()) == len(CAPS)
    assert legend_texts(fig) == ["C = 15 (full feedback)", "C = 10", "C = 5", "C = 2"]
    assert len(ax.collections) == len(CAPS)  # CI bands
    assert ax.get_xlabel() == "Error threshold (m)"
    assert ax.get_ylabel() == "Active tracks under threshold (%)"
    assert ax.get_title() == "AoI, 40 runs per curve"  # what it shows, in the figure
    assert ax.get_xscale() == "linear"
    # Percent, not fraction.
    assert max(np.max(line.get_ydata()) for line in ax.get_lines()) > 90
    # Tight error axis: it ends soon after every curve has reached 99.5%, not at 30 m.
    df = data["fig2_capacity_ecdf"]
    near = fg.fig2_capacity_ecdf(df[df["capacity"] >= 10], N_NODES, ctx).axes[0]
    assert near.get_xlim()[1] == pytest.approx(1.15 * 3.1 * np.log(200), abs=1.0)


def test_fig2_log_error_axis_leaves_out_zero(data):
    fig = fg.fig2_capacity_ecdf(data["fig2_capacity_ecdf"], N_NODES, fg.Context(log_error=True))
    ax = fig.axes[0]
    assert ax.get_xscale() == "log"
    assert min(np.min(line.get_xdata()) for line in ax.get_lines()) > 0
    labels = [t.get_text() for t in ax.get_xticklabels()]
    assert "1" in labels and "10" in labels  # plain numbers, not 10^0


def test_fig2_without_node_count_has_no_full_feedback_label(data):
    fig = fg.fig2_capacity_ecdf(data["fig2_capacity_ecdf"])
    assert "C = 15" in legend_texts(fig)


def test_fig3_policy_labels_in_paper_order(data):
    df = data["fig3_policy_ecdf"].iloc[::-1]  # order of rows must not matter
    fig = fg.fig3_policy_ecdf(df)
    assert legend_texts(fig) == ["AoI", "UCB", "Random"]
    assert len(fig.axes[0].get_lines()) == 3


def test_ecdf_figure_generic_groups_and_default_labels(data):
    df = data["fig2_capacity_ecdf"].rename(columns={"capacity": "alpha"})
    fig = fg.ecdf_figure(df, "alpha", {10: "ten"}, title="sweep")
    assert legend_texts(fig) == ["ten", "alpha = 2", "alpha = 5", "alpha = 15"]
    assert fig.axes[0].get_title() == "sweep"
    with pytest.raises(ConfigError, match="fraction"):
        fg.ecdf_figure(df.drop(columns="fraction"), "alpha")


def test_ecdf_figure_string_groups_keep_their_order_and_names(data):
    # A sweep's combined labels: drawn in grid order, each labelled by itself.
    df = data["fig2_capacity_ecdf"]
    df = df.assign(combo=df["capacity"].map(lambda c: f"capacity={c}, aoi"))
    fig = fg.ecdf_figure(df, "combo")
    assert legend_texts(fig) == [f"capacity={c}, aoi" for c in CAPS]


def test_fig4_is_a_distribution_per_policy(data):
    dist = pd.DataFrame(
        {"policy": ["aoi"] * 3 + ["ucb"] * 3 + ["random"] * 3,
         "peak_age": [1.0, 2.0, 3.0] * 3, "count": [80, 15, 5, 70, 20, 10, 60, 25, 15]}
    )  # fmt: skip
    fig = fg.fig4_peak_age(
        data["fig4_peak_age"], per_run=data["runs"], dist=dist, ctx=fg.Context(runs=10)
    )
    box, tail = fig.axes
    assert [t.get_text() for t in box.get_xticklabels()] == ["AoI", "UCB", "Random"]
    # The axis spans the data, not 0 (so 1.31 and 1.41 do not look the same).
    assert box.get_ylim()[0] > 0
    assert fig.get_suptitle() == "C = 5, 10 runs per policy"
    # Tail: share of resets with peak age ≥ k starts at 1, falls, on a log axis.
    assert tail.get_yscale() == "log"
    aoi = tail.get_lines()[0]
    np.testing.assert_allclose(aoi.get_ydata(), [1.0, 0.2, 0.05])
    assert [t.get_text() for t in tail.get_legend().get_texts()] == ["AoI", "UCB", "Random"]


def test_fig4_without_runs_or_distribution_shows_the_means(data):
    fig = fg.fig4_peak_age(data["fig4_peak_age"])
    assert len(fig.axes) == 1
    means = fig.axes[0].get_lines()[0].get_ydata()
    np.testing.assert_allclose(means, data["fig4_peak_age"]["mean_peak_age"])


def test_fig5_one_line_per_capacity(data):
    fig = fg.fig5_mean_age(data["fig5_mean_age"], N_NODES)
    ax = fig.axes[0]
    assert len(ax.get_lines()) == len(CAPS)
    assert legend_texts(fig)[0] == "C = 15 (full feedback)"
    assert ax.get_xlabel() == "Update period"


def test_age_figure_draws_ci_band_when_given(data):
    df = (
        data["fig5_mean_age"]
        .assign(ci_low=lambda d: d.mean_age - 0.1)
        .assign(ci_high=lambda d: d.mean_age + 0.1)
    )
    fig = fg.age_figure(df, "capacity", y_col="mean_age", ylabel="Age")
    assert len(fig.axes[0].collections) == len(CAPS)
    assert fig.axes[0].get_ylabel() == "Age"


def test_fig6_live_and_missed_on_their_own_scales_floor_labelled(data):
    fig = fg.fig6_targets(data["fig6_targets"], N_NODES)
    top, bottom = fig.axes[:2]
    assert len(top.get_lines()) == 1  # one shared live-target line
    assert top.get_yscale() == "linear" and bottom.get_yscale() == "log"
    assert all(float(v).is_integer() for v in top.get_yticks())
    texts = figure_legend_texts(fig)
    value = data["fig6_targets"]["unobservable"].iloc[0]
    caps = ["C = 15 (full feedback)", "C = 10", "C = 5", "C = 2"]
    assert texts == [*(f"Missed, {c}" for c in caps), f"{fg.FLOOR_LABEL} = {value:.2f}"]
    floor = bottom.get_lines()[-1]
    assert floor.get_linestyle() == "--"
    assert np.allclose(floor.get_ydata(), value)
    assert len(bottom.get_lines()) == len(CAPS) + 1


def test_fig6_distinct_live_series_get_one_line_each(data):
    df = data["fig6_targets"].copy()
    df["n_targets"] += df["capacity"]
    texts = legend_texts(fg.fig6_targets(df, N_NODES))
    assert sum(t.startswith("Live, ") for t in texts) == len(CAPS)


def test_save_figure_writes_valid_png_and_pdf_atomically(tmp_path: Path, data):
    fig = fg.fig4_peak_age(data["fig4_peak_age"])
    png, pdf = fg.save_figure(fig, tmp_path / "out", "peak")
    assert png.read_bytes()[:8] == PNG_MAGIC
    assert pdf.read_bytes()[:5] == b"%PDF-"
    assert png.stat().st_size > 1000 and pdf.stat().st_size > 1000
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["peak.pdf", "peak.png"]


@pytest.mark.slow
def test_plot_all_writes_every_available_figure(tmp_path: Path, data):
    written = fg.plot_all(data, tmp_path, N_NODES)
    stems = [Path(p).stem for p in written[::2]]
    assert stems == list(fg.FIGURES)
    assert [Path(p).suffix for p in written] == [".png", ".pdf"] * len(fg.FIGURES)
    for p in written:
        head = Path(p).read_bytes()[:8]
        assert head == PNG_MAGIC if p.endswith(".png") else head.startswith(b"%PDF-")
    assert not [p for p in tmp_path.iterdir() if p.suffix == ".tmp"]


def test_plot_all_skips_absent_and_empty_tables_and_accepts_fig1_alias(tmp_path: Path, data):
    subset = {
        "fig1": data["fig1_single_track"],
        "fig4_peak_age": data["fig4_peak_age"].iloc[0:0],
        "runs": data["runs"],
    }
    written = fg.plot_all(subset, tmp_path, N_NODES)
    assert [Path(p).name for p in written] == ["fig1_single_track.png", "fig1_single_track.pdf"]


@pytest.mark.parametrize("module", [fg, plots])
def test_no_pyplot_state(module):
    # Figures come from Figure() and its canvases; pyplot's global state is never touched.
    tree = ast.parse(Path(module.__file__).read_text(encoding="utf-8"))
    imported = [
        alias.name if isinstance(node, ast.Import) else f"{node.module}.{alias.name}"
        for node in ast.walk(tree)
        if isinstance(node, ast.Import | ast.ImportFrom)
        for alias in node.names
    ]
    assert imported and not [name for name in imported if "pyplot" in name]
