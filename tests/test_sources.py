"""Ways in: URDF strings (robot_description), example-robot-data:NAME, opt-in xacro."""

from __future__ import annotations

import json

import pytest

from scara_robust.app.cli import main
from scara_robust.errors import URDFError
from scara_robust.model.robot import load_robot
from scara_robust.model.sources import erd_robot_names, read_urdf_source

from .conftest import DATA

ROTATED = DATA / "scara_rrrp_rotated.urdf"


def test_urdf_string_loads_like_the_file():
    text = ROTATED.read_text()
    from_string = load_robot(text)
    from_file = load_robot(ROTATED)
    assert from_string.urdf_path is None and from_string.source == "<URDF string>"
    assert from_string.joint_names == from_file.joint_names
    assert from_string.content_sha256 == from_file.content_sha256
    assert from_string.urdf_sha256 == from_file.urdf_sha256


def test_string_design_keeps_the_text(tmp_path):
    from scara_robust.io.design import RobotSpec

    spec = RobotSpec.from_robot(load_robot(ROTATED.read_text()), tmp_path)
    assert spec.urdf_base == "inline" and spec.urdf_text == ROTATED.read_text()


@pytest.mark.parametrize(("name", "n"), [("ur5", 6), ("panda", 9), ("ur5_robot", 6)])
def test_example_robot_data_by_name(name, n):
    if not erd_robot_names():
        pytest.skip("example-robot-data not installed")
    robot = load_robot(f"example-robot-data:{name}", allow_mimic=True)
    assert robot.n == n and not robot.scara.is_scara
    # its meshes are found through its installed package: no mesh warning
    assert not [w for w in robot.warnings if "mesh" in w.lower() and "mimic" not in w]


def test_example_robot_data_in_the_cli(capsys):
    if not erd_robot_names():
        pytest.skip("example-robot-data not installed")
    assert main(["info", "example-robot-data:ur5", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["urdf"] == "example-robot-data:ur5" and len(doc["joints"]) == 6
    with pytest.raises(URDFError, match="no robot 'ur55'"):
        read_urdf_source("example-robot-data:ur55")


XACRO = """<?xml version="1.0"?>
<robot name="xarm" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:property name="l1" value="0.4"/>
  <xacro:macro name="body" params="name m">
    <link name="${name}"><inertial><mass value="${m}"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  </xacro:macro>
  <link name="base"/>
  <xacro:body name="a" m="2"/>
  <xacro:body name="b" m="${2 * 0.5}"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/></joint>
  <joint name="j2" type="revolute"><parent link="a"/><child link="b"/>
    <origin xyz="${l1} 0 0"/><axis xyz="0 0 1"/></joint>
</robot>
"""


def test_xacro_is_off_unless_allowed(tmp_path):
    path = tmp_path / "arm.urdf.xacro"
    path.write_text(XACRO)
    with pytest.raises(URDFError, match="off by default"):
        load_robot(path)
    pytest.importorskip("xacro")
    robot = load_robot(path, allow_xacro=True)
    assert robot.joint_names == ("j1", "j2")
    assert [lk.mass for lk in robot.links] == [0.0, 2.0, 1.0]
