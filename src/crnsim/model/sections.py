"""A scenario's components: built from sections, dotted keys and the flat names of 0.1.

Three spellings set a component's options, and may be mixed as long as none is given twice:

- a *section*: ``sensing = {"kind": "disk", "coverage": 0.1}`` (a TOML table), a spec string
  ``sensing = "disk:coverage=0.1"``, or a component object;
- a *dotted key*: ``"sensing.coverage" = 0.1``, ``"sensing.kind" = "disk"`` (what a sweep
  grid varies);
- a *flat name*: every scenario field of crnsim 0.1 that is an option of a paper component
  (``observe_prob`` is ``sensing.observe_prob``, ``capacity`` is ``capacity.c``,
  ``fusion = "information"`` is ``fusion.kind``).

A section with a ``kind`` starts from that kind's defaults. Errors name the key as it was
written (``field 'sensing.coverage': ...``, ``field 'capacity': ...``).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, fields
from typing import Any, Literal

from pydantic.fields import FieldInfo

from crnsim.errors import ConfigError
from crnsim.model import (
    association,
    capacity,
    channel,
    filter,
    fusion,
    layout,
    noise,
    sensing,
    targets,
)
from crnsim.model.base import Component, kind_of
from crnsim.model.registry import family


@dataclass(frozen=True)
class Components:
    """One component of each family (docs/components.md)."""

    targets: targets.Targets
    layout: layout.Layout
    sensing: sensing.Sensing
    noise: noise.Noise
    filter: filter.Filter
    association: association.Association
    fusion: fusion.Fusion
    capacity: capacity.Capacity
    channel: channel.Channel

    def get(self, name: str) -> Component:
        """The component of family ``name``."""
        if name not in FAMILY_NAMES:
            family(name)  # a one-line error naming the families
        value: Component = getattr(self, name)
        return value

    def items(self) -> Iterator[tuple[str, Component]]:
        for name in FAMILY_NAMES:
            yield name, self.get(name)


FAMILY_NAMES: tuple[str, ...] = tuple(f.name for f in fields(Components))


def _legacy() -> dict[str, tuple[str, str]]:
    """Flat name → (family, option) for every option of a paper component."""
    out: dict[str, tuple[str, str]] = {"fusion": ("fusion", "kind")}
    for name in FAMILY_NAMES:
        default = family(name).lookup(family(name).default)
        for option in default.model_fields:
            out[default.aliases.get(option, option)] = (name, option)
    return out


#: Flat name → (family, option); ``fusion`` names the fusion kind.
LEGACY: dict[str, tuple[str, str]] = _legacy()

#: The description of the flat name ``fusion`` (a kind, not an option).
FUSION_KIND = FieldInfo(
    annotation=Literal["mean", "information", "covariance-intersection"],
    default="mean",
    description="How the FC fuses reports of one track: simple average (paper), "
    "information-weighted, or covariance intersection.",
)


def _is_section(name: str, value: Any) -> bool:
    """Whether ``value`` under a family's own name is a whole section (not a flat option:
    ``capacity = 2`` is ``capacity.c``)."""
    if name not in LEGACY:
        return True
    return isinstance(value, Mapping | Component | str)


def _section(
    name: str, value: Any
) -> tuple[type[Component] | None, dict[str, Any], Component | None]:
    """A section's class (None: the kind is not given), options and component object."""
    fam = family(name)
    if isinstance(value, Component):
        if not isinstance(value, fam.base):
            raise ConfigError(f"field {name!r}: a {value.family} component, not a {name} one")
        return type(value), value.options(), value
    if isinstance(value, str):
        kind, options = fam.split(value)
        return fam.lookup(kind), options, None
    if isinstance(value, Mapping):
        options = dict(value)
        has_kind = "kind" in options
        kind = options.pop("kind", None)
        if has_kind and not isinstance(kind, str):
            raise ConfigError(f"field '{name}.kind': must be a string, got {kind!r}")
        bad = next((k for k in options if not isinstance(k, str)), None)
        if bad is not None:
            raise ConfigError(f"field {name!r}: option names are strings, got {bad!r}")
        return (fam.lookup(kind) if isinstance(kind, str) else None), options, None
    raise ConfigError(
        f"field {name!r}: give a table with 'kind', a spec string or a component, "
        f"got {type(value).__name__}"
    )


@contextmanager
def _named(key: str) -> Iterator[None]:
    """A ConfigError raised inside, with ``field 'key': `` in front if it names no field."""
    try:
        yield
    except ConfigError as exc:
        if str(exc).startswith("field "):
            raise
        raise ConfigError(f"field {key!r}: {exc}") from None


def build_components(data: Mapping[str, Any]) -> Components:
    """The components ``data`` sets (its keys: sections, dotted keys, flat names); each
    family not set is the paper's."""
    whole: dict[str, tuple[Any, str]] = {}
    given: dict[str, dict[str, tuple[Any, str]]] = {name: {} for name in FAMILY_NAMES}
    for key, value in data.items():
        if key in FAMILY_NAMES and _is_section(key, value):
            whole[key] = (value, key)
            continue
        if key in LEGACY:
            name, option = LEGACY[key]
        else:
            name, dot, option = key.partition(".")
            if not dot or name not in FAMILY_NAMES:
                raise ConfigError(f"field {key!r}: unknown field")
            if not option:
                raise ConfigError(f"field {key!r}: nothing after '.'")
        if option in given[name]:
            raise ConfigError(f"field {key!r}: also given as {given[name][option][1]!r}")
        given[name][option] = (value, key)
    built: dict[str, Any] = {}
    for name in FAMILY_NAMES:
        fam = family(name)
        opts = given[name]
        cls: type[Component] | None = None
        options: dict[str, Any] = {}
        obj = None
        names = {o: k for o, (_, k) in opts.items()}
        if name in whole:
            with _named(name):
                cls, options, obj = _section(name, whole[name][0])
            names |= {o: f"{name}.{o}" for o in options}
            for o in set(options) & set(opts):
                raise ConfigError(f"field {opts[o][1]!r}: also given in [{name}]")
        if "kind" in opts:
            value, key = opts.pop("kind")
            if cls is not None:
                raise ConfigError(f"field {key!r}: the kind is also given in [{name}]")
            if not isinstance(value, str):
                raise ConfigError(f"field {key!r}: must be a string, got {value!r}")
            with _named(key):
                cls = fam.lookup(value)
        if cls is None:  # options only: on the default kind
            cls = fam.lookup(fam.default)
        options |= {o: v for o, (v, _) in opts.items()}
        if obj is not None and not opts:
            built[name] = obj
        else:
            built[name] = fam.build(cls, options, names)
    return Components(**built)


def is_flat(name: str, comp: Component) -> bool:
    """Whether the flat names say all of ``comp`` (a paper component, or a built-in fusion
    rule): then a scenario's flat form has no dotted key for its family."""
    fam = family(name)
    cls = type(comp)
    if cls is not fam.lookup(fam.default) and not (
        name == "fusion" and cls.__module__.startswith("crnsim.") and kind_of(cls) == cls.kind
    ):
        return False
    mapped = {opt for fam_name, opt in LEGACY.values() if fam_name == name}
    return set(cls.model_fields) <= mapped


def check_together(comps: Components, n_nodes: int, dt: float) -> None:
    """What one component needs of the others and of the run, each a one-line
    :class:`ConfigError`: node positions for a kind that needs them, as many fixed positions
    as nodes, a reference range for range noise, probabilities per CPI of ``dt`` seconds
    that are at most 1 (the journal's targets)."""
    check_step = getattr(comps.targets, "check_step", None)
    if check_step is not None:
        check_step(dt)
    lay = comps.layout
    if isinstance(lay, layout.FixedLayout) and len(lay.at) != n_nodes:
        raise ConfigError(
            f"field 'layout.at': {len(lay.at)} positions for n_nodes = {n_nodes} "
            "(give one [x, y] per node)"
        )
    for name, comp in comps.items():
        if comp.needs_positions and not lay.has_positions:
            raise ConfigError(
                f"field '{name}.kind': {kind_of(type(comp))!r} needs node positions: set "
                "layout.kind to 'uniform' or 'fixed'"
            )
    if comps.noise.per_measurement and not isinstance(comps.noise, noise.RangeNoise):
        raise ConfigError(
            f"field 'noise.kind': {kind_of(type(comps.noise))!r} sets per_measurement, which "
            "only crnsim's 'range' kind can do in this version (its variance is computed in "
            "the node stage's compiled kernel); define variance() per pair instead"
        )
    if (
        isinstance(comps.noise, noise.RangeNoise)
        and comps.noise.reference is None
        and not isinstance(comps.sensing, sensing.DiskSensing)
    ):
        raise ConfigError(
            "field 'noise.reference': range noise needs a reference range r: set it, or "
            "use disk sensing (r is then the disk's radius)"
        )


def reference_range(comps: Components) -> float:
    """r of ``range`` noise: its own ``reference``, or the disk sensing's radius."""
    nz = comps.noise
    if not isinstance(nz, noise.RangeNoise):
        raise TypeError("reference_range: the noise kind is not 'range'")
    if nz.reference is not None:
        return nz.reference
    if not isinstance(comps.sensing, sensing.DiskSensing):
        raise ConfigError("field 'noise.reference': not set, and the sensing kind is not disk")
    return comps.sensing.radius(region_of(comps))


def typical_variance(comps: Components) -> float:
    """A typical σ_kj (m²) of the network, what a policy assumes of a pair it knows nothing
    of: the noise's own, or for ``range`` noise (σ₀²/r²)·E[d²], with E[d²] = R²/2 for a
    target uniform in a disk of radius R (disk sensing) and L²/3 between two points uniform
    in the square region otherwise (the floor d_min left out)."""
    nz = comps.noise
    if not isinstance(nz, noise.RangeNoise):
        return float(nz.typical_variance)
    scale, _ = nz.terms(reference_range(comps))
    if isinstance(comps.sensing, sensing.DiskSensing):
        return scale * comps.sensing.radius(region_of(comps)) ** 2 / 2.0
    return scale * region_of(comps) ** 2 / 3.0


def region_of(comps: Components) -> float:
    """L, the side of the targets' square region (m)."""
    return float(getattr(comps.targets, "region_size", 1000.0))


def flat_items(name: str, comp: Component) -> dict[str, Any]:
    """A component's keys in a scenario's flat form: flat names if :func:`is_flat`, else
    ``name.kind`` and every option dotted (but those that are None)."""
    if is_flat(name, comp):
        back = {opt: key for key, (fam_name, opt) in LEGACY.items() if fam_name == name}
        out = {back[o]: v for o, v in comp.options().items()}
        if "kind" in back:
            out[back["kind"]] = type(comp).kind
        return out
    # An option left at None (its default: "derived from the rest") is not spelled: TOML
    # has no None.
    return {f"{name}.kind": kind_of(type(comp))} | {
        f"{name}.{o}": v for o, v in comp.options().items() if v is not None
    }


def field_info(key: str, comps: Components | None = None) -> FieldInfo | None:
    """The description, type and default of a flat name or dotted key (None if unknown).
    A dotted key is looked up in the kind ``comps`` holds (default: the paper's)."""
    if key == "fusion":
        return FUSION_KIND
    if key in LEGACY:
        name, option = LEGACY[key]
        cls = (
            type(comps.get(name))
            if comps is not None
            else family(name).lookup(family(name).default)
        )
        return cls.model_fields.get(option)
    name, _, option = key.partition(".")
    if name not in FAMILY_NAMES:
        return None
    if option == "kind":
        return FieldInfo(
            annotation=str, default=family(name).default, description=family(name).summary
        )
    cls = type(comps.get(name)) if comps is not None else family(name).lookup(family(name).default)
    return cls.model_fields.get(option)


def merged(*layers: Mapping[str, Any]) -> dict[str, Any]:
    """The keys of ``layers`` as one set of constructor arguments, later layers winning.

    A later value of an option replaces every earlier spelling of that option; a later kind
    of a family (a section with ``kind``, a spec string, a component, ``family.kind``)
    drops every earlier key of that family, so the family starts from the new kind's
    defaults; a later section without ``kind`` changes only the options it gives.
    """
    out: dict[str, Any] = {}
    for given in layers:
        layer = _expanded(given)
        _once(layer)
        # A layer's kinds first: its options apply to its own kinds, whatever its order.
        for key, value in sorted(layer.items(), key=lambda kv: not _sets_kind(*kv)):
            name, option = _slot(key, value)
            if key == "fusion" and isinstance(value, str) and ":" not in value:
                _put_fusion_kind(out, value)  # 0.1's flat name: the rule only, as in 0.1
                continue
            if (
                name is not None
                and option is None
                and isinstance(value, Mapping)
                and "kind" not in value
            ):  # options only
                for opt, v in value.items():
                    _put(out, name, opt, v)
                continue
            if name is not None and option in (None, "kind"):
                for old in [k for k, v in out.items() if _slot(k, v)[0] == name]:
                    del out[old]
                out[key] = value
            elif name is not None and option is not None:
                _put(out, name, option, value, key)
            else:
                out[key] = value
    return out


def _sets_kind(key: str, value: Any) -> bool:
    """Whether ``key`` sets its family's kind (a section with one, or ``family.kind``)."""
    name, option = _slot(key, value)
    if name is None or option not in (None, "kind"):
        return False
    return option == "kind" or not (isinstance(value, Mapping) and "kind" not in value)


def slots(key: str, value: Any) -> list[tuple[str, str]]:
    """The (family, option) pairs ``key = value`` sets, ``(family, "kind")`` for a kind;
    none for a run-wide field."""
    name, option = _slot(key, value)
    if name is None:
        return []
    if option is not None:
        return [(name, option)]
    with _named(key):
        cls, options, _ = _section(name, value)
    return [(name, o) for o in [*(["kind"] if cls is not None else []), *options]]


def resets(key: str, value: Any) -> bool:
    """Whether ``key = value``, set over other settings, drops its family's earlier options
    (a new kind; not the flat name ``fusion``, which changes only the rule, as in 0.1)."""
    flat_fusion = key == "fusion" and isinstance(value, str) and ":" not in value
    return _sets_kind(key, value) and not flat_fusion


def _expanded(layer: Mapping[str, Any]) -> dict[str, Any]:
    """``layer`` with ``components`` (a :class:`Components`) as one section per family;
    a family also given by its own key is refused."""
    comps = layer.get("components")
    if not isinstance(comps, Components):
        return dict(layer)
    out = {k: v for k, v in layer.items() if k != "components"}
    for name, comp in comps.items():
        if name in out:
            raise ConfigError(f"field {name!r}: also given in 'components'")
        out[name] = comp
    return out


def _once(layer: Mapping[str, Any]) -> None:
    """Refuse a layer that gives one option (or kind) of a family twice, as the constructor
    does: no spelling of it may silently win over another of the same layer."""
    seen: dict[tuple[str, str], str] = {}
    for key, value in layer.items():
        for slot in slots(key, value):
            if slot in seen:
                raise ConfigError(f"field {key!r}: also given as {seen[slot]!r}")
            seen[slot] = key


def _put_fusion_kind(out: dict[str, Any], kind: str) -> None:
    """``fusion = "information"`` (the flat name of 0.1): change the rule, and keep the
    fusion options set before (every fusion rule has them)."""
    whole = out.pop("fusion", None)
    out.pop("fusion.kind", None)
    if whole is not None and _is_section("fusion", whole):
        for option, value in _section("fusion", whole)[1].items():
            _put(out, "fusion", option, value)
    out["fusion"] = kind


def _slot(key: str, value: Any) -> tuple[str | None, str | None]:
    """(family, option) a key sets; (family, None) for a whole section; (None, None) for a
    run-wide field."""
    if key in FAMILY_NAMES and _is_section(key, value):
        return key, None
    if key in LEGACY:
        return LEGACY[key]
    name, dot, option = key.partition(".")
    if dot and name in FAMILY_NAMES:
        return name, option
    return None, None


def _put(out: dict[str, Any], name: str, option: str, value: Any, key: str | None = None) -> None:
    """Set one option of family ``name`` in ``out``: into its section if ``out`` holds one
    (made a table), else as ``key`` (default: dotted), replacing other spellings of it."""
    whole = out.get(name)
    if whole is not None and _is_section(name, whole):
        cls, options, _ = _section(name, whole)
        table = {"kind": kind_of(cls)} if cls is not None else {}
        out[name] = {**table, **options, option: value}
        return
    for old in [k for k, v in out.items() if _slot(k, v) == (name, option)]:
        del out[old]
    out[key or f"{name}.{option}"] = value
