"""Reinforcement learning on crnsim: the Gymnasium environment and the policy/agent wrappers.

``crnsim.envs.NodeSelectionEnv`` (registered as ``crnsim/NodeSelection-v0`` when
``import crnsim`` finds Gymnasium) needs the extra ``crnsim[rl]``; everything else here,
:class:`AgentPolicy` in particular (a learned agent run through ``simulate``, sweeps and
``crnsim compare``), is plain numpy. See docs/learning.md.
"""

from __future__ import annotations

from typing import Any

from crnsim.envs.core import (
    ACTIONS,
    ENV_ID,
    FEATURES,
    KEYS,
    MAX_TRACKS,
    REWARDS,
    AgentPolicy,
    LinearAgent,
    PolicyAgent,
    node_features,
    observation,
    to_action,
    to_selection,
    view_from,
)


def __getattr__(name: str) -> Any:
    if name == "NodeSelectionEnv":
        try:
            from crnsim.envs.env import NodeSelectionEnv
        except ModuleNotFoundError as exc:
            if exc.name != "gymnasium":
                raise
            raise ModuleNotFoundError(
                "crnsim.envs.NodeSelectionEnv needs gymnasium: pip install 'crnsim[rl]'",
                name="gymnasium",
            ) from None
        return NodeSelectionEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def register_env() -> bool:
    """Register ``crnsim/NodeSelection-v0`` with Gymnasium, once; False without Gymnasium.

    Only the entry-point string is registered: the environment module loads at the first
    ``gymnasium.make``.
    """
    try:
        from gymnasium.envs.registration import register, registry
    except ModuleNotFoundError:
        return False
    if ENV_ID not in registry:
        register(id=ENV_ID, entry_point="crnsim.envs:NodeSelectionEnv")
    return True


__all__ = [
    "ACTIONS",
    "ENV_ID",
    "FEATURES",
    "KEYS",
    "MAX_TRACKS",
    "REWARDS",
    "AgentPolicy",
    "LinearAgent",
    "NodeSelectionEnv",
    "PolicyAgent",
    "node_features",
    "observation",
    "register_env",
    "to_action",
    "to_selection",
    "view_from",
]
