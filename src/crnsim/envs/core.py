"""What the environment is made of, without Gymnasium: observations, actions, rewards and the
wrappers between policies and agents.

Everything here is plain numpy, so a learned agent runs through :func:`crnsim.simulate`,
sweeps and ``crnsim compare`` (as an :class:`AgentPolicy`) on a core install; only
:class:`~crnsim.envs.NodeSelectionEnv` needs ``crnsim[rl]``. The parts:

* :mod:`crnsim.envs.encoding`: the observation of an update period (its keys, padding and
  what happens beyond ``max_tracks``) and the action rules;
* :mod:`crnsim.envs.rewards`: one update period's summary and the rewards;
* :mod:`crnsim.envs.agents`: :class:`PolicyAgent`, :class:`AgentPolicy` and
  :class:`LinearAgent`.

This module gathers their names (and the environment's id).
"""

from __future__ import annotations

from crnsim.envs.agents import (
    FEATURES,
    AgentPolicy,
    LinearAgent,
    PolicyAgent,
    node_features,
    policy_rng,
)
from crnsim.envs.encoding import (
    ACTIONS,
    KEYS,
    MAX_TRACKS,
    Observation,
    check_choice,
    check_max_tracks,
    check_scenario,
    observation,
    to_action,
    to_selection,
    view_from,
)
from crnsim.envs.rewards import (
    REWARD_KEY,
    REWARDS,
    PeriodScorer,
    StepReports,
    reward_of,
)

#: The id :func:`gymnasium.make` knows the environment by (after ``import crnsim``).
ENV_ID = "crnsim/NodeSelection-v0"

__all__ = [
    "ACTIONS",
    "ENV_ID",
    "FEATURES",
    "KEYS",
    "MAX_TRACKS",
    "REWARDS",
    "REWARD_KEY",
    "AgentPolicy",
    "LinearAgent",
    "Observation",
    "PeriodScorer",
    "PolicyAgent",
    "StepReports",
    "check_choice",
    "check_max_tracks",
    "check_scenario",
    "node_features",
    "observation",
    "policy_rng",
    "reward_of",
    "to_action",
    "to_selection",
    "view_from",
]
