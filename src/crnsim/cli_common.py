"""What the commands of ``crnsim`` (:mod:`crnsim.cli`) share: the consoles, the one-line error
and note, the options of the commands that run grids, and the scenario, policy, summary and
results of a command.

Every user mistake (a bad field, file, policy or method) is a :class:`ConfigError`, which a
command turns into :func:`fail`: one line naming what is wrong, exit status 2.
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console

from crnsim import __version__
from crnsim.cli_guard import fix_columns
from crnsim.errors import ConfigError
from crnsim.model.presets import changes as preset_changes
from crnsim.model.presets import names as preset_names
from crnsim.policies.registry import available, from_spec, lookup, parse_spec
from crnsim.scenario import Scenario

fix_columns()  # before the consoles read it: COLUMNS=0 or garbage is 80
console = Console()
err_console = Console(stderr=True)


def fail(message: str) -> None:
    """Print a one-line error and exit with status 2."""
    err_console.print(f"crnsim: error: {message}", highlight=False, markup=False, soft_wrap=True)
    raise typer.Exit(2)


def note(message: str) -> None:
    """One line on stderr saying what crnsim does about an option."""
    err_console.print(f"crnsim: note: {message}", highlight=False, markup=False, soft_wrap=True)


def given(ctx: typer.Context, option: str) -> bool:
    """Whether ``option`` (a parameter name) was given, not left at its default."""
    source = ctx.get_parameter_source(option)
    return source is not None and source.name not in ("DEFAULT", "DEFAULT_MAP")


def note_quick_runs(ctx: typer.Context, quick: bool, runs: int, most: int) -> None:
    """``--quick`` runs at most ``most`` runs: say so when ``--runs`` asked for more."""
    if quick and runs > most and given(ctx, "runs"):
        note(f"--quick runs {most} runs, not --runs {runs}; drop --quick for {runs}")


def warn(message: str) -> None:
    """One line on stderr: what the user should change (a deprecated option, say)."""
    err_console.print(f"crnsim: warning: {message}", highlight=False, markup=False, soft_wrap=True)


#: When the command started (reset by :func:`crnsim.cli.main`): its times are wall times.
STARTED = [time.perf_counter()]


def elapsed() -> float:
    """Seconds since the command started: the wall time of the whole command."""
    return time.perf_counter() - STARTED[0]


def interrupted(out: Path) -> None:
    """Ctrl-C during a sweep: say what is kept and how to go on, exit 130."""
    err_console.print(
        f"crnsim: interrupted; the finished runs are kept in {out}/.store: run the same "
        "command with --resume to continue",
        highlight=False,
        markup=False,
    )
    raise typer.Exit(130)


def build_scenario(config: Path | None, *, preset: str | None = None, **overrides: Any) -> Scenario:
    """Scenario from an optional preset and TOML file, with command-line overrides that are
    not None."""
    given = {k: v for k, v in overrides.items() if v is not None}
    if preset is not None:
        try:
            preset_changes(preset)  # an unknown --preset is not the file's fault
        except ConfigError as exc:
            raise ConfigError(f"--preset: {exc}") from None
    if config is not None:
        return Scenario.from_toml(config, preset=preset, **given)
    if preset is not None:
        try:
            return Scenario.preset(preset, **given)
        except ConfigError as exc:
            raise ConfigError(f"--preset: {exc}") from None
    return Scenario(**given)


#: The presets, for the --preset help.
PRESETS_HELP = ", ".join(preset_names())
POLICIES_HELP = ", ".join(available())


def print_summary(
    title: str, rows: list[dict[str, Any]], labels: list[str], note: str | None = None
) -> None:
    """Print a summary table whole at the terminal's width (80 columns in a pipe)."""
    from crnsim.console import summary_table

    console.print(summary_table(title, rows, labels, note=note, width=console.width))


def _error_axis(value: str) -> bool:
    if value not in ("log", "linear"):
        raise ConfigError(f"--error-axis must be log or linear, got {value!r}")
    return value == "log"


def changed_components(sc: Scenario) -> str:
    """The families whose component is not the paper's default, as ``family spec`` pairs
    (``"layout uniform, sensing disk:coverage=0.2"``); empty for the paper's model."""
    paper = Scenario().components
    return ", ".join(
        f"{name} {comp.spec()}" for name, comp in sc.components.items() if comp != paper.get(name)
    )


def policy_from_options(
    spec: str,
    *,
    method: str | None = None,
    age: str | None = None,
    reward: str | None = None,
    exploration: float | None = None,
) -> Any:
    """The policy of ``--policy SPEC``; ``--method``, ``--age``, ``--reward`` and
    ``--exploration`` add the options ``method``/``age`` of aoi and ``reward``/``c`` of ucb."""
    parsed = parse_spec(spec)
    name = (parsed.name or "").lower()
    options, bare = dict(parsed.options), parsed.bare
    short = lookup(name).short if parsed.name is not None else None
    if bare is not None and short is not None:  # aoi:coverage, short for method=coverage
        options, bare = {short: bare, **options}, None
    given = False
    for flag, key, value, owner in (
        ("--method", "method", method, "aoi"),
        ("--age", "age", age, "aoi"),
        ("--reward", "reward", reward, "ucb"),
        ("--exploration", "c", exploration, "ucb"),
    ):
        if value is None:
            continue
        if name != owner:
            raise ConfigError(f"{flag} applies only to policy {owner!r}, not {spec!r}")
        if key in {k.lower() for k in options}:
            raise ConfigError(f"{flag} and the option {key!r} of --policy {spec!r}: give one")
        options[key] = value
        given = True
    return from_spec(replace(parsed, options=options, bare=bare) if given else parsed)


def write_run(folder: Any, result: Any, *, name: str, seed: int) -> None:
    """The tables of one run into a results folder, replacing its old ones in one step."""
    from crnsim.io import write_json, write_parquet
    from crnsim.provenance import code_provenance

    with folder.staged() as stage:
        write_parquet(result.periods, stage / "periods.parquet")
        write_parquet(result.errors, stage / "errors.parquet")
        write_parquet(result.tracks, stage / "tracks.parquet")
        write_parquet(result.peaks, stage / "peaks.parquet")
        write_parquet(result.nodes, stage / "nodes.parquet")
        write_json(
            {
                "crnsim_version": __version__,
                "code": code_provenance(),
                "policy": name,
                "seed": seed,
                "scenario": result.scenario.model_dump(),
                "summary": result.summary(),
            },
            stage / "scenario.json",
        )
        if result.trace is not None:
            for stem, table in result.trace.items():
                write_parquet(table, stage / f"{stem}.parquet")


Workers = Annotated[
    int | None,
    typer.Option(help="Worker processes, local or of a Dask local cluster (default: all cores)."),
]
Backend = Annotated[
    str | None,
    typer.Option(
        help="Where the runs go: local (a process pool on this machine; the default) or dask "
        "(a Dask cluster; needs pip install 'crnsim\\[distributed]').",
        show_default=False,
    ),
]
Scheduler = Annotated[
    str | None,
    typer.Option(
        help="Address of a running Dask scheduler, e.g. tcp://host:8786 (implies --backend "
        "dask). Without it, --backend dask starts a local cluster of --workers processes.",
        show_default=False,
    ),
]
Force = Annotated[
    bool,
    typer.Option(
        "--force",
        metavar="",
        help="Replace the results in --out (only files crnsim wrote are deleted).",
    ),
]
BlockSeconds = Annotated[
    float,
    typer.Option(
        "--block-seconds",
        help="Target seconds of work in each block of runs sent to a worker.",
    ),
]


def run_warmup(workers: int, *, force: bool) -> None:
    """``crnsim warmup``: compile the engine in up to ``workers`` processes, saying so."""
    from crnsim.engine.jit import COMPILED, cache_dir
    from crnsim.status import step
    from crnsim.warmup import COMPILE_MESSAGE, is_warm, warm_up

    if workers < 1:
        fail(f"--workers must be at least 1, got {workers}")
    if not COMPILED:
        console.print(
            "crnsim: numba is off (NUMBA_DISABLE_JIT or no numba): nothing to compile",
            soft_wrap=True,
        )
        return
    if is_warm() and not force:
        console.print(
            f"crnsim: the engine is compiled already (cache: {cache_dir()})", soft_wrap=True
        )
        return
    err_console.print(f"crnsim: {COMPILE_MESSAGE} …", highlight=False, markup=False, soft_wrap=True)
    with step(f"compiling in {workers} process{'es' if workers > 1 else ''}"):
        warm_up(workers, force=True)
    console.print(f"compiled the engine in {elapsed():.1f} s; cache: {cache_dir()}", soft_wrap=True)


def components(
    family: Annotated[str | None, typer.Argument(help="One family (default: all of them).")] = None,
) -> None:
    """List the component families, their kinds and options (for a scenario's sections)."""
    from crnsim.model import describe

    try:
        sys.stdout.write(describe(family))
    except ConfigError as exc:
        fail(str(exc))
