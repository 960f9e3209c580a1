"""What identifies a grid's policies: their labels' keys, their pickled form and the source
of a user's code.

:func:`policy_key` tells when two specs are the same policy (``UCB:c=2`` and ``ucb:c=2``), so
that a grid never runs one twice under two labels; :func:`policy_digest` and
:func:`policy_source` enter the grid's fingerprint, so that a resume never mixes results of
two versions of a policy (:mod:`crnsim.experiments.store`).
"""

from __future__ import annotations

import copy
import hashlib
import importlib
import inspect
import pickle
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from crnsim.errors import ConfigError
from crnsim.policies import label
from crnsim.policies.registry import lookup, parse_spec

#: What ``Grid(policies=...)`` takes: a spec string (``"ucb:c=2"``), a policy object, a
#: policy class or a zero-argument factory.
PolicyLike = Any


def policy_digest(policy: PolicyLike) -> str | None:
    """A hash of a policy object, class or factory as pickled to workers; None for a spec.

    Pickling an object stores its attributes (its hyperparameters) and the import path of its
    class; a class or function pickles as its import path only.

    Raises
    ------
    ConfigError
        If it cannot be pickled (a lambda, a class defined inside a function, ...).
    """
    if isinstance(policy, str):
        return None
    try:
        data = pickle.dumps(policy, protocol=4)
    except Exception as exc:
        raise ConfigError(
            f"policy {label(policy)!r}: cannot be pickled to workers or fingerprinted "
            f"({type(exc).__name__}: {exc}); define it at the top level of a module"
        ) from None
    return hashlib.sha256(data).hexdigest()[:16]


def is_object(policy: PolicyLike) -> bool:
    """A policy object (not a spec, class or factory)."""
    return not isinstance(policy, str | type) and hasattr(policy, "select")


def policy_key(given: PolicyLike, built: Any) -> str:
    """What makes two policies the same, case-insensitive: the name of the policy built (a
    built-in or BasePolicy names itself by its canonical spec, so ``UCB:c=2``, ``ucb:c=2``
    and ``ucb:c=2.0`` are one), else the label of what was given."""
    name = getattr(built, "name", None)
    return (name if isinstance(name, str) else label(given)).strip().lower()


def refuse_duplicates(policies: Sequence[PolicyLike], keys: dict[str, str], where: str) -> None:
    """Raise ConfigError naming two policies of ``policies`` that are the same policy."""
    first: dict[str, str] = {}
    for policy in policies:
        name = label(policy)
        key = keys[name]
        if key in first:
            what = (
                "is given twice"
                if first[key] == name
                else f"and {name!r} are the same policy ({key})"
            )
            raise ConfigError(f"field 'policies': {first[key]!r} {what}{where}; give each once")
        first[key] = name


def same_policy(a: PolicyLike, b: PolicyLike) -> bool:
    if isinstance(a, str) or isinstance(b, str):
        return False  # equal labels: a string and an object, or the same string (caught before)
    try:
        return policy_digest(a) == policy_digest(b)
    except ConfigError:
        return False


def fresh_policy(policy: PolicyLike) -> PolicyLike:
    """What one run starts from: a deep copy of a policy object; a spec, class or factory as
    is (each is built anew). No state passes from one run to another."""
    return copy.deepcopy(policy) if is_object(policy) else policy


def policy_source(policy: PolicyLike) -> tuple[str, str] | None:
    """The file of the module defining a user's policy and a hash of its bytes, or None for
    a policy of crnsim itself (crnsim's source counts whole in the fingerprint) or one with
    no file.

    A spec counts by the module it imports (``mymod:MyPolicy``) or, for a registered name,
    by its factory's module; an object by its class's module; a class or factory by its own.
    Only that module's file counts, not the modules it imports.
    """
    target: Any = policy
    module: Any
    if isinstance(policy, str):
        try:
            spec = parse_spec(policy)
            if spec.path is not None:
                module = spec.path[0]
            else:
                module = getattr(lookup(spec.name or "").factory, "__module__", None)
        except ConfigError:
            return None
    else:
        if is_object(policy):
            target = type(policy)
        module = getattr(target, "__module__", None)
    if not isinstance(module, str) or module == "crnsim" or module.startswith("crnsim."):
        return None
    found = sys.modules.get(module)
    if found is None and isinstance(policy, str):  # as resolving the spec imports it
        try:
            found = importlib.import_module(module)
        except Exception:  # refused when the spec is resolved
            return None
    path = getattr(found, "__file__", None) if found is not None else None
    if path is None and not isinstance(policy, str):
        try:
            path = inspect.getsourcefile(target)
        except TypeError:
            path = None
    if not path:
        return None
    try:
        data = Path(path).read_bytes()
    except OSError:
        return None
    return path, hashlib.sha256(data).hexdigest()[:16]
