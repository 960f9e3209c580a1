"""Sweeps on a Dask cluster: ``run_grid(..., backend="dask")``, ``--backend dask``.

A ``dask.distributed`` client is used as one more ``concurrent.futures.Executor``: the blocks
of tasks of :mod:`crnsim.experiments.runner` go to its workers and come back as they finish, and
this process stores each task's table, so ``--resume`` and the progress bar work as on the
local backend. If a worker dies, the scheduler runs its unfinished blocks again on the
others; a task's table depends on the task only, so the result is the same.

Dask is imported here only, when asked for: the local backend needs none of it (the extra
``crnsim[distributed]``).
"""

from __future__ import annotations

from collections.abc import Iterator
from concurrent.futures import Executor
from contextlib import ExitStack, contextmanager
from typing import Any

from crnsim import __version__
from crnsim.errors import ConfigError
from crnsim.limits import usable_cores

#: Seconds to wait for a scheduler to answer before giving up on its address.
CONNECT_TIMEOUT = 10.0

NEEDS_EXTRA = "--backend dask needs the extra: pip install 'crnsim[distributed]'"


def worker_versions() -> dict[str, str]:
    """Versions of crnsim (its number and the hash of its source) and numpy where this runs
    (results depend on all three)."""
    import numpy

    import crnsim
    from crnsim.engine.jit import source_digest

    return {
        "crnsim": crnsim.__version__,
        "crnsim source": source_digest(),
        "numpy": numpy.__version__,
    }


def _import_distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise ConfigError(NEEDS_EXTRA) from None
    return distributed


@contextmanager
def dask_executor(
    scheduler: str | None = None, workers: int | None = None
) -> Iterator[tuple[Executor, int]]:
    """A Dask cluster as an Executor, and its number of worker threads.

    Parameters
    ----------
    scheduler
        Address of a running scheduler (``tcp://host:8786``). Without it a ``LocalCluster``
        of ``workers`` single-threaded worker processes is started, and closed on exit.
    workers
        Worker processes of the local cluster; default all cores.

    Raises
    ------
    ConfigError
        Dask is not installed; the scheduler does not answer within CONNECT_TIMEOUT; or a
        worker runs other versions of crnsim or numpy than this process.
    """
    distributed = _import_distributed()

    with ExitStack() as stack:
        if scheduler is None:
            cluster = stack.enter_context(
                distributed.LocalCluster(
                    n_workers=workers or usable_cores(),
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=":0",
                )
            )
            client = stack.enter_context(distributed.Client(cluster, set_as_default=False))
        else:
            client = stack.enter_context(connect(scheduler))
            check_workers(client, scheduler)
        n_threads = sum(client.nthreads().values())
        yield client.get_executor(pure=False), max(n_threads, 1)


def connect(scheduler: str) -> Any:
    """A client of the scheduler at ``scheduler``; ConfigError naming it if unreachable."""
    distributed = _import_distributed()
    from distributed.comm import resolve_address

    def bad(what: str, exc: Exception) -> ConfigError:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        return ConfigError(f"--scheduler {scheduler}: {what} ({reason})")

    try:  # a malformed address or unknown host, before a Client exists (it would linger)
        resolve_address(scheduler)
    except (ValueError, OSError) as exc:
        raise bad("not a valid scheduler address", exc) from None
    try:
        return distributed.Client(scheduler, timeout=CONNECT_TIMEOUT, set_as_default=False)
    except Exception as exc:  # OSError on a timeout, or a peer that is no Dask scheduler
        raise bad("no Dask scheduler answered there", exc) from None


def check_workers(client: Any, scheduler: str) -> None:
    """Raise ConfigError if a connected worker cannot run crnsim or runs other versions.

    Workers that join later are not checked.
    """
    here = worker_versions()
    found = client.run(worker_versions, on_error="return")
    for address, versions in sorted(found.items()):
        if isinstance(versions, BaseException):
            raise ConfigError(
                f"--scheduler {scheduler}: worker {address} cannot run crnsim "
                f"({type(versions).__name__}: {versions}); install crnsim {__version__} on "
                "every worker"
            )
        if versions != here:
            theirs = ", ".join(f"{k} {v}" for k, v in sorted(versions.items()))
            ours = ", ".join(f"{k} {v}" for k, v in sorted(here.items()))
            raise ConfigError(
                f"--scheduler {scheduler}: worker {address} has {theirs}, this process "
                f"{ours}; install the same versions on every worker"
            )
