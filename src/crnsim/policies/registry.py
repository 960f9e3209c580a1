"""The policy registry: names, spec strings and entry points, resolved to policy objects.

A *policy spec* names a policy with its options wherever crnsim accepts a policy
(``simulate(policy=...)``, ``Grid(policies=[...])``, sweep files, ``crnsim run --policy``)::

    spec     := name [":" options]              a registered policy: "ucb", "ucb:c=2,reward=mean"
              | module ":" attr [":" options]   an import path: "mypkg.policies:Oldest",
                                                "mymod:MyPolicy:k=3"
    options  := item ("," item)*
    item     := key "=" value
              | word                            first item only, for a policy with a short
                                                option: "aoi:coverage" = "aoi:method=coverage"
    value    := true | false | an int | a float | 'quoted' | "quoted" | any other text (a str)

Names and option keys are case-insensitive (a key matches the factory's parameter of that
name in any case); values and import paths are not. A head (the
text before the first colon) that is a registered name is that policy; any other head is a
module to import, and ``attr`` (dotted) is looked up in it: a policy class (a subclass of
:class:`~crnsim.policies.BasePolicy`, or any class with a ``select`` method; called with the
options as keyword arguments), a factory registered with :func:`register`, or a policy
object (taken as is; no options). Anything else (a function, a class without ``select``) is
refused before it is called, and option values are literals only (numbers, bools, strings).
Importing the module runs its top-level code, as ``import`` always does: a spec names code
to trust like a script.

Third-party packages register policies through the entry-point group ``crnsim.policies``:
each entry point's name is the policy's name and its object the factory, e.g. in
``pyproject.toml``::

    [project.entry-points."crnsim.policies"]
    oldest = "mypkg.policies:Oldest"

Entry points are read when a name is not registered here, and loaded only when used.
Names registered in this process (the built-ins first) take precedence over entry points.
"""

from __future__ import annotations

import inspect
import re
from collections.abc import Callable
from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points
from typing import Any

from crnsim.errors import ConfigError, is_ours, raise_user_error
from crnsim.specs import first_line, import_attr, parse_value, signature

#: The entry-point group third-party packages register their policies in.
ENTRY_POINT_GROUP = "crnsim.policies"

_NAME = re.compile(r"^[a-z][a-z0-9_-]*$")


@dataclass(frozen=True)
class Entry:
    """A registered policy: its name, its factory, and the option a bare word sets."""

    name: str
    factory: Callable[..., Any]
    short: str | None = None


_REGISTRY: dict[str, Entry] = {}
_LOADED: dict[tuple[str, str], Entry] = {}  # entry points loaded: (name, value) -> Entry


def register(
    name: str, factory: Callable[..., Any], *, short: str | None = None, replace: bool = False
) -> None:
    """Register ``factory`` under ``name`` (case-insensitive).

    Parameters
    ----------
    name
        Letters, digits, ``-`` and ``_``, starting with a letter (no ``:``, ``.`` or ``,``).
    factory
        A policy class, or any callable that returns a policy; called with the spec's options
        as keyword arguments. If the result has a ``validate()`` method, it is called.
    short
        The option a bare word after the colon sets (``aoi:coverage`` sets ``method``).
    replace
        Allow replacing a different factory already registered under ``name``.

    Raises
    ------
    ConfigError
        A malformed name, or a name already taken by another factory.
    """
    key = name.lower() if isinstance(name, str) else ""
    if not _NAME.match(key):
        raise ConfigError(
            f"policy name {name!r}: use letters, digits, '-' and '_', starting with a letter"
        )
    if not callable(factory):
        raise ConfigError(f"policy {name!r}: the factory {factory!r} is not callable")
    old = _REGISTRY.get(key)
    if old is not None and old.factory is not factory and not replace:
        raise ConfigError(f"policy {name!r} is already registered (pass replace=True)")
    _REGISTRY[key] = Entry(key, factory, short)


def _entry_points() -> dict[str, EntryPoint]:
    """The group's entry points by lower-case name (the first one of each name counts)."""
    found: dict[str, EntryPoint] = {}
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        found.setdefault(ep.name.lower(), ep)
    return found


def available() -> list[str]:
    """Names of every policy: the registered ones in order, then entry points, sorted.

    Entry points are listed, not loaded.
    """
    names = list(_REGISTRY)
    return names + sorted(set(_entry_points()) - set(names))


def builtin_names() -> list[str]:
    """Names of the policies crnsim ships, in registry order: those registered with a
    factory defined in crnsim itself (not a user's ``register``, not an entry point)."""
    return [
        name
        for name, entry in _REGISTRY.items()
        if getattr(entry.factory, "__module__", "").startswith("crnsim.")
    ]


def lookup(name: str) -> Entry:
    """The registered policy ``name`` (case-insensitive), loading its entry point if needed.

    Raises
    ------
    ConfigError
        An unknown name, or an entry point that cannot be loaded (naming it).
    """
    key = name.lower()
    if key in _REGISTRY:
        return _REGISTRY[key]
    ep = _entry_points().get(key)
    if ep is None:
        raise ConfigError(f"unknown policy {name!r} (choose from {', '.join(available())})")
    cached = _LOADED.get((key, ep.value))
    if cached is not None:
        return cached
    try:
        factory = ep.load()
    except Exception as exc:
        raise ConfigError(
            f"policy {name!r}: entry point {ep.name} = {ep.value!r} (group {ENTRY_POINT_GROUP}) "
            f"cannot be loaded: {first_line(exc)}"
        ) from None
    if not callable(factory):
        raise ConfigError(
            f"policy {name!r}: entry point {ep.name} = {ep.value!r} is not a policy factory"
        )
    entry = Entry(key, factory)
    _LOADED[(key, ep.value)] = entry
    return entry


def registered_name(factory: object) -> str | None:
    """The name ``factory`` is registered (or was loaded) under, or None."""
    for entry in (*_REGISTRY.values(), *_LOADED.values()):
        if entry.factory is factory:
            return entry.name
    return None


@dataclass(frozen=True)
class Spec:
    """A parsed spec string: a registered ``name`` or an import ``path``, and options."""

    text: str
    name: str | None
    path: tuple[str, str] | None
    options: dict[str, Any]
    bare: str | None = None  # a bare first word, for the policy's short option


def parse_spec(text: str) -> Spec:
    """Split a spec string (see the module doc); raise ConfigError naming it if malformed."""
    spec = text.strip()

    def bad(msg: str) -> ConfigError:
        return ConfigError(f"policy {text!r}: {msg}")

    head, sep, rest = spec.partition(":")
    head = head.strip()
    if not head:
        raise bad("empty policy name")
    if head.lower() in _REGISTRY or head.lower() in _entry_points() or not sep:
        name, path, opts = head, None, rest
        if sep and not rest.strip():
            raise bad("nothing after ':'")
    else:
        attr, _, opts = rest.partition(":")
        attr = attr.strip()
        if not attr:
            raise bad(f"{head!r} is not a registered policy; an import path needs module:attr")
        name, path = None, (head, attr)
    options: dict[str, Any] = {}
    bare = None
    items = [s.strip() for s in opts.split(",")] if opts else []
    for k, item in enumerate(items):
        key, eq, value = item.partition("=")
        key = key.strip()
        if not eq:
            if k or not key:
                raise bad(f"option {item!r} must be key=value")
            bare = item
            continue
        if not key.isidentifier():
            raise bad(f"bad option name {key!r}")
        if key.lower() in {k.lower() for k in options}:
            raise bad(f"option {key!r} given twice")
        options[key] = parse_value(value.strip())
    return Spec(spec, name, path, options, bare)


def _accepted(factory: Callable[..., Any]) -> tuple[str, ...] | None:
    """Keyword options ``factory`` accepts, or None if it takes ``**kwargs`` (or is opaque)."""
    try:
        params = signature(factory).parameters.values()
    except (TypeError, ValueError):
        return None
    if any(p.kind is p.VAR_KEYWORD for p in params):
        return None
    kinds = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    return tuple(p.name for p in params if p.kind in kinds)


def build(factory: Callable[..., Any], options: dict[str, Any], label: str) -> Any:
    """Call ``factory(**options)``, validate the result and check that it is a policy.

    ``label`` names the policy in every error (a ConfigError of one line).
    """
    for key, value in options.items():
        if not isinstance(value, bool | int | float | str):
            raise ConfigError(
                f"policy {label!r}: option {key!r} must be a number, a bool or a string, "
                f"got {type(value).__name__}"
            )
    accepted = _accepted(factory)
    if accepted is not None:
        by_lower = {name.lower(): name for name in accepted}
        named = {}
        for key, value in options.items():
            if key not in accepted and key.lower() not in by_lower:
                hint = f"choose from {', '.join(accepted)}" if accepted else "it takes none"
                raise ConfigError(f"unknown option {key!r} for policy {label!r} ({hint})")
            named[key if key in accepted else by_lower[key.lower()]] = value
        options = named
    try:  # options that do not fit the signature are the spec's fault
        signature(factory).bind(**options)
    except TypeError as exc:
        raise ConfigError(f"policy {label!r}: cannot build it: {first_line(exc)}") from None
    except ValueError:  # no signature to check against
        pass
    try:
        policy = factory(**options)
    except ConfigError as exc:
        raise _named(exc, label) from None
    except BaseException as exc:  # the constructor's own error: the user's code, named
        if is_ours(factory) and isinstance(exc, TypeError | ValueError):
            raise ConfigError(f"policy {label!r}: cannot build it: {first_line(exc)}") from None
        raise_user_error(exc, factory, "__init__" if isinstance(factory, type) else "")
    return check_is_policy(policy, label)


def check_is_policy(policy: Any, label: str) -> Any:
    """Raise ConfigError naming ``label`` unless ``policy`` has a ``select`` method or
    compiled kernels (``kernels(setting)``, :mod:`crnsim.policies.compiled`); validate."""
    runnable = any(callable(getattr(policy, hook, None)) for hook in ("select", "kernels"))
    if isinstance(policy, type) or not runnable:
        raise ConfigError(
            f"policy {label!r}: {type(policy).__name__} object has no select(view, rng) method"
            " and no kernels(setting)"
        )
    validate = getattr(policy, "validate", None)
    if callable(validate):
        try:
            validate()
        except ConfigError as exc:
            raise _named(exc, label) from None
        except BaseException as exc:
            raise_user_error(exc, policy, "validate")
    return policy


def _named(exc: ConfigError, label: str) -> ConfigError:
    """``exc`` with the policy's label in front, unless its message names it already."""
    text = str(exc)
    return exc if repr(label) in text else ConfigError(f"policy {label!r}: {text}")


def _import(module: str, attr: str, text: str) -> Any:
    unknown = (
        f"unknown policy {text!r}: {module!r} is neither a registered policy "
        f"({', '.join(available())}) nor an importable module (is its folder on "
        "PYTHONPATH?)"
    )
    return import_attr(module, attr, f"policy {text!r}", unknown)


def from_spec(spec: Spec) -> Any:
    """The policy a parsed spec names (see :func:`resolve`)."""
    options = dict(spec.options)
    if spec.name is not None:
        entry = lookup(spec.name)
        if spec.bare is not None:
            if entry.short is None:
                raise ConfigError(
                    f"policy {spec.text!r}: {entry.name!r} takes no bare option "
                    f"{spec.bare!r}; use key=value"
                )
            if entry.short in {k.lower() for k in options}:
                raise ConfigError(f"policy {spec.text!r}: option {entry.short!r} given twice")
            options = {entry.short: spec.bare, **options}
        return build(entry.factory, options, spec.text)
    module, attr = spec.path or ("", "")
    if spec.bare is not None:
        raise ConfigError(f"policy {spec.text!r}: option {spec.bare!r} must be key=value")
    obj = _import(module, attr, spec.text)
    if not isinstance(obj, type) and any(callable(getattr(obj, h, None)) for h in _HOOKS):
        if options:
            raise ConfigError(f"policy {spec.text!r}: {attr} is a policy object: no options")
        return check_is_policy(obj, spec.text)
    if not (is_policy_class(obj) or (callable(obj) and registered_name(obj) is not None)):
        raise ConfigError(
            f"policy {spec.text!r}: {module}:{attr} is not a policy (a class with a "
            "select(view, rng) or kernels(setting) method, or a factory registered with "
            "crnsim.policies.register); refused before calling it"
        )
    return build(obj, options, spec.text)


#: A policy's hooks and how many arguments each takes after ``self``.
_HOOKS = {"select": 2, "kernels": 1}


def is_policy_class(obj: Any) -> bool:
    """Whether ``obj`` is a policy class: any class (a subclass of BasePolicy among them) whose
    ``select`` takes ``(view, rng)`` or whose ``kernels`` takes ``(setting)``
    (``selectors:DefaultSelector``'s ``select`` does not). Checked on the class, so nothing
    of it runs."""
    if not isinstance(obj, type):
        return False
    # Structural: a BasePolicy subclass has BasePolicy's select(view, rng) at least (the
    # policies' base module imports this one, so it is not imported back here).
    return any(_takes(inspect.getattr_static(obj, h, None), n) for h, n in _HOOKS.items())


def _takes(method: Any, n: int) -> bool:
    """Whether ``method`` (as found on a class) is a function callable with ``n`` arguments."""
    args: tuple[None, ...] = (None,) * (n + 1)  # self first
    if isinstance(method, staticmethod | classmethod):
        method, args = method.__func__, args[isinstance(method, staticmethod) :]
    if not inspect.isfunction(method):
        return False
    try:
        inspect.signature(method).bind(*args)
    except (TypeError, ValueError):
        return False
    return True


def resolve(spec: Any) -> Any:
    """A policy object from a spec string, a policy object, a policy class or a factory.

    A policy object (anything with ``select``) is returned as is; a class or zero-argument
    factory is called; a string is parsed as in the module doc.

    Raises
    ------
    ConfigError
        One line naming the bad spec: an unknown name or option, a bad value, an
        unimportable path, an object without ``select``.
    """
    if isinstance(spec, str):
        return from_spec(parse_spec(spec))
    if isinstance(spec, type):
        if not is_policy_class(spec):
            raise ConfigError(
                f"policy {label(spec)!r}: the class has no select(view, rng) or "
                "kernels(setting) method; refused before calling it"
            )
        return build(spec, {}, label(spec))
    if callable(spec) and not hasattr(spec, "select"):
        return build(spec, {}, label(spec))
    return check_is_policy(spec, label(spec))


def label(policy: Any) -> str:
    """The name results give ``policy``: its ``policy`` column and its resume fingerprint.

    A spec string is its own label (stripped). A policy object is labelled by its ``name``
    attribute if that is a string (built-in policies and :class:`BasePolicy` subclasses name
    themselves by their spec, e.g. ``ucb:c=2,reward=mean``), else by the import path of its
    class, ``module:Class``. A class or factory is labelled by its ``name`` if that is a
    string (a class attribute), else by its registered name, else by its import path
    ``module:qualname``.
    """
    if isinstance(policy, str):
        return policy.strip()
    if not isinstance(policy, type):
        name = getattr(policy, "name", None)
        if isinstance(name, str) and hasattr(policy, "select"):
            return name
    target = policy if isinstance(policy, type) or not hasattr(policy, "select") else type(policy)
    if isinstance(getattr(target, "name", None), str):  # a class attribute name = "..."
        return str(target.name)
    registered = registered_name(target)
    if registered is not None:
        return registered
    module = getattr(target, "__module__", None) or "?"
    qualname = getattr(target, "__qualname__", None) or type(target).__name__
    return f"{module}:{qualname}"
