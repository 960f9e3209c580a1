"""What one traced run says about single tracks: turns, retirements and Fig. 1's track.

Every table here is computed from the per-CPI tables of one traced AoI run
(:func:`traced_run`): the ground truth, the nodes' measurements and their tracks.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from crnsim.paper.rules import FLAG_WINDOW_CPI
from crnsim.scenario import Scenario
from crnsim.simulation import simulate

#: Causes of a flag in Fig. 1, in legend order.
CAUSES = ("birth", "turn", "retirement", "innovation")


def traced_run(scenario: Scenario, seed: int, policy: Any = "aoi") -> dict[str, pd.DataFrame]:
    """The per-CPI tables of one run of ``policy`` (AoI; Figure 1 and the turn statistics
    use it)."""
    result = simulate(scenario, policy, seed=seed, trace=True)
    assert result.trace is not None
    return result.trace


def turns(truth: pd.DataFrame) -> pd.DataFrame:
    """Every turn of every target: ``target_id``, ``cpi`` (first CPI with the new velocity),
    ``dv`` (|Δv|, m/s)."""
    truth = truth.sort_values(["target_id", "cpi"], kind="stable")
    same = truth["target_id"].to_numpy()[1:] == truth["target_id"].to_numpy()[:-1]
    dvel = np.diff(truth[["vx", "vy"]].to_numpy(), axis=0)
    changed = same & (np.abs(dvel).max(axis=1) > 0)
    return pd.DataFrame(
        {
            "target_id": truth["target_id"].to_numpy()[1:][changed],
            "cpi": truth["cpi"].to_numpy()[1:][changed],
            "dv": np.hypot(dvel[changed, 0], dvel[changed, 1]),
        }
    )


def turn_flags(trace: dict[str, pd.DataFrame], scenario: Scenario) -> pd.DataFrame:
    """Whether each node flags each turn of a target it tracks, for all tracks of a run.

    A turn is a CPI c after whose scene step a target's velocity differs from the CPI
    before. It is counted for every node that measures the target in CPI c + 1, and it
    is *flagged* when that node's track of the target has an innovation ≥ d_I in one of
    CPIs c + 1 … c + FLAG_WINDOW_CPI. Returns one row per (turn, node): ``target_id``,
    ``node``, ``cpi``, ``dv`` (|Δv|, m/s), ``big`` (|Δv|·dt ≥ d_I: a turn the threshold
    can see in one CPI) and ``flagged``.
    """
    truth = trace["truth"]
    turned = turns(truth)
    meas = trace["measurements"][["cpi", "node", "target_id"]]
    seen = turned.assign(next_cpi=turned["cpi"] + 1).merge(
        meas.rename(columns={"cpi": "next_cpi"}), on=["target_id", "next_cpi"]
    )
    tracks = trace["node_tracks"]
    events = tracks[tracks["innovation"] >= scenario.flag_threshold]
    # One sorted key per large-innovation event, (node, target, cpi); a turn is flagged
    # when the first event of its (node, target) after CPI c comes within the window.
    n_ids = int(truth["target_id"].max()) + 1 if len(truth) else 1
    span = scenario.n_cpi + FLAG_WINDOW_CPI + 2

    def key(node: np.ndarray, target: np.ndarray, cpi: np.ndarray) -> np.ndarray:
        return (node.astype(np.int64) * n_ids + target) * span + cpi

    keys = np.sort(
        key(events["node"].to_numpy(), events["target_id"].to_numpy(), events["cpi"].to_numpy())
    )
    lo = key(seen["node"].to_numpy(), seen["target_id"].to_numpy(), seen["cpi"].to_numpy() + 1)
    first = np.searchsorted(keys, lo, side="left")
    nxt = keys[np.minimum(first, max(keys.size - 1, 0))] if keys.size else np.full(lo.size, -1)
    flagged = (first < keys.size) & (nxt < lo + FLAG_WINDOW_CPI)
    return pd.DataFrame(
        {
            "target_id": seen["target_id"].to_numpy(),
            "node": seen["node"].to_numpy(),
            "cpi": seen["cpi"].to_numpy(),
            "dv": seen["dv"].to_numpy(),
            "big": seen["dv"].to_numpy() * scenario.dt >= scenario.flag_threshold,
            "flagged": flagged,
        }
    )


def retirements(trace: dict[str, pd.DataFrame], scenario: Scenario) -> pd.DataFrame:
    """When each node drops its track of a target that retired, for all tracks of a run.

    One row per (node, target) whose target retired at least τ + 1 CPIs before the run's
    end while the node held a track of it: ``node``, ``target_id``, ``last_cpi`` (the
    target's last CPI), ``dropped`` (the CPI the node retired its track: one after the
    track's last row) and ``delay`` = dropped − last_cpi (CPIs).
    """
    truth, tracks = trace["truth"], trace["node_tracks"]
    last = truth.groupby("target_id")["cpi"].max()
    gone = last[last < scenario.n_cpi - 1 - scenario.track_timeout - 1]
    ends = tracks.groupby(["node", "target_id"], as_index=False)["cpi"].max()
    ends = ends[ends["target_id"].isin(gone.index)]
    held = tracks.merge(
        gone.rename("last_cpi").reset_index(),
        left_on=["target_id", "cpi"],
        right_on=["target_id", "last_cpi"],
    )[["node", "target_id", "last_cpi"]]
    out = held.merge(ends, on=["node", "target_id"])
    out["dropped"] = out["cpi"] + 1
    out["delay"] = out["dropped"] - out["last_cpi"]
    return out[["node", "target_id", "last_cpi", "dropped", "delay"]].reset_index(drop=True)


#: CPIs a chosen turn of Fig. 1 keeps from the target's birth and end, so its flag stands
#: apart from the birth and retirement markers.
TURN_MARGIN_CPI = 30


def _pick(
    scenario: Scenario, trace: dict[str, pd.DataFrame], flagged_turns: pd.DataFrame
) -> tuple[int, int, float, str]:
    """The (node, target) of Fig. 1, its σ_kj, and why it was chosen.

    Candidates are pairs in which the node flags a large turn (|Δv|·dt ≥ d_I) at least
    TURN_MARGIN_CPI CPIs from the target's birth and end, of a target that lives at least
    60 CPIs and retires within the run. Among them: first those whose node flags every turn
    of the target it saw, then the fewest unflagged turns, then the lowest σ_kj ("relatively
    low variance"). Failing that, any pair with a flagged turn; failing that, the lowest σ_kj.
    """
    truth, meas = trace["truth"], trace["measurements"]
    life = truth.groupby("target_id")["cpi"].agg(["min", "max", "size"])
    var = meas.drop_duplicates(["node", "target_id"])[["node", "target_id", "variance"]]
    ft = flagged_turns.merge(life, left_on="target_id", right_index=True)
    clear = (
        ft["flagged"]
        & ft["big"]
        & (ft["cpi"] - ft["min"] >= TURN_MARGIN_CPI)
        & (ft["max"] - ft["cpi"] >= TURN_MARGIN_CPI)
        & (ft["size"] >= 60)
        & (ft["max"] < scenario.n_cpi - 15)
    )
    per_pair = (
        ft.assign(clear=clear, missed=~ft["flagged"])
        .groupby(["node", "target_id"], as_index=False)[["clear", "missed"]]
        .sum()
        .merge(var, on=["node", "target_id"])
    )
    good = per_pair[per_pair["clear"] > 0].sort_values(["missed", "variance", "target_id", "node"])
    if len(good):
        best = good.iloc[0]
        why = (
            "its node flags every turn it sees, a large one among them, and the target retires"
            if best["missed"] == 0
            else f"its node flags a large turn ({int(best['missed'])} smaller ones unflagged)"
        )
        return int(best["node"]), int(best["target_id"]), float(best["variance"]), why
    hits = ft[ft["flagged"]].drop_duplicates(["node", "target_id"]).merge(var)
    for cands, why in ((hits, "its node flags a turn"), (var, "lowest σ_kj, no flagged turn")):
        if len(cands):
            best = cands.sort_values(["variance", "target_id", "node"]).iloc[0]
            return int(best["node"]), int(best["target_id"]), float(best["variance"]), why
    raise ValueError("no node measured any target in the traced run")


def single_track(
    scenario: Scenario, seed: int, trace: dict[str, pd.DataFrame] | None = None
) -> tuple[pd.DataFrame, dict[str, Any]]:  # the traced run is run 0 of the grid
    """Figure 1's data: one node's track of one target whose turn the node flags.

    The pair is chosen from the data (:func:`_pick`), never by hand. Returns rows ``cpi``,
    ``x_true``, ``y_true``, ``x_est``, ``y_est`` (NaN where the node holds no track),
    ``turn`` (the target's first CPI with a new velocity), ``flag`` (an interesting CPI of
    this track) and ``cause`` (for flags: ``"birth"``, the track's initiation; ``"turn"``,
    an innovation ≥ d_I within FLAG_WINDOW_CPI CPIs after a turn; ``"retirement"``, the
    node's last CPI with the track before it drops it; ``"innovation"``, any other
    innovation ≥ d_I), and the choice made.
    """
    trace = trace if trace is not None else traced_run(scenario, seed)
    truth, tracks = trace["truth"], trace["node_tracks"]
    node, target, variance, why = _pick(scenario, trace, turn_flags(trace, scenario))
    est = tracks[(tracks["node"] == node) & (tracks["target_id"] == target)]
    tru = truth[truth["target_id"] == target]
    df = (
        est[["cpi", "x", "y", "innovation"]]
        .merge(tru[["cpi", "x", "y"]], on="cpi", how="outer", suffixes=("_est", "_true"))
        .sort_values("cpi", ignore_index=True)
    )
    cpi = df["cpi"].to_numpy()
    turn_cpis = turns(tru)["cpi"].to_numpy()
    df["turn"] = np.isin(cpi, turn_cpis)
    has_est = df["x_est"].notna().to_numpy()
    cause = np.full(len(df), "", dtype=object)
    big = (df["innovation"] >= scenario.flag_threshold).to_numpy()
    after_turn = np.array(
        [bool(((c - turn_cpis >= 1) & (c - turn_cpis <= FLAG_WINDOW_CPI)).any()) for c in cpi]
    )
    cause[big] = "innovation"
    cause[big & after_turn] = "turn"
    if has_est.any():
        cause[int(np.flatnonzero(has_est)[0])] = "birth"
        if int(tru["cpi"].max()) < scenario.n_cpi - 1:  # retired: the node drops the track
            cause[int(np.flatnonzero(has_est)[-1])] = "retirement"
    df["flag"] = cause != ""
    df["cause"] = cause
    info = {
        "target_id": target,
        "node": node,
        "variance": variance,
        "seed": seed,
        "chosen": why,
        "run": 0,
    }
    cols = ["cpi", "x_true", "y_true", "x_est", "y_est", "turn", "flag", "cause"]
    return df[cols], info
