"""What a component is: one replaceable part of the network, with its own validated options.

A component is a frozen pydantic model. Its fields are its options, each with a range and a
description (the paper's symbol first, as the scenario's fields have); its class attributes
say which family it belongs to and under which kind it is registered. A family's base class
(:class:`~crnsim.model.sensing.Sensing`, say) adds the methods the engine calls.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict, model_validator

from crnsim.specs import format_value

#: The registered kinds of each family: family → kind → class (filled by
#: :mod:`crnsim.model.registry`, which owns the lookups).
KINDS: dict[str, dict[str, type[Component]]] = {}


class Component(BaseModel):
    """Base of every component of every family (see :mod:`crnsim.model`).

    Class attributes
    ----------------
    family : str
        The family it belongs to (``"sensing"``); set by the family's base class.
    kind : str
        The name it is registered under (``"paper"``, ``"disk"``); a component used by its
        import path (``"mymod:Half"``) needs none.
    aliases : dict[str, str]
        Option → the flat :class:`~crnsim.Scenario` name that sets it too (the paper's
        components only: ``capacity`` sets the fixed capacity's ``c``).
    stream : str
        Where its random draws come from: ``"own"`` (a stream of its own, spawned from the
        run's seed: changing this component changes no other draw), or ``"scene"`` (the
        scene stream, at the place the paper's run draws it; the paper's components only,
        so that their runs keep their results).
    needs_positions : bool
        Whether it needs the nodes' positions (a ``layout`` other than ``none``).
    """

    model_config = ConfigDict(
        frozen=True, extra="forbid", validate_default=True, allow_inf_nan=False, strict=True
    )

    family: ClassVar[str] = ""
    kind: ClassVar[str] = ""
    aliases: ClassVar[dict[str, str]] = {}
    stream: ClassVar[str] = "own"
    needs_positions: ClassVar[bool] = False

    @classmethod
    def __pydantic_init_subclass__(cls, **kwargs: Any) -> None:
        """Refuse an option that would hide an attribute of a base class (pydantic only
        warns, and the base's property would then be read instead of the option)."""
        super().__pydantic_init_subclass__(**kwargs)
        for name in cls.__pydantic_fields__:
            for base in cls.__mro__[1:]:
                if base is BaseModel or not issubclass(base, Component):
                    continue
                if name in vars(base) and name not in getattr(base, "__pydantic_fields__", {}):
                    raise TypeError(
                        f"{cls.__qualname__}: option {name!r} hides "
                        f"{base.__qualname__}.{name}; give the option another name"
                    )

    @model_validator(mode="before")
    @classmethod
    def _numpy_scalars(cls, data: Any) -> Any:
        """NumPy scalars as the Python numbers they hold (np.bool_ stays a bool)."""
        if isinstance(data, dict):
            return {k: v.item() if isinstance(v, np.generic) else v for k, v in data.items()}
        return data

    def options(self) -> dict[str, Any]:
        """Every option's value, in field order."""
        return {name: getattr(self, name) for name in type(self).model_fields}

    def changed(self) -> dict[str, Any]:
        """The options that differ from their defaults, in field order."""
        default = type(self)()
        return {k: v for k, v in self.options().items() if v != getattr(default, k)}

    def spec(self) -> str:
        """The spec string that builds this component again: ``"disk:coverage=0.1"``."""
        head = kind_of(type(self))
        opts = ",".join(f"{k}={format_value(v)}" for k, v in self.changed().items())
        return f"{head}:{opts}" if opts else head

    def __str__(self) -> str:
        return self.spec()


def kind_of(cls: type[Component]) -> str:
    """The text that names ``cls`` in a spec: its kind if registered as such, else its import
    path (``"mymod:Half"``)."""
    if cls.kind and KINDS.get(cls.family, {}).get(cls.kind) is cls:
        return cls.kind
    return f"{cls.__module__}:{cls.__qualname__}"


#: The spawn key that makes a family's own stream out of a run's stream seed (far from any
#: child a run spawns): the targets, layout, sensing and noise from the scene stream's seed,
#: the capacity from the policy stream's (so that C_t is the same for every policy).
OWN_STREAM = {
    "sensing": 1 << 40,
    "noise": (1 << 40) + 1,
    "layout": (1 << 40) + 2,
    "targets": (1 << 40) + 3,
    "capacity": (1 << 40) + 5,
}


def own_stream(rng: np.random.Generator, family: str) -> np.random.Generator:
    """A family's own stream: a child of ``rng``'s seed, so that its draws move no other
    draw of the run (``rng`` itself is not advanced)."""
    seq = rng.bit_generator.seed_seq
    if not isinstance(seq, np.random.SeedSequence):  # pragma: no cover - default_rng's always is
        raise TypeError("a run's stream must come from a SeedSequence")
    child = np.random.SeedSequence(seq.entropy, spawn_key=(*seq.spawn_key, OWN_STREAM[family]))
    return np.random.default_rng(child)
