"""The reproduction report: a Markdown file and a self-contained HTML file.

:func:`write_report` renders the scenario, the claims table of :mod:`crnsim.claims`, the
figures of :mod:`crnsim.figures` and the provenance of the runs. ``report.md`` links the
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

TITLE = "crnsim reproduction report"
PAPER = (
    "Howard, Thornton and Buehrer, “Timely Target Tracking in Cognitive Radar Networks”: "
    "track-sensitive Age-of-Information node selection"
)

#: Display titles of the figure stems of :data:`crnsim.figures.FIGURES`.
FIGURE_TITLES: dict[str, str] = {
    "fig1_single_track": "Fig. 1: single-node track of one target, with flags",
    "fig2_capacity_ecdf": "Fig. 2: tracks under an error threshold, by capacity",
    "fig3_policy_ecdf": "Fig. 3: tracks under an error threshold, by policy (C = 5)",
    "fig4_peak_age": "Fig. 4: mean peak age, by policy",
    "fig5_mean_age": "Fig. 5: mean age of active tracks, by capacity",
    "fig6_targets": "Fig. 6: live targets and missed tracks, by capacity",
}

#: Provenance keys shown first, with their labels; other keys follow as given.
PROVENANCE_LABELS: dict[str, str] = {
    "version": "crnsim version",
    "root_seed": "Root seed",
    "runs": "Runs",
    "wall_time": "Wall time",
    "wall_time_s": "Wall time",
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
figure { margin: 1.5rem 0; } figure img { max-width: 100%; border: 1px solid #eee; }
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


def _markdown(
    out_dir: Path,
    scenario_table: Mapping[str, object],
    claims: pd.DataFrame,
    provenance: Mapping[str, object],
    figures: list[_Figure],
    notes: Sequence[str],
) -> str:
    lines = [f"# {TITLE}", "", f"Reproduction of {PAPER}.", "", "## Scenario", ""]
    lines += _md_table(["Parameter", "Value"], scenario_table.items())
    lines += ["", "## Claims", "", _verdict_counts(claims), ""]
    lines += _md_table(
        ["Figure", "Claim (the paper's words)", "Measured", "Verdict"],
        (
            (r.figure, f"“{r.claim}”", r.measured, f"**{r.verdict}**")
            for r in claims.itertuples(index=False)
        ),
    )
    lines += ["", "## Figures", ""]
    for f in figures:
        lines += [f"### {f.title}", ""]
        if f.png is not None:
            lines += [f"![{f.title}]({_rel(f.png, out_dir)})", ""]
        if f.pdf is not None:
            lines += [f"[PDF]({_rel(f.pdf, out_dir)})", ""]
    if not figures:
        lines += ["No figures.", ""]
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
    scenario_table: Mapping[str, object],
    claims: pd.DataFrame,
    provenance: Mapping[str, object],
    figures: list[_Figure],
    notes: Sequence[str],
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
        "<h2>Scenario</h2>",
        *_html_table(["Parameter", "Value"], scenario_table.items()),
        "<h2>Claims</h2>",
        f"<p>{html.escape(_verdict_counts(claims))}</p>",
        "<table>",
        "<tr><th>Figure</th><th>Claim (the paper's words)</th><th>Measured</th>"
        "<th>Verdict</th></tr>",
    ]
    for r in claims.itertuples(index=False):
        cls = _VERDICT_CLASS.get(str(r.verdict), "untested")
        parts.append(
            f"<tr><td>{_h(r.figure)}</td><td>“{_h(r.claim)}”</td><td>{_h(r.measured)}</td>"
            f'<td class="verdict {cls}">{_h(r.verdict)}</td></tr>'
        )
    parts += ["</table>", "<h2>Figures</h2>"]
    for f in figures:
        parts.append("<figure>")
        if f.png is not None:
            data = base64.b64encode(f.png.read_bytes()).decode("ascii")
            parts.append(f'<img alt="{_h(f.title)}" src="data:image/png;base64,{data}">')
        caption = _h(f.title)
        if f.pdf is not None:
            caption += f' (<a href="{html.escape(_rel(f.pdf, out_dir))}">PDF</a>)'
        parts += [f"<figcaption>{caption}</figcaption>", "</figure>"]
    if not figures:
        parts.append("<p>No figures.</p>")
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
    scenario_table: Mapping[str, object],
    claims: pd.DataFrame,
    provenance: Mapping[str, object],
    figures: Sequence[str | os.PathLike[str]],
    notes: Sequence[str] = (),
) -> tuple[Path, Path]:
    """Write ``report.md`` and a self-contained ``report.html`` into ``out_dir``.

    Parameters
    ----------
    out_dir
        Directory of the report, created if needed; figure links are relative to it.
    scenario_table
        Parameter → value rows of the scenario table (e.g. ``"M, radar nodes": 15``).
    claims
        The table of :func:`crnsim.claims.evaluate_claims`: ``figure``, ``claim``,
        ``measured``, ``verdict``.
    provenance
        Facts about the runs. ``version``, ``root_seed``, ``runs``, ``wall_time`` (seconds,
        or a string) and ``machine`` are shown first, under readable labels; other keys
        follow as given.
    figures
        Figure files, as returned by :func:`crnsim.figures.plot_all`: ``.png`` and ``.pdf``
        paths (or bare stems), grouped by stem. The HTML embeds each PNG as base64.
    notes
        Free-text remarks, one bullet each.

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
    _atomic_write_text(md_path, _markdown(out, scenario_table, claims, provenance, figs, notes))
    _atomic_write_text(html_path, _html(out, scenario_table, claims, provenance, figs, notes))
    return md_path, html_path
