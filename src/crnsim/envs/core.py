"""What the environment is made of, without Gymnasium: observations, actions, rewards and the
wrappers between policies and agents.

Everything here is plain numpy, so a learned agent runs through :func:`crnsim.simulate`,
sweeps and ``crnsim compare`` (as an :class:`AgentPolicy`) on a core install; only
:class:`~crnsim.envs.NodeSelectionEnv` needs ``crnsim[rl]``.

The observation of an update period (:func:`observation`) is a dict of arrays, what the fusion
center knows and nothing more, with J active tracks padded (or cut) to ``max_tracks`` columns:

============== =============== ======= ===========================================
key            shape           dtype   value; padding (columns J … max_tracks−1)
============== =============== ======= ===========================================
ages           (max_tracks,)   float64 Δ_j[t − 1] of each active track; 0
visibility     (M, max_tracks) int8    1 VISIBLE, 0 UNKNOWN, −1 NOT_VISIBLE; 0
variances      (M, max_tracks) float64 reported variance where VISIBLE, else 0; 0
track_mask     (max_tracks,)   int8    1 for an active track; 0
track_variance (max_tracks,)   float64 s_j, variance of the FC's fused estimate; 0
available      (M,)            int8    1 if node k's flag A_k is raised
capacity       (1,)            int64   C, the number of nodes polled
t              (1,)            int64   the update period number, 1, 2, …
============== =============== ======= ===========================================

Tracks are in the FC's order (ascending id, the longest-standing first). Beyond
``max_tracks`` active tracks, the newest ones are left out of the observation (the FC still
fuses them, and the reward still counts them); the step's ``info["tracks_dropped"]`` says how
many were, and the environment warns the first time it happens.
"""

from __future__ import annotations

import inspect
from typing import Any

import numpy as np
import numpy.typing as npt

from crnsim.engine.jit import njit
from crnsim.errors import ConfigError
from crnsim.gospa import gospa_parts
from crnsim.policies.base import VISIBLE, Reports, View, make_view
from crnsim.policies.registry import label, resolve
from crnsim.scenario import Scenario

IntArray = npt.NDArray[np.intp]
FloatArray = npt.NDArray[np.float64]
Observation = dict[str, np.ndarray]

#: Accepted ``action`` arguments: exactly C ones of M, or M scores of which the C highest win.
ACTIONS = ("multi-binary", "scores")
#: Accepted ``reward`` arguments: minus the period's GOSPA, mean error or mean age.
REWARDS = ("gospa", "error", "age")
#: Default ``max_tracks`` (observation padding).
MAX_TRACKS = 64
#: The id :func:`gymnasium.make` knows the environment by (after ``import crnsim``).
ENV_ID = "crnsim/NodeSelection-v0"
#: The observation's keys, in order.
KEYS = (
    "ages",
    "visibility",
    "variances",
    "track_mask",
    "track_variance",
    "available",
    "capacity",
    "t",
)


def check_choice(value: Any, name: str, choices: tuple[str, ...]) -> str:
    """``value`` if it is one of ``choices``; else a one-line ConfigError naming ``name``."""
    if not isinstance(value, str) or value not in choices:
        raise ConfigError(f"{name}: expected one of {', '.join(choices)}, got {value!r}")
    return value


def check_max_tracks(value: Any) -> int:
    """``max_tracks`` as an int ≥ 1; else a one-line ConfigError naming it."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ConfigError(f"max_tracks: expected an integer >= 1, got {value!r}")
    return int(value)


def check_scenario(value: Any) -> Scenario:
    """``value`` if it is a Scenario (None gives the paper's); else a one-line ConfigError."""
    if value is None:
        return Scenario()
    if not isinstance(value, Scenario):
        raise ConfigError(f"scenario: expected a crnsim.Scenario, got {type(value).__name__}")
    return value


# ---------------------------------------------------------------------------------------------
# Observations


@njit
def _padded(
    ages: FloatArray,
    vis: npt.NDArray[np.int8],
    var: FloatArray,
    s: FloatArray,
    max_tracks: int,
) -> tuple[FloatArray, npt.NDArray[np.int8], FloatArray, npt.NDArray[np.int8], FloatArray]:
    """Fresh ages, visibility, variances, track mask and track variances, padded or cut to
    ``max_tracks``."""
    m = vis.shape[0]
    j = min(ages.shape[0], max_tracks)
    ages_o = np.zeros(max_tracks)
    vis_o = np.zeros((m, max_tracks), dtype=np.int8)
    var_o = np.zeros((m, max_tracks))
    mask = np.zeros(max_tracks, dtype=np.int8)
    s_o = np.zeros(max_tracks)
    for b in range(j):
        ages_o[b] = ages[b]
        mask[b] = 1
        s_o[b] = s[b]
    for k in range(m):
        for b in range(j):
            v = vis[k, b]
            vis_o[k, b] = v
            if v == 1:  # VISIBLE
                var_o[k, b] = var[k, b]
    return ages_o, vis_o, var_o, mask, s_o


def observation(view: View, max_tracks: int) -> tuple[Observation, int]:
    """The observation of ``view`` (see the module doc) and how many tracks it leaves out."""
    ages, vis, var, mask, s = _padded(
        np.ascontiguousarray(view.ages, dtype=np.float64),
        np.ascontiguousarray(view.visibility, dtype=np.int8),
        np.ascontiguousarray(view.variances, dtype=np.float64),
        np.ascontiguousarray(view.track_variance, dtype=np.float64),
        max_tracks,
    )
    obs = {
        "ages": ages,
        "visibility": vis,
        "variances": var,
        "track_mask": mask,
        "track_variance": s,
        "available": view.available.astype(np.int8),
        "capacity": np.array([view.capacity], dtype=np.int64),
        "t": np.array([view.t], dtype=np.int64),
    }
    return obs, max(view.n_tracks - max_tracks, 0)


def view_from(obs: Observation, scenario: Scenario) -> View:
    """The :class:`View` an observation shows, for a crnsim policy.

    The observation holds no track ids and no CPI: the tracks are numbered 0 … J−1 in their
    observation order and ``cpi`` is −1 (no built-in policy reads either).
    """
    j = int(np.count_nonzero(obs["track_mask"]))
    vis = np.array(obs["visibility"][:, :j], dtype=np.int8)
    var = np.where(vis == VISIBLE, np.asarray(obs["variances"][:, :j], dtype=np.float64), np.nan)
    return make_view(
        t=int(obs["t"][0]),
        cpi=-1,
        capacity=int(obs["capacity"][0]),
        available=np.asarray(obs["available"]).astype(bool),
        track_ids=np.arange(j, dtype=np.intp),
        ages=np.array(obs["ages"][:j], dtype=np.float64),
        visibility=vis,
        variances=var,
        scenario=scenario,
        track_variance=np.array(obs["track_variance"][:j], dtype=np.float64),
    )


# ---------------------------------------------------------------------------------------------
# Actions


def to_selection(
    action: Any, available: npt.ArrayLike, capacity: int, kind: str
) -> tuple[IntArray, bool]:
    """The C polled nodes an action names, and whether it had to be repaired.

    ``multi-binary``: an (M,) array of 0/1 (or bool). Exactly C ones poll those nodes, in
    ascending index order. Any other count is repaired deterministically: the nodes are ranked
    chosen first, then available, then by lower index, and the C first are polled (so extra
    ones drop the unavailable and higher-index chosen nodes; missing ones are filled with
    available, then lower-index, unchosen nodes).

    ``scores``: an (M,) array of finite reals; the C highest are polled, highest first, ties
    broken by availability, then lower index. Only the order matters, so scores outside the
    space's [−1, 1] are accepted as they are. Never repaired.

    Raises
    ------
    ValueError
        An action of the wrong shape or type, a multi-binary value other than 0 or 1, a
        non-finite score.
    """
    avail = np.ascontiguousarray(available, dtype=np.bool_)
    m = avail.shape[0]
    a = np.asarray(action)
    if a.shape != (m,):
        raise ValueError(f"action: expected shape ({m},), got {a.shape}")
    if a.dtype.kind not in "biuf":
        raise ValueError(f"action: expected numbers, got dtype {a.dtype}")
    out = np.empty(capacity, dtype=np.intp)
    code = _select(a.astype(np.float64), avail, kind == "scores", out)
    if code < 0:
        raise ValueError(
            "action: scores must be finite"
            if kind == "scores"
            else "action: a multi-binary action holds only 0 and 1"
        )
    return out, bool(code)


@njit
def _select(a: FloatArray, avail: npt.NDArray[np.bool_], scores: bool, out: IntArray) -> int:
    """Fill ``out`` by :func:`to_selection`'s rule; 1 if repaired, 0 if not, −1 if invalid.

    Nodes are ranked by (key descending, available first, lower index): the key is the score,
    or for a multi-binary action whether the node is chosen.
    """
    m = a.shape[0]
    n_chosen = 0
    for k in range(m):
        v = a[k]
        if scores:
            if not np.isfinite(v):
                return -1
        elif v != 0.0 and v != 1.0:
            return -1
        elif v == 1.0:
            n_chosen += 1
    capacity = out.shape[0]
    if not scores and n_chosen == capacity:
        c = 0
        for k in range(m):
            if a[k] == 1.0:
                out[c] = k
                c += 1
        return 0
    taken = np.zeros(m, dtype=np.bool_)
    for c in range(capacity):
        best = -1
        for k in range(m):
            if taken[k]:
                continue
            if best < 0 or a[k] > a[best] or (a[k] == a[best] and avail[k] and not avail[best]):
                best = k
        taken[best] = True
        out[c] = best
    return 0 if scores else 1


def to_action(selection: npt.ArrayLike, n_nodes: int, kind: str) -> np.ndarray:
    """The action that polls ``selection`` (C distinct nodes); for ``scores``, in its order.

    ``multi-binary`` loses the order (the environment polls chosen nodes in index order);
    ``scores`` keeps it: the r-th node of the selection scores 1 − r/C, the others −1.
    """
    sel = np.asarray(selection, dtype=np.intp)
    if kind == "scores":
        scores = np.full(n_nodes, -1.0, dtype=np.float32)
        scores[sel] = 1.0 - np.arange(sel.size) / max(sel.size, 1)
        return scores
    out = np.zeros(n_nodes, dtype=np.int8)
    out[sel] = 1
    return out


# ---------------------------------------------------------------------------------------------
# Rewards: one update period's summary


@njit
def period_summary(
    cpi: int,
    ids: IntArray,
    ages: FloatArray,
    pos: FloatArray,
    by_first: IntArray,
    first: IntArray,
    last: IntArray,
    rows_start: IntArray,
    position: FloatArray,
    c: float,
    p: float,
    out: FloatArray,
) -> None:  # pragma: no cover - compiled
    """One update period's gospa, localisation, missed, false, mean_error, mean_age into
    ``out`` (6,), reduced exactly as the periods table reduces them.

    The live targets are taken in :func:`crnsim.gospa.gospa_per_period`'s order (by first
    CPI, stably: ``by_first``) and scored by the same :func:`~crnsim.gospa.gospa_parts`; the
    means are sums in track order, as ``np.bincount`` sums them in ``build_tables``.
    """
    n_live = 0
    for a in range(by_first.shape[0]):
        j = by_first[a]
        if first[j] <= cpi and last[j] >= cpi:
            n_live += 1
    x = np.empty((n_live, 2))
    b = 0
    for a in range(by_first.shape[0]):
        j = by_first[a]
        if first[j] <= cpi and last[j] >= cpi:
            row = rows_start[j] + cpi - first[j]
            x[b, 0] = position[row, 0]
            x[b, 1] = position[row, 1]
            b += 1
    loc, missed, false, _ = gospa_parts(x, pos, c, p)
    out[0] = (loc + missed + false) ** (1.0 / p)
    out[1] = loc
    out[2] = missed
    out[3] = false
    total, n_err = 0.0, 0
    for a in range(ids.shape[0]):
        j = ids[a]
        if first[j] <= cpi and cpi <= last[j]:
            row = rows_start[j] + (cpi - first[j])
            dx = pos[a, 0] - position[row, 0]
            dy = pos[a, 1] - position[row, 1]
            total += np.sqrt(dx * dx + dy * dy)
            n_err += 1
    out[4] = total / n_err if n_err else np.nan
    age = 0.0
    for a in range(ages.shape[0]):
        age += ages[a]
    out[5] = age / ages.shape[0] if ages.shape[0] else np.nan


class PeriodScorer:
    """The summary of one update period of an episode, as the periods table has it
    (:func:`period_summary`; a test checks every value against the table, bit for bit)."""

    def __init__(self, episode: Any) -> None:
        self.episode = episode
        truth = episode.truth
        self.first = np.ascontiguousarray(truth.first, dtype=np.intp)
        self.last = np.ascontiguousarray(truth.last, dtype=np.intp)
        self.rows_start = np.ascontiguousarray(truth.rows_start, dtype=np.intp)
        self.position = np.ascontiguousarray(truth.position, dtype=np.float64)
        self.by_first = np.argsort(self.first, kind="mergesort").astype(np.intp)
        self.cpis = episode.stage.update_cpis
        sc = episode.scenario
        self.c, self.p = float(sc.gospa_cutoff), float(sc.gospa_order)
        self._out = np.zeros(6)

    def __call__(self, i: int) -> dict[str, Any]:
        """Period ``i`` (0-based): t, cpi, n_tracks, gospa and its parts, mean_error,
        mean_age (NaN without a track on a live target, or without a track)."""
        ids, ages, pos = self.episode.period_tracks(i)
        cpi = int(self.cpis[i])
        out = self._out
        period_summary(
            cpi, ids, ages, pos, self.by_first, self.first, self.last, self.rows_start,
            self.position, self.c, self.p, out,
        )  # fmt: skip
        return {
            "t": i + 1,
            "cpi": cpi,
            "n_tracks": int(ids.shape[0]),
            "gospa": float(out[0]),
            "gospa_localisation": float(out[1]),
            "gospa_missed": float(out[2]),
            "gospa_false": float(out[3]),
            "mean_error": float(out[4]),
            "mean_age": float(out[5]),
        }


#: The summary key each ``reward`` negates.
REWARD_KEY = {"gospa": "gospa", "error": "mean_error", "age": "mean_age"}


def reward_of(summary: dict[str, Any], reward: str) -> float:
    """Minus the summary's value for ``reward``; 0 where it is undefined (NaN: no track)."""
    value = summary[REWARD_KEY[reward]]
    return 0.0 if value != value else -value


class StepReports(Reports):
    """A period's :class:`~crnsim.policies.Reports` that compares by value (two steps of the
    same seed and actions give equal ``info``, as Gymnasium's checker requires)."""

    __hash__ = None  # type: ignore[assignment]

    @classmethod
    def of(cls, reports: Reports) -> StepReports:
        """The same reports, comparable by value."""
        return cls(
            reports.t,
            reports.selected,
            reports.node,
            reports.track_id,
            reports.variance,
            reports.n_tracks,
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Reports):
            return NotImplemented
        return (
            self.t == other.t
            and self.n_tracks == other.n_tracks
            and all(
                np.array_equal(getattr(self, k), getattr(other, k))
                for k in ("selected", "node", "track_id", "variance")
            )
        )


# ---------------------------------------------------------------------------------------------
# Wrappers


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


# ---------------------------------------------------------------------------------------------
# A small learnable agent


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
