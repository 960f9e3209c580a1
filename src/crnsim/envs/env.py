"""The Gymnasium environment: one step is one update period of a crnsim run."""

from __future__ import annotations

import warnings
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from crnsim.engine.episode import Episode
from crnsim.envs.encoding import (
    ACTIONS,
    MAX_TRACKS,
    Observation,
    check_choice,
    check_max_tracks,
    check_scenario,
    observation,
    observation_bytes,
    to_selection,
)
from crnsim.envs.rewards import REWARDS, PeriodScorer, StepReports, reward_of
from crnsim.limits import check_memory
from crnsim.policies.base import View
from crnsim.scenario import Scenario


class NodeSelectionEnv(gym.Env[Observation, np.ndarray]):
    """Choose which C of the M radar nodes the fusion center hears, one update period a step.

    Between two steps the network runs on to the next update period (the CPIs without an
    update are not steps). The observation is what the fusion center knows (see
    :mod:`crnsim.envs.encoding` for its keys, padding and what happens beyond ``max_tracks``); the
    action names the nodes to poll; the reward is minus the period's GOSPA (or mean error, or
    mean age), exactly the value ``simulate``'s periods table records for it.

    Parameters
    ----------
    scenario : Scenario, optional
        The network; the paper's (``Scenario()``) by default. Its ``n_cpi`` fixes the length
        of an episode.
    max_tracks : int
        Track columns of the observation (default 64).
    reward : {"gospa", "error", "age"}
        Minus the period's GOSPA (default), mean track error, or mean track age. A period
        without a track (age) or without a track on a live target (error) scores 0.
    action : {"multi-binary", "scores"}
        ``MultiBinary(M)``, repaired deterministically when it does not hold exactly C ones,
        or ``Box(-1, 1, (M,))`` scores of which the C highest are polled
        (:func:`crnsim.envs.encoding.to_selection`).

    Notes
    -----
    ``terminated`` is never set; ``truncated`` is set by the step that applies the run's last
    update period, whose observation repeats the previous one (the run has no next period).
    ``reset(seed=s)`` runs the episode ``crnsim.simulate(scenario, seed=s)`` runs; a reset
    without a seed draws the next episode's seed from the environment's generator.
    The step's ``info`` is the period's summary (as in the periods table: t, cpi, n_tracks,
    gospa and its parts, mean_error, mean_age), with ``n_reports``, ``selected`` (C,),
    ``repaired``, ``tracks_dropped`` and ``reports`` (the :class:`crnsim.policies.Reports`
    a learning policy observes).
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 - Gymnasium's convention

    def __init__(
        self,
        scenario: Scenario | None = None,
        max_tracks: int = MAX_TRACKS,
        reward: str = "gospa",
        action: str = "multi-binary",
    ) -> None:
        sc = check_scenario(scenario)
        self.max_tracks = check_max_tracks(max_tracks)
        self.reward = check_choice(reward, "reward", REWARDS)
        self.action = check_choice(action, "action", ACTIONS)
        self.scenario = sc
        m = sc.n_nodes
        # The episode's run, and the observations: the one held, the one made and its parts.
        check_memory(
            sc,
            what="NodeSelectionEnv's episode",
            extra=4 * observation_bytes(m, self.max_tracks),
        )
        self.n_nodes, self.capacity = m, min(sc.capacity, m)
        t = self.max_tracks
        self.observation_space = spaces.Dict(  # type: ignore[assignment]
            {
                "ages": spaces.Box(0.0, np.inf, (t,), np.float64),
                "visibility": spaces.Box(-1, 1, (m, t), np.int8),
                "variances": spaces.Box(0.0, np.inf, (m, t), np.float64),
                "track_mask": spaces.MultiBinary(t),
                "track_variance": spaces.Box(0.0, np.inf, (t,), np.float64),
                "available": spaces.MultiBinary(m),
                "capacity": spaces.Box(0, m, (1,), np.int64),
                "t": spaces.Box(1, max(sc.n_cpi, 1), (1,), np.int64),
            }
        )
        self.action_space: spaces.Space[np.ndarray] = (
            spaces.MultiBinary(m)
            if self.action == "multi-binary"
            else spaces.Box(-1.0, 1.0, (m,), np.float32)
        )
        self.episode: Episode | None = None
        self.view: View | None = None
        self._obs: Observation | None = None
        self._done = False
        self._warned = False
        self._selections: list[np.ndarray] = []  # of this episode: replayed when unpickled

    def _observe(self, view: View) -> tuple[Observation, int]:
        obs, dropped = observation(view, self.max_tracks)
        if dropped and not self._warned:
            self._warned = True
            warnings.warn(
                f"NodeSelectionEnv: {view.n_tracks} active tracks exceed max_tracks="
                f"{self.max_tracks}; the newest are left out of the observation",
                RuntimeWarning,
                stacklevel=3,
            )
        return obs, dropped

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Observation, dict[str, Any]]:
        """Start the episode of ``seed`` (the run ``simulate(scenario, seed=seed)`` makes)."""
        super().reset(seed=seed)
        episode_seed = int(seed) if seed is not None else int(self.np_random.integers(2**63 - 1))
        self.episode = Episode(self.scenario, episode_seed)
        self.scorer = PeriodScorer(self.episode)
        self.view = self.episode.reset()
        self._done = False
        self._selections = []
        if self.view is None:  # a run without an update period: one empty, final step
            obs = self.observation_space.sample()
            for value in obs.values():
                value[...] = 0
            obs["t"][...], obs["capacity"][...] = 1, self.capacity
            self._obs, dropped, t, cpi, n = obs, 0, 0, -1, 0
        else:
            self._obs, dropped = self._observe(self.view)
            t, cpi, n = self.view.t, self.view.cpi, self.view.n_tracks
        info = {"seed": episode_seed, "t": t, "cpi": cpi, "n_tracks": n, "tracks_dropped": dropped}
        return self._obs, info

    def step(self, action: np.ndarray) -> tuple[Observation, float, bool, bool, dict[str, Any]]:
        """Poll the nodes ``action`` names in this update period; run on to the next one."""
        ep, view = self.episode, self.view
        if ep is None or self._obs is None or self._done:
            raise RuntimeError("NodeSelectionEnv.step: call reset() first (the episode is over)")
        if view is None:  # the one step of a run without an update period
            self._done = True
            return self._obs, 0.0, False, True, {"tracks_dropped": 0}
        selected, repaired = to_selection(action, view.available, view.capacity, self.action)
        i = ep.period
        nxt = ep.step(selected)
        self._selections.append(np.array(selected, dtype=np.intp))
        info = self.scorer(i)
        reward = reward_of(info, self.reward)
        reports = ep.reports()
        info["n_reports"] = int(reports.node.shape[0]) if reports is not None else 0
        info["selected"] = selected
        info["repaired"] = repaired
        info["reports"] = StepReports.of(reports) if reports is not None else None
        self.view = nxt
        if nxt is None:
            info["tracks_dropped"] = 0
            self._done = True
            return self._obs, reward, False, True, info
        self._obs, info["tracks_dropped"] = self._observe(nxt)
        return self._obs, reward, False, False, info

    def __getstate__(self) -> dict[str, Any]:
        """What pickling and deep-copying keep: everything but the running episode, which
        counts by its seed and the selections made so far (the engine's generators cannot
        be pickled)."""
        state = self.__dict__.copy()
        for key in ("episode", "view", "scorer"):
            state.pop(key, None)
        state["_episode_seed"] = None if self.episode is None else self.episode.seed
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        """Replay the episode to the same period: the engine is deterministic, so the copy
        goes on exactly as the original would."""
        seed = state.pop("_episode_seed")
        self.__dict__.update(state)
        self.episode, self.view = None, None
        if seed is None:
            return
        self.episode = Episode(self.scenario, seed)
        self.scorer = PeriodScorer(self.episode)
        view = self.episode.reset()
        for selected in self._selections:
            view = self.episode.step(selected)
        self.view = view

    def action_masks(self) -> np.ndarray:
        """Which choices are allowed, in sb3-contrib's ``MaskablePPO`` layout.

        For ``multi-binary``, (2M,) bool: per node k, [may be 0, may be 1]. The model forbids
        no node (an unavailable node may be polled: it only counts less, α), so every entry
        is True; the exactly-C rule is kept by the repair, not by the mask. For ``scores``,
        (M,) True (masks do not apply to a Box).
        """
        n = 2 * self.n_nodes if self.action == "multi-binary" else self.n_nodes
        return np.ones(n, dtype=bool)
