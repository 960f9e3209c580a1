"""The setting of a reproduction: the paper's policies and capacities, or a user's, and
what of it differs from the paper's.

The paper sweeps the capacity C ∈ {15, 10, 5, 2} (C = M = 15 is full feedback) under AoI
and compares AoI, UCB and random at C = 5. ``crnsim reproduce --policy ... --config ...``
keeps that layout for other policies and scenarios: :func:`capacities` gives the swept
capacities of any M, :func:`changes_from_paper` the sentence the report opens with, and
:func:`scenario_table` the report's table of the scenario.
"""

from __future__ import annotations

from collections.abc import Sequence

import pandas as pd

from crnsim.scenario import Scenario

__all__ = [
    "PAPER_CAPACITIES",
    "PAPER_POLICIES",
    "POLICY_CAPACITY",
    "UNITS",
    "capacities",
    "changes_from_paper",
    "scenario_table",
]

PAPER_CAPACITIES = (15, 10, 5, 2)
PAPER_POLICIES = ("aoi", "ucb", "random")
POLICY_CAPACITY = 5


def capacities(n_nodes: int) -> tuple[int, ...]:
    """The capacities of Figs. 2, 5 and 6: C = M (full feedback), 10, 5 and 2, those ≤ M.

    For the paper's M = 15 these are :data:`PAPER_CAPACITIES`.
    """
    return tuple(
        sorted({c for c in (n_nodes, *PAPER_CAPACITIES[1:]) if c <= n_nodes}, reverse=True)
    )


#: Unit of each Scenario field in the report ("" for a dimensionless number or a choice).
#: A test checks that every field of :class:`crnsim.Scenario` has an entry.
UNITS: dict[str, str] = {
    "n_nodes": "nodes",
    "capacity": "nodes per update period",
    "birth_rate": "targets per CPI",
    "retire_prob": "per CPI",
    "turn_prob": "per CPI",
    "region_size": "m",
    "speed_min": "m/s",
    "speed_max": "m/s",
    "initial_scene": "",
    "retire_on_exit": "",
    "observe_prob": "",
    "variance_shape": "",
    "variance_scale": "m²",
    "process_noise": "m²/s⁴",
    "flag_threshold": "m",
    "flag_hold": "CPIs",
    "track_timeout": "CPIs or update periods (timeout_unit)",
    "timeout_unit": "",
    "report_variance": "",
    "update_prob": "per CPI",
    "fusion": "",
    "age_unit": "",
    "between_updates": "",
    "alpha": "",
    "beta": "",
    "gamma": "",
    "n_cpi": "CPIs",
    "dt": "time unit of speeds",
    "gospa_cutoff": "m",
    "gospa_order": "",
}


def scenario_table(sc: Scenario) -> pd.DataFrame:
    """The scenario for the report: ``Symbol``, ``Parameter`` (field), ``Value``, ``Unit``,
    ``Meaning`` (the field's description, without its symbol)."""
    rows = []
    for name, value in sc.to_dict().items():
        info = sc.field_info(name)
        desc = ((info.description if info is not None else "") or "").strip()
        head, _, rest = desc.partition(", ")
        symbolic = bool(rest) and len(head) <= 12 and " " not in head.replace(" (p_v)", "")
        rows.append(
            {
                "Symbol": head if symbolic else "",
                "Parameter": name,
                "Value": value,
                "Unit": UNITS.get(name, ""),
                "Meaning": (rest if symbolic else desc).rstrip("."),
            }
        )
    return pd.DataFrame(rows)


def changes_from_paper(policies: Sequence[str], base: Scenario, *, quick: bool = False) -> str:
    """What differs from the paper's setting, in a sentence or two ("" if nothing does).

    ``policies`` are the labels of the runs' policies, the first swept over the
    capacities; ``base`` is their scenario (its capacity is swept, so it does not count,
    nor, with ``quick``, the shortened runs).
    """
    parts = []
    if tuple(policies) != PAPER_POLICIES:
        first, rest = policies[0], ", ".join(policies[1:])
        parts.append(
            f"Not the paper's policies: {first} takes AoI's place (swept over the capacities "
            f"in Figs. 1, 2, 5 and 6 and in the claims about capacity)"
            + (f", compared at C = {POLICY_CAPACITY} with {rest}" if rest else "")
            + " (the paper's: aoi, ucb, random). The claims that name AoI, UCB or random in "
            "Figs. 3 and 4 are judged only where those policies ran."
        )
    paper = Scenario(n_cpi=base.n_cpi) if quick else Scenario()
    ours, theirs = base.to_dict(), paper.to_dict()
    fields = [
        f"{name} = {ours.get(name, 'not set')!r} (paper: {theirs.get(name, 'not set')!r})"
        for name in {**ours, **theirs}
        if name != "capacity" and ours.get(name) != theirs.get(name)
    ]
    if fields:
        parts.append("Not the paper's scenario: " + "; ".join(fields) + ".")
    return " ".join(parts)
