"""The report: Markdown and self-contained HTML, with every claim and the figures."""

from __future__ import annotations

import re
from pathlib import Path

import pandas as pd
import pytest

from crnsim.errors import ConfigError
from crnsim.paper.figures import plot_all
from crnsim.paper.report import write_report
from tests.test_claims import MEAN_TARGETS, N_NODES, P_O, make_data

SCENARIO = {"M, radar nodes": 15, "C, capacity": "15, 10, 5, 2", "p_o": 0.2}
PROVENANCE = {
    "machine": "test-box",
    "version": "0.1.0",
    "root_seed": 12345,
    "runs": 40,
    "wall_time": 12.34,
    "backend": "numpy",
}


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory):
    from crnsim.paper.claims import evaluate_claims

    out = tmp_path_factory.mktemp("report")
    data = make_data(n_periods=60)
    figs = plot_all(
        {k: data[k] for k in ("fig2_capacity_ecdf", "fig4_peak_age")}, out / "figures", N_NODES
    )
    claims = evaluate_claims(data, N_NODES, MEAN_TARGETS, P_O, empty_start=False)
    md, html = write_report(
        out,
        scenario_table=SCENARIO,
        claims=claims,
        provenance=PROVENANCE,
        figures=figs,
        notes=["Synthetic data | for tests."],
    )
    return out, md, html, claims


def test_files_exist_and_no_temp_files_remain(built):
    out, md, html, _ = built
    assert md == out / "report.md" and html == out / "report.html"
    assert md.stat().st_size > 0 and html.stat().st_size > 0
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]


def test_markdown_has_every_claim_verdict_figure_and_provenance(built):
    _, md, _, claims = built
    text = md.read_text(encoding="utf-8")
    assert text.startswith("# ")
    for claim, verdict in zip(claims["claim"], claims["verdict"], strict=True):
        assert claim.replace("|", "\\|") in text
        assert f"**{verdict}**" in text
    assert "](figures/fig2_capacity_ecdf.png)" in text
    assert "[PDF](figures/fig4_peak_age.pdf)" in text
    assert "| M, radar nodes | 15 |" in text
    # Findings first: the verdicts come before the figures, the scenario and provenance.
    order = [text.index(h) for h in ("## Verdicts", "## Terms", "## Figures", "## Scenario")]
    assert order == sorted(order) and order[0] < text.index("## Provenance")
    assert "| Root seed | 12345 |" in text
    assert "| Wall time | 12.3 s |" in text
    assert "| backend | numpy |" in text
    assert "Synthetic data \\| for tests." not in text  # notes are bullets, not cells
    assert "- Synthetic data | for tests." in text
    # Provenance is listed in the documented order.
    order = [text.index(s) for s in ("crnsim version", "Root seed", "Runs", "Wall time")]
    assert order == sorted(order)


def test_markdown_table_rows_have_four_cells(built):
    _, md, _, claims = built
    lines = md.read_text(encoding="utf-8").splitlines()
    start = lines.index("| Figure | Claim (the paper's words) | Verdict | Measured |")
    rows = lines[start + 2 : start + 2 + len(claims)]
    for row in rows:
        assert len(re.split(r"(?<!\\)\|", row)) == 6  # 4 cells between 5 unescaped pipes


def test_html_is_self_contained(built):
    _, _, html, claims = built
    text = html.read_text(encoding="utf-8")
    assert text.count("data:image/png;base64,") == 2
    assert "<style>" in text
    assert not re.search(r"""(src|href)=["']https?://""", text)
    assert "<link" not in text and "<script" not in text
    assert 'class="verdict holds"' in text
    assert text.count("<tr><td>Fig.") == len(claims)


def test_figures_given_as_stems_or_pngs(tmp_path: Path):
    figs = plot_all({"fig4_peak_age": make_data()["fig4_peak_age"]}, tmp_path, N_NODES)
    claims = pd.DataFrame(
        {"figure": ["Fig. 4"], "claim": ["a | b"], "measured": ["x"], "verdict": ["partly"]}
    )
    md, html = write_report(
        tmp_path,
        scenario_table={},
        claims=claims,
        provenance={},
        figures=["fig4_peak_age", figs[0]],
    )
    text = md.read_text(encoding="utf-8")
    assert text.count("![") == 1  # one figure, however named
    assert "“a \\| b”" in text
    assert html.read_text(encoding="utf-8").count("data:image/png;base64,") == 1


def test_missing_figure_or_claims_column_is_a_config_error(tmp_path: Path):
    claims = pd.DataFrame({"figure": [], "claim": [], "measured": [], "verdict": []})
    with pytest.raises(ConfigError, match="not found"):
        write_report(
            tmp_path, scenario_table={}, claims=claims, provenance={}, figures=["nope.png"]
        )
    with pytest.raises(ConfigError, match="verdict"):
        write_report(
            tmp_path,
            scenario_table={},
            claims=claims.drop(columns="verdict"),
            provenance={},
            figures=[],
        )


def test_banner_first_terms_defined_and_units_shown(tmp_path: Path):
    from crnsim.paper.claims import evaluate_claims
    from crnsim.paper.reproduce import UNITS, scenario_table
    from crnsim.scenario import Scenario

    data = make_data()
    claims = evaluate_claims(data, N_NODES, MEAN_TARGETS, P_O)
    table = scenario_table(Scenario())
    md, html = write_report(
        tmp_path,
        scenario_table=table,
        claims=claims,
        provenance={"wall_time": 3.0, "resumed": True, "sessions": 2},
        figures=[],
        banner="Quick run: 4 runs.",
    )
    text = md.read_text(encoding="utf-8")
    lines = text.splitlines()
    assert lines[4] == "> **Quick run: 4 runs.**"  # right under the title
    assert "**informative thresholds**" in text and "**pp (percentage points)**" in text
    assert "| Resumed | True |" in text and "| Sessions | 2 |" in text
    assert "| Symbol | Parameter | Value | Unit | Meaning |" in text
    assert "| d_I | flag_threshold | 5 | m |" in text
    assert set(UNITS) == set(Scenario.fields())  # every field has a unit entry
    assert 'class="banner"' in html.read_text(encoding="utf-8")
