"""The ``targets`` family: how targets are born, move and retire (the ground truth).

``paper``: constant velocity with random turns, Poisson births, geometric lifetimes
(docs/model.md, "Targets"). ``journal``: the journal version's targets (Howard, Martone,
Buehrer, arXiv 2307.12936, and its public MATLAB code): straight flight and turns switched by
a Markov chain of each target's own, births pulled toward a saturation N_sat, retirement
faster near and outside the border (docs/model.md, "The journal's targets"; made by
:mod:`crnsim.journal_targets`). The family is closed to users' kinds in this version: the
targets step runs crnsim's own generator of each built-in kind, and a kind of yours (another
motion model, recorded trajectories) needs a protocol for the ground truth it makes.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field, ValidationInfo, field_validator, model_validator

from crnsim.errors import ConfigError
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

    def expected_sizes(self, n_cpi: int, dt: float) -> tuple[float, float]:
        """(live targets per CPI, target ids) a run of ``n_cpi`` CPIs of ``dt`` seconds is
        expected to hold, an upper estimate: they size the memory check."""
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

    def expected_sizes(self, n_cpi: int, dt: float) -> tuple[float, float]:
        live = max(self.mean_targets, self.birth_rate)  # a target lives in its birth CPI
        initial = self.mean_targets if self.initial_scene == "steady" else 0.0
        return live, initial + self.birth_rate * n_cpi


class JournalTargets(Targets):
    """The journal's targets: Markov straight and turning flight, births pulled to N_sat."""

    kind = "journal"
    stream = "own"

    n_sat: float = Field(
        30.0,
        ge=0.0,
        le=1e6,
        description="N_sat, saturation: births pull the number of live targets toward it.",
    )
    retire_rate: float = Field(
        0.01,
        ge=0.0,
        le=1e6,
        description="p_r, retirement rate inside the inner square (/s); also sets the base "
        "birth rate p_s = p_r N_sat (/s).",
    )
    pull_time: float = Field(
        10.0,
        ge=1e-6,
        le=1e9,
        description="κ, births per step Poisson(Δt (p_s + (N_sat − N)/κ)), N the live "
        "targets, no births while that is negative (s).",
    )
    region_size: float = Field(
        1000.0, gt=0.0, le=1e9, description="L, side of the region [0, L]^2 (m)."
    )
    inner: float = Field(
        100.0,
        ge=0.0,
        le=5e8,
        description="Margin of the inner square [m, L − m]^2, where targets are born and "
        "retire at p_r (m).",
    )
    band_factor: float = Field(
        10.0,
        ge=0.0,
        le=1e6,
        description="Retirement rate × this in the border band: inside [0, L]^2, outside "
        "the inner square.",
    )
    outside_factor: float = Field(
        100.0, ge=0.0, le=1e6, description="Retirement rate × this outside [0, L]^2."
    )
    min_age: float = Field(
        1.0, ge=0.0, le=1e9, description="A target retires only once older than this (s)."
    )
    initial_targets: int | Literal["n_sat"] = Field(
        "n_sat",
        description="Targets at the start (born in [m, L − m]^2 at age 0): a number, or "
        "'n_sat' for round(N_sat).",
    )
    speed_max: float = Field(
        10.0 * math.sqrt(2.0),
        ge=0.0,
        le=1e6,
        description="v_max, initial speed U[0, v_max] (m/s): the code's max_vel = 10 times "
        "the √2 of its direction vector.",
    )
    speed_jitter: float = Field(
        0.1,
        ge=0.0,
        le=1e3,
        description="s, a turn that ends rescales the speed by (1 + s N(0, 1)).",
    )
    turn_rate_max: float = Field(
        5.0,
        ge=0.0,
        le=1e6,
        description="ω_max, a turn's rate U[−ω_max, ω_max] (rad/s): the code's 5ω, ω ~ U[−1, 1].",
    )
    stay_prob: float | Literal["random"] = Field(
        "random",
        description="p, each chain's stay entry [[p, 1 − p], [1 − (p − o), p − o]] (/s "
        "off the diagonal): a number for every target, or 'random': "
        "p = 1 − (1 − p_min) 2^(−b U), U ~ U[0, 1], per target.",
    )
    stay_min: float = Field(
        0.7, ge=0.0, le=1.0, description="p_min, the smallest random p (the code's pStaySeed)."
    )
    stay_spread: float = Field(
        4.0, ge=0.0, le=1e3, description="b, the spread of the random p: 2^(−b U)."
    )
    turn_offset: float = Field(
        0.1,
        ge=0.0,
        le=1.0,
        description="o, the turning state stays with p − o: a turn ends at rate 1 − p + o (/s).",
    )
    initial_mode: Literal["straight", "stationary"] = Field(
        "straight",
        description="A new target's mode: 'straight' (the code), or drawn from its chain's "
        "stationary law.",
    )

    @field_validator("inner")
    @classmethod
    def _inner_fits(cls, inner: float, info: ValidationInfo) -> float:
        size = info.data.get("region_size")
        if size is not None and 2.0 * inner >= size:
            raise ValueError(f"must be less than half of region_size ({size:g}), got {inner:g}")
        return inner

    @model_validator(mode="after")
    def _check(self) -> JournalTargets:
        if isinstance(self.initial_targets, int) and not 0 <= self.initial_targets <= 10**7:
            raise ValueError(
                f"initial_targets must be from 0 to 10000000, got {self.initial_targets}"
            )
        if isinstance(self.stay_prob, float) and not 0.0 <= self.stay_prob <= 1.0:
            raise ValueError(f"stay_prob must be 'random' or from 0 to 1, got {self.stay_prob}")
        if max(self.n_sat, self.n_initial) > MAX_MEAN_TARGETS:
            raise ValueError(f"more than {MAX_MEAN_TARGETS:.0e} live targets")
        return self

    @property
    def birth_base(self) -> float:
        """p_s = p_r N_sat, the base birth rate (/s)."""
        return self.retire_rate * self.n_sat

    @property
    def n_initial(self) -> int:
        """The number of targets at the start."""
        if self.initial_targets == "n_sat":
            return round(self.n_sat)
        return int(self.initial_targets)

    @property
    def mean_targets(self) -> float:
        """N̄ = N_sat: the fixed point of the mean's balance (docs/model.md).

        With N live targets, births come at p_s + (N_sat − N)/κ per second and retirements
        at p_r N while every target is in the inner square, so E[N] settles where
        p_s + (N_sat − N̄)/κ = p_r N̄: N̄ = (p_s + N_sat/κ)/(p_r + 1/κ) = N_sat, since
        p_s = p_r N_sat. The faster retirement near the border lowers the mean, the births
        cut off at zero raise it; a test measures the two together (a few percent).
        """
        return (self.birth_base + self.n_sat / self.pull_time) / (
            self.retire_rate + 1.0 / self.pull_time
        )

    def expected_sizes(self, n_cpi: int, dt: float) -> tuple[float, float]:
        # Births per second are at most p_s + N_sat/κ (no target alive).
        most = self.birth_base + self.n_sat / self.pull_time
        return max(self.mean_targets, self.n_initial), self.n_initial + most * dt * n_cpi

    def check_step(self, dt: float) -> None:
        """Raise ConfigError unless every probability per step of ``dt`` seconds is at most 1."""
        factor = max(1.0, self.band_factor, self.outside_factor)
        retire = self.retire_rate * factor * dt
        if retire > 1.0:
            raise ConfigError(
                f"field 'targets.retire_rate': p_r × {factor:g} × dt = {retire:.3g} is a "
                f"probability per step of dt = {dt:g} s, more than 1 (lower dt, the rate or the "
                "zone factors)"
            )
        name = "stay_prob" if isinstance(self.stay_prob, float) else "stay_min"
        low = self.stay_prob if isinstance(self.stay_prob, float) else self.stay_min
        end = (1.0 - low + self.turn_offset) * dt
        if end > 1.0:
            raise ConfigError(
                f"field 'targets.{name}': (1 − p + o) × dt = {end:.3g}, the probability that "
                f"a turn ends in a step of dt = {dt:g} s, is more than 1 (lower dt or "
                f"turn_offset, or raise {name})"
            )


FAMILY = add_family(
    Family(
        "targets",
        Targets,
        "paper",
        open=False,
        summary="how targets are born, move and retire",
        waits_for="the targets step runs crnsim's own generator of each kind; a kind of "
        "yours needs a protocol for the ground truth it makes (planned with the "
        "recorded-traffic targets)",
    )
)
FAMILY.register(PaperTargets)
FAMILY.register(JournalTargets)

__all__ = ["FAMILY", "MAX_MEAN_TARGETS", "JournalTargets", "PaperTargets", "Targets"]
