"""Fig. 1: one node's track of one target, the truth under it, and why the node flags."""

from __future__ import annotations

import matplotlib as mpl
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from crnsim.plots import require_columns

#: Marker and colour of each flag cause in Fig. 1.
FLAG_MARKERS: dict[str, tuple[str, str]] = {
    "birth": ("s", "C2"),
    "turn": ("o", "C3"),
    "retirement": ("D", "C4"),
    "innovation": ("^", "C7"),
}


def fig1_single_track(
    df: pd.DataFrame,
    *,
    target_id: int | None = None,
    node: int | None = None,
    variance: float | None = None,
) -> Figure:
    """Fig. 1: a target's ground track, one node's estimate of it, and why the node flags.

    The truth is drawn wide and grey under the estimate, so both stay visible; the start
    is a filled dot and arrows give the direction; true turns are crosses. Each flag is
    marked by its cause (``cause`` column: birth, turn, retirement, innovation; all "Flag"
    without it). Limits are tight around the track, with equal aspect: the figure's height
    follows the track's shape.

    Parameters
    ----------
    df
        ``cpi``, ``x_true``, ``y_true``, ``x_est``, ``y_est``, ``flag``; optionally
        ``cause`` and ``turn``.
    target_id, node, variance
        Shown in the title; each defaults to ``df.attrs`` of the same name. ``variance`` is
        σ_kj, the node's per-axis measurement variance of the target (m²).
    """
    require_columns(df, ["cpi", "x_true", "y_true", "x_est", "y_est", "flag"], "Fig. 1 table")
    target_id = df.attrs.get("target_id") if target_id is None else target_id
    node = df.attrs.get("node") if node is None else node
    variance = df.attrs.get("variance") if variance is None else variance
    d = df.sort_values("cpi").reset_index(drop=True)
    x = np.concatenate([d["x_true"].to_numpy(float), d["x_est"].to_numpy(float)])
    y = np.concatenate([d["y_true"].to_numpy(float), d["y_est"].to_numpy(float)])
    ok = np.isfinite(x) & np.isfinite(y)
    x0, x1 = (float(x[ok].min()), float(x[ok].max())) if ok.any() else (0.0, 1.0)
    y0, y1 = (float(y[ok].min()), float(y[ok].max())) if ok.any() else (0.0, 1.0)
    pad = 0.06 * max(x1 - x0, y1 - y0, 1.0)
    xlim, ylim = (x0 - pad, x1 + pad), (y0 - pad, y1 + pad)
    w, _ = mpl.rcParams["figure.figsize"]
    aspect = (ylim[1] - ylim[0]) / (xlim[1] - xlim[0])
    fig = Figure(
        figsize=(w, w * 0.8 * float(np.clip(aspect, 0.4, 1.05)) + 0.9 * w / 3.5),
        layout="constrained",
    )
    ax = fig.add_subplot()
    lw = float(mpl.rcParams["lines.linewidth"])
    ax.plot(
        d["x_true"],
        d["y_true"],
        color="0.6",
        linewidth=3.5 * lw,
        zorder=1,
        solid_capstyle="round",
        label="Ground truth",
    )
    est_label = f"Node {node}'s estimate" if node is not None else "Node estimate"
    ax.plot(d["x_est"], d["y_est"], color="C0", linewidth=0.8 * lw, zorder=2, label=est_label)
    truth = d[["x_true", "y_true"]].dropna().to_numpy(float)
    if len(truth):
        ax.plot(
            *truth[0],
            marker="o",
            color="k",
            linestyle="none",
            zorder=4,
            label="Start (arrows: direction)",
        )
        step = max(len(truth) // 40, 1)
        for frac in (0.2, 0.45, 0.7):
            i = int(frac * (len(truth) - 1 - step))
            if i + step < len(truth) and np.hypot(*(truth[i + step] - truth[i])) > 0:
                ax.annotate(
                    "",
                    xy=tuple(truth[i + step]),
                    xytext=tuple(truth[i]),
                    zorder=4,
                    arrowprops={
                        "arrowstyle": "-|>",
                        "color": "k",
                        "lw": 0.8 * lw,
                        "mutation_scale": 9,
                        "shrinkA": 0,
                        "shrinkB": 0,
                    },
                )
    if "turn" in d.columns and d["turn"].any():
        t = d[d["turn"].astype(bool)]
        ax.plot(
            t["x_true"],
            t["y_true"],
            marker="x",
            color="k",
            linestyle="none",
            zorder=3,
            markersize=1.6 * float(mpl.rcParams["lines.markersize"]),
            label="Turn (truth)",
        )
    flags = d[d["flag"].astype(bool)]
    fx = flags["x_est"].where(flags["x_est"].notna(), flags["x_true"])
    fy = flags["y_est"].where(flags["y_est"].notna(), flags["y_true"])
    causes = flags["cause"] if "cause" in flags.columns else pd.Series("", index=flags.index)
    ms = 2.2 * float(mpl.rcParams["lines.markersize"])
    for cause in [*FLAG_MARKERS, ""]:
        sel = (causes == cause).to_numpy()
        if not sel.any():
            continue
        marker, color = FLAG_MARKERS.get(cause, ("o", "C3"))
        ax.plot(
            fx[sel],
            fy[sel],
            linestyle="none",
            marker=marker,
            markersize=ms,
            markerfacecolor="none",
            markeredgecolor=color,
            markeredgewidth=1.1 * lw,
            zorder=5,
            label=f"Flag: {cause}" if cause else "Flag",
        )
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    parts = []
    if target_id is not None:
        parts.append(f"target {target_id}")
    if node is not None:
        parts.append(f"node {node}")
    if variance is not None:
        parts.append(f"$\\sigma_{{kj}}$ = {float(variance):.2f} m²")
    run = df.attrs.get("run")
    if parts:
        head = f"Run {run}, one node's track" if run is not None else "One node's track"
        ax.set_title(f"{head}: " + ", ".join(parts))
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncols=2)
    return fig
