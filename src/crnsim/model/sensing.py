"""The ``sensing`` family: which node can see which target.

``paper``: each node can see each new target with probability p_o, for the target's whole
life. ``disk``: node k sees a target while it is within the radius r = √(c L²/π) of the
node, so visibility changes as targets move (it needs node positions: a ``layout``). The
family is open: a subclass of :class:`Sensing` with a ``visible`` method (decided at birth)
or, with ``dynamic = True``, a ``sees`` method (decided in every CPI) runs in the engine
(docs/components.md).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
import numpy.typing as npt
from pydantic import Field

from crnsim.model.base import Component
from crnsim.model.registry import Family, add_family

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


class Sensing(Component):
    """Base of the ``sensing`` family: subclass it and define :meth:`visible`."""

    family = "sensing"
    #: Whether visibility changes as targets move: decided in every CPI by :meth:`sees`
    #: instead of once at birth by :meth:`visible`.
    dynamic: ClassVar[bool] = False

    def visible(self, rng: np.random.Generator, position: FloatArray, n_nodes: int) -> BoolArray:
        """Which node can see which target, for each target's whole life.

        Parameters
        ----------
        rng
            The component's random stream (the same for every run of the seed).
        position
            (N, 2) each target's first position (m), in order of target id.
        n_nodes
            M.

        Returns
        -------
        (N, M) bool
            Entry (j, k): node k can see target j.
        """
        raise NotImplementedError(f"{type(self).__qualname__} defines no visible()")

    def sees(self, position: FloatArray, nodes: FloatArray | None, region_size: float) -> BoolArray:
        """Which node can see a target at each position, for a ``dynamic`` kind.

        Parameters
        ----------
        position
            (R, 2) positions of live targets (m), one row per (target, CPI), in any order.
        nodes
            (M, 2) the nodes' positions (m), or None for a layout without positions.
        region_size
            L, the side of the targets' square region (m).

        Returns
        -------
        (R, M) bool
            Entry (i, k): node k can see a target at ``position[i]``. A pure function of
            its arguments (no random draws): the engine may call it on any split of the rows.
        """
        raise NotImplementedError(f"{type(self).__qualname__} defines no sees()")

    @property
    def share(self) -> float:
        """The expected share of (target, node) pairs that can see each other (the paper's
        p_o). It sizes the memory check and the node stage's blocks, and priors such as
        info-gain's; 1 (the most) unless a component says less."""
        return 1.0


class PaperSensing(Sensing):
    """The paper's sensing: node k sees target j with probability p_o, drawn at birth."""

    kind = "paper"
    stream = "scene"

    observe_prob: float = Field(
        0.2, ge=0.0, le=1.0, description="p_o, probability that a node can see a new target."
    )

    def visible(self, rng: np.random.Generator, position: FloatArray, n_nodes: int) -> BoolArray:
        out: BoolArray = rng.random((position.shape[0], n_nodes)) < self.observe_prob
        return out

    @property
    def share(self) -> float:
        return self.observe_prob


class DiskSensing(Sensing):
    """Node k sees a target while it is within r = √(c L²/π) of the node (the journal's)."""

    kind = "disk"
    dynamic = True
    needs_positions = True

    coverage: float = Field(
        0.1,
        gt=0.0,
        le=1.0,
        description="c, share of the region's area L^2 one node's disk covers: its radius is "
        "r = sqrt(c L^2 / pi).",
    )

    def radius(self, region_size: float) -> float:
        """r = √(c L²/π) (m)."""
        return float(np.sqrt(self.coverage * region_size**2 / np.pi))

    def visible(self, rng: np.random.Generator, position: FloatArray, n_nodes: int) -> BoolArray:
        raise NotImplementedError("disk sensing is dynamic: the engine calls sees()")

    def sees(self, position: FloatArray, nodes: FloatArray | None, region_size: float) -> BoolArray:
        if nodes is None:
            raise ValueError("disk sensing needs node positions")
        r = self.radius(region_size)
        dx = position[:, None, 0] - nodes[None, :, 0]
        dy = position[:, None, 1] - nodes[None, :, 1]
        out: BoolArray = dx * dx + dy * dy <= r * r
        return out

    @property
    def share(self) -> float:
        """c (a disk near the region's edge covers less of it: an upper bound)."""
        return self.coverage


FAMILY = add_family(
    Family("sensing", Sensing, "paper", open=True, summary="which node can see which target")
)
FAMILY.register(PaperSensing)
FAMILY.register(DiskSensing)

__all__ = ["FAMILY", "DiskSensing", "PaperSensing", "Sensing"]
