"""Cases, not paths: the paper's SR 60 recognised by its content, wherever the file lives."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from scara_robust.app import pipeline
from scara_robust.app.cli import main
from scara_robust.cases import case_for_robot, get_case, resolve_case
from scara_robust.cases import sr60 as paper
from scara_robust.errors import ParameterError
from scara_robust.model.robot import load_robot

REPO = Path(__file__).resolve().parents[1]
FAST = ["--levels", "2", "--structure", "two-dof", "--validation", "0", "--quiet"]


def reformatted(text: str) -> str:
    """The SR 60 without comments, with other whitespace and other spellings of its numbers."""
    text = re.sub(r"<!--.*?-->", "", text, flags=re.S)
    text = text.replace('value="15.0"', 'value="1.5e1"').replace("  ", "\t")
    return text


def test_sr60_is_recognised_by_content(tmp_path):
    copy = tmp_path / "elsewhere" / "my_sr60.urdf"
    copy.parent.mkdir()
    copy.write_text(reformatted(paper.sr60_urdf_path().read_text()))
    assert paper.is_sr60_urdf(copy)
    assert paper.is_sr60_urdf(REPO / "urdf" / "bosch_sr60.urdf")  # the README's symlink
    robot = load_robot(copy)
    assert case_for_robot(robot).name == "sr60-ismcr2018"
    # any change to a value is another robot
    changed = copy.with_name("changed.urdf")
    changed.write_text(copy.read_text().replace('value="1.5e1"', 'value="15.5"'))
    assert not paper.is_sr60_urdf(changed)
    assert case_for_robot(load_robot(changed)) is None
    # locking a joint makes it another arm too
    assert case_for_robot(load_robot(copy, lock=["joint4"], payload=None)) is None


def test_resolve_case_by_name_and_default():
    assert get_case("sr60-ismcr2018").box.names == ("m4", "Fv1", "Fv2", "Fv3", "Fv4")
    with pytest.raises(ParameterError, match="unknown case 'sr61'"):
        get_case("sr61")
    arm = load_robot(REPO / "tests" / "data" / "scara_rrrp_rotated.urdf")
    assert resolve_case(arm).name == "generic"
    assert resolve_case(arm, "sr60-ismcr2018").name == "sr60-ismcr2018"


def test_default_box_and_payload_for_the_sr60_anywhere(tmp_path):
    copy = tmp_path / "sr60.urdf"
    shutil.copy(paper.sr60_urdf_path(), copy)
    robot = load_robot(copy)
    assert pipeline.default_box(robot) == paper.table1_box()


def _design_doc(tmp_path, urdf, name):
    out = tmp_path / name / "design.json"
    assert main(["design", str(urdf), "--out", str(out), *FAST]) == 0
    return json.loads(out.read_text())


def test_same_design_from_the_symlink_a_copy_and_reproduce(tmp_path, capsys):
    copy = tmp_path / "copy" / "sr60.urdf"
    copy.parent.mkdir()
    copy.write_text(reformatted(paper.sr60_urdf_path().read_text()))
    a = _design_doc(tmp_path, REPO / "urdf" / "bosch_sr60.urdf", "symlink")
    b = _design_doc(tmp_path, copy, "copy")
    capsys.readouterr()
    reference = pipeline.run_design(
        paper.sr60_robot(), paper.table1_box(), levels=2, structures=("two-dof",), n_validation=0
    ).to_design(tmp_path)
    ref = reference.to_dict()
    for doc in (a, b):
        assert doc["case"] == "sr60-ismcr2018"
        assert doc["robot"]["payload"]["mass_nominal"] == 3.0
        assert doc["parameters"] == ref["parameters"]  # Table 1: 3 kg in [2, 4], friction
        assert doc["parameters"]["low"][0] == 2.0 and doc["parameters"]["high"][0] == 4.0
        assert doc["weights"] == ref["weights"]
        np.testing.assert_array_equal(
            np.array(doc["controllers"]["two-dof"]["A"]),
            np.array(ref["controllers"]["two-dof"]["A"]),
        )
