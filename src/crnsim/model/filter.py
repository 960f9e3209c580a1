"""The ``filter`` family: the node's tracker, its track management and its flag.

``kf``: a constant-velocity Kalman filter per (node, target) track, initiated at rest at the
first measurement, retired after τ missed measurements; a CPI is interesting on an
initiation, a retirement or an innovation ≥ d_I, and the flag A_k is held a_max CPIs
(docs/model.md, "Nodes"). The family is closed in this version: the node stage runs the
Kalman filter in its own compiled kernel.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from crnsim.model.base import Component
from crnsim.model.registry import Family, add_family


class Filter(Component):
    """Base of the ``filter`` family."""

    family = "filter"


class KalmanFilter(Filter):
    """The paper's tracker: a constant-velocity Kalman filter per node track."""

    kind = "kf"

    process_noise: float = Field(
        0.05, ge=0.0, le=1e6, description="q, constant-velocity process-noise intensity (m²/s⁴)."
    )
    flag_threshold: float = Field(
        5.0, ge=0.0, le=1e12, description="d_I, innovation that makes a CPI interesting (m)."
    )
    flag_hold: int = Field(
        10,
        ge=1,
        le=10_000_000,
        description="a_max, CPIs a raised flag A_k is held without a new event.",
    )
    track_timeout: int = Field(
        3,
        ge=1,
        le=10_000_000,
        description="τ, missed measurements after which a node retires a track.",
    )
    timeout_unit: Literal["cpi", "update"] = Field(
        "cpi",
        description="Unit of τ: consecutive CPIs without a measurement (default), or update "
        "periods since the last measurement (the paper's wording).",
    )


FAMILY = add_family(
    Family(
        "filter",
        Filter,
        "kf",
        open=False,
        summary="the node's tracker",
        waits_for="the node stage runs its own Kalman kernel (IMM filters come with the "
        "filter kernels)",
    )
)
FAMILY.register(KalmanFilter)

__all__ = ["FAMILY", "Filter", "KalmanFilter"]
