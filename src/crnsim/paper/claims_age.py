"""Claims about ages and targets: Figs. 4 (peak age), 5 (mean age) and 6 (missed tracks).

Each ``figN_claims`` returns one :class:`crnsim.paper.rules.Claim` per claim of the figure;
the rules are stated in :func:`crnsim.paper.claims.evaluate_claims`.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from crnsim.paper import rules as R

# --------------------------------------------------------------------------------------
# Fig. 4
# --------------------------------------------------------------------------------------

F4 = "Fig. 4"


def fig4_claims(df: pd.DataFrame | None) -> list[R.Claim]:
    c_aoi = "the AoI metric outperforms the others in terms of peak age"
    c_ucb = "UCB ... performs better than random selection (peak age)"
    if not R.has(df, "policy", "mean_peak_age", "ci_low", "ci_high"):
        why = "No peak-age table (fig4_peak_age)."
        return [R.untested(F4, c_aoi, why), R.untested(F4, c_ucb, why)]
    assert df is not None
    d = df.groupby("policy")[["mean_peak_age", "ci_low", "ci_high"]].mean()

    def txt(p: str) -> str:
        r = d.loc[p]
        return f"{p} {r['mean_peak_age']:.2f} [{r['ci_low']:.2f}, {r['ci_high']:.2f}]"

    out: list[R.Claim] = []
    order = [p for p in ("aoi", "ucb", "random") if p in d.index]
    order += [p for p in d.index if p not in order]
    others = [p for p in order if p != "aoi"]
    if "aoi" not in d.index or not others:
        out.append(R.untested(F4, c_aoi, "Needs the peak age of AoI and another policy."))
    else:
        a = d.loc["aoi"]
        rest = d.loc[others]
        if a["ci_high"] < rest["ci_low"].min():
            v: R.Verdict = R.HOLDS
        elif a["mean_peak_age"] < rest["mean_peak_age"].min():
            v = R.PARTLY
        else:
            v = R.FAILS
        out.append(
            R.Claim(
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
        out.append(R.untested(F4, c_ucb, "Needs the peak age of UCB and random."))
    else:
        u, r = d.loc["ucb"], d.loc["random"]
        if u["ci_high"] < r["ci_low"]:
            v = R.HOLDS
        elif u["mean_peak_age"] < r["mean_peak_age"]:
            v = R.PARTLY
        else:
            v = R.FAILS
        out.append(
            R.Claim(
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


def fig5_claims(
    runs: pd.DataFrame | None, curve: pd.DataFrame | None, reference: str = R.REFERENCE_POLICY
) -> list[R.Claim]:
    c_dec = "higher-capacity networks are able to maintain a lower mean age"
    c_one = "A capacity of ten is sufficient to maintain an average age near one"
    c_sev = "any lower capacity results in an average age of several time steps"
    s, source = R.stats_source(runs, "mean_age", curve, "mean_age", reference)
    if s is None:
        why = "No mean-age data (runs or fig5_mean_age)."
        return [R.untested(F5, c, why) for c in (c_dec, c_one, c_sev)]
    out = [R.decreasing(s, F5, c_dec, "mean age", source)]

    if R.CAP_REDUCED not in s.index:
        out.append(R.untested(F5, c_one, "No data for C = 10."))
    else:
        r = R.row(s, R.CAP_REDUCED)
        m, hi = float(r["mean"]), float(r["ci_high"])
        if m <= R.NEAR_ONE and not hi > R.NEAR_ONE:
            v: R.Verdict = R.HOLDS
        elif m < R.SEVERAL:
            v = R.PARTLY
        else:
            v = R.FAILS
        out.append(
            R.Claim(
                F5,
                c_one,
                f"Mean age at C = 10 ({source}): {R.fmt_ci(r)} update periods. Holds if "
                f"≤ {R.NEAR_ONE:g} (CI included); partly if < {R.SEVERAL:g}.",
                v,
            )
        )

    low = s[s.index < R.CAP_REDUCED]
    if low.empty:
        out.append(R.untested(F5, c_sev, "No data for a capacity below 10."))
    else:
        reach = low["mean"] >= R.SEVERAL
        sure = reach & ~(low["ci_low"] < R.SEVERAL)
        if sure.all():
            v = R.HOLDS
        elif reach.any():
            v = R.PARTLY
        else:
            v = R.FAILS
        per = ", ".join(f"C = {int(c)}: {R.fmt_ci(R.row(low, int(c)))}" for c in low.index)
        out.append(
            R.Claim(
                F5,
                c_sev,
                f"Mean age ({source}): {per}. Holds if every capacity below 10 has a mean "
                f"age ≥ {R.SEVERAL:g} (CI included); partly if some do.",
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
        early = y[t < t.min() + R.SPIKE_WINDOW]
        late = y[t > np.median(t)]
        res[int(cap)] = (float(np.nanmax(early)), float(np.nanmean(late)))
    return res, n_periods


def _unobservable(counts: pd.DataFrame | None) -> pd.Series | None:
    """Mean unobservable targets per update period across the sampled runs (one row per
    run: the scene, hence the count, is the same for every policy and capacity of a run)."""
    if not R.has(counts, "run", "mean_unobservable"):
        return None
    assert counts is not None
    per_run = counts.groupby("run")["mean_unobservable"].first()
    return R.mean_ci_row(per_run.to_numpy(float))


def fig6_claims(
    runs: pd.DataFrame | None,
    curve: pd.DataFrame | None,
    n_nodes: int,
    mean_targets: float,
    observe_prob: float,
    empty_start: bool | None,
    counts: pd.DataFrame | None = None,
    reference: str = R.REFERENCE_POLICY,
) -> list[R.Claim]:
    c_dec = "the network capacity is inversely correlated with the number of missed tracks"
    c_spike = "At the beginning of the simulation, the number of missed tracks spikes"
    c_floor = "this works out to <1 unobservable targets"
    c_full = (
        "Even in the case of full feedback, there is some quantity of missed tracks due to "
        "nodes unobservable to the network"
    )
    c_full_some = f"{c_full} (part 1 of 2: some missed tracks)"
    c_full_why = f"{c_full} (part 2 of 2: as many as the unobservable targets)"
    out: list[R.Claim] = []
    s, source = R.stats_source(runs, "mean_missed", curve, "n_missed", reference)
    if s is None:
        out.append(R.untested(F6, c_dec, "No missed-track data (runs or fig6_targets)."))
    else:
        out.append(R.decreasing(s, F6, c_dec, "missed tracks", source))

    # Start-up spike.
    if not R.has(curve, "capacity", "t", "n_missed"):
        out.append(R.untested(F6, c_spike, "No per-period missed-track table (fig6_targets)."))
    else:
        assert curve is not None
        res, n_periods = _spike(curve)
        per = ", ".join(f"C = {c}: {e:.1f} vs {m:.2f}" for c, (e, m) in sorted(res.items()))
        numbers = (
            f"max missed in the first {R.SPIKE_WINDOW} update periods vs steady-state mean "
            f"(second half): {per}"
        )
        if empty_start is False:
            out.append(
                R.untested(
                    F6,
                    c_spike,
                    "The runs start with the scene near steady state (Poisson(N̄) targets), "
                    "not from the paper's initialization, so its start-up spike is not "
                    f"reproduced as such. For information, the FC's own warm-up: {numbers}.",
                )
            )
        elif n_periods < 2 * R.SPIKE_WINDOW:
            out.append(
                R.untested(F6, c_spike, f"Only {n_periods} update periods: too short to judge.")
            )
        else:
            spikes = {
                c: e >= R.SPIKE_RATIO * m and e - m >= R.SPIKE_MIN for c, (e, m) in res.items()
            }
            n_sp = sum(spikes.values())
            v: R.Verdict = R.HOLDS if n_sp == len(spikes) else R.PARTLY if n_sp else R.FAILS
            start = "" if empty_start else " (judged on the data: the FC starts with no tracks)"
            out.append(
                R.Claim(
                    F6,
                    c_spike,
                    f"{numbers}{start}. A spike: the start-up max is ≥ {R.SPIKE_RATIO:g}× the "
                    f"steady-state mean and ≥ {R.SPIKE_MIN:g} above it. Holds if at every "
                    "capacity; partly if at some.",
                    v,
                )
            )

    # The floor N̄(1 − p_o)^M, and the unobservable targets counted in the simulation.
    floor = mean_targets * (1.0 - observe_prob) ** n_nodes
    arith = f"N̄(1 − p_o)^M = {mean_targets:g} × (1 − {observe_prob:g})^{n_nodes} = {floor:.3f}"
    seen = _unobservable(counts)
    if seen is None:
        out.append(R.untested(F6, c_floor, f"{arith}; no per-period counts (period_counts)."))
    else:
        if seen["ci_high"] < 1:
            v = R.HOLDS
        elif seen["mean"] < 1:
            v = R.PARTLY
        else:
            v = R.FAILS
        out.append(
            R.Claim(
                F6,
                c_floor,
                f"Measured: live targets no node can see, per update period, "
                f"{R.fmt_ci(seen)} (mean over {int(seen['n'])} runs, 95% CI); the paper's "
                f"{arith}. Holds if the CI lies below 1; partly if the mean does.",
                v,
            )
        )

    # Full feedback: (1) some missed tracks, (2) as many as the unobservable targets.
    ref, ref_txt = (
        (float(seen["mean"]), f"the measured unobservable targets, {float(seen['mean']):.3f}")
        if seen is not None
        else (floor, f"N̄(1 − p_o)^M = {floor:.3f} (no measured count)")
    )
    if s is None or n_nodes not in s.index:
        why = f"No missed-track data for C = {n_nodes}."
        out += [R.untested(F6, c_full_some, why), R.untested(F6, c_full_why, why)]
    else:
        r = R.row(s, n_nodes)
        m, lo_, hi_ = float(r["mean"]), float(r["ci_low"]), float(r["ci_high"])
        some = lo_ > 0 if not math.isnan(lo_) else m > 0
        out.append(
            R.Claim(
                F6,
                c_full_some,
                f"Missed tracks at C = {n_nodes} ({source}): {R.fmt_ci(r)}. Holds if above 0 "
                "(with its CI, where there is one).",
                R.HOLDS if some else R.PARTLY if m > 0 else R.FAILS,
            )
        )
        if abs(m - ref) <= R.FLOOR_REL_TOL * ref or lo_ <= ref <= hi_:
            v = R.HOLDS
        elif 0 < m < 2 * ref:
            v = R.PARTLY
        else:
            v = R.FAILS
        out.append(
            R.Claim(
                F6,
                c_full_why,
                f"Missed tracks at C = {n_nodes}: {R.fmt_ci(r)}, against {ref_txt}. Holds if "
                f"within ±{100 * R.FLOOR_REL_TOL:g}% of it or the CI covers it; partly if above 0 "
                "and below twice it.",
                v,
            )
        )
    return out
