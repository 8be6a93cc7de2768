"""The examples run headless and write what they promise."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

from scara_robust.io import schema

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
    _check_contracts(tmp_path / "r", doc)


def _check_contracts(folder: Path, doc: dict) -> None:
    """The public file contracts (docs/contracts.md), which other tools read."""
    import numpy as np

    assert doc["schema"] == "scara-robust/summary/1"
    schema.validate(doc, schema.SUMMARY_SCHEMA)
    V = doc["grid"]["vertices"]
    for key in ("covered_fraction", "max_ratio", "validation"):
        assert key in doc["cover"]
    for s in ("prefilter", "two-dof"):
        assert {"gamma", "verified_norm", "order"} <= set(doc["synthesis"][s])
        assert doc["robust_stability"][s]["vertices"] == V
        assert "stable_vertices" in doc["robust_stability"][s]
    for k in ("without", "prefilter", "two-dof"):
        for j in doc["simulation"][k]["per_joint"]:
            assert {"worst_rms_error", "max_spread"} <= set(j)
    assert doc["timing_s"]["total"] > 0

    data = np.load(folder / "trajectories.npz")
    T, n = data["t"].shape[0], 4
    assert data["params"].shape == (V, 5) and list(data["param_names"]) == [
        "m4",
        "Fv1",
        "Fv2",
        "Fv3",
        "Fv4",
    ]
    for name in ("q_without", "q_with", "q_with_prefilter", "q_with_two_dof"):
        assert data[name].shape == (V, T, n), name
    assert data["r"].shape == (T, n) and data["y_model"].shape == (T, n)

    design = json.loads((folder / "design.json").read_text())
    assert design["schema"] == "scara-robust/design/1"
    schema.validate(design, schema.DESIGN_SCHEMA)
    robot = design["robot"]
    assert {"urdf", "sha256", "joints", "friction_nominal", "payload"} <= set(robot)
    assert {"parent_joint", "placement", "mass_nominal", "com", "inertia_per_kg"} <= set(
        robot["payload"]
    )
    assert {"names", "nominal", "low", "high"} <= set(design["parameters"])
    assert design["parameters"]["names"][0] == "m4"  # the mass parameter first
    assert {"levels", "vertices"} <= set(design["grid"])
    assert {"lambda0", "lambda1"} <= set(design["ctc"]) and {"q", "qd"} <= set(
        design["operating_point"]
    )
    assert set(design["weights"]) == {"W1", "W2", "M", "We", "Wu"}
    assert all({"num", "den"} <= set(e) for e in design["weights"]["W1"])
    for s in ("prefilter", "two-dof"):
        c = design["controllers"][s]
        assert {"A", "B", "C", "D", "inputs", "outputs", "gamma", "verified_norm"} <= set(c)
        assert len(c["inputs"]) == (8 if s == "two-dof" else 4) and len(c["outputs"]) == 4
    assert "version" in design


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


def test_the_walkthrough_notebook_runs():
    nb = nbformat.read(EXAMPLES / "walkthrough.ipynb", as_version=4)
    client = NotebookClient(
        nb, timeout=900, kernel_name="python3", resources={"metadata": {"path": str(EXAMPLES)}}
    )
    client.execute()  # raises CellExecutionError on the first cell that fails
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    shown = [
        o.get("data", {}) for o in outputs if o.output_type in ("execute_result", "display_data")
    ]
    verdicts = [d["text/markdown"] for d in shown if "text/markdown" in d]
    assert len(verdicts) == 2 and all("verifications passed" in v for v in verdicts), verdicts
    # joints without/with, cover, robustness.png, the compensators' singular values, the arm
    assert sum("image/png" in d for d in shown) == 6
    assert any("text/html" in d and "<iframe srcdoc=" in d["text/html"] for d in shown)
