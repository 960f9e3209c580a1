"""What stands between the commands of ``crnsim`` and the terminal.

* Every error is one line on stderr: a usage error (an unknown option, a missing argument,
  a bad value) is ``crnsim: error: ...`` with exit status 2, as a :class:`ConfigError` is;
  an error of a user's code (:class:`UserCodeError`, ``SystemExit`` included) is one line
  naming the class, the method and the update period, exit status 1; ``crnsim --debug``
  (or ``CRNSIM_DEBUG=1``) prints its traceback too. A real Ctrl-C is one line, exit 130.
* The console never aborts the work: a closed pipe (``| head -1``) ends the output quietly
  and the work goes on; a full stdout (``> /dev/full``) is said in one line naming stdout
  at the end, exit status 1; a terminal that cannot show ``Δ`` or ``≥`` gets ASCII
  (``D``, ``>=``). ``COLUMNS`` below 40, or not a number, counts as 80.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import traceback
from collections.abc import Sequence
from typing import Any, TextIO

import typer
from typer.core import TyperGroup

from crnsim.errors import ConfigError, UserCodeError, describe
from crnsim.interrupts import is_real_interrupt, record_interrupts

#: Narrowest ``COLUMNS`` honoured; below it (0, negative, not a number) the width is 80.
MIN_COLUMNS = 40

#: The environment variable that turns on ``--debug``.
DEBUG_ENV = "CRNSIM_DEBUG"

_debug = False


def set_debug(on: bool) -> None:
    """``crnsim --debug``: print the traceback of an error of a user's code."""
    global _debug
    _debug = on


def debugging() -> bool:
    """Whether ``--debug`` or ``CRNSIM_DEBUG`` (set, not 0) asks for tracebacks."""
    return _debug or os.environ.get(DEBUG_ENV, "").strip() not in ("", "0")


def fix_columns() -> None:
    """Make ``COLUMNS`` below MIN_COLUMNS, or not an integer, read as 80 (rich honours it)."""
    value = os.environ.get("COLUMNS")
    if value is None:
        return
    try:
        width = int(value)
    except ValueError:
        width = 0
    if width < MIN_COLUMNS:
        os.environ["COLUMNS"] = "80"


#: ASCII for the symbols crnsim prints, where the terminal cannot show them. One character
#: for one where it can (tables keep their columns); anything else becomes "?".
FALLBACKS = str.maketrans(
    {
        "Δ": "D",
        "–": "-",
        "—": "-",
        "−": "-",
        "×": "x",
        "·": "-",
        "σ": "s",
        "α": "a",
        "β": "b",
        "γ": "g",
        "λ": "l",
        "μ": "u",
        "≥": ">=",
        "≤": "<=",
        "≈": "~",
        "…": "...",
        "→": "->",
        "±": "+-",
        "↓": "v",
        "↑": "^",
        "²": "^2",
        "⁷": "^7",
        "⁵": "^5",
    }
)


def _can_show(encoding: str | None) -> bool:
    try:
        "Δ≥–·×…".encode(encoding or "utf-8")
    except (UnicodeEncodeError, LookupError):
        return False
    return True


class SafeStream:
    """A text stream whose writes never raise: stdout or stderr of the command line.

    A write that fails (a closed pipe, a full disk, ...) is kept in ``error``; the stream's
    file descriptor then points at /dev/null, so that later writes and the interpreter's
    last flush go nowhere instead of failing again. Text the stream's encoding cannot hold
    is written with :data:`FALLBACKS`.
    """

    def __init__(self, inner: TextIO) -> None:
        self.inner = inner
        self.error: OSError | None = None
        self.ascii = not _can_show(getattr(inner, "encoding", None))

    def write(self, text: str) -> int:
        if self.error is None:
            if self.ascii:
                enc = getattr(self.inner, "encoding", None) or "ascii"
                text = text.translate(FALLBACKS).encode(enc, "replace").decode(enc)
            try:
                self.inner.write(text)
            except OSError as exc:
                self._failed(exc)
        return len(text)

    def flush(self) -> None:
        if self.error is None:
            try:
                self.inner.flush()
            except OSError as exc:
                self._failed(exc)

    def _failed(self, exc: OSError) -> None:
        self.error = exc
        with contextlib.suppress(OSError, ValueError, AttributeError):
            fd = self.inner.fileno()
            null = os.open(os.devnull, os.O_WRONLY)
            os.dup2(null, fd)
            os.close(null)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


def _say(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _where_it_exited(exc: BaseException) -> str:
    """``file:line in function`` of the innermost frame of ``exc``'s traceback."""
    frames = traceback.extract_tb(exc.__traceback__)
    if not frames:
        return "code crnsim ran"
    last = frames[-1]
    return f"{os.path.basename(last.filename)}:{last.lineno} in {last.name}"


def _user_error(exc: BaseException) -> None:
    """Say an error of a user's code in one line (and its traceback under --debug)."""
    if debugging():
        traceback.print_exception(exc, file=sys.stderr)
    if isinstance(exc, UserCodeError):
        what = str(exc)
    else:  # SystemExit, or a KeyboardInterrupt without Ctrl-C, raised where crnsim does not look
        verb = "" if isinstance(exc, SystemExit) else "raised "
        what = f"{_where_it_exited(exc)} {verb}{describe(exc)}"
    hint = "" if debugging() else " (--debug for the traceback)"
    _say(f"crnsim: error: {what}{hint}")


def _usage_error(exc: Exception) -> int:
    """A usage error of click (typer) in one line: ``crnsim: error: ...``; its exit status."""
    if type(exc).__name__ == "NoArgsIsHelpError":  # bare ``crnsim``: the help, already shown
        text = exc.format_message()  # type: ignore[attr-defined]
        if text:
            print(text)
        return 2
    message = " ".join(str(exc.format_message()).split()).rstrip(".")  # type: ignore[attr-defined]
    if message[:1].isupper() and message[1:2].islower():
        message = message[0].lower() + message[1:]
    ctx = getattr(exc, "ctx", None)
    hint = f" (see {ctx.command_path} --help)" if ctx is not None else ""
    _say(f"crnsim: error: {message}{hint}")
    return int(getattr(exc, "exit_code", 2))


class CrnsimGroup(TyperGroup):
    """The ``crnsim`` app: its commands, with one-line errors and a console that never
    aborts the work (see the module doc)."""

    def main(  # type: ignore[override]
        self,
        args: Sequence[str] | None = None,
        prog_name: str | None = None,
        complete_var: str | None = None,
        standalone_mode: bool = True,
        **extra: Any,
    ) -> Any:
        fix_columns()
        before = signal.getsignal(signal.SIGINT)
        record_interrupts()
        out, err = sys.stdout, sys.stderr
        safe_out = SafeStream(out) if out is not None else None
        if safe_out is not None:
            sys.stdout = safe_out
        if err is not None:
            sys.stderr = SafeStream(err)
        try:
            try:
                rv = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
                code = rv if isinstance(rv, int) else 0
            except typer.Abort:
                _say("crnsim: aborted")
                code = 1
            except Exception as exc:
                if not callable(getattr(exc, "format_message", None)):
                    raise
                code = _usage_error(exc)
            if safe_out is not None:
                safe_out.flush()
            failed = safe_out.error if safe_out is not None else None
            if failed is not None and not isinstance(failed, BrokenPipeError):
                reason = os.strerror(failed.errno) if failed.errno else str(failed)
                _say(f"crnsim: error: cannot write to stdout: {reason.lower()}")
                code = code or 1
        finally:
            sys.stdout, sys.stderr = out, err
            if before is not None:
                with contextlib.suppress(ValueError):  # not the main thread
                    signal.signal(signal.SIGINT, before)
        if standalone_mode:
            sys.exit(code)
        return code

    def invoke(self, ctx: Any) -> Any:
        try:
            return super().invoke(ctx)
        except KeyboardInterrupt as exc:
            if is_real_interrupt(exc):
                _say("crnsim: interrupted")
                raise typer.Exit(130) from None
            _user_error(exc)
            raise typer.Exit(1) from None
        except ConfigError as exc:  # bad input found while running (a scenario a policy refuses)
            _say(f"crnsim: error: {' '.join(str(exc).split())}")
            raise typer.Exit(2) from None
        except (UserCodeError, SystemExit) as exc:  # crnsim never calls sys.exit in a command
            _user_error(exc)
            raise typer.Exit(1) from None
