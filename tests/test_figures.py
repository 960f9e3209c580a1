"""The figures: their lines and legends, and valid PNG and PDF files, from synthetic tables."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from matplotlib.figure import Figure

from crnsim import figures as fg
from crnsim.errors import ConfigError
from tests.test_claims import CAPS, N_NODES, make_data

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def data() -> dict[str, pd.DataFrame]:
    return make_data(n_periods=60)


def legend_texts(fig: Figure) -> list[str]:
    legend = fig.axes[0].get_legend()
    assert legend is not None
    return [t.get_text() for t in legend.get_texts()]


def test_fig1_has_truth_estimate_and_hollow_flag_circles(data):
    df = data["fig1_single_track"]
    fig = fg.fig1_single_track(df)
    ax = fig.axes[0]
    _truth, _est, flags = ax.get_lines()
    assert legend_texts(fig) == ["Ground truth", "Node estimate", "Flag"]
    assert flags.get_marker() == "o" and flags.get_markerfacecolor() == "none"
    assert len(flags.get_xdata()) == int(df["flag"].sum())
    # The flag at CPI 82 has no truth but an estimate; none is NaN.
    assert np.isfinite(np.asarray(flags.get_xdata(), float)).all()
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("x (m)", "y (m)")
    assert "target 7" in ax.get_title() and "node 3" in ax.get_title()


def test_fig2_one_line_per_capacity_full_feedback_label(data):
    fig = fg.fig2_capacity_ecdf(data["fig2_capacity_ecdf"], N_NODES)
    ax = fig.axes[0]
    assert len(ax.get_lines()) == len(CAPS)
    assert legend_texts(fig) == ["C = 15 (full feedback)", "C = 10", "C = 5", "C = 2"]
    assert len(ax.collections) == len(CAPS)  # CI bands
    assert ax.get_xlabel() == "Error threshold (m)"
    assert ax.get_ylabel() == "Percent of active tracks under threshold"
    # Percent, not fraction.
    assert max(np.max(line.get_ydata()) for line in ax.get_lines()) > 90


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


def test_fig4_bars_with_asymmetric_error_bars(data):
    df = data["fig4_peak_age"]
    fig = fg.fig4_peak_age(df)
    ax = fig.axes[0]
    assert len(ax.patches) == 3
    assert [t.get_text() for t in ax.get_xticklabels()] == ["AoI", "UCB", "Random"]
    assert ax.get_ylabel() == "Mean peak age (update periods)"
    heights = [p.get_height() for p in ax.patches]
    assert heights == pytest.approx(df["mean_peak_age"].tolist())
    assert len(ax.containers) >= 2  # bars and their error bars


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


def test_fig6_shared_live_line_missed_per_capacity_and_dashed_floor(data):
    fig = fg.fig6_targets(data["fig6_targets"], N_NODES)
    ax = fig.axes[0]
    texts = legend_texts(fig)
    assert texts[0] == "Live targets"
    assert sum(t.startswith("Missed, ") for t in texts) == len(CAPS)
    assert texts[-1] == fg.FLOOR_LABEL
    floor = ax.get_lines()[-1]
    assert floor.get_linestyle() == "--"
    assert np.allclose(floor.get_ydata(), data["fig6_targets"]["unobservable"].iloc[0])
    assert len(ax.get_lines()) == 1 + len(CAPS) + 1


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


def test_no_pyplot_state():
    # Figures come from Figure() and its canvases; pyplot's global state is never touched.
    tree = ast.parse(Path(fg.__file__).read_text(encoding="utf-8"))
    imported = [
        alias.name if isinstance(node, ast.Import) else f"{node.module}.{alias.name}"
        for node in ast.walk(tree)
        if isinstance(node, ast.Import | ast.ImportFrom)
        for alias in node.names
    ]
    assert imported and not [name for name in imported if "pyplot" in name]
