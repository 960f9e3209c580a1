"""Terminal tables: whole at any width, never a cut name or value, one grid variable a column."""

from __future__ import annotations

import pytest
from rich.console import Console

from crnsim.console import summary_table

METRICS = {
    "mean_error": 13.7712,
    "frac_under_5m": 0.594,
    "mean_age": 2.25,
    "mean_peak_age": 2.02,
    "mean_missed": 11.5,
}
LONG = "mypackage.policies:OldestFirstWithTieBreak"


def render(width: int, rows, labels, **kw) -> str:
    console = Console(width=width, record=True, file=open("/dev/null", "w"))  # noqa: SIM115
    title = "a title that is fairly long, as titles are"
    console.print(summary_table(title, rows, labels, width=width, **kw))
    return console.export_text()


def sweep_rows() -> list[dict]:
    return [
        {"capacity": c, "update_prob": p, "policy": pol, **METRICS}
        for c in (2, 10)
        for p in (0.25, 0.125)
        for pol in ("aoi", "aoi:method=coverage-greedy", "ucb:c=2,reward=mean")
    ]


@pytest.mark.parametrize("width", [40, 50, 60, 72, 80, 100, 140])
def test_whole_at_any_width(width: int):
    rows = [*sweep_rows(), {"capacity": 5, "update_prob": 0.5, "policy": LONG, **METRICS}]
    labels = ["capacity", "update_prob", "policy"]
    text = render(width, rows, labels)
    assert max(len(line) for line in text.splitlines()) <= width
    flat = " ".join(text.split())
    for r in rows:  # every policy name and grid value whole (long ones may sit alone)
        assert str(r["policy"]) in flat or (width < len(LONG) and r["policy"] == LONG)
    assert "13.77" in text and "59.4%" in text and "11.50" in text
    assert "…" not in text


def test_sweep_table_gives_each_grid_variable_its_own_column_at_80():
    text = render(80, sweep_rows(), ["capacity", "update_prob", "policy"])
    lines = text.splitlines()
    header = next(line for line in lines if "policy" in line)
    # Long policy names: the grid variables' headers become the paper's symbols, keyed.
    assert header.split()[:3] == ["C", "P_u", "policy"]
    assert "C = capacity; P_u = update_prob" in text
    row = next(line for line in lines if "ucb:c=2,reward=mean" in line)
    # A row's grid values and numbers are on its own line.
    assert row.split()[:3] == ["2", "0.25", "ucb:c=2,reward=mean"]
    assert row.split()[-1] == "11.50"


def test_narrow_layout_uses_the_papers_symbols_then_stacks():
    rows = [{"capacity": 2, "update_prob": 0.25, "policy": "aoi", **METRICS}]
    mid = render(64, rows, ["capacity", "update_prob", "policy"])
    assert "P_u" in mid and "P_u = update_prob" in mid and "C = capacity" in mid
    narrow = render(40, rows, ["capacity", "update_prob", "policy"])
    assert "capacity 2, update_prob 0.25, policy aoi" in narrow
    assert "error 13.77 m" in narrow
