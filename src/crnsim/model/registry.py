"""The families of components: each a registry of kinds, with spec strings and entry points.

A component is named wherever a scenario takes one by a *component spec*::

    spec     := kind [":" options]              a registered kind: "paper", "disk:coverage=0.1"
              | module ":" attr [":" options]   an import path: "mymod:Half", "mymod:Half:k=3"
    options  := key "=" value ("," key "=" value)*

or by a table (``{"kind": "disk", "coverage": 0.1}``, a TOML section), or by the component
object itself. Kinds are case-insensitive; option values are read as in a policy spec
(:func:`crnsim.specs.parse_value`).

Third-party packages register kinds through the entry-point group ``crnsim.<family>``
(``crnsim.sensing``): the entry point's name is the kind, its object the class.

A family is *open* when the engine calls its components' methods: then any subclass of the
family's base class (a user's too) runs. The families whose engine step is still built in
are *closed*: they take the kinds crnsim ships, and refuse others in one line rather than
run a component the engine would ignore.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib.metadata import EntryPoint, entry_points
from typing import Any

from pydantic import ValidationError

from crnsim.errors import ConfigError, qualified_name
from crnsim.model.base import KINDS, Component, kind_of
from crnsim.specs import import_attr, parse_value

_NAME = re.compile(r"^[a-z][a-z0-9_-]*$")


@dataclass
class Family:
    """One family: its name, its base class, its default kind, and whether it is open."""

    name: str
    base: type[Component]
    default: str
    open: bool
    summary: str
    waits_for: str = ""  # closed families: what opening them needs
    _loaded: dict[str, type[Component]] = field(default_factory=dict)

    @property
    def kinds(self) -> dict[str, type[Component]]:
        return KINDS.setdefault(self.name, {})

    @property
    def group(self) -> str:
        """The entry-point group of the family."""
        return f"crnsim.{self.name}"

    def register(self, cls: type[Component], *, replace: bool = False) -> type[Component]:
        """Register ``cls`` under its ``kind``; returns it (so it works as a decorator)."""
        if not (isinstance(cls, type) and issubclass(cls, self.base)):
            raise ConfigError(
                f"{self.name}: {cls!r} is not a subclass of {self.base.__module__}."
                f"{self.base.__qualname__}"
            )
        key = cls.kind.lower() if isinstance(cls.kind, str) else ""
        if not _NAME.match(key):
            raise ConfigError(
                f"{self.name} kind {cls.kind!r}: set the class's 'kind' to letters, digits, "
                "'-' and '_', starting with a letter"
            )
        self._check_open(cls, key)
        old = self.kinds.get(key)
        if old is not None and old is not cls and not replace:
            raise ConfigError(f"{self.name} kind {key!r} is already registered (replace=True)")
        self.kinds[key] = cls
        return cls

    def _check_open(self, cls: type[Component], text: str) -> None:
        if not self.open and not cls.__module__.startswith("crnsim."):
            raise ConfigError(
                f"{self.name} kind {text!r}: the {self.name} family takes only the kinds "
                f"crnsim ships ({', '.join(self.builtin())}) in this version: "
                f"{self.waits_for or 'the engine does not call its components yet'}"
            )

    def _entry_points(self) -> dict[str, EntryPoint]:
        found: dict[str, EntryPoint] = {}
        for ep in entry_points(group=self.group):
            found.setdefault(ep.name.lower(), ep)
        return found

    def available(self) -> list[str]:
        """Every kind: the registered ones in order, then entry points (not loaded), sorted."""
        names = list(self.kinds)
        return names + sorted(set(self._entry_points()) - set(names))

    def builtin(self) -> list[str]:
        """The kinds crnsim ships."""
        return [k for k, c in self.kinds.items() if c.__module__.startswith("crnsim.")]

    def lookup(self, text: str) -> type[Component]:
        """The class a kind or an import path (``"mymod:Half"``) names."""
        key = text.strip().lower()
        if key in self.kinds:
            return self.kinds[key]
        eps = self._entry_points()
        if key in eps:
            if key not in self._loaded:
                try:
                    obj = eps[key].load()
                except Exception as exc:  # a broken third-party package, said in one line
                    raise ConfigError(
                        f"{self.name} kind {text!r}: cannot load entry point "
                        f"{eps[key].value}: {type(exc).__name__}: {exc}"
                    ) from None
                self._loaded[key] = self._as_class(obj, text)
            return self._loaded[key]
        module, sep, attr = text.strip().partition(":")
        if not sep or not attr:
            raise ConfigError(
                f"unknown {self.name} kind {text!r} (choose from {', '.join(self.available())}, "
                "or give an import path module:Class)"
            )
        what = f"{self.name} kind {text!r}"
        found = import_attr(module, attr, what, f"{what}: no module named {module!r}")
        return self._as_class(found, text)

    def _as_class(self, obj: Any, text: str) -> type[Component]:
        if not (isinstance(obj, type) and issubclass(obj, self.base)):
            raise ConfigError(
                f"{self.name} kind {text!r}: {obj!r} is not a subclass of "
                f"{self.base.__module__}.{self.base.__qualname__}"
            )
        if obj is self.base:
            raise ConfigError(
                f"{self.name} kind {text!r}: the base class of the {self.name} family, not a "
                f"kind (choose from {', '.join(self.available())}, or subclass it)"
            )
        self._check_open(obj, text)
        return obj

    def split(self, text: str) -> tuple[str, dict[str, Any]]:
        """A spec string's kind (or import path) and options."""
        spec = text.strip()
        head, sep, rest = spec.partition(":")
        if not head.strip():
            raise ConfigError(f"{self.name} {text!r}: empty kind")
        if head.strip().lower() in self.kinds or head.strip().lower() in self._entry_points():
            kind, opts = head.strip(), rest
        elif sep:
            attr, _, opts = rest.partition(":")
            kind = f"{head.strip()}:{attr.strip()}"
        else:
            kind, opts = head.strip(), ""
        if sep and not rest.strip():
            raise ConfigError(f"{self.name} {text!r}: nothing after ':'")
        options: dict[str, Any] = {}
        for item in (s.strip() for s in opts.split(",")) if opts else ():
            key, eq, value = item.partition("=")
            key = key.strip()
            if not eq or not key.isidentifier():
                raise ConfigError(f"{self.name} {text!r}: option {item!r} must be key=value")
            if key in options:
                raise ConfigError(f"{self.name} {text!r}: option {key!r} given twice")
            options[key] = parse_value(value.strip())
        return kind, options

    def build(
        self, cls: type[Component], options: Mapping[str, Any], names: Mapping[str, str]
    ) -> Component:
        """``cls(**options)``, a bad option named as the user wrote it (``names``: option →
        the key it came from; by default ``family.option``)."""
        try:
            return cls(**options)
        except ValidationError as exc:
            raise ConfigError(_one_line(exc, self.name, cls, names)) from None
        except Exception as exc:  # a bug of a user's __init__, said in one line
            if cls.__module__.startswith("crnsim."):
                raise
            said = f"{qualified_name(cls)} raised {type(exc).__name__}: {exc}"
            raise ConfigError(f"field {self.name!r}: " + said.replace("\n", " ")) from None


#: Pydantic error types that mean "wrong type" (the message then names the type given).
TYPE_ERRORS = frozenset(
    {"int_type", "float_type", "bool_type", "string_type", "literal_error", "int_from_float"}
)


def error_message(err: Mapping[str, Any], unknown: str) -> str:
    """A pydantic error's message for one line: ``unknown`` for an unknown field, the type
    and value given for a wrong type."""
    msg = str(err["msg"]).removeprefix("Value error, ")
    if err["type"] == "extra_forbidden":
        return unknown
    if err["type"] in TYPE_ERRORS:
        given = err.get("input")
        shown = repr(given)
        if len(shown) > 40:
            shown = shown[:37] + "..."
        msg = f"{msg}, got {type(given).__name__} {shown}"
    return msg


def _one_line(
    exc: ValidationError, family_name: str, cls: type[Component], names: Mapping[str, str]
) -> str:
    """The first error as ``field 'sensing.coverage': message``, named as the user wrote it."""
    err = exc.errors()[0]
    loc = [str(part) for part in err["loc"]]
    msg = error_message(err, f"not an option of {family_name} kind {kind_of(cls)!r}")
    option = loc[0] if loc else next((o for o in cls.model_fields if o in msg), None)
    text = msg
    if option is not None:
        key = names.get(option, f"{family_name}.{option}")
        text = f"field {key!r}: {msg}"
    more = len(exc.errors()) - 1
    if more:
        text += f" (and {more} more)"
    return text.replace("\n", " ")


_FAMILIES: dict[str, Family] = {}

#: The order a scenario lists the families in (the flow of a report: from the targets to
#: the fusion center).
ORDER = (
    "targets", "layout", "sensing", "noise", "filter", "association", "fusion", "capacity",
    "channel",
)  # fmt: skip


def add_family(fam: Family) -> Family:
    _FAMILIES[fam.name] = fam
    return fam


def family(name: str) -> Family:
    """The family called ``name``."""
    try:
        return _FAMILIES[name]
    except KeyError:
        raise ConfigError(
            f"unknown component family {name!r} (choose from "
            f"{', '.join(f.name for f in families())})"
        ) from None


def families() -> list[Family]:
    """Every family, in the order a scenario lists them (:data:`ORDER`)."""
    return sorted(_FAMILIES.values(), key=lambda f: ORDER.index(f.name))
