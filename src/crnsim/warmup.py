"""Compile the engine once, ahead of the work: what ``crnsim warmup`` and every command's
first run do.

numba compiles each step the first time it runs and caches the machine code on disk, a
folder per file of steps, keyed by the source of that file and of every crnsim module it
imports (:func:`crnsim.engine.jit.cache_dir`). The first run after an install therefore
spends about half a minute compiling, and so does the first run after an edit of code the
steps call (the filter, say); an edit of code they do not call (the figures, the command
line) recompiles nothing. :func:`warm_up`
does that compilation up front, in a few tiny runs that reach every compiled step the
built-in policies, a Python policy, a traced run and a sweep's worker use, split over up to
two processes. When it is done it leaves a stamp in the cache folder, named by the keys of
every file of steps, so :func:`is_warm` answers at once whether a command is about to
compile.

>>> from crnsim.warmup import is_warm
>>> isinstance(is_warm(), bool)
True
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["COMPILE_MESSAGE", "JOBS", "is_warm", "stamp_path", "warm_up"]

#: What a command says before it compiles.
COMPILE_MESSAGE = "compiling the engine (once per code version: 1-2 min idle)"

#: The tiny runs of the warm-up, in groups a process each can run.
JOBS = ("compiled", "python")


def stamp_path() -> Path:
    """The stamp a finished warm-up leaves in the cache folder, for this code, numba and Python.

    It names the hash of the cache keys of every file of compiled steps
    (:func:`crnsim.engine.cache_keys.kernels_digest`): an edit that re-keys any of them
    makes the cache cold, one that re-keys none leaves it warm. numba drops its cache when
    its own version changes, so the stamp names it too.
    """
    from crnsim.engine.cache_keys import kernels_digest
    from crnsim.engine.jit import _numba, cache_dir

    numba_version = getattr(_numba, "__version__", "none")
    python = f"{sys.version_info.major}.{sys.version_info.minor}"
    return Path(cache_dir()) / f"warm-numba{numba_version}-py{python}-{kernels_digest()}"


def is_warm() -> bool:
    """True when nothing is left to compile: a warm-up finished for this code, or nothing is
    compiled at all (numba missing, or ``NUMBA_DISABLE_JIT=1``)."""
    from crnsim.engine.jit import COMPILED

    return not COMPILED or stamp_path().is_file()


class _FirstAvailable:
    """A Python policy: the first C available nodes (reaches the Python driver)."""

    def select(self, view: Any, rng: Any) -> Any:
        import numpy as np

        order = np.argsort(~view.available, kind="stable")
        return order[: view.capacity]


def run_job(name: str) -> str:
    """Run one group of the warm-up's tiny runs (in this process); return its name."""
    from crnsim.policies.registry import builtin_names
    from crnsim.scenario import Scenario
    from crnsim.simulation import simulate, simulate_group

    sc = Scenario(n_cpi=80)
    if name == "compiled":
        # Every built-in policy in the compiled loop, as a sweep's worker runs them: in one
        # group sharing the network. AoI's solvers are one compiled function, by code.
        names = builtin_names()
        simulate_group([sc] * len(names), names, seed=1)
        simulate(sc.replace(capacity=20), "aoi", seed=1)  # C ≥ M: full feedback
    elif name == "python":
        # A Python policy through the Python driver; a traced run (animate, Fig. 1).
        simulate(sc, _FirstAvailable(), seed=1)
        simulate(sc, "aoi", seed=1, trace=True)
        # The journal's network: its targets, disk coverage, range noise, the closest report.
        journal = sc.replace(
            dt=0.2, update_prob=1.0, targets="journal", layout="uniform", sensing="disk",
            noise="range", fusion="closest",
        )  # fmt: skip
        simulate(journal, "aoi-journal:weight=range", seed=1)
    else:
        raise ValueError(f"unknown warm-up job {name!r} (one of {', '.join(JOBS)})")
    return name


def warm_up(
    workers: int = 2, *, on_done: Callable[[str], None] | None = None, force: bool = False
) -> float:
    """Compile every step the built-in commands need; return the seconds it took.

    ``workers`` processes (at most one per job of :data:`JOBS`) compile in parallel; one
    runs everything here. The parent then runs the jobs once more, which loads what the
    workers cached and compiles whatever they did not leave (two processes may race on a
    cache index), and writes the stamp of :func:`is_warm`. ``on_done(job)`` is called as
    each job ends. Already warm, it returns 0 at once unless ``force``.
    """
    from crnsim.engine.jit import COMPILED

    if not COMPILED or (is_warm() and not force):
        return 0.0
    t0 = time.perf_counter()
    n = max(1, min(int(workers), len(JOBS)))
    if n > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        # spawn: a clean interpreter (this one may run a spinner's thread).
        with ProcessPoolExecutor(n, mp_context=mp.get_context("spawn")) as pool:
            for done in as_completed([pool.submit(run_job, job) for job in JOBS]):
                if on_done is not None:
                    on_done(done.result())
    for job in JOBS:
        run_job(job)
        if on_done is not None and n == 1:
            on_done(job)
    path = stamp_path()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    tmp.write_text(f"warm-up took {time.perf_counter() - t0:.1f} s\n", encoding="utf-8")
    os.replace(tmp, path)
    return time.perf_counter() - t0
