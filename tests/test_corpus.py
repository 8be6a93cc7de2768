"""A corpus of real-world-like SCARA URDFs through info -> design -> simulate -> animate.

Each layout of ``tests/data/corpus`` (see its README) runs through the CLI with no flag that
describes the robot except ``--lock`` for gripper fingers; the remaining flags only keep the runs
small (2-level grid, one structure, no interior samples, a 3 s horizon).
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from scara_robust.app.cli import main

from .conftest import DATA

CORPUS = DATA / "corpus"
FAST_DESIGN = ["--levels", "2", "--structure", "two-dof", "--validation", "0", "--quiet"]

LAYOUTS = {
    "rrpr_renamed_pkg": ("rrpr_renamed_pkg/my_repo/urdf/scara.urdf", [], "RRPR"),
    "rrrp_ros_path": ("rrrp_ros_path/urdf/arm.urdf", [], "RRRP"),
    "prrr_gripper": (
        "prrr_gripper/prrr_gripper.urdf",
        ["--lock", "finger_left,finger_right"],
        "PRRR",
    ),
}


@pytest.fixture
def ros_path(monkeypatch):
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(CORPUS / "rrrp_ros_path" / "elsewhere"))
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)


def _info(capsys, urdf, lock):
    assert main(["info", str(urdf), *lock, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("name", sorted(LAYOUTS))
def test_corpus_info(capsys, ros_path, name):
    rel, lock, order = LAYOUTS[name]
    doc = _info(capsys, CORPUS / rel, lock)
    assert doc["is_scara"] is True, doc["scara_reason"]
    assert doc["case"] == "generic"
    assert (
        doc["joints"]
        and "".join("P" if j["type"] == "prismatic" else "R" for j in doc["joints"]) == order
    )
    # never a degenerate friction interval
    for b in doc["box"]:
        assert b["high"] > b["low"], b


def test_renamed_package_is_found_by_its_manifest(capsys, ros_path):
    doc = _info(capsys, CORPUS / LAYOUTS["rrpr_renamed_pkg"][0], [])
    root = doc["package_roots"]["scara_description"]
    assert root.endswith("my_repo")
    assert doc["warnings"] == []
    # no damping anywhere: every friction is uncertain in [0, f_max] with the URDF's nominal 0
    assert [b["nominal"] for b in doc["box"] if b["kind"] == "friction"] == [0, 0, 0, 0]
    assert any("time constant" in n for n in doc["notes"])


def test_ros_package_path_is_used(capsys, monkeypatch, ros_path):
    urdf = CORPUS / LAYOUTS["rrrp_ros_path"][0]
    doc = _info(capsys, urdf, [])
    assert doc["warnings"] == []
    assert doc["package_roots"]["remote_meshes"].endswith("remote_meshes")
    assert 0.08 < doc["scara_max_deviation_deg"] < 0.1  # rpy 3.14 instead of pi
    monkeypatch.delenv("ROS_PACKAGE_PATH")
    doc = _info(capsys, urdf, [])
    (warning,) = doc["warnings"]  # once, though two meshes use the package
    assert "remote_meshes" in warning and "ROS_PACKAGE_PATH" in warning


def test_missing_meshes_only_warn(capsys, ros_path):
    rel, lock, _ = LAYOUTS["prrr_gripper"]
    doc = _info(capsys, CORPUS / rel, lock)
    assert len(doc["warnings"]) == 3
    assert any("vendor_meshes" in w for w in doc["warnings"])


@pytest.mark.parametrize("name", sorted(LAYOUTS))
def test_corpus_design_simulate_animate(tmp_path, capsys, ros_path, name):
    rel, lock, _ = LAYOUTS[name]
    # a copy elsewhere, with its package layout, so nothing is written into tests/data
    src = CORPUS / rel.split("/")[0]
    work = tmp_path / src.name
    shutil.copytree(src, work)
    urdf = tmp_path / rel
    out = tmp_path / "out"
    assert main(["design", str(urdf), *lock, "--out", str(out / "design.json"), *FAST_DESIGN]) == 0
    assert (out / "cover.png").is_file()
    doc = json.loads((out / "design.json").read_text())
    assert doc["robot"]["lock"] == (lock[1].split(",") if lock else [])
    assert doc["case"] == "generic"
    capsys.readouterr()
    assert (
        main(["simulate", str(out / "design.json"), "--out", str(out), "--horizon", "3", "--quiet"])
        == 0
    )
    with np.load(out / "trajectories.npz", allow_pickle=False) as npz:
        assert list(npz["lock"]) == (lock[1].split(",") if lock else [])
        r = npz["r"]
    # the default reference stays inside the joint limits
    info = json.loads((out / "simulation.json").read_text())["simulation"]
    assert info["warnings"] == []
    assert np.all(np.isfinite(r))
    assert main(["animate", str(out / "trajectories.npz"), "--fps", "5"]) == 0
    assert (out / "animation.html").stat().st_size > 10_000
