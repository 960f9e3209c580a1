"""Named scenarios (presets): each a base of changes from the paper's defaults.

``paper`` is the paper's setting (Table I, C = 5, 2,000 CPIs) and the default; the others
are the standard suite of ``crnsim compare`` (docs/policies.md): the paper's with one change
each. Plain data, below the scenario, so that :meth:`crnsim.Scenario.preset`,
``crnsim run --preset``, ``preset = "NAME"`` in a file and the suite read one list.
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


def names() -> list[str]:
    """The presets' names, ``paper`` first."""
    return list(PRESETS)


def changes(name: str) -> dict[str, Any]:
    """The changes preset ``name`` makes to the paper's defaults (a copy)."""
    if not isinstance(name, str):
        raise ConfigError(f"preset: must be a preset name, got {name!r}")
    key = name.lower()
    if key not in PRESETS:
        raise ConfigError(f"unknown preset {name!r} (choose from {', '.join(PRESETS)})")
    return dict(PRESETS[key][0])


__all__ = ["PRESETS", "changes", "names"]
