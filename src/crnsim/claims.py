"""The Results section's claims, each checked against the reproduced data.

:func:`evaluate_claims` turns the figure tables (see :mod:`crnsim.figures`) and the per-run
summaries into one row per claim of the paper: the figure, the paper's words, what was
measured, and a verdict. A verdict is computed from the data by the rule stated in
:func:`evaluate_claims`; no outcome is written down in advance.

A note on the network size: the caption of the paper's Fig. 2 says "The simulated network
contains 20 radar nodes", while the Results text says "There are 15 radar nodes in the
network" and calls C = 15 full feedback. crnsim follows the text, M = 15; the caption's 20 is
taken for a typo, and :func:`evaluate_claims` lists it as a "not tested" row.

Thresholds of the verdict rules are module constants, so a reader can see, and a test can
vary, what "very slightly", "much worse", "near one" and "several" mean here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Final, Literal

import numpy as np
import pandas as pd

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


@dataclass(frozen=True)
class _Claim:
    figure: str
    claim: str
    measured: str
    verdict: Verdict


def _untested(figure: str, claim: str, why: str) -> _Claim:
    return _Claim(figure, claim, why, UNTESTED)


def _has(df: pd.DataFrame | None, *cols: str) -> bool:
    return df is not None and not df.empty and set(cols) <= set(df.columns)


# --------------------------------------------------------------------------------------
# Helpers on the tables
# --------------------------------------------------------------------------------------


def _paired(df: pd.DataFrame, col: str, a: object, b: object) -> pd.DataFrame | None:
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


def _a_above(p: pd.DataFrame) -> pd.Series:
    """Thresholds where a's CI lies wholly above b's."""
    return p["lo_a"] > p["hi_b"]


def _a_below(p: pd.DataFrame) -> pd.Series:
    """Thresholds where a's CI lies wholly below b's."""
    return p["hi_a"] < p["lo_b"]


def _informative_mean_gap(p: pd.DataFrame) -> tuple[float, int]:
    mid = 0.5 * (p["f_a"] + p["f_b"])
    sel = (mid >= INFORMATIVE_RANGE[0]) & (mid <= INFORMATIVE_RANGE[1])
    g = p.loc[sel, "gap"] if sel.any() else p["gap"]
    return float(g.mean()), int(g.size)


def _max_gap(p: pd.DataFrame) -> tuple[float, float, int]:
    """Largest gap (pp), its threshold (m) and row index."""
    i = int(p["gap"].to_numpy().argmax())
    return float(p["gap"].iloc[i]), float(p["threshold"].iloc[i]), i


def _t975(n: int) -> float:
    """The 97.5% quantile of Student's t with n − 1 degrees of freedom (NaN for n < 2)."""
    from scipy import stats  # deferred: scipy.stats is slow to import

    return float(stats.t.ppf(0.975, n - 1)) if n > 1 else math.nan


def _run_stats(runs: pd.DataFrame | None, value: str) -> pd.DataFrame | None:
    """Mean and 95% t-interval across runs of ``value`` per capacity (reference policy).

    Index ``capacity``; columns ``mean``, ``ci_low``, ``ci_high``, ``n``.
    """
    if not _has(runs, "policy", "capacity", value):
        return None
    assert runs is not None
    r = runs[runs["policy"] == REFERENCE_POLICY]
    if r.empty:
        return None
    g = r.groupby("capacity")[value]
    out = pd.DataFrame({"mean": g.mean(), "sd": g.std(ddof=1), "n": g.count()})
    half = np.array([_t975(int(n)) for n in out["n"]]) * out["sd"] / np.sqrt(out["n"])
    out["ci_low"] = out["mean"] - half
    out["ci_high"] = out["mean"] + half
    return out[["mean", "ci_low", "ci_high", "n"]]


def _curve_stats(df: pd.DataFrame | None, value: str) -> pd.DataFrame | None:
    """Time average of a per-period curve per capacity, without a CI (NaN)."""
    if not _has(df, "capacity", value):
        return None
    assert df is not None
    g = df.groupby("capacity")[value]
    out = pd.DataFrame({"mean": g.mean(), "n": 0})
    out["ci_low"] = np.nan
    out["ci_high"] = np.nan
    return out[["mean", "ci_low", "ci_high", "n"]]


def _stats_source(
    runs: pd.DataFrame | None, run_col: str, curve: pd.DataFrame | None, curve_col: str
) -> tuple[pd.DataFrame | None, str]:
    s = _run_stats(runs, run_col)
    if s is not None:
        n = int(s["n"].min())
        return s, f"across runs ({REFERENCE_POLICY}, ≥ {n} runs per capacity, 95% t-CI)"
    s = _curve_stats(curve, curve_col)
    return s, "time average of the figure's curve (no across-run CI)"


def _row(s: pd.DataFrame, key: int) -> pd.Series:
    r = s.loc[key]
    assert isinstance(r, pd.Series)
    return r


def _fmt_ci(row: pd.Series) -> str:
    if math.isnan(row["ci_low"]):
        return f"{row['mean']:.2f}"
    return f"{row['mean']:.2f} [{row['ci_low']:.2f}, {row['ci_high']:.2f}]"


def _spearman(x: Sequence[float], y: Sequence[float]) -> float:
    rx = pd.Series(x).rank().to_numpy(float)
    ry = pd.Series(y).rank().to_numpy(float)
    if np.ptp(rx) == 0 or np.ptp(ry) == 0:
        return math.nan
    return float(np.corrcoef(rx, ry)[0, 1])


# --------------------------------------------------------------------------------------
# Fig. 1
# --------------------------------------------------------------------------------------

F1 = "Fig. 1"


#: Share of turns that must be flagged for "the node raises a flag" to hold (partly: half).
TURN_SHARE = 0.9


def _turn_claims(df: pd.DataFrame | None) -> list[_Claim]:
    """The turn-flag claim over every track of a run (table of reproduce.turn_flags)."""
    claim = "the node raises a flag at a turn (counted over every track of run 0, not one)"
    if not _has(df, "flagged", "big", "dv"):
        return [_untested("Fig. 1", claim, "No turn table.")]
    assert df is not None
    n = len(df)
    if n == 0:
        return [_untested("Fig. 1", claim, "No turn was seen by a node in run 0.")]
    share = float(df["flagged"].mean())
    big = df[df["big"]]
    big_share = float(big["flagged"].mean()) if len(big) else float("nan")
    small = df[~df["big"]]
    small_share = float(small["flagged"].mean()) if len(small) else float("nan")
    measured = (
        f"{int(df['flagged'].sum())} of {n} (node, turn) pairs flagged within "
        f"{FLAG_WINDOW_CPI} CPIs ({share:.0%}): {big_share:.0%} of the {len(big)} turns with "
        f"|Δv|·dt ≥ d_I, {small_share:.0%} of the {len(small)} smaller ones. Holds if ≥ "
        f"{TURN_SHARE:.0%} of all are flagged; partly if ≥ {TURN_SHARE:.0%} of the large ones "
        "or half of all are."
    )
    if share >= TURN_SHARE:
        verdict: Verdict = HOLDS
    elif (len(big) and big_share >= TURN_SHARE) or share >= 0.5:
        verdict = PARTLY
    else:
        verdict = FAILS
    return [_Claim("Fig. 1", claim, measured, verdict)]


def _fig1_claims(df: pd.DataFrame | None) -> list[_Claim]:
    c_acc = "with low variance, the node is able to maintain an accurate track of the target"
    c_turn = "When the target changes velocity ... the node raises a flag"
    c_ret = "the node accurately observes when the target turns and retires"
    cols = ("cpi", "x_true", "y_true", "x_est", "y_est", "flag")
    if not _has(df, *cols):
        why = "No single-track table (fig1_single_track)."
        return [_untested(F1, c, why) for c in (c_acc, c_turn, c_ret)]
    assert df is not None
    d = df.sort_values("cpi").reset_index(drop=True)
    cpi = d["cpi"].to_numpy(np.int64)
    flag = d["flag"].fillna(False).to_numpy(bool)
    true = d[["x_true", "y_true"]].to_numpy(float)
    est = d[["x_est", "y_est"]].to_numpy(float)
    var = df.attrs.get("variance")
    var_txt = f" (σ² = {float(var):.3g} m²)" if var is not None else ""
    out: list[_Claim] = []

    both = np.isfinite(true).all(1) & np.isfinite(est).all(1)
    if not both.any():
        out.append(_untested(F1, c_acc, "The node never holds an estimate of the target."))
    else:
        err = np.hypot(*(est[both] - true[both]).T)
        mean, med = float(err.mean()), float(np.median(err))
        if mean <= ACCURATE_M:
            v: Verdict = HOLDS
        elif med <= ACCURATE_M:
            v = PARTLY
        else:
            v = FAILS
        out.append(
            _Claim(
                F1,
                c_acc,
                f"Node position error{var_txt} over {int(both.sum())} CPIs: mean {mean:.2f} m, "
                f"median {med:.2f} m, max {float(err.max()):.2f} m. Holds if the mean is "
                f"≤ {ACCURATE_M:g} m (partly if only the median is).",
                v,
            )
        )

    # Turns: the true displacement per CPI changes. A turn drawn in CPI n−1 first shows in
    # the move of CPI n, which is when the node's innovation can reveal it.
    alive = np.isfinite(true).all(1)
    idx = np.flatnonzero(alive)
    turns: list[int] = []
    if idx.size >= 3:
        step = np.diff(cpi[idx])
        vel = np.diff(true[idx], axis=0) / step[:, None]
        contiguous = (step[1:] == 1) & (step[:-1] == 1)
        change = np.linalg.norm(np.diff(vel, axis=0), axis=1) > TURN_TOL
        rows = idx[2:][change & contiguous]
        turns = [int(cpi[r]) for r in rows if np.isfinite(est[r]).all()]
    if not turns:
        out.append(_untested(F1, c_turn, "The target does not turn while the node tracks it."))
    else:
        hit = [bool(flag[(cpi >= n) & (cpi <= n + FLAG_WINDOW_CPI)].any()) for n in turns]
        frac = sum(hit) / len(hit)
        v = HOLDS if frac == 1.0 else PARTLY if frac >= 0.5 else FAILS
        out.append(
            _Claim(
                F1,
                c_turn,
                f"{sum(hit)} of {len(turns)} turns (CPIs {', '.join(map(str, turns))}) are "
                f"followed by a flag within {FLAG_WINDOW_CPI} CPIs. Holds if all are, partly if "
                "at least half.",
                v,
            )
        )

    if not alive.any():
        out.append(_untested(F1, c_ret, "No ground truth in the table."))
    else:
        last = int(cpi[idx[-1]])
        if cpi.max() <= last:
            out.append(
                _untested(
                    F1,
                    c_ret,
                    f"The table ends at the target's last CPI ({last}), so a retirement flag "
                    "cannot be seen.",
                )
            )
        else:
            win = (cpi >= last) & (cpi <= last + FLAG_WINDOW_CPI)
            hits = cpi[win & flag]
            out.append(
                _Claim(
                    F1,
                    c_ret,
                    f"The target's last CPI is {last}; flags within {FLAG_WINDOW_CPI} CPIs "
                    f"after it: {', '.join(map(str, hits)) or 'none'}. Holds if any.",
                    HOLDS if hits.size else FAILS,
                )
            )
    return out


# --------------------------------------------------------------------------------------
# Fig. 2
# --------------------------------------------------------------------------------------

F2 = "Fig. 2"


def _fig2_claims(
    df: pd.DataFrame | None, n_nodes: int, mean_targets: float, observe_prob: float
) -> list[_Claim]:
    c_slight = "reducing C by 33% to 10 results in very slightly reduced performance"
    c_much = "going down to C=5 results in much worse performance"
    c_two = "Reducing the capacity further to 2 nodes results in reduced performance"
    c_eight = "with C=2 nodes we can observe at most N * p_o * C = 8 targets per update"
    c_twenty = "The simulated network contains 20 radar nodes (caption)"
    out: list[_Claim] = []
    ok = _has(df, "capacity", "threshold", "fraction")

    def pair(a: int, b: int) -> pd.DataFrame | None:
        return _paired(df, "capacity", a, b) if ok and df is not None else None

    # Very slightly reduced: gap = F(C=M) − F(C=10).
    p = pair(n_nodes, CAP_REDUCED)
    if p is None:
        out.append(_untested(F2, c_slight, f"Needs ECDFs for C = {n_nodes} and C = 10."))
    else:
        mx, at, _ = _max_gap(p)
        mean, n = _informative_mean_gap(p)
        if mx < VERY_SLIGHT_PP and mean >= 0:
            v: Verdict = HOLDS
        elif mx < SLIGHT_PP:
            v = PARTLY
        else:
            v = FAILS
        out.append(
            _Claim(
                F2,
                c_slight,
                f"C = {n_nodes} minus C = 10: largest drop {mx:.1f} pp (at {at:g} m), mean "
                f"{mean:.1f} pp over {n} informative thresholds. Holds if the drop is "
                f"< {VERY_SLIGHT_PP:g} pp at every threshold and ≥ 0 on average; partly if "
                f"< {SLIGHT_PP:g} pp.",
                v,
            )
        )

    # Much worse: gap = F(C=M) − F(C=5).
    p = pair(n_nodes, CAP_LOW)
    if p is None:
        out.append(_untested(F2, c_much, f"Needs ECDFs for C = {n_nodes} and C = 5."))
    else:
        mx, at, i = _max_gap(p)
        above = _a_above(p)
        mean, n = _informative_mean_gap(p)
        if mx >= MUCH_WORSE_PP and bool(above.iloc[i]):
            v = HOLDS
        elif above.any():
            v = PARTLY
        else:
            v = FAILS
        out.append(
            _Claim(
                F2,
                c_much,
                f"C = {n_nodes} minus C = 5: largest drop {mx:.1f} pp (at {at:g} m), mean "
                f"{mean:.1f} pp; CIs separate at {int(above.sum())} of {len(p)} thresholds. "
                f"Holds if the largest drop is ≥ {MUCH_WORSE_PP:g} pp with separate CIs "
                "there; partly if CIs separate anywhere.",
                v,
            )
        )

    # Reduced at C = 2, against the next larger capacity in the data.
    caps = sorted(int(c) for c in pd.unique(df["capacity"])) if ok and df is not None else []
    higher = [c for c in caps if c > CAP_MIN]
    p = pair(higher[0], CAP_MIN) if higher and CAP_MIN in caps else None
    if p is None:
        out.append(_untested(F2, c_two, "Needs ECDFs for C = 2 and a larger capacity."))
    else:
        ref = higher[0]
        above, below = _a_above(p), _a_below(p)
        mean, n = _informative_mean_gap(p)
        if above.any() and not below.any():
            v = HOLDS
        elif above.any() or mean > 0:
            v = PARTLY
        else:
            v = FAILS
        out.append(
            _Claim(
                F2,
                c_two,
                f"C = {ref} minus C = 2: mean gap {mean:.1f} pp, largest "
                f"{float(p['gap'].max()):.1f} pp; C = 2 is significantly lower at "
                f"{int(above.sum())} and higher at {int(below.sum())} of {len(p)} thresholds. "
                "Holds if significantly lower somewhere and higher nowhere; partly if lower "
                "on average or somewhere.",
                v,
            )
        )

    bound = mean_targets * observe_prob * CAP_MIN
    out.append(
        _Claim(
            F2,
            c_eight,
            f"N̄ p_o C = {mean_targets:g} × {observe_prob:g} × {CAP_MIN} = {bound:.2f}. "
            "Holds if it rounds to 8.",
            HOLDS if abs(bound - 8.0) < 0.5 else FAILS,
        )
    )
    out.append(
        _untested(
            F2,
            c_twenty,
            f"The text says 15 nodes and calls C = 15 full feedback; crnsim simulates "
            f"M = {n_nodes} and takes the caption's 20 for a typo.",
        )
    )
    return out


# --------------------------------------------------------------------------------------
# Fig. 3
# --------------------------------------------------------------------------------------

F3 = "Fig. 3"


def _dominance(
    df: pd.DataFrame, subject: str, others: list[str], better: bool
) -> tuple[Verdict, str]:
    """Is ``subject`` significantly better (or worse) than each of ``others`` somewhere and
    significantly the opposite nowhere?"""
    parts = []
    wins, losses = [], []
    for o in others:
        p = _paired(df, "policy", subject, o)
        assert p is not None
        up, down = (_a_above(p), _a_below(p)) if better else (_a_below(p), _a_above(p))
        wins.append(bool(up.any()))
        losses.append(bool(down.any()))
        mean, _ = _informative_mean_gap(p)
        parts.append(
            f"vs {o}: mean gap {mean:+.1f} pp, significantly {'above' if better else 'below'} "
            f"at {int(up.sum())} and {'below' if better else 'above'} at {int(down.sum())} of "
            f"{len(p)} thresholds"
        )
    if all(wins) and not any(losses):
        v: Verdict = HOLDS
    elif not any(wins):
        v = FAILS
    else:
        v = PARTLY
    return v, "; ".join(parts)


def _fig3_claims(df: pd.DataFrame | None) -> list[_Claim]:
    c_gain = "10% - 15% more tracks fall under a given error threshold for AoI over random"
    c_ucb = "UCB performs worse than random selection for high error cases"
    c_best = "track sensitive AoI ... is able to perform the best"
    c_worst = "Random selection exhibits the worst performance"
    if not _has(df, "policy", "threshold", "fraction"):
        why = "No policy ECDF table (fig3_policy_ecdf)."
        return [_untested(F3, c, why) for c in (c_gain, c_ucb, c_best, c_worst)]
    assert df is not None
    present = set(pd.unique(df["policy"]))
    out: list[_Claim] = []
    lo, hi = AOI_GAIN_PP

    p = _paired(df, "policy", "aoi", "random")
    if p is None:
        out.append(_untested(F3, c_gain, "Needs ECDFs for AoI and random."))
    else:
        mx, at, i = _max_gap(p)
        above = _a_above(p)
        mean, n = _informative_mean_gap(p)
        if lo <= mx <= hi and bool(above.iloc[i]):
            v: Verdict = HOLDS
        elif above.any():
            v = PARTLY
        else:
            v = FAILS
        out.append(
            _Claim(
                F3,
                c_gain,
                f"AoI minus random: largest gap {mx:.1f} pp (at {at:g} m), mean {mean:.1f} pp "
                f"over {n} informative thresholds; CIs separate at {int(above.sum())} of "
                f"{len(p)}. Holds if the largest gap is in [{lo:g}, {hi:g}] pp with separate "
                "CIs there; partly if AoI is significantly above random anywhere.",
                v,
            )
        )

    p = _paired(df, "policy", "ucb", "random")
    if p is None:
        out.append(_untested(F3, c_ucb, "Needs ECDFs for UCB and random."))
    else:
        high = p[p["f_b"] >= HIGH_ERROR_FRACTION]
        if high.empty:
            out.append(
                _untested(F3, c_ucb, "Random's ECDF never reaches 50%: no high-error range.")
            )
        else:
            below = _a_below(high)
            mean = float(high["gap"].mean())
            if below.any() and mean < 0:
                v = HOLDS
            elif below.any() or mean < 0:
                v = PARTLY
            else:
                v = FAILS
            out.append(
                _Claim(
                    F3,
                    c_ucb,
                    f"Over thresholds ≥ {float(high['threshold'].min()):g} m (random's ECDF "
                    f"≥ {100 * HIGH_ERROR_FRACTION:g}%), UCB minus random: mean {mean:+.1f} pp, "
                    f"min {float(high['gap'].min()):+.1f} pp; UCB significantly below at "
                    f"{int(below.sum())} of {len(high)}. Holds if below on average and "
                    "significantly somewhere; partly if either.",
                    v,
                )
            )

    others = [o for o in ("ucb", "random") if o in present]
    if "aoi" not in present or not others:
        out.append(_untested(F3, c_best, "Needs ECDFs for AoI and another policy."))
    else:
        v, txt = _dominance(df, "aoi", others, better=True)
        out.append(
            _Claim(
                F3,
                c_best,
                f"AoI {txt}. Holds if AoI's CI lies above each other policy's somewhere and "
                "below nowhere; does not hold if above none.",
                v,
            )
        )

    others = [o for o in ("aoi", "ucb") if o in present]
    if "random" not in present or not others:
        out.append(_untested(F3, c_worst, "Needs ECDFs for random and another policy."))
    else:
        v, txt = _dominance(df, "random", others, better=False)
        out.append(
            _Claim(
                F3,
                c_worst,
                f"Random {txt}. Holds if random's CI lies below each other policy's somewhere "
                "and above nowhere; does not hold if below none.",
                v,
            )
        )
    return out


# --------------------------------------------------------------------------------------
# Fig. 4
# --------------------------------------------------------------------------------------

F4 = "Fig. 4"


def _fig4_claims(df: pd.DataFrame | None) -> list[_Claim]:
    c_aoi = "the AoI metric outperforms the others in terms of peak age"
    c_ucb = "UCB ... performs better than random selection (peak age)"
    if not _has(df, "policy", "mean_peak_age", "ci_low", "ci_high"):
        why = "No peak-age table (fig4_peak_age)."
        return [_untested(F4, c_aoi, why), _untested(F4, c_ucb, why)]
    assert df is not None
    d = df.groupby("policy")[["mean_peak_age", "ci_low", "ci_high"]].mean()

    def txt(p: str) -> str:
        r = d.loc[p]
        return f"{p} {r['mean_peak_age']:.2f} [{r['ci_low']:.2f}, {r['ci_high']:.2f}]"

    out: list[_Claim] = []
    order = [p for p in ("aoi", "ucb", "random") if p in d.index]
    order += [p for p in d.index if p not in order]
    others = [p for p in order if p != "aoi"]
    if "aoi" not in d.index or not others:
        out.append(_untested(F4, c_aoi, "Needs the peak age of AoI and another policy."))
    else:
        a = d.loc["aoi"]
        rest = d.loc[others]
        if a["ci_high"] < rest["ci_low"].min():
            v: Verdict = HOLDS
        elif a["mean_peak_age"] < rest["mean_peak_age"].min():
            v = PARTLY
        else:
            v = FAILS
        out.append(
            _Claim(
                F4,
                c_aoi,
                "Mean peak age [95% CI] (update periods): "
                + ", ".join(txt(p) for p in order)
                + ". Holds if AoI's CI lies below every other's; partly if only its mean is "
                "lowest.",
                v,
            )
        )
    if not {"ucb", "random"} <= set(d.index):
        out.append(_untested(F4, c_ucb, "Needs the peak age of UCB and random."))
    else:
        u, r = d.loc["ucb"], d.loc["random"]
        if u["ci_high"] < r["ci_low"]:
            v = HOLDS
        elif u["mean_peak_age"] < r["mean_peak_age"]:
            v = PARTLY
        else:
            v = FAILS
        out.append(
            _Claim(
                F4,
                c_ucb,
                f"{txt('ucb')} vs {txt('random')}. Holds if UCB's CI lies below random's; "
                "partly if only its mean is lower.",
                v,
            )
        )
    return out


# --------------------------------------------------------------------------------------
# Figs. 5 and 6: per-capacity summaries
# --------------------------------------------------------------------------------------

F5 = "Fig. 5"
F6 = "Fig. 6"


def _decreasing(s: pd.DataFrame, figure: str, claim: str, what: str, source: str) -> _Claim:
    """Higher capacity → lower value.

    Holds if every step up in capacity lowers the mean with separate CIs; partly if the rank
    correlation with capacity is negative (but some step does not lower it, or CIs overlap);
    does not hold otherwise.
    """
    s = s.sort_index()
    if len(s) < 2:
        return _untested(figure, claim, f"Needs {what} for at least two capacities.")
    caps = [int(c) for c in s.index]
    m, lo, hi = (s[c].to_numpy(float) for c in ("mean", "ci_low", "ci_high"))
    lower = m[1:] < m[:-1]
    separate = hi[1:] < lo[:-1]
    rho = _spearman(caps, list(m))
    if lower.all() and separate.all():
        v: Verdict = HOLDS
    elif rho < 0:
        v = PARTLY
    else:
        v = FAILS
    per = ", ".join(f"C = {c}: {_fmt_ci(s.iloc[i])}" for i, c in enumerate(caps))
    return _Claim(
        figure,
        claim,
        f"{what.capitalize()} ({source}): {per}; Spearman ρ(C, {what}) = {rho:.2f}; "
        f"{int(lower.sum())} of {len(lower)} steps up in C lower it, {int(separate.sum())} "
        "with separate CIs. Holds if every step lowers it with separate CIs; partly if ρ < 0.",
        v,
    )


def _fig5_claims(runs: pd.DataFrame | None, curve: pd.DataFrame | None) -> list[_Claim]:
    c_dec = "higher-capacity networks are able to maintain a lower mean age"
    c_one = "A capacity of ten is sufficient to maintain an average age near one"
    c_sev = "any lower capacity results in an average age of several time steps"
    s, source = _stats_source(runs, "mean_age", curve, "mean_age")
    if s is None:
        why = "No mean-age data (runs or fig5_mean_age)."
        return [_untested(F5, c, why) for c in (c_dec, c_one, c_sev)]
    out = [_decreasing(s, F5, c_dec, "mean age", source)]

    if CAP_REDUCED not in s.index:
        out.append(_untested(F5, c_one, "No data for C = 10."))
    else:
        r = _row(s, CAP_REDUCED)
        m, hi = float(r["mean"]), float(r["ci_high"])
        if m <= NEAR_ONE and not hi > NEAR_ONE:
            v: Verdict = HOLDS
        elif m < SEVERAL:
            v = PARTLY
        else:
            v = FAILS
        out.append(
            _Claim(
                F5,
                c_one,
                f"Mean age at C = 10 ({source}): {_fmt_ci(r)} update periods. Holds if "
                f"≤ {NEAR_ONE:g} (CI included); partly if < {SEVERAL:g}.",
                v,
            )
        )

    low = s[s.index < CAP_REDUCED]
    if low.empty:
        out.append(_untested(F5, c_sev, "No data for a capacity below 10."))
    else:
        reach = low["mean"] >= SEVERAL
        sure = reach & ~(low["ci_low"] < SEVERAL)
        if sure.all():
            v = HOLDS
        elif reach.any():
            v = PARTLY
        else:
            v = FAILS
        per = ", ".join(f"C = {int(c)}: {_fmt_ci(_row(low, int(c)))}" for c in low.index)
        out.append(
            _Claim(
                F5,
                c_sev,
                f"Mean age ({source}): {per}. Holds if every capacity below 10 has a mean "
                f"age ≥ {SEVERAL:g} (CI included); partly if some do.",
                v,
            )
        )
    return out


def _spike(curve: pd.DataFrame) -> tuple[dict[int, tuple[float, float]], int]:
    """Per capacity: (max missed in the start-up window, steady-state mean)."""
    res: dict[int, tuple[float, float]] = {}
    n_periods = 0
    for cap in pd.unique(curve["capacity"]):
        sub = curve[curve["capacity"] == cap].sort_values("t")
        t = sub["t"].to_numpy(float)
        y = sub["n_missed"].to_numpy(float)
        n_periods = max(n_periods, len(t))
        early = y[t < t.min() + SPIKE_WINDOW]
        late = y[t > np.median(t)]
        res[int(cap)] = (float(np.nanmax(early)), float(np.nanmean(late)))
    return res, n_periods


def _fig6_claims(
    runs: pd.DataFrame | None,
    curve: pd.DataFrame | None,
    n_nodes: int,
    mean_targets: float,
    observe_prob: float,
    empty_start: bool | None,
) -> list[_Claim]:
    c_dec = "the network capacity is inversely correlated with the number of missed tracks"
    c_spike = "At the beginning of the simulation, the number of missed tracks spikes"
    c_floor = "this works out to <1 unobservable targets"
    c_full = "Even in the case of full feedback, there is some quantity of missed tracks"
    out: list[_Claim] = []
    s, source = _stats_source(runs, "mean_missed", curve, "n_missed")
    if s is None:
        out.append(_untested(F6, c_dec, "No missed-track data (runs or fig6_targets)."))
    else:
        out.append(_decreasing(s, F6, c_dec, "missed tracks", source))

    # Start-up spike.
    if not _has(curve, "capacity", "t", "n_missed"):
        out.append(_untested(F6, c_spike, "No per-period missed-track table (fig6_targets)."))
    else:
        assert curve is not None
        res, n_periods = _spike(curve)
        per = ", ".join(f"C = {c}: {e:.1f} vs {m:.2f}" for c, (e, m) in sorted(res.items()))
        numbers = (
            f"max missed in the first {SPIKE_WINDOW} update periods vs steady-state mean "
            f"(second half): {per}"
        )
        if empty_start is False:
            out.append(
                _untested(
                    F6,
                    c_spike,
                    "The runs start with the scene near steady state (Poisson(N̄) targets), "
                    "not from the paper's initialization, so its start-up spike is not "
                    f"reproduced as such. For information, the FC's own warm-up: {numbers}.",
                )
            )
        elif n_periods < 2 * SPIKE_WINDOW:
            out.append(
                _untested(F6, c_spike, f"Only {n_periods} update periods: too short to judge.")
            )
        else:
            spikes = {c: e >= SPIKE_RATIO * m and e - m >= SPIKE_MIN for c, (e, m) in res.items()}
            n_sp = sum(spikes.values())
            v: Verdict = HOLDS if n_sp == len(spikes) else PARTLY if n_sp else FAILS
            start = "" if empty_start else " (start mode not stated)"
            out.append(
                _Claim(
                    F6,
                    c_spike,
                    f"{numbers}{start}. A spike: the start-up max is ≥ {SPIKE_RATIO:g}× the "
                    f"steady-state mean and ≥ {SPIKE_MIN:g} above it. Holds if at every "
                    "capacity; partly if at some.",
                    v,
                )
            )

    # The analytic floor N̄(1 − p_o)^M.
    floor = mean_targets * (1.0 - observe_prob) ** n_nodes
    note = ""
    consistent = True
    if _has(curve, "unobservable"):
        assert curve is not None
        given = float(curve["unobservable"].mean())
        consistent = math.isclose(given, floor, rel_tol=1e-6, abs_tol=1e-9)
        note = f" The table's floor is {given:.3f}" + ("." if consistent else ", which differs.")
    v = FAILS if floor >= 1 else HOLDS if consistent else PARTLY
    out.append(
        _Claim(
            F6,
            c_floor,
            f"N̄(1 − p_o)^M = {mean_targets:g} × (1 − {observe_prob:g})^{n_nodes} = "
            f"{floor:.3f}.{note} Holds if < 1 (partly if the table's floor disagrees).",
            v,
        )
    )

    # Full feedback misses ≈ the floor.
    if s is None or n_nodes not in s.index:
        out.append(_untested(F6, c_full, f"No missed-track data for C = {n_nodes}."))
    else:
        r = _row(s, n_nodes)
        m, lo_, hi_ = float(r["mean"]), float(r["ci_low"]), float(r["ci_high"])
        if abs(m - floor) <= FLOOR_REL_TOL * floor or lo_ <= floor <= hi_:
            v = HOLDS
        elif 0 < m < 2 * floor:
            v = PARTLY
        else:
            v = FAILS
        out.append(
            _Claim(
                F6,
                c_full,
                f"Missed tracks at C = {n_nodes} ({source}): {_fmt_ci(r)}; floor "
                f"N̄(1 − p_o)^M = {floor:.3f}. Holds if within ±{100 * FLOOR_REL_TOL:g}% of the "
                "floor or the CI covers it; partly if above 0 and below twice the floor.",
                v,
            )
        )
    return out


def evaluate_claims(
    data: Mapping[str, pd.DataFrame],
    n_nodes: int,
    mean_targets: float,
    observe_prob: float,
    *,
    empty_start: bool | None = None,
) -> pd.DataFrame:
    """Check each claim of the paper's Results section against the reproduced data.

    Parameters
    ----------
    data
        Tables keyed as in :mod:`crnsim.figures` (``fig1_single_track`` or ``fig1``,
        ``fig2_capacity_ecdf``, ``fig3_policy_ecdf``, ``fig4_peak_age``, ``fig5_mean_age``,
        ``fig6_targets``) plus ``runs`` (one row per run: ``policy``, ``capacity``, ``run``,
        ``seed``, ``mean_error``, ``frac_under_5m``, ``mean_age``, ``mean_peak_age``,
        ``mean_missed``). Any may be absent; its claims are then "not tested".
    n_nodes
        M, radar nodes; C = M is full feedback.
    mean_targets
        N̄ = p_s / p_r, the mean number of live targets.
    observe_prob
        p_o, the probability that a node can see a target.
    empty_start
        Whether the runs start from an empty scene. ``False`` makes the start-up spike
        "not tested" (the scene starts near steady state); ``None`` (unknown) judges the
        data as it is.

    Returns
    -------
    DataFrame
        Columns ``figure``, ``claim`` (the paper's words), ``measured`` (the numbers and the
        rule applied), ``verdict`` ∈ {"holds", "partly", "does not hold", "not tested"}.

    Notes
    -----
    ECDF gaps are in percentage points (pp): 100 × (F_a − F_b) at the same threshold. "CIs
    separate" means one group's 95% interval lies wholly above the other's at that threshold.
    A difference "holds" only if CIs separate; a claim whose data is absent is "not tested".
    Mean ages and missed tracks per capacity come from ``runs`` (reference policy AoI; mean
    and 95% t-interval across runs) or, without ``runs``, from the time average of the
    figure's curve, which has no CI (so a difference can then be at most "partly").

    Fig. 1 (one node's track of one target)
      - accurate track: holds if the mean position error ≤ ACCURATE_M (5 m); partly if only
        the median is; else does not hold.
      - flags at turns: a turn is a change of the true per-CPI displacement > TURN_TOL while
        the node tracks the target; holds if every turn is followed by a flag within
        FLAG_WINDOW_CPI (10) CPIs; partly if at least half are; else does not hold.
      - flag at retirement: holds if a flag falls within FLAG_WINDOW_CPI CPIs of the target's
        last CPI; not tested if the table ends there.
    Fig. 2 (capacity)
      - C = 10 "very slightly reduced" vs C = M: holds if F_M − F_10 < VERY_SLIGHT_PP (5 pp)
        at every threshold and ≥ 0 on average; partly if < SLIGHT_PP (10 pp) everywhere;
        else does not hold.
      - C = 5 "much worse" than C = M: holds if the largest drop is ≥ MUCH_WORSE_PP (10 pp)
        with separate CIs there; partly if CIs separate at any threshold; else does not hold.
      - C = 2 "reduced", against the next larger capacity (5): holds if significantly lower
        somewhere and significantly higher nowhere; partly if lower somewhere or on average;
        else does not hold.
      - N̄ p_o C = 8 at C = 2: holds if the product rounds to 8.
      - the caption's "20 radar nodes": not tested (crnsim uses the text's 15).
    Fig. 3 (policies at C = 5)
      - AoI "10%–15% more" than random: the largest gap over thresholds and the mean gap over
        the informative range (mean ECDF in INFORMATIVE_RANGE) are reported; holds if the
        largest gap is in AOI_GAIN_PP = [10, 15] pp with separate CIs there; partly if AoI is
        significantly above random at any threshold; else does not hold.
      - UCB worse than random "for high error cases" (thresholds where random's ECDF
        ≥ HIGH_ERROR_FRACTION): holds if UCB is below on average there and significantly
        below somewhere; partly if either; else does not hold.
      - AoI "performs the best": holds if AoI is significantly above each other policy
        somewhere and significantly below none anywhere; does not hold if significantly above
        none; partly otherwise.
      - random "the worst": the mirror image of the previous rule.
    Fig. 4 (peak age)
      - AoI lowest: holds if AoI's CI lies below every other policy's; partly if only its
        mean is lowest; else does not hold.
      - UCB below random: holds if UCB's CI lies below random's; partly if only its mean
        does; else does not hold.
    Fig. 5 (mean age)
      - lower with higher capacity: holds if every step up in capacity lowers the mean with
        separate CIs; partly if Spearman ρ(C, age) < 0; else does not hold.
      - "near one" at C = 10: holds if the mean ≤ NEAR_ONE (1.5) and its CI does not reach
        above it; partly if the mean < SEVERAL (2); else does not hold.
      - "several time steps" below C = 10: holds if every such capacity has mean ≥ SEVERAL
        (2) with its CI above 2 too; partly if some mean ≥ 2; else does not hold.
    Fig. 6 (targets)
      - missed tracks fall with capacity: the rule of Fig. 5's first claim.
      - start-up spike: not tested if ``empty_start`` is False or fewer than 2 SPIKE_WINDOW
        periods; per capacity a spike is a maximum over the first SPIKE_WINDOW (20) periods
        ≥ SPIKE_RATIO (2) × the mean over the second half and ≥ SPIKE_MIN (1) above it;
        holds if at every capacity, partly if at some, else does not hold.
      - N̄(1 − p_o)^M < 1: holds if the computed floor is < 1 (partly if the table's
        ``unobservable`` column disagrees with it).
      - full feedback misses ≈ the floor: holds if the mean is within FLOOR_REL_TOL (±25%)
        of the floor or its CI covers the floor; partly if 0 < mean < 2 × floor; else does
        not hold.
    """
    fig1 = data.get("fig1_single_track", data.get("fig1"))
    rows: list[_Claim] = [
        *_fig1_claims(fig1),
        *_turn_claims(data.get("turn_flags")),
        *_fig2_claims(data.get("fig2_capacity_ecdf"), n_nodes, mean_targets, observe_prob),
        *_fig3_claims(data.get("fig3_policy_ecdf")),
        *_fig4_claims(data.get("fig4_peak_age")),
        *_fig5_claims(data.get("runs"), data.get("fig5_mean_age")),
        *_fig6_claims(
            data.get("runs"),
            data.get("fig6_targets"),
            n_nodes,
            mean_targets,
            observe_prob,
            empty_start,
        ),
    ]
    return pd.DataFrame([r.__dict__ for r in rows], columns=list(COLUMNS))
