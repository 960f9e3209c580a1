"""Node-selection policies: the paper's track-sensitive AoI, UCB, random, and baselines.

Any policy is named by a spec string (``"ucb:c=2,reward=mean"``, ``"aoi:coverage"``,
``"mypkg.policies:Oldest"``; see :mod:`crnsim.policies.registry`) and built by
:func:`resolve`; :func:`register` and the entry-point group ``crnsim.policies`` add names.
"""

from __future__ import annotations

from typing import Any

from crnsim.errors import ConfigError
from crnsim.policies import aoi, compiled
from crnsim.policies.aoi import AGES, METHODS, AoI, aoi_weights, solve
from crnsim.policies.base import (
    NOT_VISIBLE,
    UNKNOWN,
    VISIBLE,
    BasePolicy,
    KernelPolicy,
    Policy,
    PolicyError,
    Reports,
    View,
    check_policy,
    make_view,
    random_view,
)
from crnsim.policies.distributed import AoII, DistRandom
from crnsim.policies.full import Full
from crnsim.policies.info_gain import InfoGain
from crnsim.policies.oracle import Oracle
from crnsim.policies.random import Random
from crnsim.policies.registry import available, build, label, lookup, register, resolve
from crnsim.policies.round_robin import RoundRobin
from crnsim.policies.ucb import UCB

register("aoi", AoI, short="method")
register("aoi-journal", aoi.journal, short="method")
register("ucb", UCB)
register("random", Random)
register("round-robin", RoundRobin)
register("full", Full)
register("info-gain", InfoGain)
register("oracle", Oracle)
register("dist-random", DistRandom)
register("aoii", AoII)

#: Names kept one release for what was public, with the warning they give.
_DEPRECATED = {
    "POLICY_NAMES": (
        ("aoi", "ucb", "random", "round-robin", "full"),
        "crnsim.policies.POLICY_NAMES is deprecated (it lists 5 of the built-in policies): "
        "use crnsim.policies.available(); it goes in crnsim 0.3",
    ),
}


def __getattr__(name: str) -> Any:
    """Deprecated names, still importable for one release, with a DeprecationWarning."""
    if name in _DEPRECATED:
        import warnings

        value, message = _DEPRECATED[name]
        warnings.warn(message, DeprecationWarning, stacklevel=2)
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def make_policy(name: str, method: str | None = None, **options: Any) -> Policy:
    """Build a registered policy from its name and options, validating every argument.

    ``make_policy("aoi", "coverage")`` is ``resolve("aoi:method=coverage")``.

    Parameters
    ----------
    name : str
        A registered name (:func:`available`), case-insensitive.
    method : str, optional
        For ``"aoi"`` only: one of :data:`METHODS` (default ``"greedy-matching"``).
    **options
        The policy's hyperparameters: ``method`` and ``age`` for ``"aoi"``; ``c`` and
        ``reward`` for ``"ucb"``; none for the other built-ins.

    Raises
    ------
    ConfigError
        With a one-line message naming the bad name, method or option.
    """
    entry = lookup(name)
    if method is not None:
        if entry.short != "method":
            raise ConfigError(f"method {method!r} applies only to policy 'aoi', not {name!r}")
        options = {"method": method, **options}
    policy: Policy = build(entry.factory, options, name)
    return policy


__all__ = [
    "AGES",
    "METHODS",
    "NOT_VISIBLE",
    "UCB",
    "UNKNOWN",
    "VISIBLE",
    "AoI",
    "AoII",
    "BasePolicy",
    "DistRandom",
    "Full",
    "InfoGain",
    "KernelPolicy",
    "Oracle",
    "Policy",
    "PolicyError",
    "Random",
    "Reports",
    "RoundRobin",
    "View",
    "aoi",
    "aoi_weights",
    "available",
    "check_policy",
    "compiled",
    "label",
    "make_policy",
    "make_view",
    "random_view",
    "register",
    "resolve",
    "solve",
]
