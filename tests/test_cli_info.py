"""`scara-robust info`: JSON document, one-line errors, exit codes."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from scara_robust.app.cli import main
from scara_robust.cases import sr60 as paper

from .conftest import DATA


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "scara_robust", *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_info_json_on_sr60(capsys):
    assert main(["info", str(paper.sr60_urdf_path()), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["name"] == "bosch_turboscara_sr60"
    assert [j["name"] for j in doc["joints"]] == list(paper.JOINT_NAMES)
    assert [j["type"] for j in doc["joints"]] == ["revolute", "revolute", "prismatic", "revolute"]
    assert doc["joints"][2]["axis"] == pytest.approx([0, 0, -1])
    assert doc["is_scara"] is True
    assert doc["friction_nominal"] == pytest.approx([0.5, 0.5, 0.05, 0.5])
    assert doc["payload"]["parent_joint"] == "joint4"
    assert doc["payload"]["mass_nominal"] == 3.0
    assert {lk["name"]: lk["mass"] for lk in doc["links"]}["link1"] == 15.0
    assert doc["warnings"] == []


def test_info_text_and_lock(capsys, erd_dir):
    path = erd_dir / "panda_description/urdf/panda.urdf"
    assert (
        main(["info", str(path), "--lock", "panda_finger_joint1,panda_finger_joint2", "--json"])
        == 0
    )
    doc = json.loads(capsys.readouterr().out)
    assert len(doc["joints"]) == 7
    assert doc["is_scara"] is False and "7 movable joints" in doc["scara_reason"]
    assert main(["info", str(DATA / "scara_rrrp_rotated.urdf")]) == 0
    out = capsys.readouterr().out
    assert "SCARA        yes" in out


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (None, "URDF file not found"),
        ("<robot name='x'><link name='a'>", "not well-formed XML"),
        ("<robot name='x'><link name='a'/></robot>", "no movable joint"),
    ],
)
def test_info_errors_are_one_line(tmp_path, content, message):
    path = tmp_path / "bad.urdf"
    if content is not None:
        path.write_text(content)
    proc = run_cli("info", str(path))
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("scara-robust: error: ") and message in lines[0]
    assert "Traceback" not in proc.stderr
    assert proc.stdout == ""


def test_help_lists_info():
    proc = run_cli("info", "--help")
    assert proc.returncode == 0 and "--lock" in proc.stdout
