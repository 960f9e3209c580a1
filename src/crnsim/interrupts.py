"""Ctrl-C as the user meant it: a real SIGINT, not a ``KeyboardInterrupt`` a policy raised.

Python turns SIGINT into ``KeyboardInterrupt`` wherever the main thread is, often inside a
user's ``select``; a policy can also raise ``KeyboardInterrupt`` itself. The command line
records each SIGINT it receives (:func:`record_interrupts`), so that an interrupt raised
in user code without one is that code's error (:mod:`crnsim.errors`), while a real Ctrl-C
stays an interrupt: one line, exit status 130.

During start-up (the imports, before the command line's handler is in place) a Ctrl-C of
the ``crnsim`` command prints one line and exits 130 at once: nothing has been written yet
(:func:`quiet_startup`). That handler is in place before this module imports anything: it
is the first thing ``import crnsim`` does, and it uses only the interpreter's built-in
``_signal`` (``import signal`` alone takes longer than the rest of Python's start-up). A
Ctrl-C before the interpreter runs any code ends it by the signal itself, silently (a
shell reports status 130).
"""

import _signal  # type: ignore[import-not-found]
import os  # os and sys are loaded before any Python code runs, and so is _signal
import sys


def _startup(signum: int, frame: object) -> None:  # pragma: no cover - a subprocess
    os.write(2, b"crnsim: interrupted\n")
    os._exit(130)


def _is_the_command() -> bool:
    """Whether this process is the ``crnsim`` command (its script, or ``python -m crnsim``)."""
    name = os.path.basename(sys.argv[0] if sys.argv else "").removesuffix(".exe")
    orig = getattr(sys, "orig_argv", [])
    return name == "crnsim" or orig[1:3] == ["-m", "crnsim"]


def quiet_startup() -> None:
    """In the ``crnsim`` command only: a Ctrl-C before the command line takes over is one
    line and exit status 130, not a traceback of the imports. Any other program importing
    crnsim keeps its own SIGINT handling, as does a thread other than the main one."""
    if _is_the_command() and _signal.getsignal(_signal.SIGINT) is _signal.default_int_handler:
        try:  # noqa: SIM105  (contextlib would import much before the handler)
            _signal.signal(_signal.SIGINT, _startup)
        except ValueError:  # not the main thread
            pass


quiet_startup()

# After the handler: these imports take a while.
import signal  # noqa: E402
import threading  # noqa: E402
from types import FrameType  # noqa: E402

_received = 0  # SIGINTs received since record_interrupts()


def _record(signum: int, frame: FrameType | None) -> None:
    """The command line's SIGINT handler: count the signal, then behave as Python's own."""
    global _received
    _received += 1
    raise KeyboardInterrupt


def record_interrupts() -> None:
    """Make SIGINT raise ``KeyboardInterrupt`` as usual, and count it (the command line)."""
    global _received
    _received = 0
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, _record)


def is_real_interrupt(exc: BaseException) -> bool:
    """Whether ``exc`` is a Ctrl-C of the user rather than an exception raised by code.

    A ``KeyboardInterrupt`` is real unless it cannot have come from SIGINT: raised in
    another thread, in a process that ignores SIGINT (a pool worker), or while the command
    line's handler is in place and received none. Under any other handler (Python's own, a
    notebook's) crnsim cannot tell, and takes it as real.
    """
    if not isinstance(exc, KeyboardInterrupt):
        return False
    if threading.current_thread() is not threading.main_thread():
        return False
    handler = signal.getsignal(signal.SIGINT)
    if handler is _record:
        return _received > 0
    return handler is not signal.SIG_IGN
