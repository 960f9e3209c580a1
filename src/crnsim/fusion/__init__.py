"""Fusion rules: how the fusion center combines several nodes' reports of one track."""

from crnsim.errors import ConfigError
from crnsim.fusion.base import Fusion, FusionRule, fuse_groups
from crnsim.fusion.closest import ClosestFusion
from crnsim.fusion.information import InformationFusion
from crnsim.fusion.intersection import CovarianceIntersection
from crnsim.fusion.mean import MeanFusion

RULES: dict[str, type[FusionRule]] = {
    "mean": MeanFusion,
    "information": InformationFusion,
    "covariance-intersection": CovarianceIntersection,
    "closest": ClosestFusion,
}


def make_rule(name: str) -> FusionRule:
    """The fusion rule called ``name`` (see :data:`RULES`)."""
    try:
        rule: FusionRule = RULES[name]()
    except KeyError:
        raise ConfigError(
            f"unknown fusion rule {name!r} (choose from {', '.join(RULES)})"
        ) from None
    return rule


#: The compiled kernels' code of each rule name.
CODES: dict[str, int] = {name: int(rule.code) for name, rule in RULES.items()}

__all__ = [
    "CODES",
    "RULES",
    "ClosestFusion",
    "CovarianceIntersection",
    "Fusion",
    "FusionRule",
    "InformationFusion",
    "MeanFusion",
    "fuse_groups",
    "make_rule",
]
