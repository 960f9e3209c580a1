"""Node-selection policies: the paper's track-sensitive AoI, UCB, random, and baselines."""

from __future__ import annotations

from typing import Any

from crnsim.errors import ConfigError
from crnsim.policies import aoi
from crnsim.policies.aoi import AGES, METHODS, AoI, aoi_weights, solve
from crnsim.policies.base import (
    NOT_VISIBLE,
    UNKNOWN,
    VISIBLE,
    Policy,
    Reports,
    View,
    check_policy,
    make_view,
    random_view,
)
from crnsim.policies.full import Full
from crnsim.policies.random import Random
from crnsim.policies.round_robin import RoundRobin
from crnsim.policies.ucb import UCB, check_ucb_options

#: Names accepted by :func:`make_policy`.
POLICY_NAMES = ("aoi", "ucb", "random", "round-robin", "full")

_OPTIONS: dict[str, tuple[str, ...]] = {
    "aoi": ("age",),
    "ucb": ("c", "reward"),
    "random": (),
    "round-robin": (),
    "full": (),
}


def make_policy(name: str, method: str | None = None, **options: Any) -> Policy:
    """Build a policy from its name, validating every argument.

    Parameters
    ----------
    name : str
        One of :data:`POLICY_NAMES`.
    method : str, optional
        For ``"aoi"`` only: one of :data:`METHODS` (default ``"greedy-matching"``).
    **options
        The policy's hyperparameters: ``c`` and ``reward`` for ``"ucb"``; none for the others.

    Raises
    ------
    ConfigError
        With a one-line message naming the bad name, method or option.
    """
    if name not in POLICY_NAMES:
        raise ConfigError(f"unknown policy {name!r} (choose from {', '.join(POLICY_NAMES)})")
    if method is not None and name != "aoi":
        raise ConfigError(f"method {method!r} applies only to policy 'aoi', not {name!r}")
    allowed = _OPTIONS[name]
    for key in options:
        if key not in allowed:
            hint = f" (choose from {', '.join(allowed)})" if allowed else " (it takes none)"
            raise ConfigError(f"unknown option {key!r} for policy {name!r}{hint}")
    if name == "aoi":
        chosen = "greedy-matching" if method is None else method
        if chosen not in METHODS:
            raise ConfigError(f"unknown method {chosen!r} (choose from {', '.join(METHODS)})")
        age = options.get("age", "previous")
        if age not in AGES:
            raise ConfigError(
                f"unknown age {age!r} for policy 'aoi' (choose from {', '.join(AGES)})"
            )
        return AoI(method=chosen, age=age)
    if name == "ucb":
        ucb = UCB(**options)
        check_ucb_options(ucb.c, ucb.reward)
        return ucb
    if name == "random":
        return Random()
    if name == "round-robin":
        return RoundRobin()
    return Full()


__all__ = [
    "METHODS",
    "NOT_VISIBLE",
    "POLICY_NAMES",
    "UCB",
    "UNKNOWN",
    "VISIBLE",
    "AoI",
    "Full",
    "Policy",
    "Random",
    "Reports",
    "RoundRobin",
    "View",
    "aoi",
    "aoi_weights",
    "check_policy",
    "make_policy",
    "make_view",
    "random_view",
    "solve",
]
