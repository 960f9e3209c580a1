"""The network's replaceable parts: one family of components each (docs/components.md).

=============  =========================================  ==================  ======
family         what it decides                            paper's kind        open
=============  =========================================  ==================  ======
targets        how targets are born, move and retire      ``paper``           no
layout         where the radar nodes are                  ``none``            yes
sensing        which node can see which target            ``paper``           yes
noise          each measurement's error                   ``inverse-gamma``   yes
filter         the node's tracker                         ``kf``              no
association    which measurement belongs to which track   ``truth``           no
fusion         how the FC combines reports of one track   ``mean``            no
capacity       how many reports the FC takes per period   ``fixed``           no
channel        what happens to a report on its way        ``perfect``         no
=============  =========================================  ==================  ======

The selection policy is the tenth family; it has its own registry
(:mod:`crnsim.policies`). A scenario holds one component of each family
(``Scenario().components.sensing``); the paper's is each family's default.
"""

from __future__ import annotations

from typing import Any

from crnsim.model import (
    association,
    capacity,
    channel,
    filter,
    fusion,
    layout,
    noise,
    sensing,
    targets,
)
from crnsim.model.base import Component
from crnsim.model.registry import Family, families, family
from crnsim.model.sections import FAMILY_NAMES, Components, build_components

_ = (targets, layout, sensing, noise, filter, association, fusion, capacity, channel)  # in order


def register(family_name: str, cls: type[Component], *, replace: bool = False) -> type[Component]:
    """Register the component class ``cls`` under its ``kind`` in ``family_name``.

    Returns ``cls``. Raises :class:`~crnsim.ConfigError` for a class of another family, a
    malformed or taken kind, or a family that takes only crnsim's own kinds.
    """
    return family(family_name).register(cls, replace=replace)


def available(family_name: str) -> list[str]:
    """The kinds of a family: registered ones first, then entry points."""
    return family(family_name).available()


def component(family_name: str, spec: Any) -> Component:
    """The component a spec string (``"disk:coverage=0.1"``), a table (``{"kind": "disk"}``)
    or a component object names, validated."""
    return build_components({family_name: spec}).get(family_name)


def describe(family_name: str | None = None) -> str:
    """Every family (or one), its kinds and their options with defaults, as plain text of
    at most 80 columns: what ``crnsim components`` prints."""
    import textwrap

    lines: list[str] = []
    for fam in families() if family_name is None else [family(family_name)]:
        state = "your own kinds run too" if fam.open else "only crnsim's kinds, for now"
        lines.append(f"{fam.name}: {fam.summary} ({state})")
        for kind in fam.available():
            try:
                cls = fam.lookup(kind)
            except Exception as exc:  # a broken entry point is listed, not fatal
                lines.append(f"  {kind}: cannot load ({exc})")
                continue
            default = " (default)" if kind == fam.default else ""
            doc = (cls.__doc__ or "").strip().splitlines()[0] if cls.__doc__ else ""
            lines += textwrap.wrap(
                f"{kind}{default}: {doc}", 78, initial_indent="  ", subsequent_indent="    "
            )
            for name, info in cls.model_fields.items():
                alias = cls.aliases.get(name)
                also = f" (or {alias})" if alias else ""
                text = f"{fam.name}.{name}{also} = {_shown(info)}: {info.description or ''}"
                lines += textwrap.wrap(text, 78, initial_indent="    ", subsequent_indent="      ")
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def _shown(info: Any) -> str:
    """An option's default as ``crnsim components`` shows it: required, or short."""
    if info.is_required():
        return "(required)"
    value = info.get_default(call_default_factory=True)
    return f"{value:.6g}" if isinstance(value, float) else repr(value)


__all__ = [
    "FAMILY_NAMES",
    "Component",
    "Components",
    "Family",
    "available",
    "build_components",
    "component",
    "describe",
    "families",
    "family",
    "register",
]
