"""Named scenarios (presets): the paper's defaults with one change each, the standard suite
of ``crnsim compare`` (docs/policies.md). Below the engine and the experiments, so that
``crnsim.simulate("tight")`` and the suite take them from one place.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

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


#: The standard suite (docs/policies.md): the paper's defaults (Table I, C = 5, 2,000 CPIs)
#: with one change each.
SUITE: dict[str, SuiteScenario] = {
    s.name: s
    for s in (
        SuiteScenario("paper", {}, "the paper's setting"),
        SuiteScenario("tight", {"capacity": 2}, "severe bandwidth limit"),
        SuiteScenario("maneuvering", {"turn_prob": 0.05}, "frequent turns"),
        SuiteScenario("dense", {"birth_rate": 0.3}, "many targets"),
        SuiteScenario("sparse", {"observe_prob": 0.1}, "few nodes see each target"),
        SuiteScenario(
            "large", {"n_nodes": 60, "capacity": 10, "birth_rate": 0.4}, "a larger network"
        ),
        SuiteScenario("poor-sensors", {"variance_scale": 10.0}, "noisy nodes"),
    )
}
