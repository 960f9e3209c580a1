"""Fusion rules: how the fusion center combines several nodes' reports of one track."""

from crnsim.errors import ConfigError
from crnsim.fusion.base import FusionRule
from crnsim.fusion.information import InformationFusion
from crnsim.fusion.intersection import CovarianceIntersection
from crnsim.fusion.mean import MeanFusion

RULES: dict[str, type] = {
    "mean": MeanFusion,
    "information": InformationFusion,
    "covariance-intersection": CovarianceIntersection,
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


__all__ = [
    "RULES",
    "CovarianceIntersection",
    "FusionRule",
    "InformationFusion",
    "MeanFusion",
    "make_rule",
]
