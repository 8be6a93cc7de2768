"""Rebuilding the robot from a design file alone: URDF strings, old files, overrides."""

from __future__ import annotations

import dataclasses

import pytest

from scara_robust.errors import DesignFileError
from scara_robust.io.design import Design, RobotSpec, load_design, load_design_robot, save_design
from scara_robust.model.robot import load_robot

from .conftest import DATA


def test_a_design_of_a_urdf_string_round_trips(small_design, tmp_path):
    _, path = small_design
    text = (DATA / "scara_rrrp_rotated.urdf").read_text()
    spec = RobotSpec.from_robot(load_robot(text), tmp_path)
    design = load_design(path)
    inline = dataclasses.replace(design, robot=spec)
    saved = save_design(inline, tmp_path / "inline.json")
    back = load_design(saved)  # validates against the shipped schema
    assert back.robot.urdf_base == "inline" and back.robot.urdf_text == text
    robot = load_design_robot(back, saved)
    assert robot.joint_names == ("j1", "j2", "j3", "j4") and robot.urdf_path is None


def test_a_design_made_before_the_content_hash_still_loads(small_design, tmp_path):
    # a 0.1 design of the bundled SR 60: raw sha256 of the release before its comment changed
    _, path = small_design
    design = load_design(path)
    old = dataclasses.replace(
        design.robot,
        sha256="4824888ea1c89c92dfce48dabeeafb967120007e57d5f9f6026bd48f982f0039",
        content_sha256="",
        package_roots={},
        source="",
    )
    doc = Design.to_dict(dataclasses.replace(design, robot=old))
    for key in ("content_sha256", "package_roots", "source"):
        del doc["robot"][key]
    assert load_design_robot(Design.from_dict(doc), path).joint_names[0] == "joint1"
    # any other hash is a changed URDF
    doc["robot"]["sha256"] = "0" * 64
    with pytest.raises(DesignFileError, match="changed since the design was made"):
        load_design_robot(Design.from_dict(doc), path)
