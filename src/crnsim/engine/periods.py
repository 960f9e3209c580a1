"""The compiled loop over a block's update periods, for any policy that has compiled kernels.

:func:`run_periods` names no policy: it takes the policy's compiled ``select`` and
``observe`` as arguments (numba compiles one specialisation of the loop for each pair, with
direct calls, as fast as if the loop had been written for that policy) and the policy's own
state, a structure numba understands. The built-in policies reach it exactly as a user's
compiled policy does (:mod:`crnsim.policies.compiled`).

This module imports no policy, so a policy module may import it to define its cached entry
point (see :class:`crnsim.policies.compiled.Kernels`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from crnsim import fusion_center as fcm
from crnsim.engine.jit import njit

#: ``status`` of :func:`run_periods`: [problem (0 none, 1 a node out of range, 2 repeated
#: nodes, 3 a count below 0 or above the width, 4 not exactly the width), period of the
#: problem, and an input: 1 if every selection must be exactly the width (a policy the FC
#: runs selects C nodes; only pushes vary in number)].
PROBLEM, PERIOD, EXACT = range(3)


def _run_periods(
    select: Any,
    observe: Any,
    state: Any,
    fc: Any,
    prm: Any,
    sn: Any,
    rec: Any,
    rep: Any,
    first_period: int,
    p_start: int,
    status: Any,
) -> int:
    """Run the block's update periods from ``p_start`` on with a compiled policy.

    Each period: poll (step 1), ``n = select(state, fc, prm, sn, p, t, available,
    out[:C_t])`` (step 2: K[t] is ``out[:n]``; C_t is ``sn.capacity[p]``, at most the
    record's width; with ``status[EXACT]`` set, n must be C_t), steps 3–8, then
    ``observe(state, out[:n], rep)``. A selection out of range or repeated stops the loop
    with ``status[PROBLEM]`` set (compiled code has no bounds checks, so it is checked
    here for every policy). Returns the index of the first period not run: the block's end,
    or a period for which ``rec`` has no room (the caller grows it and calls again), or the
    period of a problem.
    """
    width = rec.selected.shape[1]
    m = rec.available.shape[1]
    flag_hold = int(prm[fcm.P_FLAG_HOLD])
    out = np.empty(width, dtype=np.intp)
    for p in range(p_start, sn.cpis.shape[0]):
        if not fcm.has_room(fc, sn, p, rec):
            return p
        i = first_period + p
        available = rec.available[i]
        fcm.poll(fc, sn.last_event[p], sn.cpis[p], flag_hold, available)
        k = sn.capacity[p]  # C_t, at most the width
        n = select(state, fc, prm, sn, p, i + 1, available, out[:k])
        if n < 0 or n > k:
            problem = 3
        elif status[EXACT] != 0 and n != k:
            problem = 4
        else:
            problem = fcm.check_selection(out[:n], m, fc.chosen)
        if problem:
            status[PROBLEM], status[PERIOD] = problem, p
            return p
        fcm.apply(fc, prm, sn, p, i, out[:n], rec, rep)
        observe(state, out[:n], rep)
    return sn.cpis.shape[0]


#: The loop, inlined into its caller: what a policy's cached entry point calls with its
#: kernels as globals. (numba cannot cache a function that passes a compiled function as a
#: value; once inlined, the kernels are called as the globals they are.)
run_periods = njit(_run_periods, inline=True)

#: The same loop, compiled in memory only, called from Python with the kernels as
#: arguments: for kernels that bring no cached entry point of their own (a user's), whose
#: specialisations numba could not find on disk again.
run_periods_uncached = njit(_run_periods, cache=False)
