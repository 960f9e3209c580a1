"""Generic plots: styles sized for a paper, TrueType fonts in PDFs, colours never reused."""

from __future__ import annotations

import re
from pathlib import Path

import matplotlib as mpl
import numpy as np
import pandas as pd
import pytest
from matplotlib.colors import to_rgba

from crnsim import plots
from crnsim.errors import ConfigError
from tests.test_claims import make_data


def pdf_font_subtypes(path: Path) -> set[str]:
    """The /Subtype of every /Font object of a PDF (matplotlib writes them uncompressed)."""
    raw = path.read_bytes().decode("latin-1")
    fonts = re.findall(r"/Type\s*/Font\b(.*?)>>", raw, flags=re.S)
    return {m.group(1) for f in fonts if (m := re.search(r"/Subtype\s*/(\w+)", f))}


@pytest.mark.parametrize("name", list(plots.STYLES))
def test_saved_pdf_embeds_truetype_fonts_only(tmp_path: Path, name: str):
    df = make_data()["fig2_capacity_ecdf"]
    with plots.style(name):
        fig = plots.ecdf_figure(df, "capacity", title="C and runs, with σ and $\\sigma_{kj}$")
        _, pdf = plots.save_figure(fig, tmp_path, "f")
    subtypes = pdf_font_subtypes(pdf)
    assert subtypes, "no font found in the PDF"
    assert "Type3" not in subtypes
    assert subtypes <= {"TrueType", "Type0", "CIDFontType2"}  # Type 42 embeds TrueType
    assert b"/FontFile2" in pdf.read_bytes()  # the TrueType program itself


def test_pdf_of_the_default_rc_would_be_type3(tmp_path: Path):
    # The check above can fail: without the style, matplotlib's default writes Type 3.
    from matplotlib.figure import Figure

    with mpl.rc_context({"pdf.fonttype": 3}):
        fig = Figure()
        fig.add_subplot().set_title("x")
        fig.savefig(tmp_path / "t3.pdf")
    assert "Type3" in pdf_font_subtypes(tmp_path / "t3.pdf")


def test_ieee_style_is_one_column_with_8pt_text():
    df = make_data()["fig2_capacity_ecdf"]
    with plots.style("ieee"):
        fig = plots.ecdf_figure(df, "capacity", title="t")
    assert fig.get_size_inches()[0] == pytest.approx(3.5)
    ax = fig.axes[0]
    sizes = {ax.title.get_fontsize(), ax.xaxis.label.get_fontsize()}
    legend = ax.get_legend() or fig.legends[0]  # inside, or under the axes
    sizes |= {t.get_fontsize() for t in ax.get_xticklabels() + legend.get_texts()}
    assert sizes and min(sizes) >= 8 and max(sizes) <= 9
    with plots.style("slides"):
        big = plots.ecdf_figure(df, "capacity")
    assert big.get_size_inches()[0] > 7 and big.axes[0].xaxis.label.get_fontsize() >= 14


def test_unknown_style_is_a_config_error():
    with pytest.raises(ConfigError, match="style"), plots.style("poster"):
        pass


@pytest.mark.parametrize("n", [3, 10, 16, 25])
def test_distinct_colors_never_repeat(n: int):
    colors = [to_rgba(c) for c in plots.distinct_colors(n)]
    assert len(colors) == n and len(set(colors)) == n


def sweep_ecdf(n_policies: int, capacities: tuple[int, ...] = (2, 5)) -> pd.DataFrame:
    th = np.linspace(0, 20, 41)
    rows = []
    for c in capacities:
        for i in range(n_policies):
            f = 1 - np.exp(-th / (1 + i + c))
            rows.append(
                pd.DataFrame(
                    {"capacity": c, "line": f"policy{i}", "threshold": th, "fraction": f,
                     "ci_low": f - 0.01, "ci_high": f + 0.01}
                )
            )  # fmt: skip
    return pd.concat(rows, ignore_index=True)


def test_facets_by_grid_variable_with_one_colour_per_line_identity():
    df = sweep_ecdf(16)
    fig = plots.facet_figure(df, "capacity", "line", kind="ecdf", title="16 lines")
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert [ax.get_title() for ax in panels] == ["capacity = 2", "capacity = 5"]
    per_panel = [[to_rgba(line.get_color()) for line in ax.get_lines()] for ax in panels]
    assert all(len(c) == 16 and len(set(c)) == 16 for c in per_panel)
    assert per_panel[0] == per_panel[1]  # the same line identity, the same colour
    # The legend is the figure's, below the panels: it hides no data.
    assert len(fig.legends) == 1 and len(fig.legends[0].get_texts()) == 16
    assert all(ax.get_legend() is None for ax in panels)


def test_many_lines_put_the_legend_outside_the_axes():
    df = sweep_ecdf(12, capacities=(5,)).drop(columns="capacity")
    fig = plots.ecdf_figure(df, "line")
    assert fig.axes[0].get_legend() is None and len(fig.legends) == 1


def test_policy_labels_keep_the_spelling_of_specs_and_import_paths():
    from crnsim.plots import policy_label

    assert policy_label("aoi") == "AoI" and policy_label("ucb:c=2") == "UCB:c=2"
    assert policy_label("mymod.policies:LeastPolled") == "mymod.policies:LeastPolled"
    assert policy_label("my_policy") == "My policy"
