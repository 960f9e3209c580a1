"""The ``sensing`` family: which node can see which target.

``paper``: each node can see each new target with probability p_o, for the target's whole
life. The family is open: a subclass of :class:`Sensing` with a ``visible`` method runs in
the engine (docs/components.md).
"""

from __future__ import annotations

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


FAMILY = add_family(
    Family("sensing", Sensing, "paper", open=True, summary="which node can see which target")
)
FAMILY.register(PaperSensing)

__all__ = ["FAMILY", "PaperSensing", "Sensing"]
