"""Two commands of ``crnsim`` that run no experiment: ``animate`` (one run, drawn) and
``warmup`` (compile the engine). :mod:`crnsim.cli` registers them on its app."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from crnsim.cli_common import (
    POLICIES_HELP,
    PRESETS_HELP,
    build_scenario,
    console,
    fail,
    policy_from_options,
)
from crnsim.errors import ConfigError


def animate(
    file: Annotated[Path, typer.Argument(help="Output file: .gif (Pillow) or .mp4 (ffmpeg).")],
    policy: Annotated[
        str, typer.Option(help=f"Selection policy spec (see crnsim run): a name ({POLICIES_HELP}).")
    ] = "aoi",
    method: Annotated[str | None, typer.Option(help="AoI solver (see crnsim run).")] = None,
    capacity: Annotated[int | None, typer.Option(help="C, nodes polled per update period.")] = None,
    nodes: Annotated[int | None, typer.Option(help="M, number of radar nodes.")] = None,
    n_cpi: Annotated[int, typer.Option("--n-cpi", help="CPIs simulated.")] = 400,
    seed: Annotated[int, typer.Option(help="Seed; fixes the run bit for bit.")] = 0,
    config: Annotated[Path | None, typer.Option(help="TOML file of Scenario fields.")] = None,
    preset: Annotated[
        str | None, typer.Option(help=f"Named scenario to start from: {PRESETS_HELP}.")
    ] = None,
    fps: Annotated[int, typer.Option(help="Update periods per second of video.")] = 8,
    frames: Annotated[
        int | None, typer.Option(help="Only the first N update periods (default: all).")
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Replace an existing FILE.")] = False,
) -> None:
    """Animate one run: targets, FC tracks' ages and errors, the nodes available and polled."""
    from crnsim.animation import animate as write_animation
    from crnsim.animation import check_frames
    from crnsim.simulation import check_fits

    try:
        check_frames(frames)
        sc = build_scenario(config, preset=preset, capacity=capacity, n_nodes=nodes, n_cpi=n_cpi)
        pol = policy_from_options(policy, method=method)
        check_fits(sc, pol)
        path = write_animation(
            file, sc, pol, seed=seed, fps=fps, max_frames=frames, force=force, progress=True
        )
    except ConfigError as exc:
        fail(str(exc))
    console.print(f"wrote {path}")


def warmup(
    workers: Annotated[
        int, typer.Option(help="Processes compiling at once (1: all in this one).")
    ] = 2,
    force: Annotated[
        bool, typer.Option("--force", metavar="", help="Compile again even if compiled.")
    ] = False,
) -> None:
    """Compile the engine now (once per version of its code) rather than in the first command.

    It compiles what the built-ins need; no command compiles again until crnsim changes."""
    from crnsim.cli_common import run_warmup

    run_warmup(workers, force=force)
