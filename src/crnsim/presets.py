"""Named scenarios (presets): the paper's defaults with one change each, the standard suite
of ``crnsim compare`` (docs/policies.md). Below the engine and the experiments, so that
``crnsim.simulate("tight")`` and the suite take them from one place.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from crnsim.model.presets import PRESETS
from crnsim.scenario import Scenario


@dataclass(frozen=True)
class SuiteScenario:
    """A named scenario of the suite: overrides of the paper's defaults, and why."""

    name: str
    changes: dict[str, Any]
    stresses: str
    source: str = "suite"  # or the scenario file it was read from

    def scenario(self) -> Scenario:
        return Scenario(**self.changes)


#: The standard suite (docs/policies.md): the presets, the paper's defaults (Table I, C = 5,
#: 2,000 CPIs) with one change each (:mod:`crnsim.model.presets`).
SUITE: dict[str, SuiteScenario] = {
    name: SuiteScenario(name, changes, stresses) for name, (changes, stresses) in PRESETS.items()
}
