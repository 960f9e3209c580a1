"""The exception types for a user's mistake: bad input, and a failure of a user's code."""

from __future__ import annotations

from typing import Any, NoReturn

from crnsim.interrupts import is_real_interrupt


class ConfigError(ValueError):
    """A bad input from the user: a field, a file, a policy or a method name.

    The message is one line and names what is wrong; the command line prints it and exits
    with status 2. Any other exception is a bug in crnsim.
    """


class UserCodeError(RuntimeError):
    """An exception raised in a user's code while crnsim ran it, or a broken contract.

    A user's policy (its constructor, ``validate``, ``reset``, ``select`` or ``observe``;
    later any user component) raised, ``SystemExit`` and a ``KeyboardInterrupt`` that was no
    Ctrl-C included, or its ``select`` returned what is not a selection. The message is one
    line naming the class, the method, the update period (where there is one) and the
    exception; the original exception is ``__cause__`` (from a worker process, the worker's
    traceback is). The command line prints the message and exits with status 1;
    ``crnsim --debug`` (or ``CRNSIM_DEBUG=1``) prints the traceback too.

    Attributes
    ----------
    owner : str
        The class (or factory) the code belongs to, ``module.Class``.
    method : str
        The method that raised: ``__init__``, ``validate``, ``reset``, ``select``,
        ``observe``.
    period : int or None
        The update period t (1-based, as ``View.t``), if the method ran in one.
    """

    def __init__(
        self, message: str, *, owner: str = "", method: str = "", period: int | None = None
    ) -> None:
        super().__init__(message)
        self.owner, self.method, self.period = owner, method, period


class PolicyError(UserCodeError, AssertionError):
    """A selection policy's code raised, or it broke its contract (``select`` returned what
    is not C distinct nodes of the network; :func:`crnsim.policies.check_policy` found a
    violation): a :class:`UserCodeError` of a policy. One class, also
    ``crnsim.policies.PolicyError``; an ``AssertionError`` too, so that test runners report
    a failed ``check_policy`` as a failed check.

    >>> import crnsim
    >>> class Broken:
    ...     def select(self, view, rng):
    ...         raise ValueError("no idea")
    >>> try:
    ...     crnsim.simulate(crnsim.Scenario(n_cpi=20), Broken())
    ... except PolicyError as exc:
    ...     print(exc.method, exc.period, type(exc.__cause__).__name__)
    select 1 ValueError
    """


def _code_of(obj: Any) -> Any:
    """The class or function whose code ``obj`` runs: a class or factory is itself, a policy
    object its class."""
    return obj if isinstance(obj, type) or not hasattr(obj, "select") else type(obj)


def qualified_name(obj: Any) -> str:
    """``module.Class`` of an object's class, or of a class or function itself."""
    target = _code_of(obj)
    module = getattr(target, "__module__", None)
    name = getattr(target, "__qualname__", None) or type(target).__name__
    return f"{module}.{name}" if module and module != "builtins" else name


def describe(exc: BaseException) -> str:
    """An exception in a few words: ``ValueError: bad thing``, ``called sys.exit(3)``."""
    if isinstance(exc, SystemExit):
        code = "" if exc.code is None else repr(exc.code)
        return f"called sys.exit({code})"
    lines = [line for line in str(exc).strip().splitlines() if line.strip()]
    return f"{type(exc).__name__}: {lines[0].strip()}" if lines else type(exc).__name__


def is_ours(obj: Any) -> bool:
    """Whether ``obj`` (a policy, a class or a factory) is crnsim's own code."""
    module = getattr(_code_of(obj), "__module__", None) or ""
    return module == "crnsim" or module.startswith("crnsim.")


def raise_user_error(
    exc: BaseException, owner: Any, method: str, period: int | None = None
) -> NoReturn:
    """Raise what ``exc``, raised by ``owner.method`` (user code), stands for.

    A real Ctrl-C, a :class:`ConfigError` (bad input, said as such), a
    :class:`UserCodeError` already naming its place, and any exception of crnsim's own
    classes (a bug of crnsim, kept with its traceback) are raised as they are. Anything
    else, ``SystemExit`` included, becomes a :class:`PolicyError` naming the class, the
    method and the period, with ``exc`` as its cause.
    """
    if (
        is_real_interrupt(exc)
        or isinstance(exc, ConfigError | UserCodeError)
        or is_ours(owner)
        or isinstance(exc, GeneratorExit)
    ):
        raise exc
    where = qualified_name(owner)
    place = f" in update period {period}" if period is not None else ""
    verb = "" if isinstance(exc, SystemExit) else "raised "
    raise PolicyError(
        f"{where}{'.' + method if method else ''}{place} {verb}{describe(exc)}",
        owner=where,
        method=method,
        period=period,
    ) from exc
