"""The Results section's claims, each checked against the reproduced data.

:func:`evaluate_claims` turns the figure tables (see :mod:`crnsim.figures`) and the per-run
summaries into one row per claim of the paper: the figure, the paper's words, what was
measured, and a verdict. A verdict is computed from the data by the rule stated in
:func:`evaluate_claims`; no outcome is written down in advance.

A note on the network size: the caption of the paper's Fig. 2 says "The simulated network
contains 20 radar nodes", while the Results text says "There are 15 radar nodes in the
network" and calls C = 15 full feedback. crnsim follows the text, M = 15; the caption's 20 is
taken for a typo, and :func:`evaluate_claims` lists it as a "not tested" row.

The verdict machinery and its thresholds are in :mod:`crnsim.paper.rules`; the claims of
each figure in :mod:`crnsim.paper.claims_tracking` (Figs. 1–3) and
:mod:`crnsim.paper.claims_age` (Figs. 4–6).
"""

from __future__ import annotations

from collections.abc import Mapping

import pandas as pd

from crnsim.paper import claims_age as age
from crnsim.paper import claims_tracking as track
from crnsim.paper.rules import COLUMNS, VERDICTS, Claim

__all__ = ["COLUMNS", "VERDICTS", "evaluate_claims"]


def evaluate_claims(
    data: Mapping[str, pd.DataFrame],
    n_nodes: int,
    mean_targets: float,
    observe_prob: float,
    *,
    empty_start: bool | None = None,
    reference: str = "aoi",
) -> pd.DataFrame:
    """Check each claim of the paper's Results section against the reproduced data.

    Parameters
    ----------
    data
        Tables keyed as in :mod:`crnsim.paper.figures` (``fig1_single_track`` or ``fig1``,
        ``fig2_capacity_ecdf``, ``fig3_policy_ecdf``, ``fig4_peak_age``, ``fig5_mean_age``,
        ``fig6_targets``) plus ``runs`` (one row per run: ``policy``, ``capacity``, ``run``,
        ``seed``, ``mean_error``, ``frac_under_5m``, ``mean_age``, ``mean_peak_age``,
        ``mean_missed``), ``turn_flags`` and ``retirements`` (every track of run 0, see
        :mod:`crnsim.paper.tracks`) and ``period_counts`` (per sampled run: ``mean_reports``,
        ``max_reports``, ``mean_unobservable``; see
        :func:`crnsim.paper.reproduce.sampled_runs`). Any may be absent; its claims are then
        "not tested". No verdict rests on the parameters alone.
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
    reference
        The policy swept over the capacities (AoI in the paper): the claims about capacity
        (Figs. 2, 5 and 6) are judged on its runs. Claims naming AoI, UCB or random in
        Figs. 3 and 4 compare those policies, and are "not tested" where one is absent.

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

    Fig. 1 (one node's track of one target; every track of run 0)
      - accurate track (Fig. 1's track): holds if the mean position error ≤ ACCURATE_M
        (5 m); partly if only the median is; else does not hold.
      - flags at turns, and part 1 (turns) of "observes when the target turns and retires",
        over every (node, turn) of run 0: holds if ≥ TURN_SHARE (90%) are flagged within
        FLAG_WINDOW_CPI (10) CPIs; partly if ≥ 90% of the large turns (|Δv|·dt ≥ d_I), or
        half of all, are; else does not hold.
      - part 2 (retires), over every (node, retired target) of run 0: holds if ≥ 90% of the
        nodes drop their track within FLAG_WINDOW_CPI CPIs of the target's last CPI; partly
        if half do.
    Fig. 2 (capacity)
      - C = 10 "very slightly reduced" vs C = M: holds if F_M − F_10 < VERY_SLIGHT_PP (5 pp)
        at every threshold and ≥ 0 on average; partly if < SLIGHT_PP (10 pp) everywhere;
        else does not hold.
      - C = 5 "much worse" than C = M: holds if the largest drop is ≥ MUCH_WORSE_PP (10 pp)
        with separate CIs there; partly if CIs separate at any threshold; else does not hold.
      - C = 2 "reduced", against the next larger capacity (5): holds if significantly lower
        somewhere and significantly higher nowhere; partly if lower somewhere or on average;
        else does not hold.
      - at most N̄ p_o C = 8 targets per update at C = 2: the reports the FC hears per
        update period at C = 2 (one per track of a polled node, an upper bound of the
        targets observed), mean over the sampled runs; holds if its 95% CI stays within
        BOUND_TOL (5%) of the bound; partly if the mean is within 25%.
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
      - "< 1 unobservable targets": the live targets no node can see, counted per update
        period in the sampled runs; holds if the 95% CI across runs lies below 1; partly if
        the mean does.
      - full feedback, part 1 (some missed tracks): holds if the missed tracks at C = M are
        above 0 (CI included); part 2 (as many as the unobservable targets): holds if within
        FLOOR_REL_TOL (±25%) of the measured unobservable count or the CI covers it; partly
        if 0 < mean < 2 × that count.
    """
    fig1 = data.get("fig1_single_track", data.get("fig1"))
    rows: list[Claim] = [
        *track.fig1_claims(fig1),
        *track.turn_claims(data.get("turn_flags")),
        *track.retire_claims(data.get("retirements")),
        *track.fig2_claims(
            data.get("fig2_capacity_ecdf"),
            n_nodes,
            mean_targets,
            observe_prob,
            data.get("period_counts"),
            reference,
        ),
        *track.fig3_claims(data.get("fig3_policy_ecdf")),
        *age.fig4_claims(data.get("fig4_peak_age")),
        *age.fig5_claims(data.get("runs"), data.get("fig5_mean_age"), reference),
        *age.fig6_claims(
            data.get("runs"),
            data.get("fig6_targets"),
            n_nodes,
            mean_targets,
            observe_prob,
            empty_start,
            data.get("period_counts"),
            reference,
        ),
    ]
    return pd.DataFrame([r.__dict__ for r in rows], columns=list(COLUMNS))
