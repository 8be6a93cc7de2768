"""The SCARA verdict as a table: joint orders, tilted and horizontal axes, the tolerance edge."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scara_robust.errors import ParameterError
from scara_robust.model.joints import JointInfo
from scara_robust.model.robot import load_robot
from scara_robust.model.verdict import axis_angle_deg, scara_verdict

Z = (0.0, 0.0, 1.0)


def tilted(deg: float, about: str = "x") -> tuple[float, float, float]:
    a = math.radians(deg)
    return (0.0, math.sin(a), math.cos(a)) if about == "x" else (math.sin(a), 0.0, math.cos(a))


def joints(spec: str, axes=None) -> list[JointInfo]:
    axes = axes or [Z] * len(spec)
    kinds = {"R": "revolute", "C": "continuous", "P": "prismatic"}
    return [
        JointInfo(f"j{k + 1}", kinds[c], axes[k], k, -1.0, 1.0)  # type: ignore[arg-type]
        for k, c in enumerate(spec)
    ]


@pytest.mark.parametrize(
    ("spec", "axes", "is_scara", "reason"),
    [
        ("RRPR", None, True, "joint sequence RRPR"),
        ("RRRP", None, True, "joint sequence RRRP"),
        ("PRRR", None, True, "joint sequence PRRR"),
        ("RRCP", None, True, "joint sequence RRRP"),  # continuous counts as revolute
        ("RRRR", None, False, "3 revolute and 1 prismatic"),
        ("RRPP", None, False, "3 revolute and 1 prismatic"),
        ("RRP", None, False, "3 movable joints"),
        ("RRPRR", None, False, "5 movable joints"),
        # a tilted prismatic axis
        ("RRPR", [Z, Z, tilted(10), Z], False, "joint 'j3' is 10 deg away"),
        # a horizontal quill
        ("RRPR", [Z, Z, (1.0, 0.0, 0.0), Z], False, "joint 'j3' is 90 deg away"),
        # a tilted revolute axis
        ("RRPR", [Z, tilted(2, "y"), Z, Z], False, "joint 'j2' is 2 deg away"),
        # anti-parallel axes are parallel
        ("RRPR", [Z, (0.0, 0.0, -1.0), (0.0, 0.0, -1.0), Z], True, "largest deviation 0 deg"),
        # pi written 3.14: 0.09 deg off
        ("RRPR", [Z, Z, tilted(math.degrees(math.pi - 3.14)), Z], True, "0.091 deg"),
    ],
)
def test_verdict_table(spec, axes, is_scara, reason):
    v = scara_verdict(joints(spec, axes))
    assert v.is_scara is is_scara, v.reason
    assert reason in v.reason


@pytest.mark.parametrize(("deg", "expected"), [(0.49, True), (0.5, True), (0.51, False)])
def test_tolerance_boundary(deg, expected):
    v = scara_verdict(joints("RRPR", [Z, Z, Z, tilted(deg)]))
    assert v.is_scara is expected
    assert v.max_deviation_deg == pytest.approx(deg, abs=1e-9)
    assert scara_verdict(joints("RRPR", [Z, Z, Z, tilted(deg)]), tolerance_deg=0.6).is_scara


def test_the_largest_deviation_is_between_any_two_axes():
    # +0.3 deg and -0.3 deg about x: each is 0.3 deg from joint 1, but 0.6 deg from each other
    v = scara_verdict(joints("RRPR", [Z, tilted(0.3), tilted(-0.3), Z]))
    assert not v.is_scara and v.max_deviation_deg == pytest.approx(0.6)


def test_tolerance_must_be_sensible():
    with pytest.raises(ParameterError, match=r"\[0, 45\)"):
        scara_verdict(joints("RRPR"), tolerance_deg=90)


def test_axis_angle_is_accurate_near_zero():
    assert axis_angle_deg(Z, tilted(1e-6)) == pytest.approx(1e-6, rel=1e-6)
    assert axis_angle_deg(Z, (0, 0, -1)) == 0


def test_rpy_314_urdf_is_a_scara_and_dynamics_are_as_written(tmp_path):
    # the dynamics use the URDF as written: the axis really is 0.09 deg off
    text = (
        '<robot name="r"><link name="b"/>'
        + "".join(
            f'<link name="l{k}"><inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" '
            f'iyy="0.1" iyz="0" izz="0.1"/></inertial></link>'
            for k in range(1, 5)
        )
        + '<joint name="j1" type="revolute"><parent link="b"/><child link="l1"/><axis xyz="0 0 1"/></joint>'
        + '<joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.3 0 0"/><axis xyz="0 0 1"/></joint>'
        + '<joint name="j3" type="prismatic"><parent link="l2"/><child link="l3"/><origin xyz="0.3 0 0" rpy="3.14 0 0"/><axis xyz="0 0 1"/></joint>'
        + '<joint name="j4" type="revolute"><parent link="l3"/><child link="l4"/><axis xyz="0 0 1"/></joint>'
        + "</robot>"
    )
    arm = load_robot(text)
    assert arm.scara.is_scara, arm.scara.reason
    np.testing.assert_allclose(arm.joints[2].axis, [0, -math.sin(3.14), math.cos(3.14)], atol=1e-12)
    assert load_robot(text, axis_tolerance_deg=0.05).scara.is_scara is False
