"""Compiled kernels (numba, the optional extra ``crnsim[fast]``).

Each kernel performs exactly the floating-point operations of its numpy reference, in the
same order and without fused multiply-adds (no fastmath), so the two paths give
bit-identical results; the tests check this. Import :data:`AVAILABLE` to know whether numba
is installed.
"""

from __future__ import annotations

import importlib.util
import math
from typing import Any

AVAILABLE = importlib.util.find_spec("numba") is not None


def _filter_loop(
    state: Any,
    cov: Any,
    track_of: Any,
    z: Any,
    var_of: Any,
    meas_start: Any,
    update_end: Any,
    begun: Any,
    is_update: Any,
    snap_offsets: Any,
    snap_track: Any,
    dt: float,
    qpp: float,
    qpv: float,
    qvv: float,
    innovation: Any,
    snap_state: Any,
    snap_cov: Any,
) -> None:  # pragma: no cover - compiled
    """The node filters of a whole run; see ``crnsim.nodes._filter_loop_numpy``."""
    two_dt = 2.0 * dt
    dt2 = dt * dt
    i = 0
    for n in range(begun.shape[0]):
        for t in range(begun[n]):
            state[t, 0] += dt * state[t, 2]
            state[t, 1] += dt * state[t, 3]
            pp = cov[t, 0]
            pv = cov[t, 1]
            vv = cov[t, 2]
            cov[t, 0] = pp + two_dt * pv + dt2 * vv + qpp
            cov[t, 1] = pv + dt * vv + qpv
            cov[t, 2] = vv + qvv
        for r in range(meas_start[n], update_end[n]):
            t = track_of[r]
            rx = z[r, 0] - state[t, 0]
            ry = z[r, 1] - state[t, 1]
            pp = cov[t, 0]
            pv = cov[t, 1]
            var = var_of[r]
            s = pp + var
            k_pos = pp / s
            k_vel = pv / s
            state[t, 0] += k_pos * rx
            state[t, 1] += k_pos * ry
            state[t, 2] += k_vel * rx
            state[t, 3] += k_vel * ry
            cov[t, 2] -= k_vel * pv
            shrink = var / s
            cov[t, 1] = pv * shrink
            cov[t, 0] = pp * shrink
            innovation[r] = math.sqrt(rx * rx + ry * ry)
        if is_update[n]:
            for row in range(snap_offsets[i], snap_offsets[i + 1]):
                t = snap_track[row]
                for c in range(4):
                    snap_state[row, c] = state[t, c]
                for c in range(3):
                    snap_cov[row, c] = cov[t, c]
            i += 1


filter_loop: Any = None
if AVAILABLE:
    import numba

    filter_loop = numba.njit(cache=True, nogil=True)(_filter_loop)
