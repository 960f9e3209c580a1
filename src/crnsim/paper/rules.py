"""The machinery of the claim verdicts: verdict names, thresholds, and comparisons.

Thresholds of the verdict rules are module constants, so a reader can see, and a test can
vary, what "very slightly", "much worse", "near one" and "several" mean here. The claim
modules (:mod:`crnsim.paper.claims_tracking`, :mod:`crnsim.paper.claims_age`) read them
from this module at call time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final, Literal

import numpy as np
import pandas as pd

from crnsim.tables import t975

Verdict = Literal["holds", "partly", "does not hold", "not tested"]

HOLDS: Final = "holds"
PARTLY: Final = "partly"
FAILS: Final = "does not hold"
UNTESTED: Final = "not tested"
VERDICTS: Final = (HOLDS, PARTLY, FAILS, UNTESTED)

#: Columns of the table :func:`evaluate_claims` returns.
COLUMNS: Final = ("figure", "claim", "measured", "verdict")

#: "Very slightly reduced": the ECDF drops by less than this (percentage points) everywhere.
VERY_SLIGHT_PP = 5.0
#: A drop under this (pp) everywhere is still "slight" (verdict "partly" for "very slightly").
SLIGHT_PP = 10.0
#: "Much worse": the ECDF drops by at least this (pp) at some threshold.
MUCH_WORSE_PP = 10.0
#: The paper's "10% − 15% more tracks ... for AoI over random", in percentage points.
AOI_GAIN_PP = (10.0, 15.0)
#: Thresholds whose mean ECDF value of the two compared curves lies in this range make the
#: "informative range" over which a mean gap is reported (the tails, where both curves sit at
#: 0 or 1, would dilute it).
INFORMATIVE_RANGE = (0.05, 0.95)
#: "High error cases": thresholds at which the random policy's ECDF is at least this.
HIGH_ERROR_FRACTION = 0.5
#: "An average age near one": time-averaged mean age at most this (update periods).
NEAR_ONE = 1.5
#: "An average age of several time steps": time-averaged mean age at least this.
SEVERAL = 2.0
#: "An accurate track": mean node position error at most this (m), the default innovation
#: threshold d_I, i.e. an error the node itself would not find surprising.
ACCURATE_M = 5.0
#: A flag within this many CPIs after a turn or retirement counts as raised for it (a_max).
FLAG_WINDOW_CPI = 10
#: A change of the true per-CPI displacement larger than this (m/CPI) is a turn.
TURN_TOL = 1e-6
#: The start-up window of Fig. 6 (update periods) and the spike criterion: the window's
#: maximum of missed tracks is at least SPIKE_RATIO × the steady-state mean (the mean over
#: the second half of the periods) and exceeds it by at least SPIKE_MIN targets.
SPIKE_WINDOW = 20
SPIKE_RATIO = 2.0
SPIKE_MIN = 1.0
#: Full-feedback missed tracks are "≈ the floor" when within this relative distance of it.
FLOOR_REL_TOL = 0.25
#: The policy of the capacity sweep ("AoI ... unless specified otherwise").
REFERENCE_POLICY = "aoi"
#: Capacities the paper names: reduced (10), low (5), minimal (2).
CAP_REDUCED, CAP_LOW, CAP_MIN = 10, 5, 2
#: Share of turns that must be flagged for "the node raises a flag" to hold (partly: half).
TURN_SHARE = 0.9


@dataclass(frozen=True)
class Claim:
    figure: str
    claim: str
    measured: str
    verdict: Verdict


def untested(figure: str, claim: str, why: str) -> Claim:
    return Claim(figure, claim, why, UNTESTED)


def has(df: pd.DataFrame | None, *cols: str) -> bool:
    return df is not None and not df.empty and set(cols) <= set(df.columns)


# --------------------------------------------------------------------------------------
# Helpers on the tables
# --------------------------------------------------------------------------------------


def paired(df: pd.DataFrame, col: str, a: object, b: object) -> pd.DataFrame | None:
    """ECDF rows of groups ``a`` and ``b`` aligned on threshold.

    Columns ``threshold``, ``f_a``, ``lo_a``, ``hi_a``, ``f_b``, ``lo_b``, ``hi_b`` and
    ``gap`` = 100 (f_a − f_b) in percentage points; ``None`` if a group is absent. Missing CI
    columns become NaN, so no comparison of intervals can succeed.
    """
    d = df.copy()
    for c in ("ci_low", "ci_high"):
        if c not in d.columns:
            d[c] = np.nan
    keep = ["threshold", "fraction", "ci_low", "ci_high"]
    sa = d.loc[d[col] == a, keep]
    sb = d.loc[d[col] == b, keep]
    if sa.empty or sb.empty:
        return None
    m = sa.merge(sb, on="threshold", suffixes=("_a", "_b")).sort_values("threshold")
    if m.empty:
        return None
    m = m.rename(
        columns={
            "fraction_a": "f_a",
            "fraction_b": "f_b",
            "ci_low_a": "lo_a",
            "ci_low_b": "lo_b",
            "ci_high_a": "hi_a",
            "ci_high_b": "hi_b",
        }
    ).reset_index(drop=True)
    m["gap"] = 100.0 * (m["f_a"] - m["f_b"])
    return m


def a_above(p: pd.DataFrame) -> pd.Series:
    """Thresholds where a's CI lies wholly above b's."""
    return p["lo_a"] > p["hi_b"]


def a_below(p: pd.DataFrame) -> pd.Series:
    """Thresholds where a's CI lies wholly below b's."""
    return p["hi_a"] < p["lo_b"]


def informative_mean_gap(p: pd.DataFrame) -> tuple[float, int]:
    mid = 0.5 * (p["f_a"] + p["f_b"])
    sel = (mid >= INFORMATIVE_RANGE[0]) & (mid <= INFORMATIVE_RANGE[1])
    g = p.loc[sel, "gap"] if sel.any() else p["gap"]
    return float(g.mean()), int(g.size)


def max_gap(p: pd.DataFrame) -> tuple[float, float, int]:
    """Largest gap (pp), its threshold (m) and row index."""
    i = int(p["gap"].to_numpy().argmax())
    return float(p["gap"].iloc[i]), float(p["threshold"].iloc[i]), i


def run_stats(
    runs: pd.DataFrame | None, value: str, reference: str = REFERENCE_POLICY
) -> pd.DataFrame | None:
    """Mean and 95% t-interval across runs of ``value`` per capacity (of the ``reference``
    policy, the one swept over the capacities).

    Index ``capacity``; columns ``mean``, ``ci_low``, ``ci_high``, ``n``.
    """
    if not has(runs, "policy", "capacity", value):
        return None
    assert runs is not None
    r = runs[runs["policy"] == reference]
    if r.empty:
        return None
    g = r.groupby("capacity")[value]
    out = pd.DataFrame({"mean": g.mean(), "sd": g.std(ddof=1), "n": g.count()})
    half = np.array([t975(int(n)) for n in out["n"]]) * out["sd"] / np.sqrt(out["n"])
    out["ci_low"] = out["mean"] - half
    out["ci_high"] = out["mean"] + half
    return out[["mean", "ci_low", "ci_high", "n"]]


def curve_stats(df: pd.DataFrame | None, value: str) -> pd.DataFrame | None:
    """Time average of a per-period curve per capacity, without a CI (NaN)."""
    if not has(df, "capacity", value):
        return None
    assert df is not None
    g = df.groupby("capacity")[value]
    out = pd.DataFrame({"mean": g.mean(), "n": 0})
    out["ci_low"] = np.nan
    out["ci_high"] = np.nan
    return out[["mean", "ci_low", "ci_high", "n"]]


def stats_source(
    runs: pd.DataFrame | None,
    run_col: str,
    curve: pd.DataFrame | None,
    curve_col: str,
    reference: str = REFERENCE_POLICY,
) -> tuple[pd.DataFrame | None, str]:
    s = run_stats(runs, run_col, reference)
    if s is not None:
        n = int(s["n"].min())
        return s, f"{reference}, ≥ {n} runs per capacity, mean [95% CI]"
    s = curve_stats(curve, curve_col)
    return s, "time average of the figure's curve (no across-run CI)"


def row(s: pd.DataFrame, key: int) -> pd.Series:
    r = s.loc[key]
    assert isinstance(r, pd.Series)
    return r


def fmt_ci(row: pd.Series) -> str:
    if math.isnan(row["ci_low"]):
        return f"{row['mean']:.2f}"
    return f"{row['mean']:.2f} [{row['ci_low']:.2f}, {row['ci_high']:.2f}]"


def spearman(x: Sequence[float], y: Sequence[float]) -> float:
    rx = pd.Series(x).rank().to_numpy(float)
    ry = pd.Series(y).rank().to_numpy(float)
    if np.ptp(rx) == 0 or np.ptp(ry) == 0:
        return math.nan
    return float(np.corrcoef(rx, ry)[0, 1])


def decreasing(s: pd.DataFrame, figure: str, claim: str, what: str, source: str) -> Claim:
    """Higher capacity → lower value.

    Holds if every step up in capacity lowers the mean with separate CIs; partly if the rank
    correlation with capacity is negative (but some step does not lower it, or CIs overlap);
    does not hold otherwise.
    """
    s = s.sort_index()
    if len(s) < 2:
        return untested(figure, claim, f"Needs {what} for at least two capacities.")
    caps = [int(c) for c in s.index]
    m, lo, hi = (s[c].to_numpy(float) for c in ("mean", "ci_low", "ci_high"))
    lower = m[1:] < m[:-1]
    separate = hi[1:] < lo[:-1]
    rho = spearman(caps, list(m))
    if lower.all() and separate.all():
        v: Verdict = HOLDS
    elif rho < 0:
        v = PARTLY
    else:
        v = FAILS
    per = ", ".join(f"C = {c}: {fmt_ci(s.iloc[i])}" for i, c in enumerate(caps))
    return Claim(
        figure,
        claim,
        f"{what.capitalize()} ({source}): {per}; Spearman ρ(C, {what}) = {rho:.2f}; "
        f"{int(lower.sum())} of {len(lower)} steps up in C lower it, {int(separate.sum())} "
        "with separate CIs. Holds if every step lowers it with separate CIs; partly if ρ < 0.",
        v,
    )


#: "At most N̄ p_o C": the measured mean may exceed the bound by this share (noise).
BOUND_TOL = 0.05


def mean_ci_row(values: np.ndarray) -> pd.Series:
    """``mean``, ``ci_low``, ``ci_high`` (95% t-interval across runs) and ``n`` of values."""
    v = np.asarray(values, dtype=float)
    n = int(np.isfinite(v).sum())
    mean = float(np.nanmean(v)) if n else math.nan
    half = t975(n) * float(np.nanstd(v, ddof=1)) / math.sqrt(n) if n > 1 else math.nan
    return pd.Series({"mean": mean, "ci_low": mean - half, "ci_high": mean + half, "n": n})


#: How every verdict is reached, in one sentence (shown above the table).
VERDICT_RULE = (
    "Every verdict is computed from the simulated data by the rule stated in its row; "
    "a claim with two parts gets one row per part."
)

#: The terms the verdicts use, defined once for the report.
TERMS: dict[str, str] = {
    "CPI": "coherent processing interval, the radar's time step; the scene and every node "
    "advance one CPI at a time.",
    "update period": "a CPI in which the fusion center (FC) polls C of the M nodes "
    "(probability P_u per CPI).",
    "ECDF": "the time-averaged share of the FC's active tracks whose position error is under "
    "a threshold (m), as a function of the threshold.",
    "pp (percentage points)": "the difference of two percentages: 100 × (F_a − F_b) of two "
    "ECDFs at the same threshold.",
    "95% CI": "the 95% confidence interval of a mean across runs (Student's t).",
    "CIs separate": "one curve's 95% interval lies wholly above (or below) the other's at "
    "that threshold: a difference unlikely to be noise.",
    "informative thresholds": f"the error thresholds at which the mean of the two compared "
    f"ECDFs lies between {INFORMATIVE_RANGE[0]:.0%} and {INFORMATIVE_RANGE[1]:.0%}; outside "
    "them both curves sit near 0% or 100% and their gap says nothing.",
    "age (Δ_j)": "update periods since the FC last heard about track j.",
    "peak age": "the age a track had just before an update reset it.",
    "missed target": "a live target the FC holds no track of.",
    "unobservable target": "a live target that no node can see; N̄(1 − p_o)^M is their "
    "expected number.",
    "full feedback": "C = M: the FC polls every node in every update period.",
    "flag (A_k)": "node k's signal that one of its CPIs was interesting: a track initiated, "
    "retired, or with an innovation ≥ d_I (m).",
    "d_I": "the innovation threshold (m) that makes a CPI interesting.",
    "large turn": "a turn with |Δv|·dt ≥ d_I: a change of velocity that moves the target "
    "at least d_I off its predicted position within one CPI.",
    "Spearman ρ": "the rank correlation of two quantities (−1: one falls as the other rises).",
}
