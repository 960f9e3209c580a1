"""The ``association`` family: which measurement belongs to which track.

``truth``: perfect association by the targets' true ids, at the nodes and at the fusion
center (the paper's assumption). The family is closed in this version: association by truth
is built into the node stage and the fusion center.
"""

from __future__ import annotations

from crnsim.model.base import Component
from crnsim.model.registry import Family, add_family


class Association(Component):
    """Base of the ``association`` family."""

    family = "association"


class TruthAssociation(Association):
    """Perfect association by true target ids (no options)."""

    kind = "truth"


FAMILY = add_family(
    Family(
        "association",
        Association,
        "truth",
        open=False,
        summary="which measurement belongs to which track",
        waits_for="association by the truth is built into the node stage and the fusion "
        "center (measured association comes with detections and clutter)",
    )
)
FAMILY.register(TruthAssociation)

__all__ = ["FAMILY", "Association", "TruthAssociation"]
