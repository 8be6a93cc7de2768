"""The examples run headless and write what they promise."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def run_example(name: str, *args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / name), *args],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=cwd,
        env=env,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    return proc


@pytest.mark.slow
def test_reproduce_example_quick(tmp_path):
    run_example("reproduce_paper.py", "--out", str(tmp_path / "r"), "--quick", cwd=tmp_path)
    doc = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert doc["grid"]["vertices"] == 32
    assert doc["passed"] is True
    assert all(v["passed"] for v in doc["verifications"])
    # the paper's claim, measured: with the two-dof compensator the worst-vertex RMS error is
    # smaller on every joint (measured on the corners: 7.5x, 7.1x, 29x, 5.7x)
    reduction = doc["simulation"]["reduction"]["two-dof"]["worst_rms_error"]
    assert len(reduction) == 4 and min(reduction) > 4.0, reduction
    assert (
        doc["synthesis"]["two-dof"]["verified_norm"] <= doc["synthesis"]["two-dof"]["gamma"] * 1.001
    )
    assert doc["robust_stability"]["two-dof"]["stable_vertices"] == 32
    for name in (
        "design.json",
        "trajectories.npz",
        "joints_without.png",
        "joints_with.png",
        "cover.png",
    ):
        assert (tmp_path / "r" / name).is_file()


@pytest.mark.slow
def test_design_own_scara_example(tmp_path):
    proc = run_example("design_own_scara.py", "--out", str(tmp_path / "c"), cwd=tmp_path)
    assert "compact_scara" in proc.stdout
    design = json.loads((tmp_path / "c" / "design.json").read_text())
    assert design["robot"]["joints"] == ["shoulder", "elbow", "quill", "wrist"]
    assert (tmp_path / "c" / "trajectories.npz").is_file()


def test_controller_loop_example(small_design, tmp_path):
    _, path = small_design
    proc = run_example("controller_loop_1khz.py", str(path), "--seconds", "3", cwd=tmp_path)
    lines = [
        ln for ln in proc.stdout.splitlines() if ln.startswith(("none", "prefilter", "two-dof"))
    ]
    assert len(lines) == 3


def test_inspect_design_example(small_design, tmp_path):
    _, path = small_design
    proc = run_example(
        "inspect_design.py", str(path), "--png", str(tmp_path / "b.png"), cwd=tmp_path
    )
    assert "two-dof" in proc.stdout and "|W1,kk W2,kk|" in proc.stdout
    assert (tmp_path / "b.png").stat().st_size > 10_000
