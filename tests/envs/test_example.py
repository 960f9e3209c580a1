"""The worked example runs, in its quick form, to the table docs/learning.md describes."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("gymnasium", reason="needs gymnasium: pip install 'crnsim[rl]'")

EXAMPLE = Path(__file__).parents[2] / "examples" / "learn_linear_policy.py"


@pytest.mark.slow
def test_the_learning_example_runs_quick():
    out = subprocess.run(
        [sys.executable, str(EXAMPLE), "--quick"],
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
    ).stdout
    assert "iteration  3:" in out and "held-out seeds 0..4" in out
    for name in ("learned-linear", "random", "aoi", "learned - aoi"):
        assert f"  {name}" in out
    assert max(len(line) for line in out.splitlines()) <= 80
