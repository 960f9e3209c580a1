"""Line identities that read without colour: a colour, a dash pattern and a marker per line.

Every figure of crnsim tells its lines apart three ways, so they stay apart in greyscale, in
print and for readers who do not see colour: line ``i`` of a figure gets the ``i``-th colour,
``LINESTYLES[(i + i // 8) % 4]`` and ``MARKERS[i % 8]``, with hollow markers from the 33rd
line on. No two of the first 64 lines share a (dash, marker, fill) triple. Markers sit at
even distances along each line (``markevery`` as a fraction of the axes' diagonal), each
line's set shifted by its own offset, so lines that coincide (two capacities with the same
curve) still show both markers side by side instead of one hiding the other.

A legend goes inside the axes only where it covers no line or band (:func:`covers_data`);
else below them.
"""

from __future__ import annotations

from typing import Any

#: Dash patterns, in drawing order.
LINESTYLES = ("-", "--", ":", "-.")
#: Markers, in drawing order (all readable at 3.5 pt).
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")
#: Distance between two markers of a line, as a fraction of the axes' diagonal.
MARK_SPACING = 0.12
#: ``gid`` of an artist that needs no legend entry: what it is, is written on the axis it
#: sits on (a point per policy at that policy's tick label) or in itself (a node's number).
BY_AXIS = "labelled-by-axis"


def line_style(i: int, n: int = 1, *, color: Any = None, spacing: float = MARK_SPACING) -> dict:
    """Keyword arguments of ``Axes.plot`` for line ``i`` of ``n``: dashes, marker, offset.

    Parameters
    ----------
    i
        The line's index in its figure (0 first).
    n
        How many lines share the axes: their markers are offset by ``spacing / n`` from
        each other, so coinciding lines show all their markers.
    color
        The line's colour (omitted from the result when ``None``).
    spacing
        Distance between two markers of a line, a fraction of the axes' diagonal.
    """
    style: dict[str, Any] = {
        "linestyle": LINESTYLES[(i + i // len(MARKERS)) % len(LINESTYLES)],
        "marker": MARKERS[i % len(MARKERS)],
        "markevery": (spacing * ((i % max(n, 1)) / max(n, 1)), spacing),
    }
    if (i // (len(MARKERS) * len(LINESTYLES))) % 2:
        style["fillstyle"] = "none"
    if color is not None:
        style["color"] = color
    return style


def line_styles(n: int, colors: list[Any] | None = None) -> list[dict]:
    """:func:`line_style` of each of ``n`` lines, with ``colors[i]`` as line ``i``'s colour."""
    return [line_style(i, n, color=None if colors is None else colors[i]) for i in range(n)]


def covers_data(ax: Any, legend: Any) -> bool:
    """Whether ``legend`` (of a drawn figure) lies over any line or band of ``ax``."""
    box = legend.get_window_extent()
    for ln in ax.get_lines():
        if ln.get_transform().transform_path(ln.get_path()).intersects_bbox(box, filled=False):
            return True
    return any(
        coll.get_transform().transform_path(path).intersects_bbox(box)
        for coll in ax.collections
        for path in coll.get_paths()
    )
