"""The scenario: an immutable, validated configuration of one experiment.

Defaults are the paper's Table I and docs/model.md. Every field's doc names the paper's symbol
and unit, so readers of the paper can map one to the other (see ``docs/model.md``).

Types are strict: a bool is not an integer, a string is not a number, a float is not an
integer (NumPy scalars are taken as the Python numbers they hold). Every field has a range,
finite and bounded so that no run overflows (``docs/reliability.md``); what a scenario costs
as a whole is checked by :func:`crnsim.limits.check_memory` before it runs.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal, Self

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from crnsim.errors import ConfigError

#: Largest mean number of live targets N̄ = p_s / p_r a scenario may ask for.
MAX_MEAN_TARGETS = 1e7


class Scenario(BaseModel):
    """One experiment's network, targets and fusion center; immutable.

    Build one with keyword arguments (``Scenario(capacity=2)``), from a TOML file
    (:meth:`from_toml`) or by copying with changes (:meth:`replace`). Validation happens here,
    once: a bad field raises :class:`crnsim.ConfigError` naming it.
    """

    model_config = ConfigDict(
        frozen=True, extra="forbid", validate_default=True, allow_inf_nan=False, strict=True
    )

    # --- network --------------------------------------------------------------------------
    n_nodes: int = Field(15, ge=1, le=10_000, description="M, number of radar nodes.")
    capacity: int = Field(
        5,
        ge=1,
        le=10_000,
        description="C, nodes polled per update period; C >= M is full feedback.",
    )

    # --- targets --------------------------------------------------------------------------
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

    # --- nodes ----------------------------------------------------------------------------
    observe_prob: float = Field(
        0.2, ge=0.0, le=1.0, description="p_o, probability that a node can see a new target."
    )
    variance_shape: float = Field(
        2.0, ge=0.1, le=1e6, description="a, shape of the inverse-gamma measurement variance σ_kj."
    )
    variance_scale: float = Field(
        1.0,
        ge=1e-12,
        le=1e12,
        description="b, scale of the inverse-gamma measurement variance σ_kj (m²).",
    )
    process_noise: float = Field(
        0.05, ge=0.0, le=1e6, description="q, constant-velocity process-noise intensity (m²/s⁴)."
    )
    flag_threshold: float = Field(
        5.0, ge=0.0, le=1e12, description="d_I, innovation that makes a CPI interesting (m)."
    )
    flag_hold: int = Field(
        10,
        ge=1,
        le=10_000_000,
        description="a_max, CPIs a raised flag A_k is held without a new event.",
    )
    track_timeout: int = Field(
        3,
        ge=1,
        le=10_000_000,
        description="τ, missed measurements after which a node retires a track.",
    )
    timeout_unit: Literal["cpi", "update"] = Field(
        "cpi",
        description="Unit of τ: consecutive CPIs without a measurement (default), or update "
        "periods since the last measurement (the paper's wording).",
    )
    report_variance: Literal["measurement", "filter"] = Field(
        "measurement",
        description="Variance a node reports per track: σ_kj (default) or the filter's "
        "per-axis position variance.",
    )

    # --- fusion center --------------------------------------------------------------------
    update_prob: float = Field(
        0.25, ge=0.0, le=1.0, description="P_u, probability per CPI of an FC update period."
    )
    fusion: Literal["mean", "information", "covariance-intersection"] = Field(
        "mean",
        description="How the FC fuses reports of one track: simple average (paper), "
        "information-weighted, or covariance intersection.",
    )
    age_unit: Literal["update", "cpi"] = Field(
        "update", description="Unit of the track age Δ_j: update periods (default) or CPIs."
    )
    between_updates: Literal["hold", "predict"] = Field(
        "hold",
        description="FC estimate between updates: hold the last fused state (default) or "
        "predict it forward with the constant-velocity model.",
    )

    # --- track-sensitive AoI weights --------------------------------------------------------
    alpha: float = Field(
        0.01, ge=-1e6, le=1e6, description="α, weight discount for a node without a flag."
    )
    beta: float = Field(
        1.0, ge=-1e6, le=1e6, description="β, exploration weight when visibility is unknown."
    )
    gamma: float = Field(
        -1.0, ge=-1e6, le=1e6, description="γ, penalty for a track the node cannot see."
    )

    # --- what is measured ---------------------------------------------------------------------
    gospa_cutoff: float = Field(
        50.0,
        ge=1e-6,
        le=1e6,
        description="c, GOSPA cut-off distance (m): the cost of a miss or a false track.",
    )
    gospa_order: float = Field(
        2.0, ge=1.0, le=20.0, description="p, GOSPA order (p = 2: RMS-like)."
    )

    # --- time -----------------------------------------------------------------------------
    n_cpi: int = Field(2000, ge=1, le=10_000_000, description="Number of CPIs n simulated.")
    dt: float = Field(
        1.0, ge=1e-6, le=1e6, description="CPI duration (s): a target moves speed·dt per CPI."
    )

    @model_validator(mode="before")
    @classmethod
    def _numpy_scalars(cls, data: Any) -> Any:
        """NumPy scalars as the Python numbers they hold (np.bool_ stays a bool)."""
        if isinstance(data, dict):
            return {k: v.item() if isinstance(v, np.generic) else v for k, v in data.items()}
        return data

    @model_validator(mode="after")
    def _check_speeds(self) -> Scenario:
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

    def __init__(self, **data: Any) -> None:
        try:
            super().__init__(**data)
        except ValidationError as exc:
            raise ConfigError(_one_line(exc)) from None

    # --- derived quantities -----------------------------------------------------------------
    @property
    def mean_targets(self) -> float:
        """N̄ = p_s / p_r, the steady-state mean number of live targets."""
        return self.birth_rate / self.retire_prob

    @property
    def unobservable_floor(self) -> float:
        """N̄ (1 − p_o)^M, the mean number of live targets no node can see."""
        return self.mean_targets * (1.0 - self.observe_prob) ** self.n_nodes

    @property
    def full_feedback(self) -> bool:
        """True when C ≥ M: every node is polled in every update period."""
        return self.capacity >= self.n_nodes

    @property
    def n_selected(self) -> int:
        """min(C, M), the number of nodes selected per update period."""
        return min(self.capacity, self.n_nodes)

    # --- construction helpers ---------------------------------------------------------------
    def replace(self, **changes: Any) -> Scenario:
        """A validated copy with ``changes`` applied."""
        return Scenario(**{**self.model_dump(), **changes})

    def model_copy(self, *, update: Mapping[str, Any] | None = None, deep: bool = False) -> Self:
        """A copy; with ``update``, a validated one (as :meth:`replace`): pydantic's own
        skips validation, and a Scenario never exists unvalidated."""
        if update is None:
            return super().model_copy(deep=deep)
        if not isinstance(update, Mapping):
            raise TypeError(
                f"Scenario.model_copy: argument 'update' must be a mapping of Scenario fields, "
                f"got {type(update).__name__}"
            )
        return type(self)(**{**self.model_dump(), **update})

    @classmethod
    def model_construct(  # type: ignore[override]
        cls, _fields_set: set[str] | None = None, **values: Any
    ) -> Self:
        """A validated Scenario, as ``Scenario(**values)`` (pydantic's own skips validation)."""
        return cls(**values)

    @classmethod
    def from_toml(cls, path: str | Path, **overrides: Any) -> Scenario:
        """Read a scenario from a TOML file whose keys are Scenario fields.

        A ``[scenario]`` table is accepted as well as top-level keys. ``overrides`` win over
        the file. Raises :class:`ConfigError` naming the file on any problem.
        """
        data = read_toml(path)
        if "scenario" in data and isinstance(data["scenario"], dict):
            extra = set(data) - {"scenario"}
            if extra:
                raise ConfigError(f"{path}: unknown top-level key {sorted(extra)[0]!r}")
            data = data["scenario"]
        try:
            return cls(**{**data, **overrides})
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from None


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file, turning every failure into a one-line :class:`ConfigError`."""
    from crnsim.io import read_regular_file

    p = Path(path)
    raw = read_regular_file(p)  # a regular file of at most 1 MiB, or a one-line ConfigError
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise ConfigError(f"{p}: not a text file (not UTF-8)") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: malformed TOML: {str(exc).splitlines()[0]}") from None
    except RecursionError:
        raise ConfigError(f"{p}: malformed TOML: nested too deeply") from None


def _one_line(exc: ValidationError) -> str:
    """The first error of a pydantic ValidationError as 'field 'x': message'."""
    err = exc.errors()[0]
    loc = ".".join(str(part) for part in err["loc"])
    msg = err["msg"].removeprefix("Value error, ")
    if err["type"] == "extra_forbidden":
        msg = "unknown field"
    elif err["type"] in _TYPE_ERRORS:
        given = err.get("input")
        shown = repr(given)
        if len(shown) > 40:
            shown = shown[:37] + "..."
        msg = f"{msg}, got {type(given).__name__} {shown}"
    text = f"field {loc!r}: {msg}" if loc else msg
    if not loc:
        for name in ("speed_min", "birth_rate"):
            if name in msg:
                text = f"field {name!r}: {msg}"
                break
    more = len(exc.errors()) - 1
    if more:
        text += f" (and {more} more)"
    return text.replace("\n", " ")


#: Pydantic error types that mean "wrong type" (the message then names the type given).
_TYPE_ERRORS = frozenset(
    {"int_type", "float_type", "bool_type", "string_type", "literal_error", "int_from_float"}
)
