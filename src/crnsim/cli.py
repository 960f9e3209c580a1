"""The ``crnsim`` command line: the app and its commands.

Every user mistake (a bad field, file, policy or method) is a :class:`ConfigError`, printed
as one line naming what is wrong, with exit status 2 and nothing written. What the commands
share (consoles, errors, options, scenario and policy from options) is in
:mod:`crnsim.cli_common`.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from crnsim import __version__
from crnsim.cli_common import (
    POLICIES_HELP,
    PRESETS_HELP,
    STARTED,
    Backend,
    BlockSeconds,
    Force,
    Scheduler,
    Workers,
    _error_axis,
    build_scenario,
    changed_components,
    components,
    console,
    elapsed,
    fail,
    interrupted,
    note,
    note_quick_runs,
    policy_from_options,
    print_summary,
    warn,
    write_run,
)
from crnsim.cli_guard import CrnsimGroup, set_debug
from crnsim.cli_tools import animate, warmup
from crnsim.errors import ConfigError
from crnsim.experiments import BLOCK_SECONDS
from crnsim.experiments.suite import SUITE
from crnsim.policies import AGES, METHODS, Full
from crnsim.policies import label as policy_label
from crnsim.status import ensure_compiled, step

app = typer.Typer(
    name="crnsim",
    help="Node selection in communication-limited cognitive radar networks "
    "(Howard, Thornton & Buehrer, 'Timely Target Tracking in Cognitive Radar Networks').",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    cls=CrnsimGroup,  # one-line errors; a console that never aborts the work
)


def version_callback(value: bool) -> None:
    if value:
        console.print(f"crnsim {__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    version: Annotated[
        bool,
        typer.Option(
            "--version", metavar="", callback=version_callback, is_eager=True, help="The version."
        ),
    ] = False,
    debug: Annotated[
        bool,
        typer.Option(
            "--debug",
            help="On an error in your own code (a policy), print the whole traceback, not "
            "only its line (also CRNSIM_DEBUG=1).",
        ),
    ] = False,
) -> None:
    """crnsim: simulate a cognitive radar network whose fusion center hears C of M nodes."""
    import time

    STARTED[0] = time.perf_counter()  # every command's times are its wall time from here

    set_debug(debug)


app.command()(components)


@app.command()
def run(
    policy: Annotated[
        str,
        typer.Option(
            help=f"Selection policy spec: a name ({POLICIES_HELP}) with options, e.g. "
            "ucb:c=2,reward=mean or aoi:coverage, or an import path module:Class."
        ),
    ] = "aoi",
    method: Annotated[
        str | None,
        typer.Option(help=f"AoI solver: {', '.join(METHODS)} (default {METHODS[0]})."),
    ] = None,
    capacity: Annotated[
        int | None, typer.Option(help="C, nodes polled per update period (default 5).")
    ] = None,
    nodes: Annotated[
        int | None, typer.Option(help="M, number of radar nodes (default 15).")
    ] = None,
    n_cpi: Annotated[
        int | None, typer.Option("--n-cpi", help="Number of CPIs n simulated (default 2000).")
    ] = None,
    seed: Annotated[int, typer.Option(help="Seed; fixes the run bit for bit.")] = 0,
    config: Annotated[
        Path | None,
        typer.Option(
            help="TOML file of Scenario fields (p_s = birth_rate, p_o = observe_prob, …) and "
            "component sections (\\[sensing] kind = …)."
        ),
    ] = None,
    preset: Annotated[
        str | None,
        typer.Option(help=f"Named scenario to start from: {PRESETS_HELP} (default paper)."),
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option(help="Directory for periods/errors/tracks/peaks.parquet and scenario.json."),
    ] = None,
    trace: Annotated[
        bool,
        typer.Option(
            "--trace/--no-trace",
            metavar="",
            help="Also write per-CPI truth, measurements, tracks, flags.",
        ),
    ] = False,
    age: Annotated[
        str | None,
        typer.Option(
            help=f"AoI: Δ_j\\[t] in F_kj = Δ_j\\[t]/σ_kj is Δ_j\\[t−1] ('{AGES[0]}', "
            f"default) or Δ_j\\[t−1] + 1 ('{AGES[1]}')."
        ),
    ] = None,
    reward: Annotated[
        str | None,
        typer.Option(help="UCB reward: 'sum' of 1/σ_kj over FC tracks (default) or 'mean'."),
    ] = None,
    exploration: Annotated[
        float | None, typer.Option(help="UCB exploration constant c (default 1).")
    ] = None,
    engine: Annotated[
        str | None,
        typer.Option(
            hidden=True,
            help="Deprecated: auto, numpy and numba all run the one compiled engine.",
        ),
    ] = None,
    force: Annotated[
        bool,
        typer.Option("--force", metavar="", help="Replace the results of an earlier run in --out."),
    ] = False,
) -> None:
    """Simulate one run and print its summary (mean error, tracks under 5 m, ages, misses)."""
    from contextlib import ExitStack

    from crnsim.io import results_folder
    from crnsim.limits import check_memory, check_seed
    from crnsim.simulation import check_fits, simulate

    stack, folder = ExitStack(), None
    try:
        seed = check_seed(seed, "--seed")
        sc = build_scenario(config, preset=preset, capacity=capacity, n_nodes=nodes, n_cpi=n_cpi)
        pol = policy_from_options(
            policy, method=method, age=age, reward=reward, exploration=exploration
        )
        check_fits(sc, pol)
        if engine is not None:
            from crnsim.simulation import ENGINE_DEPRECATED, check_engine

            check_engine(engine)
            warn(f"--{ENGINE_DEPRECATED}")
        check_memory(sc, trace=trace)
        if out is not None:
            folder = stack.enter_context(results_folder(out, force=force, keep_store=False))
    except ConfigError as exc:
        stack.close()
        fail(str(exc))
    if trace and out is None:
        note("--trace without --out: nothing would keep the per-CPI tables, so none are made")
        trace = False
    if isinstance(pol, Full) and capacity is not None:
        note(f"--policy full polls all M = {sc.n_nodes} nodes; --capacity {capacity} is ignored")
    elif sc.capacity > sc.n_nodes:
        note(
            f"C = {sc.capacity} > M = {sc.n_nodes}: each update period polls all {sc.n_nodes} "
            "nodes (full feedback)"
        )
    name = policy_label(pol)
    with stack:
        ensure_compiled()
        with step("simulating the run"):
            result = simulate(sc, pol, seed=seed, trace=trace)
        try:
            if folder is not None:
                write_run(folder, result, name=name, seed=seed)
        except ConfigError as exc:
            fail(str(exc))
    summary = result.summary()
    changed = changed_components(sc)  # as given (full's C = M is not a change of yours)
    if changed:
        console.print(f"components: {changed}", highlight=False, markup=False)
    print_summary(
        f"crnsim run: M = {result.scenario.n_nodes}, C = {result.scenario.capacity} "
        f"(load {summary['mean_load']:.2f} ± {summary['load_sd']:.2f} reports per period), "
        f"{result.scenario.n_cpi} CPIs, {len(result.periods)} update periods, seed {seed}",
        [{"policy": name, **summary}],
        ["policy"],
        "C ≥ M: full feedback." if result.scenario.full_feedback else None,
    )
    if out is not None:
        console.print(f"wrote {out}")


@app.command()
def reproduce(
    ctx: typer.Context,
    runs: Annotated[int, typer.Option(help="Runs per curve.")] = 100,
    workers: Workers = None,
    out: Annotated[Path, typer.Option(help="Output directory.")] = Path("results/paper"),
    resume: Annotated[
        bool, typer.Option("--resume", metavar="", help="Keep the runs already finished in --out.")
    ] = False,
    quick: Annotated[
        bool,
        typer.Option(
            "--quick",
            metavar="",
            help="At most 4 short runs per curve (fewer with --runs): checks the pipeline only.",
        ),
    ] = False,
    seed: Annotated[int, typer.Option(help="Root seed of the SeedSequence tree.")] = 0,
    backend: Backend = None,
    scheduler: Scheduler = None,
    block_seconds: BlockSeconds = BLOCK_SECONDS,
    force: Force = False,
    style: Annotated[
        str, typer.Option(help="Figure style: ieee (one 3.5 in column, 8 pt) or slides.")
    ] = "ieee",
    error_axis: Annotated[
        str, typer.Option("--error-axis", help="ECDF error axis: log (default) or linear.")
    ] = "log",
    policy: Annotated[
        list[str] | None,
        typer.Option(
            "--policy",
            help="Redraw the figures with these policies (repeatable; specs as in crnsim run, "
            "e.g. mymod:MyPolicy): the first takes AoI's place, swept over C, and all are "
            "compared at C = 5. Default: aoi, ucb, random.",
            show_default=False,
        ),
    ] = None,
    config: Annotated[
        Path | None, typer.Option(help="TOML file of Scenario fields for every run (C is swept).")
    ] = None,
) -> None:
    """Reproduce the paper's six figures, their data, and a report of which claims hold.

    With --policy or --config it redraws them for yours; the report says what differs."""
    from crnsim.paper.reproduce import QUICK, run_reproduce

    note_quick_runs(ctx, quick, runs, QUICK["runs"])
    try:
        res = run_reproduce(
            out,
            runs=runs,
            workers=workers,
            resume=resume,
            quick=quick,
            seed=seed,
            backend=backend,
            scheduler=scheduler,
            block_seconds=block_seconds,
            force=force,
            style=style,
            log_error=_error_axis(error_axis),
            policies=policy or None,
            scenario=build_scenario(config) if config is not None else None,
        )
    except ConfigError as exc:
        fail(str(exc))
    except KeyboardInterrupt:
        interrupted(out)
    from crnsim.experiments import METRICS

    table = res["table"]
    rows = [
        {"policy": policy, "C": cap, **{k: float(g[k].mean()) for k in METRICS}}
        for (policy, cap), g in table.groupby(["policy", "capacity"], sort=False)
    ]
    print_summary(f"crnsim reproduce: {res['runs']} runs per curve", rows, ["policy", "C"])
    verdicts = res["claims"]["verdict"].value_counts().to_dict()
    console.print("claims: " + ", ".join(f"{v} {k}" for k, v in verdicts.items()))
    console.print(
        f"wrote {res['out']} ({elapsed():.1f} s on {res['where']}); report: {res['report'][0]}"
    )


@app.command()
def sweep(
    file: Annotated[
        Path,
        typer.Argument(help="Sweep file (TOML): runs, seed, policies, \\[scenario], \\[grid]."),
    ],
    out: Annotated[
        Path | None, typer.Option(help="Output directory (default results/<stem>).")
    ] = None,
    workers: Workers = None,
    resume: Annotated[
        bool, typer.Option("--resume", metavar="", help="Keep the runs already finished in --out.")
    ] = False,
    backend: Backend = None,
    scheduler: Scheduler = None,
    block_seconds: BlockSeconds = BLOCK_SECONDS,
    force: Force = False,
    yes: Annotated[
        bool, typer.Option("--yes", metavar="", help="Run a grid of more than 100,000 simulations.")
    ] = False,
    figures: Annotated[
        bool,
        typer.Option(
            "--figures/--no-figures",
            metavar="",
            help="Draw the figures (PNG and PDF); --no-figures writes the tables only.",
        ),
    ] = True,
) -> None:
    """Run a user-declared grid; write runs.parquet and ECDF and age plots."""
    from crnsim.experiments import load_sweep
    from crnsim.experiments.sweep import run_sweep

    try:
        grid = load_sweep(file)
        target = out or Path("results") / file.stem
        res = run_sweep(
            grid,
            target,
            workers=workers,
            resume=resume,
            backend=backend,
            scheduler=scheduler,
            block_seconds=block_seconds,
            force=force,
            yes=yes,
            figures=figures,
        )
    except ConfigError as exc:
        fail(str(exc))
    except KeyboardInterrupt:
        interrupted(target)
    fields = sorted({k for p in grid.points for k in p})
    print_summary(  # each metric's mean ± the half-width of its 95% interval
        f"crnsim sweep {file.name}: {grid.runs} runs per point", res["rows"], [*fields, "policy"]
    )
    console.print(f"wrote {res['out']}")


@app.command()
def compare(
    ctx: typer.Context,
    policy: Annotated[
        list[str] | None,
        typer.Option(
            "--policy",
            help="A policy spec to compare (repeatable), e.g. ucb:c=2,reward=mean or "
            "mymod:MyPolicy. Default: every built-in policy. aoi, the reference, is always in.",
            show_default=False,
        ),
    ] = None,
    scenario: Annotated[
        list[str] | None,
        typer.Option(
            "--scenario",
            help=f"A scenario of the suite (repeatable): {', '.join(SUITE)}. Default: all of them.",
            show_default=False,
        ),
    ] = None,
    scenario_file: Annotated[
        list[Path] | None,
        typer.Option(
            "--scenario-file",
            help="Add a scenario from a TOML file of Scenario fields (repeatable); its name is "
            "the file's 'name' key, else the file's stem.",
            show_default=False,
        ),
    ] = None,
    runs: Annotated[int, typer.Option(help="Runs per scenario and policy.")] = 50,
    out: Annotated[Path, typer.Option(help="Output directory.")] = Path("results/compare"),
    resume: Annotated[
        bool, typer.Option("--resume", metavar="", help="Keep the runs already finished in --out.")
    ] = False,
    workers: Workers = None,
    backend: Backend = None,
    scheduler: Scheduler = None,
    quick: Annotated[
        bool,
        typer.Option(
            "--quick",
            metavar="",
            help="A first look: every scenario and policy, at most 5 runs (fewer with "
            "--runs) of 500 CPIs.",
        ),
    ] = False,
    seed: Annotated[int, typer.Option(help="Root seed of the SeedSequence tree.")] = 0,
    block_seconds: BlockSeconds = BLOCK_SECONDS,
    force: Force = False,
) -> None:
    """Compare policies on the standard suite: a leaderboard with intervals and ranks."""
    from crnsim.experiments.compare import run_compare
    from crnsim.experiments.leaderboard import console_summary, quick_banner

    def banner(grid: Any) -> None:
        if quick:
            console.print(quick_banner(grid.runs, grid.base.n_cpi), style="bold", highlight=False)

    from crnsim.experiments.suite import QUICK

    note_quick_runs(ctx, quick, runs, QUICK["runs"])
    try:
        res = run_compare(
            out,
            policies=policy or [],
            scenarios=scenario or [],
            scenario_files=scenario_file or [],
            runs=runs,
            seed=seed,
            resume=resume,
            workers=workers,
            backend=backend,
            scheduler=scheduler,
            quick=quick,
            block_seconds=block_seconds,
            force=force,
            on_start=banner,
        )
    except ConfigError as exc:
        fail(str(exc))
    except KeyboardInterrupt:
        interrupted(out)
    console.print(console_summary(res["leaderboard"], res["grid"].runs))
    console.print(
        f"wrote {res['out']}: leaderboard.md, leaderboard.html, leaderboard.parquet, "
        f"runs.parquet, a figure per metric ({len(res['runs'])} simulations, "
        f"{elapsed():.1f} s on {res['where']})",
        highlight=False,
    )


app.command()(animate)
app.command()(warmup)


def _terminate(signum: int, frame: object) -> None:
    """SIGTERM (and SIGHUP) as Ctrl-C: every cleanup of an interrupt runs (no .tmp left)."""
    raise KeyboardInterrupt


def main() -> None:
    """Entry point of the ``crnsim`` command."""
    import signal

    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _terminate)
    try:
        app()
    except KeyboardInterrupt:  # between the commands' own handlers (crnsim.cli_guard)
        print("crnsim: interrupted", file=sys.stderr)
        sys.exit(130)
