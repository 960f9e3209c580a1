"""The reproduction report: a Markdown file and a self-contained HTML file.

:func:`write_report` renders the scenario, the claims table of :mod:`crnsim.paper.claims`, the
figures of :mod:`crnsim.paper.figures` and the provenance of the runs. ``report.md`` links the
figure files; ``report.html`` embeds the PNGs as base64 and carries its own CSS, so it can
be mailed or archived alone.
"""

from __future__ import annotations

import base64
import html
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import pandas as pd

from crnsim.errors import ConfigError
from crnsim.paper.rules import TERMS, VERDICT_RULE

TITLE = "crnsim reproduction report"
PAPER = (
    "Howard, Thornton and Buehrer, “Timely Target Tracking in Cognitive Radar Networks”: "
    "track-sensitive Age-of-Information node selection"
)

#: Display titles of the figure stems of :data:`crnsim.paper.figures.FIGURES`.
FIGURE_TITLES: dict[str, str] = {
    "fig1_single_track": "Fig. 1: one node's track of one target, and its flags",
    "fig2_capacity_ecdf": "Fig. 2: tracks under an error threshold, by capacity (AoI)",
    "fig3_policy_ecdf": "Fig. 3: tracks under an error threshold, by policy (C = 5)",
    "fig4_peak_age": "Fig. 4: distribution of peak ages, by policy (C = 5)",
    "fig5_mean_age": "Fig. 5: mean age of active tracks, by capacity (AoI)",
    "fig6_targets": "Fig. 6: live and missed targets, by capacity (AoI)",
}

#: What each figure shows, under it.
FIGURE_CAPTIONS: dict[str, str] = {
    "fig1_single_track": "Wide grey: the target's true path; thin blue: the node's estimate; "
    "the filled dot is the start and arrows the direction; crosses are true turns. Markers "
    "give each flag's cause: the track's birth, a turn (an innovation ≥ d_I within 10 CPIs "
    "after a true turn), the retirement of the track, or another large innovation. The node "
    "and target are chosen from the data: a pair in which the node flags a large turn.",
    "fig2_capacity_ecdf": "Time-averaged share of the FC's active tracks whose position error "
    "is under each threshold, mean over runs with its 95% confidence band.",
    "fig3_policy_ecdf": "As Fig. 2, at C = 5, for each selection policy.",
    "fig4_peak_age": "Top: each run's mean peak age (the age a track had just before an "
    "update reset it), with quartile boxes and the mean's 95% CI. Bottom: share of all age "
    "resets whose peak age is at least k, pooled over the sampled runs (log axis).",
    "fig5_mean_age": "Mean age Δ of the FC's active tracks in each update period, mean over runs.",
    "fig6_targets": "Top: live targets. Bottom: missed targets (live targets the FC holds no "
    "track of), on a log axis; the grey dashed line without markers is the expected number "
    "of targets no node can see, N̄(1 − p_o)^M.",
}

#: Provenance keys shown first, with their labels; other keys follow as given.
PROVENANCE_LABELS: dict[str, str] = {
    "version": "crnsim version",
    "source_digest": "Source digest",
    "commit": "Git commit",
    "dirty": "Uncommitted changes",
    "root_seed": "Root seed",
    "runs": "Runs",
    "wall_time": "Wall time",
    "wall_time_s": "Wall time",
    "resumed": "Resumed",
    "sessions": "Sessions",
    "this_session": "Wall time of this session",
    "machine": "Machine",
}

_VERDICT_CLASS = {
    "holds": "holds",
    "partly": "partly",
    "does not hold": "fails",
    "not tested": "untested",
}

_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; max-width: 70rem;
       margin: 2rem auto; padding: 0 1rem; color: #222; line-height: 1.45; }
h1 { font-size: 1.6rem; margin-bottom: 0.2rem; }
h2 { font-size: 1.25rem; border-bottom: 1px solid #ddd; padding-bottom: 0.2rem;
     margin-top: 2rem; }
table { border-collapse: collapse; margin: 0.5rem 0; font-size: 0.92rem; }
th, td { border: 1px solid #ccc; padding: 0.3rem 0.55rem; text-align: left;
         vertical-align: top; }
th { background: #f3f3f3; }
td.verdict { font-weight: 600; white-space: nowrap; }
.holds { background: #e3f4e1; } .partly { background: #fff4d6; }
.fails { background: #fbe1e1; } .untested { background: #eeeeee; }
table { max-width: 100%; } td { overflow-wrap: anywhere; }
table.claims td:nth-child(2) { min-width: 12rem; }
figure { margin: 1.5rem 0; } figure img { max-width: min(100%, 42rem); height: auto;
       border: 1px solid #eee; }
.banner { background: #fff4d6; border: 1px solid #e6c46a; padding: 0.5rem 0.8rem;
          font-weight: 600; }
dt { font-weight: 600; } dd { margin: 0 0 0.4rem 1.2rem; }
figcaption { font-size: 0.92rem; color: #444; }
.muted { color: #666; font-size: 0.9rem; }
"""


def _atomic_write_text(path: Path, text: str) -> None:
    from crnsim.io import write_atomic  # one atomic write, with the umask's file mode

    write_atomic(path, lambda tmp: tmp.write_text(text, encoding="utf-8", newline="\n"))


def _fmt(value: object) -> str:
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, Mapping):
        return ", ".join(f"{k} = {_fmt(v)}" for k, v in value.items())
    if isinstance(value, list | tuple):
        return ", ".join(_fmt(v) for v in value)
    return str(value)


def _fmt_provenance(key: str, value: object) -> str:
    if key.startswith("wall_time") and isinstance(value, int | float):
        s = float(value)
        return f"{s:.1f} s" if s < 120 else f"{s:.1f} s ({s / 60:.1f} min)"
    return _fmt(value)


def _provenance_rows(provenance: Mapping[str, object]) -> list[tuple[str, str]]:
    keys = [k for k in PROVENANCE_LABELS if k in provenance]
    keys += [k for k in provenance if k not in PROVENANCE_LABELS]
    return [(PROVENANCE_LABELS.get(k, k), _fmt_provenance(k, provenance[k])) for k in keys]


class _Figure:
    """One figure: its stem, title and the PNG / PDF files found for it."""

    def __init__(self, base: Path) -> None:
        self.stem = base.name
        self.title = FIGURE_TITLES.get(self.stem, self.stem)
        self.caption = FIGURE_CAPTIONS.get(self.stem, "")
        png, pdf = base.with_name(base.name + ".png"), base.with_name(base.name + ".pdf")
        self.png = png if png.is_file() else None
        self.pdf = pdf if pdf.is_file() else None


def _collect_figures(paths: Iterable[str | os.PathLike[str]], out_dir: Path) -> list[_Figure]:
    """Group figure files by stem, keeping the order of first appearance.

    Each entry may be a ``.png`` or ``.pdf`` path or a bare stem; a relative path that does
    not exist as given is looked up in ``out_dir``.
    """
    seen: dict[Path, _Figure] = {}
    for p in paths:
        path = Path(p)
        base = path.with_suffix("") if path.suffix.lower() in (".png", ".pdf") else path
        if not path.is_absolute() and not any(
            base.with_name(base.name + s).is_file() for s in (".png", ".pdf")
        ):
            base = out_dir / base
        key = base.resolve()
        if key not in seen:
            fig = _Figure(base)
            if fig.png is None and fig.pdf is None:
                raise ConfigError(f"figure file not found: {p}")
            seen[key] = fig
    return list(seen.values())


def _rel(path: Path, out_dir: Path) -> str:
    try:
        return Path(os.path.relpath(path.resolve(), out_dir.resolve())).as_posix()
    except ValueError:  # another drive on Windows
        return path.resolve().as_uri()


def _verdict_counts(claims: pd.DataFrame) -> str:
    counts = claims["verdict"].value_counts()
    order = ["holds", "partly", "does not hold", "not tested"]
    parts = [f"{int(counts[v])} {v}" for v in order if v in counts.index]
    return f"{len(claims)} claims: " + ", ".join(parts) + "."


# --------------------------------------------------------------------------------------
# Markdown
# --------------------------------------------------------------------------------------


def _md_cell(value: object) -> str:
    return _fmt(value).replace("\\", "\\\\").replace("|", "\\|").replace("\n", " ")


def _md_table(header: Sequence[str], rows: Iterable[Sequence[object]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in rows]
    return lines


def _scenario_rows(table: pd.DataFrame | Mapping[str, object]) -> tuple[list[str], list[list]]:
    if isinstance(table, pd.DataFrame):
        return [str(c) for c in table.columns], table.astype(object).values.tolist()
    return ["Parameter", "Value"], [[k, v] for k, v in table.items()]


def _terms(claims: pd.DataFrame, terms: Mapping[str, str]) -> list[tuple[str, str]]:
    """The terms that the claims table uses (all of them if it names none)."""
    text = " ".join(claims["measured"].astype(str)) + " " + " ".join(claims["claim"])
    used = [(k, v) for k, v in terms.items() if k.split(" (")[0].lower() in text.lower()]
    return used or list(terms.items())


def _markdown(
    out_dir: Path,
    scenario_table: pd.DataFrame | Mapping[str, object],
    claims: pd.DataFrame,
    provenance: Mapping[str, object],
    figures: list[_Figure],
    notes: Sequence[str],
    banner: str | None,
    terms: Mapping[str, str],
) -> str:
    lines = [f"# {TITLE}", "", f"Reproduction of {PAPER}.", ""]
    if banner:
        lines += [f"> **{banner}**", ""]
    lines += ["## Verdicts", "", _verdict_counts(claims) + " " + VERDICT_RULE, ""]
    lines += _md_table(
        ["Figure", "Claim (the paper's words)", "Verdict", "Measured"],
        (
            (r.figure, f"“{r.claim}”", f"**{r.verdict}**", r.measured)
            for r in claims.itertuples(index=False)
        ),
    )
    lines += ["", "## Terms", ""]
    lines += [f"- **{k}**: {v}" for k, v in _terms(claims, terms)]
    lines += ["", "## Figures", ""]
    for f in figures:
        lines += [f"### {f.title}", ""]
        if f.png is not None:
            lines += [f"![{f.title}]({_rel(f.png, out_dir)})", ""]
        if f.caption:
            lines += [f.caption, ""]
        if f.pdf is not None:
            lines += [f"[PDF]({_rel(f.pdf, out_dir)})", ""]
    if not figures:
        lines += ["No figures.", ""]
    header, rows = _scenario_rows(scenario_table)
    lines += ["## Scenario", ""]
    lines += _md_table(header, rows)
    lines += [""]
    if notes:
        lines += ["## Notes", ""] + [f"- {n}" for n in notes] + [""]
    lines += ["## Provenance", ""]
    lines += _md_table(["Item", "Value"], _provenance_rows(provenance))
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------
# HTML
# --------------------------------------------------------------------------------------


def _h(value: object) -> str:
    return html.escape(_fmt(value))


def _html_table(header: Sequence[str], rows: Iterable[Sequence[object]]) -> list[str]:
    out = ["<table>", "<tr>" + "".join(f"<th>{_h(c)}</th>" for c in header) + "</tr>"]
    out += ["<tr>" + "".join(f"<td>{_h(c)}</td>" for c in row) + "</tr>" for row in rows]
    return [*out, "</table>"]


def _html(
    out_dir: Path,
    scenario_table: pd.DataFrame | Mapping[str, object],
    claims: pd.DataFrame,
    provenance: Mapping[str, object],
    figures: list[_Figure],
    notes: Sequence[str],
    banner: str | None,
    terms: Mapping[str, str],
) -> str:
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en">',
        "<head>",
        '<meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{html.escape(TITLE)}</title>",
        f"<style>{_CSS}</style>",
        "</head>",
        "<body>",
        f"<h1>{html.escape(TITLE)}</h1>",
        f'<p class="muted">Reproduction of {html.escape(PAPER)}.</p>',
    ]
    if banner:
        parts.append(f'<p class="banner">{html.escape(banner)}</p>')
    parts += [
        "<h2>Verdicts</h2>",
        f"<p>{html.escape(_verdict_counts(claims) + ' ' + VERDICT_RULE)}</p>",
        '<table class="claims">',
        "<tr><th>Figure</th><th>Claim (the paper's words)</th><th>Verdict</th>"
        "<th>Measured</th></tr>",
    ]
    for r in claims.itertuples(index=False):
        cls = _VERDICT_CLASS.get(str(r.verdict), "untested")
        parts.append(
            f"<tr><td>{_h(r.figure)}</td><td>“{_h(r.claim)}”</td>"
            f'<td class="verdict {cls}">{_h(r.verdict)}</td><td>{_h(r.measured)}</td></tr>'
        )
    parts += ["</table>", "<h2>Terms</h2>", "<dl>"]
    parts += [f"<dt>{_h(k)}</dt><dd>{_h(v)}</dd>" for k, v in _terms(claims, terms)]
    parts += ["</dl>", "<h2>Figures</h2>"]
    for f in figures:
        parts.append("<figure>")
        if f.png is not None:
            data = base64.b64encode(f.png.read_bytes()).decode("ascii")
            parts.append(f'<img alt="{_h(f.title)}" src="data:image/png;base64,{data}">')
        caption = f"<b>{_h(f.title)}</b>"
        if f.caption:
            caption += f". {_h(f.caption)}"
        if f.pdf is not None:
            caption += f' (<a href="{html.escape(_rel(f.pdf, out_dir))}">PDF</a>)'
        parts += [f"<figcaption>{caption}</figcaption>", "</figure>"]
    if not figures:
        parts.append("<p>No figures.</p>")
    header, rows = _scenario_rows(scenario_table)
    parts += ["<h2>Scenario</h2>", *_html_table(header, rows)]
    if notes:
        parts += ["<h2>Notes</h2>", "<ul>", *(f"<li>{_h(n)}</li>" for n in notes), "</ul>"]
    parts += [
        "<h2>Provenance</h2>",
        *_html_table(["Item", "Value"], _provenance_rows(provenance)),
        "</body>",
        "</html>",
    ]
    return "\n".join(parts) + "\n"


def write_report(
    out_dir: str | os.PathLike[str],
    *,
    scenario_table: pd.DataFrame | Mapping[str, object],
    claims: pd.DataFrame,
    provenance: Mapping[str, object],
    figures: Sequence[str | os.PathLike[str]],
    notes: Sequence[str] = (),
    banner: str | None = None,
    terms: Mapping[str, str] | None = None,
) -> tuple[Path, Path]:
    """Write ``report.md`` and a self-contained ``report.html`` into ``out_dir``.

    Parameters
    ----------
    out_dir
        Directory of the report, created if needed; figure links are relative to it.
    scenario_table
        The scenario: a table (e.g. ``Symbol``, ``Parameter``, ``Value``, ``Unit``,
        ``Meaning``), or parameter → value rows (e.g. ``"M, radar nodes": 15``).
    claims
        The table of :func:`crnsim.paper.claims.evaluate_claims`: ``figure``, ``claim``,
        ``measured``, ``verdict``.
    provenance
        Facts about the runs. ``version``, ``root_seed``, ``runs``, ``wall_time`` (seconds,
        or a string) and ``machine`` are shown first, under readable labels; other keys
        follow as given.
    figures
        Figure files, as returned by :func:`crnsim.paper.figures.plot_all`: ``.png`` and ``.pdf``
        paths (or bare stems), grouped by stem. The HTML embeds each PNG as base64.
    notes
        Free-text remarks, one bullet each.
    banner
        A line shown first, above the verdicts (e.g. that this is a quick run).
    terms
        Term → definition, listed under the verdicts (those the claims use); by default
        :data:`crnsim.paper.rules.TERMS`.

    Returns
    -------
    tuple of Path
        The Markdown and the HTML path. Each file is written to a temporary file in
        ``out_dir`` and moved into place with :func:`os.replace`.

    Raises
    ------
    ConfigError
        If a claims column is missing or a figure file does not exist.
    """
    missing = [c for c in ("figure", "claim", "measured", "verdict") if c not in claims.columns]
    if missing:
        raise ConfigError(f"claims table: missing column(s) {', '.join(missing)}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figs = _collect_figures(figures, out)
    notes = list(notes)
    md_path, html_path = out / "report.md", out / "report.html"
    terms = TERMS if terms is None else terms
    args = (out, scenario_table, claims, provenance, figs, notes, banner, terms)
    _atomic_write_text(md_path, _markdown(*args))
    _atomic_write_text(html_path, _html(*args))
    return md_path, html_path
