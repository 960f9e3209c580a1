"""An animation of one run: the scene, the fusion center's tracks and the nodes it polls.

One frame per update period. Left, the scene: each live target's true path (its last
CPIs as a trail) and position, coloured by the age Δ of the FC's track of it (grey: the FC
holds no track, a missed target), with a ring whose radius is the FC's position error.
Right, the M nodes: polled in this period, available (a raised flag) but not polled, or
unavailable; the title says how many were available and which were polled.

:func:`animate` writes a GIF (Pillow) or an MP4 (ffmpeg) with matplotlib's animation
writers; the figure is built with the object API, never pyplot.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import matplotlib as mpl
import numpy as np
import pandas as pd
from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch

from crnsim.errors import ConfigError
from crnsim.files import check_new_file, new_file, os_reason
from crnsim.linestyles import BY_AXIS
from crnsim.model.sensing import DiskSensing
from crnsim.scenario import Scenario

#: CPIs of true path drawn behind each target.
TRAIL_CPI = 40
#: Colours of the node states.
NODE_COLORS = {"polled": "C2", "available": "C1", "unavailable": "0.85"}
#: Edge widths of the node states (pt): a polled node's thick edge reads without colour.
NODE_EDGE = {"polled": 1.8, "available": 0.5, "unavailable": 0.5}


def check_frames(max_frames: int | None) -> None:
    """Raise ConfigError unless ``max_frames`` is None (every period) or an int ≥ 1."""
    if max_frames is not None and (
        isinstance(max_frames, bool) or not isinstance(max_frames, int) or max_frames < 1
    ):
        raise ConfigError(f"animate: --frames must be at least 1, got {max_frames!r}")


def _frames(result: Any, max_frames: int | None) -> pd.DataFrame:
    check_frames(max_frames)
    periods = result.periods
    return periods if max_frames is None else periods.iloc[:max_frames]


def animation_figure(result: Any, *, max_frames: int | None = None) -> tuple[Figure, Any]:
    """The figure and the :class:`~matplotlib.animation.FuncAnimation` of a traced run.

    Parameters
    ----------
    result
        A :class:`crnsim.RunResult` from ``simulate(..., trace=True)``.
    max_frames
        Draw only the first update periods (all by default).
    """
    if result.trace is None:
        raise ConfigError("animate: the run has no trace (simulate with trace=True)")
    sc: Scenario = result.scenario
    truth = result.trace["truth"]
    frames = _frames(result, max_frames)
    errors = result.errors.set_index("t")
    has_est = {"x", "y"} <= set(result.errors.columns)
    cmap = mpl.colormaps["viridis_r"]
    age_max = max(float(result.errors["age"].quantile(0.99)) if len(result.errors) else 1.0, 2.0)
    norm = mpl.colors.Normalize(vmin=1.0, vmax=age_max)

    fig = Figure(figsize=(8.0, 5.0), layout="constrained")
    scene, nodes = fig.subplots(1, 2, width_ratios=(2.2, 1))
    pad = 0.05 * sc.region_size
    layout = result.trace.get("layout")
    spots = truth if layout is None else pd.concat([truth[["x", "y"]], layout[["x", "y"]]])
    x0, x1 = float(spots["x"].min()) - pad, float(spots["x"].max()) + pad
    y0, y1 = float(spots["y"].min()) - pad, float(spots["y"].max()) + pad
    scene.set_xlim(x0, x1)
    scene.set_ylim(y0, y1)
    scene.set_aspect("equal", adjustable="box")
    scene.set_xlabel("x (m)")
    scene.set_ylabel("y (m)")
    fig.colorbar(
        mpl.cm.ScalarMappable(norm=norm, cmap=cmap),
        ax=scene,
        shrink=0.8,
        label="Age Δ of the FC's track (periods)",
    )
    trails = scene.plot([], [], color="0.6", linewidth=0.6, zorder=1)[0]
    dot_label, ring_label, est_label = (
        "Target (colour: age Δ)",
        "Ring: FC position error",
        "FC's estimate",
    )
    dots = scene.scatter([], [], s=18, zorder=3, label=dot_label)
    rings = scene.scatter(
        [], [], s=[], facecolors="none", edgecolors="C3", linewidths=0.6, zorder=2, label=ring_label
    )
    est = (
        scene.scatter([], [], marker="x", s=14, color="k", zorder=4, label=est_label)
        if has_est
        else None
    )
    legend_marker: dict[str, Any] = {"linestyle": "none", "markersize": 5}
    placed = _draw_layout(scene, sc, layout)
    m = sc.n_nodes
    cols = int(np.ceil(np.sqrt(m)))
    gx, gy = np.arange(m) % cols, -(np.arange(m) // cols)
    # Each square's number is written in it; its state is in the legend below (a polled
    # node's thick edge tells it from an available one without colour).
    squares = nodes.scatter(gx, gy, s=260, marker="s", edgecolors="k", linewidths=0.5, gid=BY_AXIS)
    for k in range(m):
        nodes.text(gx[k], gy[k], str(k), ha="center", va="center", fontsize=7)
    nodes.set_xlim(-0.7, cols - 0.3)
    nodes.set_ylim(float(gy.min()) - 0.7, 0.7)
    nodes.set_aspect("equal")
    nodes.set_axis_off()
    scene_handles = [
        Patch(color="0.6", label="True paths (last CPIs)"),
        Line2D([], [], marker="o", color=cmap(0.5), label=dot_label, **legend_marker),
        Line2D(
            [], [], marker="o", color="0.7", label="Missed target (no FC track)", **legend_marker
        ),
        Line2D([], [], marker="o", mfc="none", mec="C3", label=ring_label, **legend_marker),
        *(
            [Line2D([], [], marker="x", color="k", label=est_label, **legend_marker)]
            if has_est
            else []
        ),
        *placed,
    ]
    # One legend under both panels, so it covers no target and no node.
    fig.legend(
        handles=[
            *scene_handles,
            *(
                Patch(facecolor=c, edgecolor="k", linewidth=NODE_EDGE[s], label=f"Node {s}")
                for s, c in NODE_COLORS.items()
            ),
        ],
        loc="outside lower center",
        ncols=4 if float(mpl.rcParams["font.size"]) <= 10 else 2,  # 2 fit 8 in at 14 pt
        fontsize="small",
        frameon=False,
    )
    by_cpi = truth.sort_values(["target_id", "cpi"]).groupby("cpi")
    title = fig.suptitle("", fontsize="medium")

    def draw(i: int) -> list[Any]:
        p = frames.iloc[i]
        t, cpi = int(p["t"]), int(p["cpi"])
        live = by_cpi.get_group(cpi) if cpi in by_cpi.groups else truth.iloc[0:0]
        recent = truth[(truth["cpi"] > cpi - TRAIL_CPI) & (truth["cpi"] <= cpi)]
        recent = recent[recent["target_id"].isin(live["target_id"])]
        xs: list[float] = []
        ys: list[float] = []
        for _, g in recent.groupby("target_id"):
            xs += [*g["x"].tolist(), np.nan]
            ys += [*g["y"].tolist(), np.nan]
        trails.set_data(xs, ys)
        fc = errors.loc[[t]] if t in errors.index else result.errors.iloc[0:0]
        fc = fc.set_index("track_id")
        ids = live["target_id"].to_numpy()
        age = fc["age"].reindex(ids).to_numpy(float)
        color = np.where(
            np.isnan(age)[:, None],
            mpl.colors.to_rgba("0.7"),
            cmap(norm(np.nan_to_num(age, nan=1.0))),
        )
        pos = live[["x", "y"]].to_numpy(float)
        dots.set_offsets(pos)
        dots.set_facecolors(color)
        err = fc["error"].reindex(ids).to_numpy(float)
        ok = np.isfinite(err)
        # Ring size in points²: the error in m at the scene's scale, at least a hair.
        scale = scene.bbox.width / (x1 - x0)
        rings.set_offsets(pos[ok])
        rings.set_sizes((2.0 * np.maximum(err[ok] * scale, 1.5)) ** 2)
        if est is not None:
            est.set_offsets(fc.loc[fc.index.intersection(ids), ["x", "y"]].to_numpy(float))
        polled = set(map(int, p["selected"]))
        avail = set(map(int, p["available"]))
        state = [
            "polled" if k in polled else "available" if k in avail else "unavailable"
            for k in range(m)
        ]
        squares.set_facecolors([NODE_COLORS[s] for s in state])
        squares.set_linewidths([NODE_EDGE[s] for s in state])
        missed = int(np.isnan(age).sum())
        title.set_text(
            f"{result.policy}, C = {sc.capacity}, M = {m}, seed {result.seed}: update period "
            f"{t} (CPI {cpi}); {len(ids)} live targets, {missed} missed\n{len(avail)} of {m} "
            f"nodes available (flag raised), polled {', '.join(map(str, sorted(polled)))}"
        )
        return [trails, dots, rings, squares, title]

    anim = FuncAnimation(fig, draw, frames=len(frames), blit=False, repeat=False)
    return fig, anim


def _draw_layout(scene: Any, sc: Scenario, layout: pd.DataFrame | None) -> list[Any]:
    """The nodes at their positions (numbered triangles) and, for disk sensing, the disk
    each sees; the legend's handles for them (none without positions)."""
    if layout is None:
        return []
    xy = layout[["x", "y"]].to_numpy(float)
    scene.scatter(xy[:, 0], xy[:, 1], marker="^", s=30, color="C0", edgecolors="k",
                  linewidths=0.4, zorder=5)  # fmt: skip
    for k, (x, y) in enumerate(xy):
        scene.annotate(str(k), (x, y), xytext=(3, 3), textcoords="offset points", fontsize=6)
    handles: list[Any] = [
        Line2D([], [], marker="^", color="C0", mec="k", linestyle="none", markersize=5,
               label="Radar node (number)")
    ]  # fmt: skip
    sensing = sc.components.sensing
    if isinstance(sensing, DiskSensing):
        r = sensing.radius(sc.region_size)
        for x, y in xy:
            scene.add_patch(Circle((x, y), r, fill=False, linestyle="--", linewidth=0.5,
                                   edgecolor="C0", alpha=0.6, zorder=0))  # fmt: skip
        handles.append(
            Line2D([], [], color="C0", linestyle="--", linewidth=0.8, label="What a node sees")
        )
    return handles


def animate(
    path: str | os.PathLike[str],
    scenario: Scenario | None = None,
    policy: Any = "aoi",
    *,
    seed: int = 0,
    fps: int = 8,
    max_frames: int | None = None,
    dpi: int = 90,
    force: bool = False,
    progress: bool = False,
) -> Path:
    """Simulate one traced run and write its animation to ``path`` (``.gif`` or ``.mp4``).

    Parameters
    ----------
    path
        Output file; ``.gif`` uses Pillow, ``.mp4`` needs ffmpeg on the PATH.
    scenario, policy, seed
        As for :func:`crnsim.simulate`.
    fps
        Frames (update periods) per second.
    max_frames
        Only the first update periods (default: all).
    dpi
        Resolution of the frames.
    force
        Replace an existing file at ``path`` (without it, an existing file is refused).
        The file appears whole or not at all: it is written unnamed and named when done, so
        a failed, interrupted or killed run leaves nothing behind (Linux).
    progress
        At a terminal, compile the engine first if it is not yet (saying so), and show
        what runs: the simulation, then a bar of the frames written.

    Raises
    ------
    ConfigError
        For another suffix, an MP4 without ffmpeg, ``fps`` or ``max_frames`` < 1, or a
        path that cannot be written (a folder, an existing file without ``force``, a
        read-only folder); checked before the run.
    """
    from crnsim.simulation import simulate

    out = Path(path)
    suffix = out.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise ConfigError(f"animate: {out.name}: the file must end in .gif or .mp4")
    if fps < 1:
        raise ConfigError(f"animate: --fps must be at least 1, got {fps}")
    check_frames(max_frames)
    if suffix == ".mp4" and not FFMpegWriter.isAvailable():
        raise ConfigError("animate: writing .mp4 needs ffmpeg on the PATH; write a .gif instead")
    from crnsim.status import counter, ensure_compiled, step

    check_new_file(out, force=force, what="animate:")
    if progress:
        ensure_compiled()
    with step("simulating the run", enabled=progress):
        result = simulate(scenario or Scenario(), policy, seed=seed, trace=True)
    if not len(result.periods):
        raise ConfigError(
            "animate: the run has no update period to draw; raise n_cpi or update_prob"
        )
    _, anim = animation_figure(result, max_frames=max_frames)
    n_frames = len(_frames(result, max_frames))
    # The file is written unnamed, so the format is given, not taken from its name.
    writer = (
        _GifWriter(fps=fps) if suffix == ".gif" else FFMpegWriter(fps=fps, extra_args=["-f", "mp4"])
    )
    try:
        with (
            new_file(out, replace=force) as target,
            counter(f"writing {out.name}: frames", n_frames, enabled=progress) as update,
        ):
            anim.save(target, writer=writer, dpi=dpi, progress_callback=lambda i, n: update(i + 1))
    except FileExistsError:
        raise ConfigError(f"animate: {out}: appeared during the run; --force replaces it") from None
    except OSError as exc:
        raise ConfigError(f"animate: {out}: cannot write: {os_reason(exc)}") from None
    return out


class _GifWriter(PillowWriter):
    """matplotlib's Pillow writer, writing a GIF whatever the file's name."""

    def finish(self) -> None:
        frames: list[Any] = getattr(self, "_frames")  # noqa: B009 - set by setup()
        frames[0].save(
            self.outfile,
            format="GIF",
            save_all=True,
            append_images=frames[1:],
            duration=int(1000 / self.fps),
            loop=0,
        )
