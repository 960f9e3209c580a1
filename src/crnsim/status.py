"""Never silent: what a long step of a command is doing, on stderr, while it does it.

* :func:`step` shows a spinner, the step's name and the time so far while the step runs
  (``drawing the figures  0:00:04``), and nothing once it is done; away from a terminal (a
  pipe, a log) it shows nothing, so logs hold only the results.
* :func:`counter` shows a bar of items done (the frames of an animation), likewise;
* :func:`ensure_compiled` compiles the engine before the first run of this crnsim version
  (:func:`crnsim.warmup.warm_up`), saying so: at a terminal with a spinner and the time
  so far, else in one line. Once compiled it returns at once, without a word.

Both print on ``sys.stderr`` as it is when they are called, so stdout keeps only results.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["counter", "ensure_compiled", "err_console", "step"]


def err_console() -> Any:
    """A rich console on the current ``sys.stderr``."""
    from rich.console import Console

    return Console(file=sys.stderr)


def _spinner(console: Any) -> Any:
    from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    return Progress(
        SpinnerColumn(),
        TextColumn("{task.description}"),
        TimeElapsedColumn(),
        console=console,
        transient=True,
    )


@contextmanager
def step(description: str, *, enabled: bool = True) -> Iterator[None]:
    """A spinner with ``description`` and the elapsed time while the block runs.

    Only at a terminal and when ``enabled``; the spinner disappears when the block ends.
    """
    console = err_console() if enabled else None
    if console is None or not console.is_terminal:
        yield
        return
    with _spinner(console) as bar:
        bar.add_task(description, total=None)
        yield


@contextmanager
def counter(description: str, total: int, *, enabled: bool = True) -> Iterator[Any]:
    """A bar of ``total`` items while the block runs; yields ``update(done)``.

    Only at a terminal and when ``enabled`` (else ``update`` does nothing).
    """
    console = err_console() if enabled else None
    if console is None or not console.is_terminal:
        yield lambda done: None
        return
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
    )

    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
        transient=True,
    ) as bar:
        task = bar.add_task(description, total=total)
        yield lambda done: bar.update(task, completed=done)


def ensure_compiled(*, enabled: bool = True, workers: int = 2) -> float:
    """Compile the engine now if this version of crnsim has not been compiled yet.

    Says what it does first (:data:`crnsim.warmup.COMPILE_MESSAGE`): with a spinner and
    the time so far at a terminal, else in one line on stderr; ``enabled=False`` compiles
    without a word. Returns the seconds spent (0 when already compiled).
    """
    from crnsim.limits import usable_cores
    from crnsim.warmup import COMPILE_MESSAGE, is_warm, warm_up

    if is_warm():
        return 0.0
    workers = max(1, min(workers, usable_cores()))
    console = err_console()
    if not enabled:
        return warm_up(workers)
    if not console.is_terminal:
        print(f"crnsim: {COMPILE_MESSAGE}", file=sys.stderr, flush=True)
        return warm_up(workers)
    t0 = time.perf_counter()
    with _spinner(console) as bar:
        bar.add_task(f"crnsim: {COMPILE_MESSAGE}", total=None)
        seconds = warm_up(workers)
    console.print(
        f"crnsim: compiled the engine in {time.perf_counter() - t0:.0f} s (cached for the "
        "next runs)",
        highlight=False,
        markup=False,
        soft_wrap=True,
    )
    return seconds
