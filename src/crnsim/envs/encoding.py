"""The environment's observations and actions, plain numpy: what the fusion center shows an
agent, and how an agent's action becomes the C polled nodes.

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

from typing import Any

import numpy as np
import numpy.typing as npt

from crnsim.engine.jit import njit
from crnsim.errors import ConfigError
from crnsim.policies.base import VISIBLE, View, make_view
from crnsim.scenario import Scenario

IntArray = npt.NDArray[np.intp]
FloatArray = npt.NDArray[np.float64]
Observation = dict[str, np.ndarray]

#: Accepted ``action`` arguments: exactly C ones of M, or M scores of which the C highest win.
ACTIONS = ("multi-binary", "scores")
#: Default ``max_tracks`` (observation padding).
MAX_TRACKS = 64
#: Largest ``max_tracks``: far above any scenario's live targets, and bounded so that an
#: observation's size is checked before it is allocated (its memory by
#: :func:`observation_bytes`).
MAX_TRACKS_LIMIT = 100_000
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
    """``max_tracks`` as an int in [1, MAX_TRACKS_LIMIT]; else a one-line ConfigError."""
    if (
        isinstance(value, bool)
        or not isinstance(value, int | np.integer)
        or not 1 <= value <= MAX_TRACKS_LIMIT
    ):
        raise ConfigError(
            f"max_tracks: expected an integer from 1 to {MAX_TRACKS_LIMIT}, got {value!r}"
        )
    return int(value)


def observation_bytes(n_nodes: int, max_tracks: int) -> float:
    """Bytes of one observation: (M, T) visibility and variances, (T,) ages, mask and track
    variances, (M,) availability."""
    return float(n_nodes * max_tracks * 9 + max_tracks * 17 + n_nodes + 64)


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
    observation order and ``cpi`` is −1 (no built-in policy reads either). It holds no
    positions either: a policy that needs them (``aoi:weight=range``) is refused by
    :class:`~crnsim.envs.agents.PolicyAgent`.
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
