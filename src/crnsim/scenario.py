"""The scenario: an immutable, validated configuration of one experiment.

A scenario is the run-wide settings (the network's size, the update schedule, the AoI
weights, the metric, time) and one *component* of each family (targets, sensing, noise,
filter, association, fusion, capacity, channel; :mod:`crnsim.model`). Defaults are the
paper's Table I and docs/model.md; every option's doc names the paper's symbol and unit.

Build one with keyword arguments, in any of three spellings (docs/components.md)::

    Scenario(capacity=2)                                  # the flat names of crnsim 0.1
    Scenario(sensing={"kind": "disk", "coverage": 0.1})   # a section (a TOML table)
    Scenario(**{"sensing.coverage": 0.1})                 # a dotted key (a sweep grid's)

from a TOML file (:meth:`from_toml`), from a preset (:meth:`preset`), or by copying with
changes (:meth:`replace`). Types are strict: a bool is not an integer, a string is not a
number, a float is not an integer (NumPy scalars are taken as the Python numbers they hold).
Every option has a range, finite and bounded so that no run overflows; what a scenario costs
as a whole is checked by :func:`crnsim.limits.check_memory` before it runs.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal, Self

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError
from pydantic.fields import FieldInfo

from crnsim.errors import ConfigError
from crnsim.model import presets as _presets
from crnsim.model.base import kind_of
from crnsim.model.noise import InverseGammaNoise
from crnsim.model.registry import error_message
from crnsim.model.sections import (
    FAMILY_NAMES,
    LEGACY,
    Components,
    build_components,
    check_together,
    field_info,
    flat_items,
    merged,
)
from crnsim.model.sensing import PaperSensing
from crnsim.model.targets import MAX_MEAN_TARGETS, PaperTargets

__all__ = ["MAX_MEAN_TARGETS", "Scenario", "read_toml"]

#: The flat names, in the order of crnsim 0.1's fields (a scenario's :meth:`~Scenario.to_dict`
#: order; a family whose component the flat names cannot say is spelled dotted, in the place
#: of its first flat name, or at the end).
FLAT_ORDER: tuple[str, ...] = (
    "n_nodes", "capacity", "birth_rate", "retire_prob", "turn_prob", "region_size",
    "speed_min", "speed_max", "initial_scene", "retire_on_exit", "observe_prob",
    "variance_shape", "variance_scale", "process_noise", "flag_threshold", "flag_hold",
    "track_timeout", "timeout_unit", "report_variance", "update_prob", "fusion", "age_unit",
    "between_updates", "alpha", "beta", "gamma", "gospa_cutoff", "gospa_order", "n_cpi", "dt",
)  # fmt: skip


class Scenario(BaseModel):
    """One experiment's network, targets and fusion center; immutable.

    Validation happens here, once: a bad field raises :class:`crnsim.ConfigError` naming it
    as it was written (``field 'sensing.coverage': ...``). The components are
    ``scenario.components.<family>``; the flat names of crnsim 0.1 (``capacity``,
    ``observe_prob``, ...) read the paper components' options.
    """

    model_config = ConfigDict(
        frozen=True,
        extra="forbid",
        validate_default=True,
        allow_inf_nan=False,
        strict=True,
        arbitrary_types_allowed=True,
    )

    # --- network --------------------------------------------------------------------------
    n_nodes: int = Field(15, ge=1, le=10_000, description="M, number of radar nodes.")
    update_prob: float = Field(
        0.25, ge=0.0, le=1.0, description="P_u, probability per CPI of an FC update period."
    )
    age_unit: Literal["update", "cpi"] = Field(
        "update", description="Unit of the track age Δ_j: update periods (default) or CPIs."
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

    # --- the components ---------------------------------------------------------------------
    components: Components = Field(
        default_factory=lambda: _DEFAULT,
        description="One component of each family (crnsim.model).",
    )

    def __init__(self, **data: Any) -> None:
        run, parts = _split(data)
        try:
            super().__init__(**run, components=build_components(parts) if parts else _DEFAULT)
        except ValidationError as exc:
            raise ConfigError(_one_line(exc)) from None
        check_together(self.components, self.n_nodes, self.dt)

    # --- the flat names of crnsim 0.1 (options of the paper's components) -------------------
    def _option(self, name: str) -> Any:
        family, option = LEGACY[name]
        comp = self.components.get(family)
        if option == "kind":
            return type(comp).kind
        if option not in type(comp).model_fields:
            raise ConfigError(
                f"Scenario.{name}: the {family} kind {comp.spec()!r} has no option {option!r}"
            )
        return getattr(comp, option)

    @property
    def capacity(self) -> int:
        """C, the most nodes polled in an update period (``capacity.c`` when fixed; with a
        ``rate`` capacity the largest C_t, ⌈M δ Δt⌉)."""
        return self.components.capacity.peak(self.n_nodes, self.dt)

    @property
    def birth_rate(self) -> float:
        """p_s, mean number of new targets per CPI (``targets.birth_rate``)."""
        return float(self._option("birth_rate"))

    @property
    def retire_prob(self) -> float:
        """p_r, probability per CPI that a target retires (``targets.retire_prob``)."""
        return float(self._option("retire_prob"))

    @property
    def turn_prob(self) -> float:
        """p_t, probability per CPI of a new velocity (``targets.turn_prob``)."""
        return float(self._option("turn_prob"))

    @property
    def region_size(self) -> float:
        """L, side of the square region (m) (``targets.region_size``)."""
        return float(self._option("region_size"))

    @property
    def speed_min(self) -> float:
        """v_min (m/s) (``targets.speed_min``)."""
        return float(self._option("speed_min"))

    @property
    def speed_max(self) -> float:
        """v_max (m/s) (``targets.speed_max``)."""
        return float(self._option("speed_max"))

    @property
    def initial_scene(self) -> str:
        """'steady' or 'empty' (``targets.initial_scene``)."""
        return str(self._option("initial_scene"))

    @property
    def retire_on_exit(self) -> bool:
        """Retire a target when it leaves the region (``targets.retire_on_exit``)."""
        return bool(self._option("retire_on_exit"))

    @property
    def observe_prob(self) -> float:
        """p_o, probability that a node can see a new target (``sensing.observe_prob``)."""
        return float(self._option("observe_prob"))

    @property
    def variance_shape(self) -> float:
        """a, inverse-gamma shape of σ_kj (``noise.shape``)."""
        return float(self._option("variance_shape"))

    @property
    def variance_scale(self) -> float:
        """b, inverse-gamma scale of σ_kj (m²) (``noise.scale``)."""
        return float(self._option("variance_scale"))

    @property
    def process_noise(self) -> float:
        """q, process-noise intensity (m²/s⁴) (``filter.process_noise``)."""
        return float(self._option("process_noise"))

    @property
    def flag_threshold(self) -> float:
        """d_I, innovation that makes a CPI interesting (m) (``filter.flag_threshold``)."""
        return float(self._option("flag_threshold"))

    @property
    def flag_hold(self) -> int:
        """a_max, CPIs a raised flag is held (``filter.flag_hold``)."""
        return int(self._option("flag_hold"))

    @property
    def track_timeout(self) -> int:
        """τ, missed measurements after which a node retires a track (``filter.track_timeout``)."""
        return int(self._option("track_timeout"))

    @property
    def timeout_unit(self) -> str:
        """Unit of τ: 'cpi' or 'update' (``filter.timeout_unit``)."""
        return str(self._option("timeout_unit"))

    @property
    def report_variance(self) -> str:
        """'measurement' or 'filter' (``fusion.report_variance``)."""
        return str(self._option("report_variance"))

    @property
    def fusion(self) -> str:
        """The fusion rule's kind: 'mean', 'information' or 'covariance-intersection'."""
        return str(self._option("fusion"))

    @property
    def between_updates(self) -> str:
        """'hold' or 'predict' (``fusion.between_updates``)."""
        return str(self._option("between_updates"))

    # --- derived quantities -----------------------------------------------------------------
    @property
    def mean_targets(self) -> float:
        """N̄, the steady-state mean number of live targets (p_s / p_r for the paper's)."""
        return self.components.targets.mean_targets

    @property
    def unobservable_floor(self) -> float:
        """N̄ (1 − p_o)^M, the mean number of live targets no node can see (p_o: the
        sensing component's share of visible pairs)."""
        return self.mean_targets * (1.0 - self.components.sensing.share) ** self.n_nodes

    @property
    def full_feedback(self) -> bool:
        """True when C ≥ M: every node is polled in every update period."""
        return self.capacity >= self.n_nodes

    @property
    def n_selected(self) -> int:
        """min(C, M), the number of nodes selected per update period."""
        return min(self.capacity, self.n_nodes)

    # --- the flat form ------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """Every setting as a key :class:`Scenario` takes, in crnsim 0.1's field order: the
        flat names where they say a component whole, ``family.kind`` and dotted options
        where they do not. ``Scenario(**sc.to_dict()) == sc``."""
        comps = {name: flat_items(name, c) for name, c in self.components.items()}
        placed: set[str] = set()
        out: dict[str, Any] = {}
        for key in FLAT_ORDER:
            if key in type(self).model_fields:
                out[key] = getattr(self, key)
                continue
            name = LEGACY[key][0]
            items = comps[name]
            if key in items:
                out[key] = items[key]
            elif name not in placed:
                out |= items
            placed.add(name)
        for name in FAMILY_NAMES:
            if name not in placed:
                out |= {k: v for k, v in comps[name].items() if "." in k}
        return out

    def model_dump(self, **_: Any) -> dict[str, Any]:
        """The flat form, :meth:`to_dict` (a pydantic dump would nest the components)."""
        return self.to_dict()

    def get(self, key: str) -> Any:
        """The value of a flat name (``"capacity"``), a dotted option (``"sensing.coverage"``)
        or a kind (``"sensing.kind"``)."""
        if key in type(self).model_fields and key != "components":
            return getattr(self, key)
        if key in LEGACY:
            return self._option(key)
        name, _, option = key.partition(".")
        if name not in FAMILY_NAMES:
            raise ConfigError(f"field {key!r}: unknown field")
        comp = self.components.get(name)
        if not option:  # the whole family: its component
            return comp
        if option == "kind":
            return kind_of(type(comp))
        if option not in type(comp).model_fields:
            raise ConfigError(f"field {key!r}: not an option of {name} kind {comp.spec()!r}")
        return getattr(comp, option)

    @classmethod
    def fields(cls) -> dict[str, FieldInfo]:
        """Every flat name with its description, type and default, in field order."""
        own = cls.model_fields
        return {k: own[k] if k in own else field_info(k) for k in FLAT_ORDER}  # type: ignore[misc]

    @classmethod
    def accepts(cls, key: str) -> bool:
        """Whether ``key`` names a setting: a run-wide field, a flat name, a family (a whole
        section) or a dotted key of a family (its options are checked when it is set)."""
        if key in cls.model_fields:
            return key != "components"
        name, _, option = key.partition(".")
        return key in LEGACY or key in FAMILY_NAMES or (name in FAMILY_NAMES and bool(option))

    @classmethod
    def field_info_of(cls, key: str) -> FieldInfo | None:
        """The description, type and default of a key, for the paper's kinds."""
        if key in cls.model_fields and key != "components":
            return cls.model_fields[key]
        return field_info(key)

    def field_info(self, key: str) -> FieldInfo | None:
        """The description, type and default of a key of this scenario (None if unknown)."""
        if key in type(self).model_fields and key != "components":
            return type(self).model_fields[key]
        return field_info(key, self.components)

    # --- construction helpers ---------------------------------------------------------------
    def replace(self, **changes: Any) -> Scenario:
        """A validated copy with ``changes`` applied.

        A change of a family's kind (``sensing="disk"``, ``**{"sensing.kind": "disk"}``)
        starts that family from the new kind's defaults; an option alone
        (``observe_prob=0.3``, ``**{"sensing.observe_prob": 0.3}``) changes only it.
        """
        return type(self)(**merged(self.to_dict(), changes))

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
        return self.replace(**update)  # type: ignore[return-value]

    @classmethod  # type: ignore[no-redef]
    def model_construct(  # type: ignore[override]
        cls, _fields_set: set[str] | None = None, **values: Any
    ) -> Self:
        """A validated Scenario, as ``Scenario(**values)`` (pydantic's own skips validation)."""
        return cls(**values)

    @classmethod
    def model_validate(cls, obj: Any, **_: Any) -> Self:
        """A validated Scenario from a mapping of the keys :class:`Scenario` takes."""
        if isinstance(obj, cls):
            return obj
        if not isinstance(obj, Mapping):
            raise ConfigError(f"a scenario is a mapping of fields, got {type(obj).__name__}")
        return cls(**obj)

    @classmethod
    def preset(cls, name: str, **changes: Any) -> Scenario:
        """The named scenario ``name`` (``"paper"``, the default; see
        :func:`crnsim.model.presets.names`), with ``changes``."""
        return cls(**merged(_presets.changes(name), changes))

    @classmethod
    def from_toml(
        cls, path: str | Path, *, preset: str | None = None, **overrides: Any
    ) -> Scenario:
        """Read a scenario from a TOML file: run-wide keys and flat names at the top,
        one table per component family (``[sensing]`` with ``kind`` and its options),
        dotted keys (``"sensing.coverage" = 0.1``) and ``preset = "NAME"`` (the base the
        file changes).

        A ``[scenario]`` table is accepted as well as top-level keys. ``preset`` is the base
        when the file names none (naming one in both is an error); ``overrides`` win over
        the file. Raises :class:`ConfigError` naming the file on any problem.
        """
        data = read_toml(path)
        if "scenario" in data and isinstance(data["scenario"], dict):
            extra = set(data) - {"scenario"}
            if extra:
                raise ConfigError(f"{path}: unknown top-level key {sorted(extra)[0]!r}")
            data = data["scenario"]
        try:
            return cls.from_mapping(data, preset=preset, **overrides)
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from None

    @classmethod
    def from_mapping(
        cls, data: Mapping[str, Any], *, preset: str | None = None, **overrides: Any
    ) -> Scenario:
        """A scenario from a file's table: its keys, on the base its ``preset`` (or the
        ``preset`` argument) names, then ``overrides``."""
        data = dict(data)
        named = data.pop("preset", None)
        for given in (named, preset):
            if given is not None and not isinstance(given, str):
                raise ConfigError(f"field 'preset': must be a preset name, got {given!r}")
        if named is not None and preset is not None and named.lower() != preset.lower():
            raise ConfigError(
                f"field 'preset': {named!r} here and {preset!r} given too; give the preset once"
            )
        if named is not None:
            try:
                base = _presets.changes(named)
            except ConfigError as exc:
                raise ConfigError(f"field 'preset': {exc}") from None
        else:
            base = _presets.changes(preset) if preset is not None else {}
        return cls(**merged(base, data, overrides))


def _split(data: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """The run-wide fields and the component keys of a constructor's arguments (NumPy scalars
    as the Python numbers they hold)."""
    run: dict[str, Any] = {}
    parts: dict[str, Any] = {}
    own = Scenario.model_fields
    for key, value in data.items():
        if isinstance(value, np.generic):
            value = value.item()
        if key == "components":
            if not isinstance(value, Components):
                raise ConfigError("field 'components': set a family by its own name")
            for name, comp in value.items():
                if name in parts:
                    raise ConfigError(f"field {name!r}: also given in 'components'")
                parts[name] = comp
        elif key in own:
            run[key] = value
        elif key in parts:  # a family given in 'components' too: neither silently wins
            raise ConfigError(f"field {key!r}: also given in 'components'")
        else:
            parts[key] = value
    return run, parts


_DEFAULT: Components = build_components({})
assert isinstance(_DEFAULT.targets, PaperTargets)
assert isinstance(_DEFAULT.sensing, PaperSensing)
assert isinstance(_DEFAULT.noise, InverseGammaNoise)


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
    msg = error_message(err, "unknown field")
    text = f"field {loc!r}: {msg}" if loc else msg
    more = len(exc.errors()) - 1
    if more:
        text += f" (and {more} more)"
    return text.replace("\n", " ")
