"""The ``capacity`` family: how many reports the fusion center takes per update period.

``fixed``: C reports in every update period (C ≥ M is full feedback). The family is closed
in this version: the period loop takes one C for the whole run.
"""

from __future__ import annotations

from typing import ClassVar

from pydantic import Field

from crnsim.model.base import Component
from crnsim.model.registry import Family, add_family


class Capacity(Component):
    """Base of the ``capacity`` family."""

    family = "capacity"

    @property
    def peak(self) -> int:
        """The most reports the FC takes in any period (the width of a selection)."""
        raise NotImplementedError


class FixedCapacity(Capacity):
    """The paper's capacity: C nodes polled in every update period."""

    kind = "fixed"
    aliases: ClassVar[dict[str, str]] = {"c": "capacity"}

    c: int = Field(
        5,
        ge=1,
        le=10_000,
        description="C, nodes polled per update period; C >= M is full feedback.",
    )

    @property
    def peak(self) -> int:
        return self.c


FAMILY = add_family(
    Family(
        "capacity",
        Capacity,
        "fixed",
        open=False,
        summary="how many reports the FC takes per period",
        waits_for="the period loop takes one C per run (rate limits come with the "
        "capacity kernels)",
    )
)
FAMILY.register(FixedCapacity)

__all__ = ["FAMILY", "Capacity", "FixedCapacity"]
