"""Compiled policies: kernels that run inside the engine's compiled loop, whoever wrote them.

A policy runs compiled when it has a method ``kernels(setting)`` that returns
:class:`Kernels`: a compiled ``select`` and ``observe`` (numba ``@njit`` functions, crnsim's
own or a user's) and the policy's state, a structure numba understands (a named tuple of
arrays; arrays are mutable, scalars are not). The engine's loop
(:func:`crnsim.engine.periods.run_periods`) takes them as arguments and names no policy;
every built-in policy is written this way.

The kernels' signatures::

    select(state, fc, prm, sn, p, t, available, out) -> int
    observe(state, selected, reports) -> None

``select`` writes K[t] into ``out[:n]`` and returns n: exactly ``out.shape[0]``, min(C, M),
for a policy the FC runs; a distributed policy returns how many nodes pushed.
``available`` (M,) bool is 𝒜[t], ``t`` the update period (1, 2, ...), ``p`` the
period's index in the block. :func:`fc_view` gives what the FC knows from
``fc, prm, sn, p``: the arrays of a :class:`~crnsim.policies.View`. ``observe`` gets
K[t] and the period's reports (``reports.node[:reports.n[0]]``, ``reports.track_id``,
``reports.variance``; ``reports.n[1]`` is the number of FC tracks after fusion). The
engine checks every selection (distinct nodes in range, exactly min(C, M) of them unless
the nodes push) before it uses it.

A policy that also defines ``select(view, rng)`` must give the same answers from both (the
built-ins call the same compiled functions from both). A subclass that overrides
``select``, ``observe`` or ``reset`` below the class that defines ``kernels`` runs as the
Python policy it is: its kernels would not know of the override.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any, NamedTuple

from crnsim import fusion_center as fcm
from crnsim.engine.jit import njit
from crnsim.errors import ConfigError
from crnsim.scenario import Scenario

#: The Python hooks a compiled policy's kernels stand in for.
HOOKS = ("select", "observe", "reset")


class Setting(NamedTuple):
    """What the engine tells a compiled policy before a run.

    Attributes
    ----------
    scenario : Scenario
        The run's configuration.
    n_node_tracks : int
        P, the number of node tracks of the run (for per-node-track state).
    truth : TargetHistory or None
        The ground truth, given only to a policy with ``uses_ground_truth = True``.
    node_positions : (M, 2) float or None
        Where the nodes are (m), known to the FC; None on a network without positions
        (layout ``none``, the paper's).
    """

    scenario: Scenario
    n_node_tracks: int
    truth: Any = None
    node_positions: Any = None


def possible_capacities(scenario: Scenario) -> list[int]:
    """Every C_t an update period of ``scenario`` can have (the capacity component's)."""
    return scenario.components.capacity.possible(scenario.n_nodes, scenario.dt)


class Kernels(NamedTuple):
    """A compiled policy as the engine runs it.

    Attributes
    ----------
    select, observe
        The compiled kernels (see the module doc for their signatures).
    state
        The policy's state for the run, a structure numba understands.
    width : int
        The nodes one period takes: ``setting.scenario.n_selected`` (min(C, M)) for a
        policy the FC runs, which must select exactly that many; M for a distributed
        policy (``distributed = True``: its nodes push, at most M).
    block : callable or None
        ``block(state, rng, n_periods) -> state`` before each block of update periods, in
        Python: for draws made a block at a time (the policy stream ``rng``).
    finish : callable or None
        ``finish(state)`` after the run: writes what was learned back to the policy object.
    run : compiled function or None
        A module-level function ``run(state, fc, prm, sn, rec, rep, first_period, p_start,
        status)``, compiled with :func:`crnsim.engine.jit.njit` (whose disk cache is keyed
        by the source of every crnsim module its file imports, so an edit of the loop or a
        step never reuses a stale loop; numba's own ``cache=True`` is not), that returns
        ``run_periods(select, observe, state, ...)``: the loop specialised on these kernels
        and cached on disk. Without it (the usual case for a user's policy) the engine
        compiles the loop for the kernels once per process (a second or two).
    """

    select: Any
    observe: Any
    state: Any
    width: int
    block: Callable[[Any, Any, int], Any] | None = None
    finish: Callable[[Any], None] | None = None
    run: Any = None


@njit
def no_observe(state: Any, selected: Any, reports: Any) -> None:
    """An ``observe`` kernel for a policy that learns nothing."""


@njit
def fc_view(fc: Any, prm: Any, sn: Any, p: int, n_nodes: int, track_variance: bool) -> Any:
    """What the FC knows in period ``p``: (ages, visibility, variances, track_variance).

    Fresh arrays, as in a :class:`~crnsim.policies.View`: ages (J,) Δ_j[t − 1];
    visibility (M, J) int8 (``crnsim.codes``); variances (M, J), NaN unless visible;
    track_variance (J,) s_j, computed only when ``track_variance`` is true (else left
    unset: skip the cost when the policy does not read it).
    """
    return fcm.gathered(fc, prm, sn.cpis[p], n_nodes, track_variance)


def _owner(cls: type, name: str) -> int:
    """Position in ``cls``'s MRO of the class that defines ``name`` (lower: more derived)."""
    for i, klass in enumerate(cls.__mro__):
        if name in vars(klass):
            return i
    return len(cls.__mro__)


def runs_compiled(policy: object) -> bool:
    """Whether ``policy``'s kernels stand for all its Python hooks (see the module doc)."""
    cls = type(policy)
    if not callable(getattr(cls, "kernels", None)):
        return False
    own = _owner(cls, "kernels")
    return all(_owner(cls, hook) >= own for hook in HOOKS)


def python_twin(policy: object) -> Any:
    """The same policy, as an instance of a subclass whose ``select`` calls the original:
    the engine runs it through the Python driver (to check that both paths agree)."""
    cls: type = type(policy)

    def select(self: Any, view: Any, rng: Any) -> Any:
        return super(twin, self).select(view, rng)

    twin: Any = type(
        f"Python{cls.__name__}", (cls,), {"select": select, "__module__": cls.__module__}
    )
    clone = twin.__new__(twin)
    clone.__dict__.update(copy.deepcopy(vars(policy)))
    return clone


def kernels_of(policy: object, setting: Setting) -> Kernels | None:
    """``policy.kernels(setting)`` if the policy runs compiled, else None (Python driver).

    A policy that cannot run from a View (a distributed one, or the oracle) and has no
    kernels here is a one-line :class:`ConfigError`.
    """
    name = getattr(policy, "name", type(policy).__name__)
    kernels = policy.kernels(setting) if runs_compiled(policy) else None  # type: ignore[attr-defined]
    if kernels is not None and not isinstance(kernels, Kernels):
        raise ConfigError(f"{name}.kernels must return crnsim.policies.compiled.Kernels or None")
    if kernels is None and not callable(getattr(policy, "select", None)):
        cls = type(policy)
        hooks = [h for h in HOOKS if _owner(cls, h) < _owner(cls, "kernels")]
        if callable(getattr(policy, "kernels", None)) and hooks:
            raise ConfigError(
                f"policy {name!r} overrides {', '.join(hooks)} of a compiled policy, so its "
                "kernels would not know of it, and it has no select(view, rng) to run instead"
            )
        raise ConfigError(
            f"policy {name!r} has no select(view, rng) and no compiled kernels for this run"
        )
    n_selected = setting.scenario.n_selected
    pushes = getattr(policy, "distributed", False)
    if kernels is not None and not pushes and kernels.width != n_selected:
        raise ConfigError(
            f"{name}.kernels: width {kernels.width} is not min(C, M) = {n_selected} (use "
            "setting.scenario.n_selected; only a distributed policy, whose nodes push, "
            "may take more)"
        )
    return kernels
