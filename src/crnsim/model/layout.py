"""The ``layout`` family: where the radar nodes are.

``none``: the paper's network, whose nodes have no positions (which node sees which target is
drawn with p_o, and noise does not depend on range). ``uniform``: M nodes uniform in the
region, drawn once per run from the layout's own stream. ``fixed``: the positions given.
Components that need positions (``disk`` sensing, ``range`` noise) refuse a layout without
them. The family is open: a subclass of :class:`Layout` with a ``positions`` method runs in
the engine (docs/components.md).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import numpy.typing as npt
from pydantic import Field, field_validator

from crnsim.model.base import Component
from crnsim.model.registry import Family, add_family

FloatArray = npt.NDArray[np.float64]

#: Largest coordinate a position may have (m), so that squared distances stay finite.
MAX_COORDINATE = 1e9


class Layout(Component):
    """Base of the ``layout`` family: subclass it and define :meth:`positions`."""

    family = "layout"
    #: Whether it gives the nodes positions (components with ``needs_positions`` need them).
    has_positions: ClassVar[bool] = True

    def positions(
        self, rng: np.random.Generator, n_nodes: int, region_size: float
    ) -> FloatArray | None:
        """The nodes' positions (m), or None for a network without positions.

        Parameters
        ----------
        rng
            The component's own random stream (one per run: a new draw for every run).
        n_nodes
            M.
        region_size
            L, the side of the targets' square region [0, L]² (m).

        Returns
        -------
        (M, 2) float or None
            Row k: node k's position (x, y).
        """
        raise NotImplementedError(f"{type(self).__qualname__} defines no positions()")


class NoLayout(Layout):
    """The paper's network: nodes without positions."""

    kind = "none"
    has_positions = False

    def positions(self, rng: np.random.Generator, n_nodes: int, region_size: float) -> None:
        return None


class UniformLayout(Layout):
    """M nodes uniform in the square [0, size]², drawn anew for every run."""

    kind = "uniform"

    size: float | None = Field(
        None,
        gt=0.0,
        le=MAX_COORDINATE,
        description="Side of the square the nodes are drawn in (m); default: the targets' "
        "region L.",
    )

    def positions(self, rng: np.random.Generator, n_nodes: int, region_size: float) -> FloatArray:
        side = region_size if self.size is None else self.size
        out: FloatArray = rng.uniform(0.0, side, (n_nodes, 2))
        return out


class FixedLayout(Layout):
    """The positions given, one [x, y] pair (m) per node, in node order."""

    kind = "fixed"

    at: list[list[float]] = Field(
        default_factory=list,
        description="[[x, y], ...], one position (m) per node, as many as n_nodes.",
    )

    @field_validator("at")
    @classmethod
    def _pairs(cls, value: list[list[float]]) -> list[list[float]]:
        for k, pair in enumerate(value):
            if len(pair) != 2:
                raise ValueError(f"position {k} has {len(pair)} coordinates, expected 2 (x, y)")
            if not all(abs(c) <= MAX_COORDINATE for c in pair):
                raise ValueError(f"position {k} is beyond ±{MAX_COORDINATE:.0e} m")
        return value

    def positions(self, rng: np.random.Generator, n_nodes: int, region_size: float) -> FloatArray:
        return np.array(self.at, dtype=np.float64).reshape(len(self.at), 2)

    def __hash__(self) -> int:
        return hash((type(self), tuple(map(tuple, self.at))))


def check_positions(comp: Layout, out: Any, n_nodes: int) -> FloatArray | None:
    """``out`` of ``comp.positions`` as an (M, 2) float array (or None), else a one-line
    :class:`~crnsim.errors.UserCodeError`."""
    from crnsim.errors import UserCodeError, qualified_name

    where = f"{qualified_name(comp)}.positions"
    if out is None:
        if comp.has_positions:
            raise UserCodeError(
                f"{where} returned None, but has_positions is True (return an ({n_nodes}, 2) "
                "array, or set has_positions = False)"
            )
        return None
    arr = np.asarray(out)
    if arr.shape != (n_nodes, 2):
        raise UserCodeError(f"{where} returned shape {arr.shape}, expected ({n_nodes}, 2)")
    if arr.dtype.kind not in "fiu":
        raise UserCodeError(f"{where} returned dtype {arr.dtype}, expected float")
    arr = np.array(arr, dtype=np.float64)
    if not (np.isfinite(arr).all() and (np.abs(arr) <= MAX_COORDINATE).all()):
        raise UserCodeError(f"{where} returned a position that is not finite or beyond 1e9 m")
    return arr


FAMILY = add_family(
    Family("layout", Layout, "none", open=True, summary="where the radar nodes are")
)
FAMILY.register(NoLayout)
FAMILY.register(UniformLayout)
FAMILY.register(FixedLayout)

__all__ = ["FAMILY", "FixedLayout", "Layout", "NoLayout", "UniformLayout", "check_positions"]
