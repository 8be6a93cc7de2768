"""URDF validation before Pinocchio: tree shape, inertias, absurd numbers; fuzzed corruptions."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from scara_robust.errors import ScaraRobustError, URDFError
from scara_robust.model.robot import load_robot

INERTIA = '<inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/>'


def link(name: str, mass: str = "1", ixx: str = "0.1", iyy: str = "0.1", izz: str = "0.1") -> str:
    inertia = INERTIA.format(ixx=ixx, iyy=iyy, izz=izz)
    return f'<link name="{name}"><inertial><mass value="{mass}"/>{inertia}</inertial></link>'


def joint(
    name: str, parent: str, child: str, jtype: str = "revolute", origin: str = "0 0 0"
) -> str:
    lim = '<limit lower="-1" upper="1" effort="1" velocity="1"/>' if jtype != "fixed" else ""
    return (
        f'<joint name="{name}" type="{jtype}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{origin}"/><axis xyz="0 0 1"/>{lim}</joint>'
    )


def robot(*parts: str) -> str:
    return '<robot name="t">' + "".join(parts) + "</robot>"


GOOD = robot(
    '<link name="base"/>',
    link("a"),
    link("b"),
    joint("j1", "base", "a"),
    joint("j2", "a", "b", origin="0.3 0 0"),
)


def test_good_tree_loads():
    assert load_robot(GOOD).n == 2


CASES = {
    # a fixed joint from the tool back to an upper link: Pinocchio's parser segfaults on it
    "cycle": (
        robot(link("a"), link("b"), joint("j1", "a", "b"), joint("back", "b", "a", "fixed")),
        "exactly one root",
    ),
    "cycle below a root": (
        robot(
            '<link name="base"/>',
            link("a"),
            link("b"),
            link("c"),
            joint("j1", "base", "a"),
            joint("j2", "b", "c"),
            joint("back", "c", "b", "fixed"),
        ),
        "their joints form a cycle",
    ),
    "two parents": (
        robot(
            '<link name="base"/>',
            link("a"),
            link("b"),
            joint("j1", "base", "a"),
            joint("j2", "a", "b"),
            joint("j3", "base", "b"),
        ),
        "link 'b' has two parents",
    ),
    "missing link": (robot('<link name="base"/>', joint("j1", "base", "ghost")), "does not exist"),
    "self joint": (robot(link("a"), joint("j1", "a", "a")), "to itself"),
    "duplicate link": (robot(link("a"), link("a")), "more than once"),
    "nan izz": (
        robot('<link name="base"/>', link("a", izz="nan"), joint("j1", "base", "a")),
        "link 'a' <inertial> <inertia>: attribute izz='nan' is not finite",
    ),
    "missing ixy": (
        robot(
            '<link name="base"/>',
            '<link name="a"><inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1"/></inertial></link>',
            joint("j1", "base", "a"),
        ),
        "ixy is missing",
    ),
    "no inertia element": (
        robot(
            '<link name="base"/>',
            '<link name="a"><inertial><mass value="1"/></inertial></link>',
            joint("j1", "base", "a"),
        ),
        "would drop the whole <inertial>",
    ),
    "not positive": (
        robot('<link name="base"/>', link("a", izz="-0.1"), joint("j1", "base", "a")),
        "not positive semi-definite",
    ),
    "triangle": (
        robot(
            '<link name="base"/>',
            link("a", ixx="0.01", iyy="0.01", izz="0.5"),
            joint("j1", "base", "a"),
        ),
        "triangle inequality",
    ),
    "absurd mass": (
        robot('<link name="base"/>', link("a", mass="1e308"), joint("j1", "base", "a")),
        "valid range is [0, 10000] kg",
    ),
    "absurd inertia": (
        robot(
            '<link name="base"/>',
            link("a", ixx="1e300", iyy="1e300", izz="1e300"),
            joint("j1", "base", "a"),
        ),
        "|I| <= 10000",
    ),
    "absurd origin": (
        robot('<link name="base"/>', link("a"), joint("j1", "base", "a", origin="1e300 0 0")),
        "beyond 1000 m",
    ),
    "negative mass": (
        robot('<link name="base"/>', link("a", mass="-1"), joint("j1", "base", "a")),
        "valid range",
    ),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_tree_is_refused_with_the_reason(name):
    text, message = CASES[name]
    with pytest.raises(URDFError) as info:
        load_robot(text)
    assert message in str(info.value)


def test_cycle_does_not_crash_the_cli(tmp_path):
    path = tmp_path / "cycle.urdf"
    path.write_text(CASES["cycle"][0])
    proc = subprocess.run(
        [sys.executable, "-m", "scara_robust", "info", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 1  # not -11 (SIGSEGV)
    assert proc.stderr.count("\n") == 1 and "exactly one root" in proc.stderr


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.sampled_from(["mass value", "ixx", "iyy", "izz", "ixy", "origin", "axis", "damping"]),
    st.one_of(
        st.sampled_from(["nan", "inf", "-inf", "1e308", "-1e308", "", "abc", "1 2", "true", "-0"]),
        st.floats(allow_nan=True, allow_infinity=True).map(repr),
        st.text(max_size=8),
    ),
)
def test_random_corruptions_end_in_a_package_error(attr, value):
    text = robot(
        '<link name="base"/>',
        '<link name="a"><inertial><origin xyz="ORIGIN"/><mass value="MASS"/>'
        '<inertia ixx="IXX" ixy="IXY" ixz="0" iyy="IYY" iyz="0" izz="IZZ"/></inertial></link>',
        '<joint name="j" type="revolute"><parent link="base"/><child link="a"/>'
        '<axis xyz="AXIS"/><dynamics damping="DAMPING"/>'
        '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>',
    )
    defaults = {
        "ORIGIN": "0 0 0",
        "MASS": "1",
        "IXX": "0.1",
        "IYY": "0.1",
        "IZZ": "0.1",
        "IXY": "0",
        "AXIS": "0 0 1",
        "DAMPING": "0.1",
    }
    key = {"mass value": "MASS", "origin": "ORIGIN", "axis": "AXIS", "damping": "DAMPING"}.get(
        attr, attr.upper()
    )
    escaped = value.replace("&", "&amp;").replace('"', "&quot;").replace("<", "&lt;")
    defaults[key] = escaped
    for k, v in defaults.items():
        text = text.replace(k, v)
    try:
        arm = load_robot(text)
    except ScaraRobustError:
        return
    # what loads is finite and physical
    inertia = arm.arm_model.inertias[1]
    assert math.isfinite(inertia.mass) and 0 <= inertia.mass <= 1e4


def test_a_joint_back_to_an_upper_link_is_named_as_the_cycle():
    text = robot(
        '<link name="base"/>',
        link("a"),
        link("b"),
        link("tool"),
        joint("j1", "base", "a"),
        joint("j2", "a", "b"),
        joint("j3", "b", "tool"),
        joint("loop", "tool", "a", "fixed"),
    )
    with pytest.raises(URDFError, match="joint 'loop' closes a cycle"):
        load_robot(text)
