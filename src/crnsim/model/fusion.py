"""The ``fusion`` family: how the fusion center combines the reports of one track.

``mean`` (the paper's simple average), ``information`` (information-weighted) and
``covariance-intersection``; each with the options every fusion center has: which variance a
node reports, and what the FC's estimate does between updates. The rules themselves are one
compiled function (:func:`crnsim.fusion.fuse_groups`); the family is closed in this version.
"""

from __future__ import annotations

from typing import ClassVar, Literal

from pydantic import Field

from crnsim.fusion.base import Fusion as Code
from crnsim.model.base import Component
from crnsim.model.registry import Family, add_family


class Fusion(Component):
    """Base of the ``fusion`` family: the options every fusion rule shares."""

    family = "fusion"
    code: ClassVar[int] = -1

    report_variance: Literal["measurement", "filter"] = Field(
        "measurement",
        description="Variance a node reports per track: σ_kj (default) or the filter's "
        "per-axis position variance.",
    )
    between_updates: Literal["hold", "predict"] = Field(
        "hold",
        description="FC estimate between updates: hold the last fused state (default) or "
        "predict it forward with the constant-velocity model.",
    )


class MeanFusion(Fusion):
    """The paper's rule: the simple average of the reported states and covariances."""

    kind = "mean"
    code = int(Code.MEAN)


class InformationFusion(Fusion):
    """Information-weighted fusion: P⁻¹ = Σ Pᵢ⁻¹, x = P Σ Pᵢ⁻¹ xᵢ."""

    kind = "information"
    code = int(Code.INFORMATION)


class IntersectionFusion(Fusion):
    """Covariance intersection, with weights ωᵢ ∝ 1/tr Pᵢ."""

    kind = "covariance-intersection"
    code = int(Code.INTERSECTION)


class ClosestFusion(Fusion):
    """The report of the node closest to the target (the journal's FC): each track takes
    the report whose node is nearest to the position it reports. Needs node positions."""

    kind = "closest"
    code = int(Code.CLOSEST)
    needs_positions: ClassVar[bool] = True


FAMILY = add_family(
    Family(
        "fusion",
        Fusion,
        "mean",
        open=False,
        summary="how the FC combines the reports of one track",
        waits_for="the fusion rules are branches of one compiled step (a user's rule needs "
        "the fusion kernels)",
    )
)
for _cls in (MeanFusion, InformationFusion, IntersectionFusion, ClosestFusion):
    FAMILY.register(_cls)

__all__ = [
    "FAMILY",
    "ClosestFusion",
    "Fusion",
    "InformationFusion",
    "IntersectionFusion",
    "MeanFusion",
]
