"""The closest report: each track takes the report of the node nearest to the target.

The journal's FC corrects each track with the report of the closest reporting node: with
range-dependent noise, that node measured it best. The FC ranks a report by the distance
from the reporting node to the position the node reports (the FC knows where its nodes
are); the smallest wins, the first report of equals on a tie.
"""

from __future__ import annotations

from crnsim.fusion.base import Fusion, FusionRule


class ClosestFusion(FusionRule):
    """The report of the closest reporting node, taken whole (state and covariance)."""

    name = "closest"
    code = Fusion.CLOSEST
