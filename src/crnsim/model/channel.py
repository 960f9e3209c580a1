"""The ``channel`` family: what happens to a report on its way to the fusion center.

``perfect``: every polled report arrives in the period it is sent. The family is closed in
this version: the fusion center takes the reports as sent.
"""

from __future__ import annotations

from crnsim.model.base import Component
from crnsim.model.registry import Family, add_family


class Channel(Component):
    """Base of the ``channel`` family."""

    family = "channel"


class PerfectChannel(Channel):
    """Every report arrives, at once (no options)."""

    kind = "perfect"


FAMILY = add_family(
    Family(
        "channel",
        Channel,
        "perfect",
        open=False,
        summary="what happens to a report on its way",
        waits_for="the fusion center takes the reports as sent (lossy and delayed links "
        "come with the channel kernels)",
    )
)
FAMILY.register(PerfectChannel)

__all__ = ["FAMILY", "Channel", "PerfectChannel"]
