"""The wrappers between policies and agents, and a small learnable agent.

A :class:`PolicyAgent` runs a crnsim policy in the environment; an :class:`AgentPolicy` runs an
agent (any callable from observation to action) wherever crnsim takes a policy: through
:func:`crnsim.simulate`, sweeps and ``crnsim compare``, on a core install. A
:class:`LinearAgent` scores nodes linearly over :func:`node_features`.
"""

from __future__ import annotations

import inspect
from typing import Any

import numpy as np
import numpy.typing as npt

from crnsim.envs.encoding import (
    ACTIONS,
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
from crnsim.errors import ConfigError
from crnsim.policies.base import VISIBLE, Reports, View
from crnsim.policies.registry import label, resolve
from crnsim.scenario import Scenario

IntArray = npt.NDArray[np.intp]
FloatArray = npt.NDArray[np.float64]


def policy_rng(seed: int | None) -> np.random.Generator:
    """The generator ``simulate(..., seed=seed)`` hands its policy (fresh entropy if None)."""
    from crnsim.simulation import streams

    return streams(seed)["policy"] if seed is not None else np.random.default_rng()


class PolicyAgent:
    """A crnsim policy as an agent: a callable from observation to action.

    Parameters
    ----------
    policy : spec or policy object
        Anything :func:`crnsim.policies.resolve` takes: ``"aoi"``, ``"ucb:c=2"``, an object.
    scenario : Scenario, optional
        The environment's scenario (the policy reads α, β, γ from it); the paper's by default.
    action : {"multi-binary", "scores"}
        The environment's action kind. With ``scores`` the policy's order is kept, so the
        environment polls exactly what ``simulate`` would.
    seed : int, optional
        Seeds the policy's generator as ``simulate(seed=...)`` does; see :meth:`reset`.

    Notes
    -----
    Call :meth:`reset` with the episode's seed at each ``env.reset``, and :meth:`observe` with
    each step's ``info`` (learning policies such as UCB read the period's reports from it).
    """

    def __init__(
        self,
        policy: Any = "aoi",
        scenario: Scenario | None = None,
        *,
        action: str = "multi-binary",
        seed: int | None = None,
    ) -> None:
        self.policy = resolve(policy)
        if getattr(self.policy, "needs_positions", False):
            raise ConfigError(
                f"PolicyAgent: policy {label(policy)!r} needs node and track positions, "
                "which the environment's observation does not hold"
            )
        self.scenario = check_scenario(scenario)
        self.action = check_choice(action, "action", ACTIONS)
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        """Start an episode: reset the policy, and seed its generator (fresh if None)."""
        hook = getattr(self.policy, "reset", None)
        if callable(hook):
            hook()
        self.rng = policy_rng(seed)

    def __call__(self, obs: Observation) -> np.ndarray:
        """The action for ``obs``: the policy's selection on the view the observation shows."""
        view = view_from(obs, self.scenario)
        selected = self.policy.select(view, self.rng)
        return to_action(selected, view.n_nodes, self.action)

    def observe(self, info: dict[str, Any]) -> None:
        """Pass the step's reports (``info["reports"]``) to the policy's ``observe``, if any."""
        hook = getattr(self.policy, "observe", None)
        reports = info.get("reports")
        if callable(hook) and isinstance(reports, Reports):
            hook(reports)


class AgentPolicy:
    """An agent as a crnsim policy, for :func:`crnsim.simulate`, sweeps and ``crnsim compare``.

    Each update period the view becomes the observation the environment would give (same
    function, same padding), the agent maps it to an action, and the action becomes the
    selection by the environment's own rule (:func:`to_selection`). Picklable whenever the
    agent is (grids send policies to worker processes).

    Parameters
    ----------
    agent : callable
        ``agent(obs) -> action``; its ``reset()``, if any, is called before each run. It is
        given no generator: a stochastic agent keeps its own, seeded state.
    action : {"multi-binary", "scores"}
        What the agent's actions are.
    max_tracks : int
        The observation padding the agent was trained with.
    name : str, optional
        The label results give this policy (default: the agent's class path).
    """

    def __init__(
        self,
        agent: Any,
        *,
        action: str = "multi-binary",
        max_tracks: int = MAX_TRACKS,
        name: str | None = None,
    ) -> None:
        if not callable(agent):
            raise ConfigError(f"agent: expected a callable obs -> action, got {agent!r}")
        self.agent = agent
        self.action = check_choice(action, "action", ACTIONS)
        self.max_tracks = check_max_tracks(max_tracks)
        self.name = name if name is not None else label(type(agent))

    def __repr__(self) -> str:
        return f"AgentPolicy({self.agent!r}, action={self.action!r}, name={self.name!r})"

    def reset(self) -> None:
        """Reset the agent, if it has a ``reset()``."""
        hook = getattr(self.agent, "reset", None)
        if callable(hook) and _takes_none(hook):
            hook()

    def select(self, view: View, rng: np.random.Generator) -> IntArray:
        """The agent's choice for this period, repaired as the environment repairs it."""
        obs, _ = observation(view, self.max_tracks)
        selected, _ = to_selection(self.agent(obs), view.available, view.capacity, self.action)
        return selected


def _takes_none(method: Any) -> bool:
    try:
        inspect.signature(method).bind()
    except TypeError:
        return False
    except ValueError:
        return True
    return True


#: Names of the per-node features of :func:`node_features`.
FEATURES = (
    "available",
    "visible_age",
    "unknown_age",
    "n_visible",
    "n_unknown",
    "precision",
    "bias",
)


def node_features(obs: Observation) -> FloatArray:
    """(M, len(FEATURES)) per-node features of an observation, each of order 1.

    For node k: whether it is available; the summed age of the tracks it sees, and of those
    it may see (UNKNOWN), over the mean age; the fraction of tracks it sees and may see; its
    mean reported precision 1/(1 + variance) over the tracks it sees; and 1.
    """
    vis = obs["visibility"]
    ages = obs["ages"]
    n = max(int(np.count_nonzero(obs["track_mask"])), 1)
    scale = max(float(ages.sum()) / n, 1.0)
    seen = vis == VISIBLE
    unknown = (vis == 0) & (obs["track_mask"] == 1)
    n_seen = seen.sum(axis=1)
    out = np.empty((vis.shape[0], len(FEATURES)))
    out[:, 0] = obs["available"]
    out[:, 1] = (seen @ ages) / (scale * n)
    out[:, 2] = (unknown @ ages) / (scale * n)
    out[:, 3] = n_seen / n
    out[:, 4] = unknown.sum(axis=1) / n
    prec = np.where(seen, 1.0 / (1.0 + obs["variances"]), 0.0).sum(axis=1)
    out[:, 5] = prec / np.maximum(n_seen, 1)
    out[:, 6] = 1.0
    return out


class LinearAgent:
    """A linear score over :func:`node_features`: an agent for ``action="scores"``.

    Picklable, deterministic, and the same for any number of nodes.
    """

    def __init__(self, weights: npt.ArrayLike) -> None:
        w = np.asarray(weights, dtype=np.float64)
        if w.shape != (len(FEATURES),):
            raise ConfigError(f"weights: expected {len(FEATURES)} numbers, got shape {w.shape}")
        self.weights = w

    def __repr__(self) -> str:
        return f"LinearAgent({np.round(self.weights, 4).tolist()})"

    def __call__(self, obs: Observation) -> FloatArray:
        """The (M,) node scores of ``obs``."""
        return node_features(obs) @ self.weights
