"""Terminal tables that stay whole at any width (80 columns in a pipe or a log).

A summary table has label columns (the policy, the capacity, each grid variable of a
sweep) and the five summary metrics. No cell is ever cut: label columns are as wide as
their longest value and never wrap, so a row's numbers always sit on its own line. When
the table does not fit, its layout changes by rule, in this order:

1. headers stay on one line if that fits; else metric headers wrap between words
   (``mean error (m)`` over three lines);
2. label headers that are Scenario fields become the paper's symbols (``update_prob`` →
   ``P_u``), with a key under the table;
3. the table is stacked: one block per row, its labels on one line and its metrics on the
   next lines, each ``header value`` (``mean error 3.59 m``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from rich import box
from rich.console import Group, RenderableType
from rich.table import Table
from rich.text import Text

#: The summary metrics: key, header, short name (stacked layout), format.
METRIC_COLUMNS: tuple[tuple[str, str, str, str], ...] = (
    ("mean_gospa", "GOSPA (m)", "GOSPA", "{:.1f} m"),
    ("mean_error", "mean error (m)", "error", "{:.2f} m"),
    ("frac_under_5m", "tracks < 5 m", "tracks < 5 m", "{:.1%}"),
    ("mean_age", "mean age Δ", "age", "{:.2f}"),
    ("mean_peak_age", "mean peak age", "peak age", "{:.2f}"),
    ("mean_missed", "missed", "missed", "{:.2f}"),
)


def _cell(value: float, fmt: str, *, unit: bool = False) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    text = fmt.format(value)
    return text if unit else text.removesuffix(" m")


def _value(row: Mapping[str, Any], key: str, fmt: str, *, unit: bool = False) -> str:
    """A metric's cell: its mean, and ``± half`` when the row holds ``<key>_half`` (the
    half-width of the mean's 95% interval)."""
    text = _cell(float(row.get(key, math.nan)), fmt)
    half = float(row.get(f"{key}_half", math.nan))
    if text != "–" and not math.isnan(half):
        text += " ± " + _cell(half, fmt)
    return text + (" m" if unit and fmt.endswith(" m") and text != "–" else "")


#: The line under a table whose cells hold intervals.
INTERVAL_NOTE = "mean ± half-width of its 95% interval across runs (Student's t)"


def _symbol(field: str) -> str | None:
    """The paper's symbol of a Scenario field (``update_prob`` → ``P_u``), if it has one."""
    from crnsim.scenario import Scenario

    info = Scenario.fields().get(field)
    if info is None or not info.description:
        return None
    head, sep, _ = info.description.partition(",")
    return head if sep and len(head) <= 6 and " " not in head else None


def _fmt_label(value: Any) -> str:
    if isinstance(value, float) and value.is_integer():
        return f"{value:g}"
    return str(value)


def _min_width(headers: Sequence[str], cells: Sequence[Sequence[str]], wrap: Sequence[bool]) -> int:
    """Narrowest width of the table: 1 space of padding left of each column, 1 between."""
    total = len(headers) - 1
    for i, header in enumerate(headers):
        head = max(map(len, header.split())) if wrap[i] else len(header)
        total += max([head, *(len(row[i]) for row in cells)]) + 1
    return total


def summary_table(
    title: str,
    rows: Sequence[Mapping[str, Any]],
    labels: Sequence[str],
    *,
    note: str | None = None,
    width: int = 80,
) -> RenderableType:
    """A table of summaries, one row per mapping of ``rows``, whole at ``width`` columns.

    Parameters
    ----------
    title
        Shown above the table.
    rows
        Each holds the label columns ``labels`` and the metric keys of
        :data:`METRIC_COLUMNS` (a missing or NaN metric shows as "–"), and optionally
        ``<metric>_half``, the half-width of the metric's 95% interval, shown as
        ``mean ± half`` with a line saying so under the table.
    labels
        The label columns, in order (e.g. ``["policy"]`` or ``["capacity", "policy"]``).
    note
        A line under the table.
    width
        The terminal's width; the layout is chosen to fit it (see the module doc).
    """
    label_cells = [[_fmt_label(r.get(k, "")) for k in labels] for r in rows]
    metric_cells = [[_value(r, key, fmt) for key, _, _, fmt in METRIC_COLUMNS] for r in rows]
    if any(f"{key}_half" in r for r in rows for key, *_ in METRIC_COLUMNS):
        note = f"{note}\n{INTERVAL_NOTE}" if note else INTERVAL_NOTE
    cells = [a + b for a, b in zip(label_cells, metric_cells, strict=True)]
    metric_headers = [h for _, h, _, _ in METRIC_COLUMNS]
    wrap = [False] * len(labels) + [True] * len(METRIC_COLUMNS)
    key_lines: list[str] = []
    headers = list(labels)
    if _min_width([*headers, *metric_headers], cells, wrap) > width:
        symbols = {k: _symbol(k) for k in labels}
        headers = [symbols[k] or k for k in labels]
        key_lines = [f"{symbols[k]} = {k}" for k in labels if symbols[k]]
    # Headers on one line when they fit; else metric headers wrap between words.
    whole = [False] * len(wrap)
    if _min_width([*headers, *metric_headers], cells, whole) <= width:
        wrap = whole
    if _min_width([*headers, *metric_headers], cells, wrap) <= width:
        table = Table(box=box.SIMPLE_HEAD, show_edge=False, padding=(0, 0, 0, 1))
        for i, h in enumerate([*headers, *metric_headers]):
            head = max(map(len, h.split())) if wrap[i] else len(h)
            need = max([head, *(len(row[i]) for row in cells)])
            table.add_column(
                h,
                justify="right" if i >= len(headers) else "left",
                no_wrap=not wrap[i],
                overflow="fold",
                width=need,
            )
        for row in cells:
            table.add_row(*row)
        parts: list[RenderableType] = [Text(title), table]
        if key_lines:
            parts.append(Text(" " + "; ".join(key_lines)))
        if note:
            parts.append(Text(note))
        return Group(*parts)
    return _stacked(title, rows, labels, note, width)


def _stacked(
    title: str,
    rows: Sequence[Mapping[str, Any]],
    labels: Sequence[str],
    note: str | None,
    width: int,
) -> RenderableType:
    """One block per row: its labels, then its metrics, wrapped at ``width`` between items."""
    lines = [Text(title)]
    for r in rows:
        lines.append(
            Text(", ".join(f"{k} {_fmt_label(r.get(k, ''))}" for k in labels), style="bold")
        )
        items = [
            f"{header.removesuffix(' (m)')} {_value(r, key, fmt, unit=True)}"
            for key, header, _, fmt in METRIC_COLUMNS
        ]
        line = "  "
        for item in items:
            if len(line) + len(item) + 3 > width and line.strip():
                lines.append(Text(line.rstrip(" ·")))
                line = "  "
            line += item + " · "
        lines.append(Text(line.rstrip(" ·")))
    if note:
        lines.append(Text(note))
    return Group(*lines)
