"""The leaderboard's files: Markdown, self-contained HTML and a figure per metric.

Drawn from :func:`crnsim.experiments.ranking.leaderboard`'s table only (no numbers of their
own). Policies keep one order and one colour in every table and panel.
``leaderboard.md`` links the figure files; ``leaderboard.html`` embeds the PNGs as base64
and carries its own CSS, so it can be mailed or archived alone.
"""

from __future__ import annotations

import base64
import html
import math
import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib as mpl
import pandas as pd
from matplotlib.figure import Figure

from crnsim.experiments.grid import Grid
from crnsim.experiments.ranking import COMPARE_METRICS, OVER_BUDGET_NOTE, REFERENCE
from crnsim.experiments.suite import SuiteScenario
from crnsim.io import write_atomic, write_parquet
from crnsim.linestyles import BY_AXIS
from crnsim.plots import save_figure

TITLE = "crnsim compare: leaderboard"

#: Colours of the policies, in policy order (tab10, then tab20's light shades).
_COLORS = [f"C{i}" for i in range(10)] + [
    "#aec7e8",
    "#ffbb78",
    "#98df8a",
    "#ff9896",
    "#c5b0d5",
    "#c49c94",
    "#f7b6d2",
    "#c7c7c7",
    "#dbdb8d",
    "#9edae5",
]

_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; max-width: 84rem;
       margin: 2rem auto; padding: 0 1rem; color: #222; line-height: 1.4; }
h1 { font-size: 1.6rem; margin-bottom: 0.2rem; }
h2 { font-size: 1.25rem; border-bottom: 1px solid #ddd; padding-bottom: 0.2rem;
     margin-top: 2rem; }
table { border-collapse: collapse; margin: 0.5rem 0; font-size: 0.88rem; }
th, td { border: 1px solid #ccc; padding: 0.25rem 0.5rem; vertical-align: top; }
th { background: #f3f3f3; text-align: left; }
td.num { text-align: right; white-space: nowrap; }
td.best { background: #e3f4e1; font-weight: 700; }
.diff { display: block; font-weight: 400; font-size: 0.82rem; color: #555; }
.sig { color: #111; font-weight: 600; }
.quick { background: #fff4d6; border: 1px solid #e0c36a; padding: 0.5rem 0.8rem;
         font-weight: 600; }
figure { margin: 1.5rem 0; } figure img { max-width: 100%; border: 1px solid #eee; }
figcaption { font-size: 0.92rem; color: #444; }
.muted { color: #666; font-size: 0.9rem; }
"""

#: What a cell's marks mean (Markdown and HTML).
MARKS = (
    "Each cell: the mean across runs ± the half-width of its 95% Student-t interval; below "
    f"it, Δ: the paired difference from `{REFERENCE}` (policy − {REFERENCE}, run by run, "
    "valid because every policy of a run faces the same targets and measurements) ± the "
    "half-width of its paired 95% interval. **Bold**: the best value in its column among the "
    "feasible policies (a bracketed note marks a bound that is not one: it uses ground "
    "truth or polls every node); lower is better (↓) except for tracks under 5 m (↑). "
    "†: a Δ whose interval excludes 0. Load: the reports the FC took per update period, "
    "the mean over runs of each run's mean ± the mean of each run's standard deviation; a "
    "policy whose mean load exceeds the budget C by more than 2% is marked over budget, "
    "listed last and never ranked or bold."
)


def policy_order(board: pd.DataFrame) -> list[str]:
    """Policies in the leaderboard's order (first appearance; the reference first; in a
    scenario's table, the policies over budget last)."""
    order = list(dict.fromkeys(board["policy"]))
    if REFERENCE in order:
        order.remove(REFERENCE)
        order.insert(0, REFERENCE)
    if board["scenario"].nunique() == 1 and "note" in board.columns:
        apart = set(board.loc[board["note"] == OVER_BUDGET_NOTE, "policy"])
        order = [p for p in order if p not in apart] + [p for p in order if p in apart]
    return order


def policy_colors(order: Sequence[str]) -> dict[str, str]:
    """One colour per policy, by position (the same in every panel and figure)."""
    return {p: _COLORS[i % len(_COLORS)] for i, p in enumerate(order)}


def policy_display(policy: str, note: str) -> str:
    """A policy's label with what makes it a reference, if anything."""
    return f"{policy} [{note}]" if note else policy


def _fmt(metric: str, value: float, *, signed: bool = False) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    sign = "+" if signed else ""
    if metric == "frac_under_5m":
        return f"{100 * value:{sign}.1f}%"
    return f"{value:{sign}.2f}"


def _half(metric: str, low: float, high: float) -> str:
    if math.isnan(low) or math.isnan(high):
        return ""
    half = (high - low) / 2
    return f" ± {100 * half:.1f}" if metric == "frac_under_5m" else f" ± {half:.2f}"


def load_text(row: Mapping[Any, Any]) -> str:
    """A policy's load cell: ``mean ± sd`` (and the budget C it exceeds, if it does)."""
    load, sd, budget = (float(row.get(k, math.nan)) for k in ("load", "load_sd", "budget"))
    if math.isnan(load):
        return "–"
    text = f"{load:.2f}" + ("" if math.isnan(sd) else f" ± {sd:.2f}")
    if bool(row.get("over_budget", False)) and not math.isnan(budget):
        text += f" (over C = {budget:g})"
    return text


LOAD_HEADER = "load (mean ± sd)"


def metric_header(metric: str) -> str:
    name, better = COMPARE_METRICS.get(metric, (metric, "lower"))
    return f"{name} {'↑' if better == 'higher' else '↓'}"


def cell_parts(row: Mapping[str, Any]) -> tuple[str, str | None, bool]:
    """(value text, Δ text or None for the reference, whether Δ's interval excludes 0)."""
    metric = str(row["metric"])
    value = _fmt(metric, row["mean"]) + _half(metric, row["ci_low"], row["ci_high"])
    if row["policy"] == REFERENCE:
        return value, None, False
    unit = " pp" if metric == "frac_under_5m" else ""
    diff = row["diff"]
    if metric == "frac_under_5m" and not math.isnan(diff):
        text = f"Δ {100 * diff:+.1f}"
        if not (math.isnan(row["diff_low"]) or math.isnan(row["diff_high"])):
            text += f" ± {100 * (row['diff_high'] - row['diff_low']) / 2:.1f}"
        text += unit
    else:
        text = (
            "Δ "
            + _fmt(metric, diff, signed=True)
            + _half(metric, row["diff_low"], row["diff_high"])
        )
    return value, text, bool(row["diff_excludes_0"])


def changes_text(sc: SuiteScenario) -> str:
    return ", ".join(f"{k} = {v}" for k, v in sc.changes.items()) or "no change"


def _scenario_tables(board: pd.DataFrame) -> dict[str, pd.DataFrame]:
    return {str(s): g for s, g in board.groupby("scenario", sort=False)}


# --- figures --------------------------------------------------------------------------------


#: Layout of a metric figure: a panel's plot width (inches); in ems of the font size, a
#: character of a policy label, a policy's row (at least ROW_MIN inches), a panel's title
#: above it and its tick labels and x label below it.
PANEL_W, CHAR_EM, ROW_EM, ROW_MIN, TITLE_EM, BELOW_EM = 2.9, 0.62, 1.7, 0.24, 1.9, 3.6


def metric_figure(board: pd.DataFrame, metric: str, *, runs: int, quick: bool) -> Figure:
    """One panel per scenario: each policy's mean and 95% interval, the reference dashed.

    Open markers: a bound or a policy over budget in that scenario (its label says which).
    Panels are placed on a fixed grid (no shared axes, no layout engine), so drawing costs
    the same per panel however many scenarios there are: the figure's cost is linear in
    them (shared axes and the constrained layout grew faster).
    """
    rows = board[board["metric"] == metric]
    scenarios = list(dict.fromkeys(rows["scenario"]))
    order = policy_order(board)
    colors = policy_colors(order)
    name, better = COMPARE_METRICS.get(metric, (metric, "lower"))
    direction = "higher" if better == "higher" else "lower"
    title = (
        f"{name}: mean and 95% interval over {runs} runs per point; {direction} is better; "
        f"dashed: {REFERENCE}; open: a bound or over budget, not ranked"
    )
    if quick:
        title = "QUICK MODE (few, short runs): " + title
    panels = []
    for scenario in scenarios:
        g = rows[rows["scenario"] == scenario].set_index("policy")
        notes = {str(p): str(n) for p, n in g["note"].items()}
        panels.append((scenario, g, [policy_display(p, notes.get(p, "")) for p in order], notes))
    em = float(mpl.rcParams["font.size"]) / 72.0  # inches
    longest = max((len(t) for _, _, labels, _ in panels for t in labels), default=0)
    label_w = 0.2 + CHAR_EM * em * longest
    ncols = min(4, len(scenarios))
    nrows = math.ceil(len(scenarios) / ncols)
    col_w = label_w + PANEL_W + 0.4
    width = ncols * col_w + 0.2
    # Wrapped to the figure's width (about 0.6 em a character), so no word is cut off.
    lines = textwrap.wrap(title, max(int(width / (0.6 * em)), 30))
    top = 0.15 + 1.4 * em * len(lines)
    axes_h = 0.3 + max(ROW_MIN, ROW_EM * em) * len(order)
    panel_h = TITLE_EM * em + axes_h + BELOW_EM * em
    height = top + nrows * panel_h + 0.1
    fig = Figure(figsize=(width, height))
    scale = 100.0 if metric == "frac_under_5m" else 1.0
    for k, (scenario, g, labels, notes) in enumerate(panels):
        row, col = divmod(k, ncols)
        left = 0.1 + col * col_w + label_w
        bottom = height - top - row * panel_h - TITLE_EM * em - axes_h
        ax = fig.add_axes((left / width, bottom / height, PANEL_W / width, axes_h / height))
        for y, policy in enumerate(order):
            if policy not in g.index:
                continue
            r = g.loc[policy]
            mean, lo, hi = (scale * float(r[c]) for c in ("mean", "ci_low", "ci_high"))
            err = None if math.isnan(lo) else [[mean - lo], [hi - mean]]
            bound = bool(notes.get(policy, ""))  # a bound or over budget: open marker
            bar = ax.errorbar(
                [mean],
                [y],
                xerr=err,
                fmt="o",
                color=colors[policy],
                mfc="white" if bound else colors[policy],
                ms=5,
                capsize=3,
                lw=1.5,
            )
            bar[0].set_gid(BY_AXIS)  # the policy is its y tick label
        if REFERENCE in g.index:
            ax.axvline(scale * float(g.loc[REFERENCE, "mean"]), color="0.6", ls="--", lw=0.8)
        ax.set_title(scenario, fontsize="medium")
        ax.set_yticks(range(len(order)), labels)
        ax.set_ylim(len(order) - 0.5, -0.5)
        ax.grid(axis="x", color="0.9")
        ax.tick_params(axis="x", labelsize="small")
        ax.set_xlabel(f"{name}{' (%)' if scale != 1 else ''}", fontsize="small")
    fig.suptitle("\n".join(lines), fontsize="medium", y=1.0 - 0.08 / height, va="top")
    return fig


def write_figures(board: pd.DataFrame, out: Path, *, runs: int, quick: bool) -> list[Path]:
    """``<metric>.png`` and ``<metric>.pdf`` for each metric of the leaderboard."""
    paths = []
    for metric in dict.fromkeys(board["metric"]):
        png, pdf = save_figure(metric_figure(board, metric, runs=runs, quick=quick), out, metric)
        paths += [png, pdf]
    return paths


# --- terminal -----------------------------------------------------------------------------


def console_summary(board: pd.DataFrame, runs: int, metric: str = "mean_gospa") -> Any:
    """A rich table for the terminal: per scenario, the two best feasible policies by
    ``metric`` and the reference's rank among the feasible ones (fits 80 columns)."""
    from rich.table import Table

    name = COMPARE_METRICS.get(metric, (metric, ""))[0]
    table = Table(
        title=f"crnsim compare: best by {name}, {runs} runs each",
        caption="feasible policies within budget; full tables in leaderboard.md and .html",
    )
    table.add_column("scenario", overflow="fold")
    table.add_column("1st", overflow="fold")
    table.add_column("2nd", overflow="fold")
    table.add_column(f"{REFERENCE} rank", justify="right")
    rows = board[(board["metric"] == metric) & (board["note"] == "")]
    for scenario, g in rows.groupby("scenario", sort=False):
        g = g.sort_values(["rank_feasible", "policy"], kind="stable", na_position="last")
        top = g.head(2)
        cells = [f"{p} {m:.1f}" for p, m in zip(top["policy"], top["mean"], strict=True)]
        cells += [""] * (2 - len(cells))
        ref = g[g["policy"] == REFERENCE]["rank_feasible"]
        rank = "–" if ref.empty or pd.isna(ref.iloc[0]) else f"{int(ref.iloc[0])} of {len(g)}"
        table.add_row(str(scenario), *cells, rank)
    return table


# --- Markdown and HTML ----------------------------------------------------------------------


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _md_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(_md_cell(h) for h in header) + " |"]
    lines.append("|" + "|".join("---" for _ in header) + "|")
    lines += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in rows]
    return lines


def quick_banner(runs: int, n_cpi: int) -> str:
    return (
        f"QUICK MODE: {runs} runs of {n_cpi} CPIs per scenario and policy, for a first look. "
        "Intervals at this size are wide and ranks are not conclusions; run without --quick "
        "for the standard suite."
    )


def _intro(grid: Grid, board: pd.DataFrame) -> str:
    n_pol = board["policy"].nunique()
    n_sc = board["scenario"].nunique()
    return (
        f"{n_sc} scenarios × {n_pol} policies × {grid.runs} runs (root seed {grid.seed}). For "
        "one run index every policy and scenario gets the same seed (common random numbers)."
    )


def _provenance_rows(provenance: Mapping[str, Any]) -> list[tuple[str, str]]:
    labels = {
        "version": "crnsim version",
        "source_digest": "source digest",
        "commit": "git commit",
        "dirty": "uncommitted changes",
        "root_seed": "root seed",
        "runs": "runs per (scenario, policy)",
        "simulations": "simulations",
        "machine": "machine",
        "workers": "ran on",
        "wall_time": "wall time (s), this session",
        "simulations_per_second": "simulations per second, this session",
        "load_average": "load average",
        "resumed": "resumed",
        "quick": "quick mode",
        "date": "date",
    }
    return [(labels.get(k, k), "–" if v is None else str(v)) for k, v in provenance.items()]


def markdown(
    board: pd.DataFrame,
    *,
    scenarios: Sequence[SuiteScenario],
    grid: Grid,
    provenance: Mapping[str, Any],
    figures: Sequence[str],
    quick: bool,
) -> str:
    """``leaderboard.md``."""
    lines = [f"# {TITLE}", ""]
    if quick:
        lines += [f"> **{quick_banner(grid.runs, grid.base.n_cpi)}**", ""]
    lines += [_intro(grid, board), "", MARKS, ""]
    defs = {s.name: s for s in scenarios}
    metrics = list(dict.fromkeys(board["metric"]))
    for scenario, g in _scenario_tables(board).items():
        sc = defs.get(scenario)
        what = f": {sc.stresses} ({changes_text(sc)})" if sc else ""
        lines += [f"## {scenario}{what}", ""]
        rows = []
        for policy in policy_order(g):
            pg = g[g["policy"] == policy].set_index("metric")
            note = str(pg["note"].iloc[0])
            name = policy_display(policy, note) + (" (reference)" if policy == REFERENCE else "")
            cells = [name]
            for metric in metrics:
                r = pg.loc[metric]
                value, diff, sig = cell_parts({**r.to_dict(), "metric": metric, "policy": policy})
                if bool(r["best"]):
                    value = f"**{value}**"
                if diff is not None:
                    value += f"<br>{diff}{' †' if sig else ''}"
                cells.append(value)
            cells.append(load_text(pg.iloc[0].to_dict()))
            rows.append(cells)
        header = ["policy", *(metric_header(m) for m in metrics), LOAD_HEADER]
        lines += [*_md_table(header, rows), ""]
    lines += ["## Figures", ""]
    for stem in figures:
        name = COMPARE_METRICS.get(stem, (stem, ""))[0]
        lines += [f"![{name}]({stem}.png)", "", f"[{stem}.pdf]({stem}.pdf)", ""]
    lines += ["## Scenarios", "", _scenario_note(grid), ""]
    lines += _md_table(
        ["scenario", "change from the paper's defaults", "what it stresses", "from"],
        [[s.name, changes_text(s), s.stresses, s.source] for s in scenarios],
    )
    lines += ["", "## Provenance", ""]
    lines += _md_table(["", ""], [list(r) for r in _provenance_rows(provenance)])
    return "\n".join(lines) + "\n"


def _scenario_note(grid: Grid) -> str:
    return (
        "Each scenario is the paper's defaults (Table I: M = 15, C = 5, p_s = 0.1, p_r = "
        f"0.005, p_o = 0.2, …) with the change shown, {grid.base.n_cpi} CPIs per run."
    )


def _h(text: object) -> str:
    return html.escape(str(text))


def html_page(
    board: pd.DataFrame,
    *,
    scenarios: Sequence[SuiteScenario],
    grid: Grid,
    provenance: Mapping[str, Any],
    images: Mapping[str, bytes],
    quick: bool,
) -> str:
    """``leaderboard.html``: self-contained (CSS inline, PNGs as base64)."""
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{_h(TITLE)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{_h(TITLE)}</h1>",
    ]
    if quick:
        parts.append(f'<p class="quick">{_h(quick_banner(grid.runs, grid.base.n_cpi))}</p>')
    marks = _h(MARKS).replace("**Bold**", "<b>Bold</b>").replace("`", "")
    parts += [f"<p>{_h(_intro(grid, board))}</p>", f'<p class="muted">{marks}</p>']
    defs = {s.name: s for s in scenarios}
    metrics = list(dict.fromkeys(board["metric"]))
    for scenario, g in _scenario_tables(board).items():
        sc = defs.get(scenario)
        what = f": {sc.stresses} ({changes_text(sc)})" if sc else ""
        parts.append(f"<h2>{_h(scenario + what)}</h2>")
        parts.append("<table><thead><tr><th>policy</th>")
        parts += [f"<th>{_h(metric_header(m))}</th>" for m in metrics]
        parts.append(f"<th>{_h(LOAD_HEADER)}</th></tr></thead><tbody>")
        for policy in policy_order(g):
            pg = g[g["policy"] == policy].set_index("metric")
            note = str(pg["note"].iloc[0])
            name = policy_display(policy, note) + (" (reference)" if policy == REFERENCE else "")
            parts.append(f"<tr><th>{_h(name)}</th>")
            for metric in metrics:
                r = pg.loc[metric]
                value, diff, sig = cell_parts({**r.to_dict(), "metric": metric, "policy": policy})
                cls = "num best" if bool(r["best"]) else "num"
                inner = _h(value)
                if diff is not None:
                    mark = " †" if sig else ""
                    inner += f'<span class="diff{" sig" if sig else ""}">{_h(diff + mark)}</span>'
                parts.append(f'<td class="{cls}">{inner}</td>')
            parts.append(f'<td class="num">{_h(load_text(pg.iloc[0].to_dict()))}</td></tr>')
        parts.append("</tbody></table>")
    parts.append("<h2>Figures</h2>")
    for stem, png in images.items():
        data = base64.b64encode(png).decode("ascii")
        name = COMPARE_METRICS.get(stem, (stem, ""))[0]
        parts.append(
            f'<figure><img alt="{_h(name)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{_h(name)} ({_h(stem)}.png, {_h(stem)}.pdf)</figcaption></figure>"
        )
    parts += ["<h2>Scenarios</h2>", f"<p>{_h(_scenario_note(grid))}</p>"]
    parts.append(
        "<table><thead><tr><th>scenario</th><th>change from the paper's defaults</th>"
        "<th>what it stresses</th><th>from</th></tr></thead><tbody>"
    )
    for s in scenarios:
        parts.append(
            f"<tr><td>{_h(s.name)}</td><td>{_h(changes_text(s))}</td><td>{_h(s.stresses)}</td>"
            f"<td>{_h(s.source)}</td></tr>"
        )
    parts += ["</tbody></table>", "<h2>Provenance</h2>", "<table><tbody>"]
    parts += [f"<tr><th>{_h(k)}</th><td>{_h(v)}</td></tr>" for k, v in _provenance_rows(provenance)]
    parts += ["</tbody></table>", "</body></html>"]
    return "\n".join(parts) + "\n"


def write_leaderboard(
    out: Path,
    *,
    board: pd.DataFrame,
    runs: pd.DataFrame,
    scenarios: Sequence[SuiteScenario],
    grid: Grid,
    provenance: Mapping[str, Any],
    quick: bool,
) -> list[Path]:
    """Write every output file into ``out`` (a results folder's staging directory)."""
    stage = Path(out)
    write_parquet(board, stage / "leaderboard.parquet")
    write_parquet(runs, stage / "runs.parquet")
    figs = write_figures(board, stage, runs=grid.runs, quick=quick)
    stems = [p.stem for p in figs if p.suffix == ".png"]
    images = {p.stem: p.read_bytes() for p in figs if p.suffix == ".png"}
    md = markdown(
        board, scenarios=scenarios, grid=grid, provenance=provenance, figures=stems, quick=quick
    )
    page = html_page(
        board, scenarios=scenarios, grid=grid, provenance=provenance, images=images, quick=quick
    )
    write_atomic(stage / "leaderboard.md", lambda tmp: tmp.write_text(md, encoding="utf-8"))
    write_atomic(stage / "leaderboard.html", lambda tmp: tmp.write_text(page, encoding="utf-8"))
    return sorted(p for p in stage.iterdir() if not p.name.startswith("."))
