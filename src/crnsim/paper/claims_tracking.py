"""Claims about tracks and errors: Figs. 1 (one node's track), 2 (capacity) and 3 (policy).

Each ``figN_claims`` returns one :class:`crnsim.paper.rules.Claim` per claim of the figure;
the rules are stated in :func:`crnsim.paper.claims.evaluate_claims`.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from crnsim.paper import rules as R

# --------------------------------------------------------------------------------------
# Fig. 1
# --------------------------------------------------------------------------------------

F1 = "Fig. 1"


C_TURN = "When the target changes velocity ... the node raises a flag"
C_OBSERVES = "the node accurately observes when the target turns and retires"
C_OBS_TURNS = f"{C_OBSERVES} (part 1 of 2: turns)"
C_OBS_RETIRES = f"{C_OBSERVES} (part 2 of 2: retires)"


def turn_claims(df: pd.DataFrame | None) -> list[R.Claim]:
    """Flags at turns over every (node, turn) of run 0 (table of tracks.turn_flags).

    Judges the flag-at-a-turn claim and part 1 (turns) of "observes when the target turns
    and retires", on the same evidence.
    """
    if not R.has(df, "flagged", "big", "dv"):
        why = "No turn table (turn_flags)."
        return [R.untested(F1, C_TURN, why), R.untested(F1, C_OBS_TURNS, why)]
    assert df is not None
    n = len(df)
    if n == 0:
        why = "No turn was seen by a node in run 0."
        return [R.untested(F1, C_TURN, why), R.untested(F1, C_OBS_TURNS, why)]
    share = float(df["flagged"].mean())
    big = df[df["big"]]
    big_share = float(big["flagged"].mean()) if len(big) else float("nan")
    small = df[~df["big"]]
    small_share = float(small["flagged"].mean()) if len(small) else float("nan")
    measured = (
        f"Over every track of run 0 (not only Fig. 1's): {int(df['flagged'].sum())} of {n} "
        f"(node, turn) pairs are flagged (an innovation ≥ d_I within {R.FLAG_WINDOW_CPI} CPIs "
        f"after the turn), {share:.0%}: {big_share:.0%} of the {len(big)} large turns "
        f"(|Δv|·dt ≥ d_I) and {small_share:.0%} of the {len(small)} smaller ones. Holds if "
        f"≥ {R.TURN_SHARE:.0%} of all are flagged; partly if ≥ {R.TURN_SHARE:.0%} of the large "
        "ones, or half of all, are."
    )
    if share >= R.TURN_SHARE:
        verdict: R.Verdict = R.HOLDS
    elif (len(big) and big_share >= R.TURN_SHARE) or share >= 0.5:
        verdict = R.PARTLY
    else:
        verdict = R.FAILS
    return [
        R.Claim(F1, C_TURN, measured, verdict),
        R.Claim(F1, C_OBS_TURNS, "The evidence of the flag-at-a-turn row: " + measured, verdict),
    ]


def retire_claims(df: pd.DataFrame | None) -> list[R.Claim]:
    """Part 2 (retires) of "observes when the target turns and retires", over every track
    of run 0 (table of tracks.retirements): does each node drop its track soon after the
    target retires?"""
    if not R.has(df, "delay"):
        return [R.untested(F1, C_OBS_RETIRES, "No retirement table (retirements).")]
    assert df is not None
    if df.empty:
        return [R.untested(F1, C_OBS_RETIRES, "No tracked target retired in run 0.")]
    d = df["delay"].to_numpy(float)
    soon = d <= R.FLAG_WINDOW_CPI
    share = float(soon.mean())
    v: R.Verdict = R.HOLDS if share >= R.TURN_SHARE else R.PARTLY if share >= 0.5 else R.FAILS
    return [
        R.Claim(
            F1,
            C_OBS_RETIRES,
            f"Over every track of run 0: {int(soon.sum())} of {d.size} (node, retired target) "
            f"pairs ({share:.0%}) see the node drop its track within {R.FLAG_WINDOW_CPI} CPIs "
            f"of the target's last CPI (delay median {float(np.median(d)):g}, max "
            f"{float(d.max()):g} CPIs); a track's retirement is an interesting CPI, so it "
            f"raises the flag. Holds if ≥ {R.TURN_SHARE:.0%} do; partly if half do.",
            v,
        )
    ]


def fig1_claims(df: pd.DataFrame | None) -> list[R.Claim]:
    """The accuracy of the single track of Fig. 1."""
    c_acc = "with low variance, the node is able to maintain an accurate track of the target"
    cols = ("cpi", "x_true", "y_true", "x_est", "y_est")
    if not R.has(df, *cols):
        return [R.untested(F1, c_acc, "No single-track table (fig1_single_track).")]
    assert df is not None
    d = df.sort_values("cpi").reset_index(drop=True)
    true = d[["x_true", "y_true"]].to_numpy(float)
    est = d[["x_est", "y_est"]].to_numpy(float)
    var = df.attrs.get("variance")
    var_txt = f" (σ_kj = {float(var):.3g} m²)" if var is not None else ""
    both = np.isfinite(true).all(1) & np.isfinite(est).all(1)
    if not both.any():
        return [R.untested(F1, c_acc, "The node never holds an estimate of the target.")]
    err = np.hypot(*(est[both] - true[both]).T)
    mean, med = float(err.mean()), float(np.median(err))
    if mean <= R.ACCURATE_M:
        v: R.Verdict = R.HOLDS
    elif med <= R.ACCURATE_M:
        v = R.PARTLY
    else:
        v = R.FAILS
    return [
        R.Claim(
            F1,
            c_acc,
            f"Fig. 1's node position error{var_txt} over {int(both.sum())} CPIs: mean "
            f"{mean:.2f} m, median {med:.2f} m, max {float(err.max()):.2f} m. Holds if the mean "
            f"is ≤ {R.ACCURATE_M:g} m (d_I: an error the node itself finds unsurprising); "
            "partly if only the median is.",
            v,
        )
    ]


# --------------------------------------------------------------------------------------
# Fig. 2
# --------------------------------------------------------------------------------------

F2 = "Fig. 2"


def bound_claim(
    counts: pd.DataFrame | None,
    claim: str,
    mean_targets: float,
    observe_prob: float,
    reference: str = R.REFERENCE_POLICY,
) -> R.Claim:
    """At C = 2 the FC hears about at most N̄ p_o C targets per update period, measured."""
    bound = mean_targets * observe_prob * R.CAP_MIN
    arith = f"N̄ p_o C = {mean_targets:g} × {observe_prob:g} × {R.CAP_MIN} = {bound:.2f}"
    col, what = (
        "mean_heard",
        "targets the FC hears about per update period (its tracks whose age is reset)",
    )
    if not R.has(counts, "policy", "capacity", col):
        col, what = "mean_reports", "reports per update period (at least the targets heard)"
    if not R.has(counts, "policy", "capacity", col):
        return R.untested(F2, claim, f"{arith}; no per-period counts (period_counts).")
    assert counts is not None
    c2 = counts[(counts["capacity"] == R.CAP_MIN) & (counts["policy"] == reference)]
    if c2.empty:
        return R.untested(F2, claim, f"{arith}; no sampled runs at C = {R.CAP_MIN}.")
    s = R.mean_ci_row(c2[col].to_numpy(float))
    top = col.replace("mean_", "max_")
    peak = int(c2[top].max()) if top in c2.columns else None
    if s["ci_high"] <= bound * (1 + R.BOUND_TOL) or (len(c2) == 1 and s["mean"] <= bound):
        v: R.Verdict = R.HOLDS
    elif s["mean"] <= bound * (1 + 5 * R.BOUND_TOL):
        v = R.PARTLY
    else:
        v = R.FAILS
    who = "AoI" if reference == "aoi" else reference
    return R.Claim(
        F2,
        claim,
        f"{arith}. Measured at C = {R.CAP_MIN} ({who}, {len(c2)} runs): {what}, "
        f"{R.fmt_ci(s)}"
        + (f", at most {peak} in one period" if peak is not None else "")
        + f". Holds if the mean's 95% CI stays ≤ the bound + {100 * R.BOUND_TOL:g}%; partly if "
        f"the mean is ≤ the bound + {500 * R.BOUND_TOL:g}%.",
        v,
    )


def fig2_claims(
    df: pd.DataFrame | None,
    n_nodes: int,
    mean_targets: float,
    observe_prob: float,
    counts: pd.DataFrame | None = None,
    reference: str = R.REFERENCE_POLICY,
) -> list[R.Claim]:
    c_slight = "reducing C by 33% to 10 results in very slightly reduced performance"
    c_much = "going down to C=5 results in much worse performance"
    c_two = "Reducing the capacity further to 2 nodes results in reduced performance"
    c_eight = "with C=2 nodes we can observe at most N * p_o * C = 8 targets per update"
    c_twenty = "The simulated network contains 20 radar nodes (caption)"
    out: list[R.Claim] = []
    ok = R.has(df, "capacity", "threshold", "fraction")

    def pair(a: int, b: int) -> pd.DataFrame | None:
        return R.paired(df, "capacity", a, b) if ok and df is not None else None

    # Very slightly reduced: gap = F(C=M) − F(C=10).
    p = pair(n_nodes, R.CAP_REDUCED)
    if p is None:
        out.append(R.untested(F2, c_slight, f"Needs ECDFs for C = {n_nodes} and C = 10."))
    else:
        mx, at, _ = R.max_gap(p)
        mean, n = R.informative_mean_gap(p)
        if mx < R.VERY_SLIGHT_PP and mean >= 0:
            v: R.Verdict = R.HOLDS
        elif mx < R.SLIGHT_PP:
            v = R.PARTLY
        else:
            v = R.FAILS
        out.append(
            R.Claim(
                F2,
                c_slight,
                f"C = {n_nodes} minus C = 10: largest drop {mx:.1f} pp (at {at:g} m), mean "
                f"{mean:.1f} pp over {n} informative thresholds. Holds if the drop is "
                f"< {R.VERY_SLIGHT_PP:g} pp at every threshold and ≥ 0 on average; partly if "
                f"< {R.SLIGHT_PP:g} pp.",
                v,
            )
        )

    # Much worse: gap = F(C=M) − F(C=5).
    p = pair(n_nodes, R.CAP_LOW)
    if p is None:
        out.append(R.untested(F2, c_much, f"Needs ECDFs for C = {n_nodes} and C = 5."))
    else:
        mx, at, i = R.max_gap(p)
        above = R.a_above(p)
        mean, n = R.informative_mean_gap(p)
        if mx >= R.MUCH_WORSE_PP and bool(above.iloc[i]):
            v = R.HOLDS
        elif above.any():
            v = R.PARTLY
        else:
            v = R.FAILS
        out.append(
            R.Claim(
                F2,
                c_much,
                f"C = {n_nodes} minus C = 5: largest drop {mx:.1f} pp (at {at:g} m), mean "
                f"{mean:.1f} pp; CIs separate at {int(above.sum())} of {len(p)} thresholds. "
                f"Holds if the largest drop is ≥ {R.MUCH_WORSE_PP:g} pp with separate CIs "
                "there; partly if CIs separate anywhere.",
                v,
            )
        )

    # Reduced at C = 2, against the next larger capacity in the data.
    caps = sorted(int(c) for c in pd.unique(df["capacity"])) if ok and df is not None else []
    higher = [c for c in caps if c > R.CAP_MIN]
    p = pair(higher[0], R.CAP_MIN) if higher and R.CAP_MIN in caps else None
    if p is None:
        out.append(R.untested(F2, c_two, "Needs ECDFs for C = 2 and a larger capacity."))
    else:
        ref = higher[0]
        above, below = R.a_above(p), R.a_below(p)
        mean, n = R.informative_mean_gap(p)
        if above.any() and not below.any():
            v = R.HOLDS
        elif above.any() or mean > 0:
            v = R.PARTLY
        else:
            v = R.FAILS
        out.append(
            R.Claim(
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

    out.append(bound_claim(counts, c_eight, mean_targets, observe_prob, reference))
    out.append(
        R.untested(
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
) -> tuple[R.Verdict, str]:
    """Is ``subject`` significantly better (or worse) than each of ``others`` somewhere and
    significantly the opposite nowhere?"""
    parts = []
    wins, losses = [], []
    for o in others:
        p = R.paired(df, "policy", subject, o)
        assert p is not None
        up, down = (R.a_above(p), R.a_below(p)) if better else (R.a_below(p), R.a_above(p))
        wins.append(bool(up.any()))
        losses.append(bool(down.any()))
        mean, _ = R.informative_mean_gap(p)
        parts.append(
            f"vs {o}: mean gap {mean:+.1f} pp, significantly {'above' if better else 'below'} "
            f"at {int(up.sum())} and {'below' if better else 'above'} at {int(down.sum())} of "
            f"{len(p)} thresholds"
        )
    if all(wins) and not any(losses):
        v: R.Verdict = R.HOLDS
    elif not any(wins):
        v = R.FAILS
    else:
        v = R.PARTLY
    return v, "; ".join(parts)


def fig3_claims(df: pd.DataFrame | None) -> list[R.Claim]:
    c_gain = "10% - 15% more tracks fall under a given error threshold for AoI over random"
    c_ucb = "UCB performs worse than random selection for high error cases"
    c_best = "track sensitive AoI ... is able to perform the best"
    c_worst = "Random selection exhibits the worst performance"
    if not R.has(df, "policy", "threshold", "fraction"):
        why = "No policy ECDF table (fig3_policy_ecdf)."
        return [R.untested(F3, c, why) for c in (c_gain, c_ucb, c_best, c_worst)]
    assert df is not None
    present = set(pd.unique(df["policy"]))
    out: list[R.Claim] = []
    lo, hi = R.AOI_GAIN_PP

    p = R.paired(df, "policy", "aoi", "random")
    if p is None:
        out.append(R.untested(F3, c_gain, "Needs ECDFs for AoI and random."))
    else:
        mx, at, i = R.max_gap(p)
        above = R.a_above(p)
        mean, n = R.informative_mean_gap(p)
        if lo <= mx <= hi and bool(above.iloc[i]):
            v: R.Verdict = R.HOLDS
        elif above.any():
            v = R.PARTLY
        else:
            v = R.FAILS
        out.append(
            R.Claim(
                F3,
                c_gain,
                f"AoI minus random: largest gap {mx:.1f} pp (at {at:g} m), mean {mean:.1f} pp "
                f"over {n} informative thresholds; CIs separate at {int(above.sum())} of "
                f"{len(p)}. Holds if the largest gap is in [{lo:g}, {hi:g}] pp with separate "
                "CIs there; partly if AoI is significantly above random anywhere.",
                v,
            )
        )

    p = R.paired(df, "policy", "ucb", "random")
    if p is None:
        out.append(R.untested(F3, c_ucb, "Needs ECDFs for UCB and random."))
    else:
        high = p[p["f_b"] >= R.HIGH_ERROR_FRACTION]
        if high.empty:
            out.append(
                R.untested(F3, c_ucb, "Random's ECDF never reaches 50%: no high-error range.")
            )
        else:
            below = R.a_below(high)
            mean = float(high["gap"].mean())
            if below.any() and mean < 0:
                v = R.HOLDS
            elif below.any() or mean < 0:
                v = R.PARTLY
            else:
                v = R.FAILS
            out.append(
                R.Claim(
                    F3,
                    c_ucb,
                    f"Over thresholds ≥ {float(high['threshold'].min()):g} m (random's ECDF "
                    f"≥ {100 * R.HIGH_ERROR_FRACTION:g}%), UCB minus random: mean {mean:+.1f} pp, "
                    f"min {float(high['gap'].min()):+.1f} pp; UCB significantly below at "
                    f"{int(below.sum())} of {len(high)}. Holds if below on average and "
                    "significantly somewhere; partly if either.",
                    v,
                )
            )

    # The best and the worst policy of Fig. 3: its CI beyond each other's somewhere, on the
    # wrong side nowhere.
    for name, ref, rivals, claim, better in (
        ("aoi", "AoI", ("ucb", "random"), c_best, True),
        ("random", "random", ("aoi", "ucb"), c_worst, False),
    ):
        others = [o for o in rivals if o in present]
        if name not in present or not others:
            out.append(R.untested(F3, claim, f"Needs ECDFs for {ref} and another policy."))
            continue
        v, txt = _dominance(df, name, others, better=better)
        side, other_side = ("above", "below") if better else ("below", "above")
        out.append(
            R.Claim(
                F3,
                claim,
                f"{ref[0].upper() + ref[1:]} {txt}. Holds if {ref}'s CI lies {side} each other "
                f"policy's somewhere and {other_side} nowhere; does not hold if {side} none.",
                v,
            )
        )
    return out
