"""The ``targets`` family: how targets are born, move and retire (the ground truth).

``paper``: constant velocity with random turns, Poisson births, geometric lifetimes
(docs/model.md, "Targets"). The family is closed in this version: the engine makes the
paper's ground truth in one compiled pass, and a component that makes its own (another
motion model, recorded trajectories) needs the targets step to call it.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from crnsim.model.base import Component
from crnsim.model.registry import Family, add_family

#: Largest mean number of live targets N̄ = p_s / p_r a scenario may ask for.
MAX_MEAN_TARGETS = 1e7


class Targets(Component):
    """Base of the ``targets`` family."""

    family = "targets"

    @property
    def mean_targets(self) -> float:
        """N̄, the steady-state mean number of live targets."""
        raise NotImplementedError


class PaperTargets(Targets):
    """The paper's targets: constant velocity with random turns, Poisson births."""

    kind = "paper"
    stream = "scene"

    birth_rate: float = Field(
        0.1, ge=0.0, le=10_000.0, description="p_s, mean number of new targets per CPI (Poisson)."
    )
    retire_prob: float = Field(
        0.005, ge=1e-9, le=1.0, description="p_r, probability per CPI that a target retires."
    )
    turn_prob: float = Field(
        0.01, ge=0.0, le=1.0, description="p_t (p_v), probability per CPI of a new velocity."
    )
    region_size: float = Field(
        1000.0,
        gt=0.0,
        le=1e9,
        description="L, side of the square region [0, L]^2 where births appear (m).",
    )
    speed_min: float = Field(1.0, ge=0.0, le=1e6, description="v_min, lowest target speed (m/s).")
    speed_max: float = Field(5.0, ge=0.0, le=1e6, description="v_max, highest target speed (m/s).")
    initial_scene: Literal["steady", "empty"] = Field(
        "steady",
        description="'steady': start with Poisson(N̄ = p_s/p_r) targets; "
        "'empty': start with none (shows the start-up spike).",
    )
    retire_on_exit: bool = Field(
        False, description="Retire a target when it leaves [0, L]^2 (default: it keeps flying)."
    )

    @model_validator(mode="after")
    def _check(self) -> PaperTargets:
        if self.speed_min > self.speed_max:
            raise ValueError(
                f"speed_min ({self.speed_min}) must not exceed speed_max ({self.speed_max})"
            )
        if self.mean_targets > MAX_MEAN_TARGETS:
            raise ValueError(
                f"birth_rate / retire_prob = {self.mean_targets:.3g} mean live targets, more "
                f"than {MAX_MEAN_TARGETS:.0e}"
            )
        return self

    @property
    def mean_targets(self) -> float:
        """N̄ = p_s / p_r."""
        return self.birth_rate / self.retire_prob


FAMILY = add_family(
    Family(
        "targets",
        Targets,
        "paper",
        open=False,
        summary="how targets are born, move and retire",
        waits_for="a component that makes its own ground truth needs the targets step to "
        "call it (planned with the maneuvering and recorded-traffic targets)",
    )
)
FAMILY.register(PaperTargets)

__all__ = ["FAMILY", "MAX_MEAN_TARGETS", "PaperTargets", "Targets"]
