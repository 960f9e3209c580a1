"""Check that a ``crnsim reproduce`` output directory is complete and well formed.

    python benchmarks/check_outputs.py results/paper

Exits 1 with a line per problem; used by CI after ``crnsim reproduce --quick``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd

FIGURES = [
    "fig1_single_track",
    "fig2_capacity_ecdf",
    "fig3_policy_ecdf",
    "fig4_peak_age",
    "fig5_mean_age",
    "fig6_targets",
]
COLUMNS = {
    "fig2_capacity_ecdf": ["capacity", "threshold", "fraction", "ci_low", "ci_high"],
    "fig3_policy_ecdf": ["policy", "threshold", "fraction", "ci_low", "ci_high"],
    "fig4_peak_age": ["policy", "mean_peak_age", "ci_low", "ci_high"],
    "fig5_mean_age": ["capacity", "t", "mean_age"],
    "fig6_targets": ["capacity", "t", "n_targets", "n_missed", "unobservable"],
    "fig4_peak_age_dist": ["policy", "peak_age", "count", "share"],
    "period_counts": ["policy", "capacity", "run", "mean_reports", "mean_unobservable"],
    "turn_flags": ["target_id", "node", "cpi", "dv", "big", "flagged"],
    "retirements": ["node", "target_id", "last_cpi", "dropped", "delay"],
    "runs": [
        "policy",
        "capacity",
        "run",
        "seed",
        "mean_error",
        "frac_under_5m",
        "mean_age",
        "mean_peak_age",
        "mean_missed",
    ],
}


def check(out: Path) -> list[str]:
    problems = []
    for stem in FIGURES:
        png, pdf = out / f"{stem}.png", out / f"{stem}.pdf"
        if not png.is_file() or png.read_bytes()[:8] != b"\x89PNG\r\n\x1a\n":
            problems.append(f"{png}: missing or not a PNG")
        if not pdf.is_file() or not pdf.read_bytes().startswith(b"%PDF"):
            problems.append(f"{pdf}: missing or not a PDF")
    for stem, cols in COLUMNS.items():
        path = out / f"{stem}.parquet"
        if not path.is_file():
            problems.append(f"{path}: missing")
            continue
        df = pd.read_parquet(path)
        if missing := [c for c in cols if c not in df.columns]:
            problems.append(f"{path}: missing columns {missing}")
            continue
        if df.empty:
            problems.append(f"{path}: empty")
        if "fraction" in df:
            f = df[["fraction", "ci_low", "ci_high"]].to_numpy()
            if not ((f >= 0) & (f <= 1)).all():
                problems.append(f"{path}: a fraction outside [0, 1]")
            if (
                not (df["ci_low"] <= df["fraction"] + 1e-12).all()
                or not (df["fraction"] <= df["ci_high"] + 1e-12).all()
            ):
                problems.append(f"{path}: an interval that does not contain its mean")
            th = np.sort(df["threshold"].unique())
            if th[0] != 0 or th[-1] < 50 or np.diff(th).max() > 0.5:
                problems.append(f"{path}: thresholds must span 0 to ≥ 50 m in steps ≤ 0.5 m")
    if (out / "fig3_policy_ecdf.parquet").is_file():
        pol = set(pd.read_parquet(out / "fig3_policy_ecdf.parquet")["policy"])
        if pol != {"aoi", "ucb", "random"}:
            problems.append(f"fig3_policy_ecdf.parquet: policies {sorted(pol)}")
    if (out / "period_counts.parquet").is_file():
        same = pd.read_parquet(out / "period_counts.parquet").get("same_as_grid")
        if same is None or not bool(same.all()):
            problems.append("period_counts.parquet: sampled runs differ from the grid's")
    md, html = out / "report.md", out / "report.html"
    if not md.is_file() or "holds" not in md.read_text():
        problems.append(f"{md}: missing or without verdicts")
    if not html.is_file() or "data:image/png;base64" not in html.read_text():
        problems.append(f"{html}: missing or without embedded figures")
    return problems


if __name__ == "__main__":
    target = Path(sys.argv[1] if len(sys.argv) > 1 else "results/paper")
    found = check(target)
    for p in found:
        print(p)
    if found:
        sys.exit(1)
    print(
        f"{target}: all {len(FIGURES)} figures, their data, runs.parquet and the report "
        "are well formed"
    )
