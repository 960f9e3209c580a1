"""Named scenarios (presets): each a base of changes from the paper's defaults.

``paper`` is the paper's setting (Table I, C = 5, 2,000 CPIs) and the default; the next
six are the standard suite of ``crnsim compare`` (docs/policies.md): the paper's with one
change each. ``journal`` is the authors' journal network as far as crnsim has it
(docs/components.md); it is not in the suite. Plain data, below the scenario, so that
:meth:`crnsim.Scenario.preset`, ``crnsim run --preset``, ``preset = "NAME"`` in a file and
the suite read one list.
"""

from __future__ import annotations

from typing import Any

from crnsim.errors import ConfigError

#: name → (the changes from the paper's defaults, what the preset stresses).
PRESETS: dict[str, tuple[dict[str, Any], str]] = {
    "paper": ({}, "the paper's setting"),
    "tight": ({"capacity": 2}, "severe bandwidth limit"),
    "maneuvering": ({"turn_prob": 0.05}, "frequent turns"),
    "dense": ({"birth_rate": 0.3}, "many targets"),
    "sparse": ({"observe_prob": 0.1}, "few nodes see each target"),
    "large": ({"n_nodes": 60, "capacity": 10, "birth_rate": 0.4}, "a larger network"),
    "poor-sensors": ({"variance_scale": 10.0}, "noisy nodes"),
}

#: Presets that are not in the suite: name → (changes, what the preset is).
OTHERS: dict[str, tuple[dict[str, Any], str]] = {
    "journal": (
        {
            "n_nodes": 20,
            "dt": 0.2,
            "update_prob": 1.0,
            "targets.kind": "journal",
            "layout.kind": "uniform",
            "sensing.kind": "disk",
            "sensing.coverage": 0.1,
            "noise.kind": "range",
            "noise.sigma0": 0.01,
            "capacity.kind": "rate",
            "capacity.rate": 0.25,
            "fusion.kind": "closest",
        },
        "the authors' journal network: positions, disks, range noise, a rate limit",
    ),
}


def names() -> list[str]:
    """The presets' names, ``paper`` first, the suite's, then the others."""
    return [*PRESETS, *OTHERS]


def changes(name: str) -> dict[str, Any]:
    """The changes preset ``name`` makes to the paper's defaults (a copy)."""
    if not isinstance(name, str):
        raise ConfigError(f"preset: must be a preset name, got {name!r}")
    key = name.lower()
    every = {**PRESETS, **OTHERS}
    if key not in every:
        raise ConfigError(f"unknown preset {name!r} (choose from {', '.join(every)})")
    return dict(every[key][0])


__all__ = ["OTHERS", "PRESETS", "changes", "names"]
