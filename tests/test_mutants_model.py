"""Mutation tests of the model layer: every field of the SCARA verdict, the URDF validator's
boundaries and messages, the tracking gains and the computed-torque law's inputs.

The expected values are written here: verdict fields from the joint table, the URDF limits from
``PhysicalLimits``' documented defaults, the torque from ``M(q) v + h(q, qd) + F qd`` with
Pinocchio's ``crba`` and ``nonLinearEffects``.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from scara_robust.errors import ParameterError, URDFError
from scara_robust.model.ctc import (
    BatchedComputedTorque,
    ComputedTorque,
    TrackingGains,
    outer_loop,
)
from scara_robust.model.joints import JointInfo
from scara_robust.model.urdf_check import PhysicalLimits, check_urdf_tree, float_attr, vector_attr
from scara_robust.model.verdict import DEFAULT_AXIS_TOLERANCE_DEG, axis_angle_deg, scara_verdict

Z = (0.0, 0.0, 1.0)


def _joints(spec: str, axes=None) -> list[JointInfo]:
    axes = axes or [Z] * len(spec)
    kinds = {"R": "revolute", "C": "continuous", "P": "prismatic"}
    return [
        JointInfo(f"j{k + 1}", kinds[c], axes[k], k, -1.0, 1.0)  # type: ignore[arg-type]
        for k, c in enumerate(spec)
    ]


def _tilt(deg: float) -> tuple[float, float, float]:
    a = math.radians(deg)
    return (0.0, math.sin(a), math.cos(a))


# ------------------------------------------------------------------------------------------
# The SCARA verdict: every field
# ------------------------------------------------------------------------------------------


def test_verdict_fields_of_a_scara():
    v = scara_verdict(_joints("RRPR", [Z, _tilt(0.2), Z, (0.0, 0.0, -1.0)]))
    assert v.is_scara is True
    assert v.order == "RRPR"
    assert v.max_deviation_deg == pytest.approx(0.2, rel=1e-9)
    assert v.tolerance_deg == DEFAULT_AXIS_TOLERANCE_DEG == 0.5
    assert "largest deviation 0.2 deg, tolerance 0.5 deg" in v.reason


def test_verdict_fields_of_the_wrong_count_and_sequence():
    v = scara_verdict(_joints("RRR"), tolerance_deg=2)
    assert (v.is_scara, v.order, v.tolerance_deg) == (False, "", 2.0)
    assert math.isnan(v.max_deviation_deg)
    assert "3 movable joints and a SCARA has 4" in v.reason
    v = scara_verdict(_joints("RRRR"), tolerance_deg=1.5)
    assert (v.is_scara, v.order, v.tolerance_deg) == (False, "RRRR", 1.5)
    assert math.isnan(v.max_deviation_deg)
    assert "joint sequence is RRRR" in v.reason
    v = scara_verdict(_joints("PPRR"))
    assert (v.is_scara, v.order) == (False, "PPRR")


def test_verdict_names_the_worst_pair_and_its_angle():
    # j2 is 3 deg off about x, j4 4 deg off about x the other way: the worst pair is (j2, j4)
    v = scara_verdict(_joints("RRPR", [Z, _tilt(3.0), Z, _tilt(-4.0)]), tolerance_deg=1.0)
    assert (v.is_scara, v.order, v.tolerance_deg) == (False, "RRPR", 1.0)
    assert v.max_deviation_deg == pytest.approx(7.0, rel=1e-9)
    assert "joint 'j4' is 7 deg away from that of joint 'j2' (tolerance 1 deg" in v.reason
    # the first axis is the off one: the first pair (j1, j2) names it
    v = scara_verdict(_joints("RRPR", [_tilt(5.0), Z, Z, Z]))
    assert "joint 'j2' is 5 deg away from that of joint 'j1'" in v.reason
    # ties go to the pair nearest the base: j1 is off, (j1, j2) and (j1, j3) tie
    v = scara_verdict(_joints("RPRR", [_tilt(5.0), Z, Z, Z]))
    assert "joint 'j2' is 5 deg away from that of joint 'j1'" in v.reason
    # only the last pair differs
    v = scara_verdict(_joints("RRRP", [Z, Z, Z, _tilt(0.6)]))
    assert "joint 'j4' is 0.6 deg away from that of joint 'j1'" in v.reason
    assert v.max_deviation_deg == pytest.approx(0.6, rel=1e-9)


@pytest.mark.parametrize("tol", [0, 0.0, 44.999, 10])
def test_verdict_accepts_tolerances_in_0_45(tol):
    v = scara_verdict(_joints("RRPR"), tolerance_deg=tol)
    assert v.is_scara and v.tolerance_deg == float(tol) and v.max_deviation_deg == 0.0


@pytest.mark.parametrize("tol", [-1e-12, 45, 45.0, 46, "1", None, math.nan])
def test_verdict_refuses_other_tolerances(tol):
    with pytest.raises(ParameterError, match=r"axis tolerance must be in \[0, 45\) deg"):
        scara_verdict(_joints("RRPR"), tolerance_deg=tol)


def test_zero_tolerance_refuses_any_deviation():
    assert not scara_verdict(_joints("RRPR", [Z, _tilt(1e-4), Z, Z]), tolerance_deg=0).is_scara
    assert scara_verdict(_joints("RRPR"), tolerance_deg=0).is_scara


def test_axis_angle_of_integer_and_unnormalized_axes():
    assert axis_angle_deg([0, 0, 2], [0, 0, -5]) == 0.0
    assert axis_angle_deg([0, 0, 1], [1, 0, 0]) == 90.0
    assert axis_angle_deg((1, 1, 0), [0, 3, 0]) == pytest.approx(45.0)


# ------------------------------------------------------------------------------------------
# The URDF validator
# ------------------------------------------------------------------------------------------

INERTIA = 'ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"'


def _urdf(inertial: str = "", joint_origin: str = "", extra: str = "") -> ET.Element:
    return ET.fromstring(
        f"""<robot name="r">
  <link name="base"/>
  <link name="arm">{inertial}</link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/>{joint_origin}
    <axis xyz="0 0 1"/></joint>
  {extra}
</robot>"""
    )


def _inertial(mass="1", origin="", inertia=INERTIA) -> str:
    m = "" if mass is None else f'<mass value="{mass}"/>'
    i = "" if inertia is None else f"<inertia {inertia}/>"
    return f"<inertial>{origin}{m}{i}</inertial>"


def test_valid_trees_pass():
    check_urdf_tree(_urdf(_inertial()), "ok.urdf")
    check_urdf_tree(_urdf(_inertial(mass="0")), "ok.urdf")  # massless link
    check_urdf_tree(_urdf(_inertial(mass="1e4")), "ok.urdf")  # exactly the limit
    lim = 'xyz="1000 -1000 0" rpy="0 0 3.14"'
    check_urdf_tree(_urdf(_inertial(origin=f"<origin {lim}/>"), f"<origin {lim}/>"), "ok.urdf")
    # the largest inertia entry at the limit; a thin rod on the triangle-inequality edge
    check_urdf_tree(
        _urdf(_inertial(inertia='ixx="1e4" ixy="0" ixz="0" iyy="1e4" iyz="0" izz="0"')), "ok"
    )
    check_urdf_tree(
        _urdf(_inertial(inertia='ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="2"')), "ok"
    )
    # an origin element without attributes is the identity
    check_urdf_tree(_urdf(_inertial(origin="<origin/>"), "<origin/>"), "ok.urdf")


@pytest.mark.parametrize(
    ("tree", "match"),
    [
        (
            _urdf(_inertial() + _inertial()),
            "link 'arm' has 2 <inertial> elements; keep one.",
        ),
        (_urdf(_inertial(mass=None)), "link 'arm' <inertial> has no <mass value=...>"),
        (
            _urdf("<inertial><mass/><inertia " + INERTIA + "/></inertial>"),
            "link 'arm' <inertial> <mass>: attribute value is missing",
        ),
        (
            _urdf(_inertial(mass="heavy")),
            "link 'arm' <inertial> <mass>: attribute value='heavy' is not a number.",
        ),
        (_urdf(_inertial(mass="inf")), "attribute value='inf' is not finite."),
        (
            _urdf(_inertial(mass="-0.001")),
            r"link 'arm' has mass -0.001 kg; the valid range is \[0, 10000\] kg.",
        ),
        (
            _urdf(_inertial(mass="10000.5")),
            r"has mass 10000.5 kg; the valid range is \[0, 10000\] kg",
        ),
        (_urdf(_inertial(inertia=None)), "link 'arm' <inertial> has no <inertia>"),
        (
            _urdf(_inertial(inertia='ixx="1" ixy="0" ixz="0" iyy="1" iyz="0"')),
            "link 'arm' <inertial> <inertia>: attribute izz is missing",
        ),
        (
            _urdf(_inertial(inertia='ixx="1e4" ixy="0" ixz="0" iyy="1e4" iyz="0" izz="10001"')),
            r"link 'arm' has an inertia entry of 10001 kg m\^2; the valid range is \|I\| <= 10000",
        ),
        (
            _urdf(_inertial(inertia='ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="-1e-6"')),
            "link 'arm' has an inertia that is not positive semi-definite",
        ),
        (
            _urdf(_inertial(inertia='ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="2.000001"')),
            "link 'arm' has principal moments 1, 1, 2 kg m\\^2, which violate the triangle",
        ),
        (
            _urdf(_inertial(origin='<origin xyz="0 0 1000.5"/>')),
            r"link 'arm' <inertial>: origin xyz \[0.0, 0.0, 1000.5\] is beyond 1000 m",
        ),
        (
            _urdf(_inertial(origin='<origin rpy="0 0"/>')),
            "link 'arm' <inertial>: rpy='0 0' is not three finite numbers.",
        ),
        (
            _urdf(_inertial(origin='<origin xyz="0 0 x"/>')),
            "link 'arm' <inertial>: xyz='0 0 x' is not three numbers.",
        ),
        (
            _urdf("", '<origin xyz="-1001 0 0"/>'),
            r"joint 'j1': origin xyz \[-1001.0, 0.0, 0.0\] is beyond 1000 m",
        ),
        (
            _urdf("", '<origin rpy="0 nan 0"/>'),
            "joint 'j1': rpy='0 nan 0' is not three finite numbers.",
        ),
        (_urdf("", "", '<link name="arm"/>'), r"link name\(s\) \['arm'\] appear more than once"),
        (_urdf("", "", "<link/>"), "a <link> element has no name; every link needs one."),
        (
            _urdf("", "", '<joint name="j1"><parent link="base"/><child link="x"/></joint>'),
            r"joint name\(s\) \['j1'\] appear more than once",
        ),
        (
            _urdf("", "", '<joint type="fixed"/>'),
            "a <joint> element has no name; every joint needs one.",
        ),
        (
            _urdf("", "", '<link name="t"/><joint name="j2"><child link="t"/></joint>'),
            r"joint 'j2' has no <parent link=...>; add it.",
        ),
        (
            _urdf("", "", '<link name="t"/><joint name="j2"><parent link="arm"/></joint>'),
            r"joint 'j2' has no <child link=...>; add it.",
        ),
        (
            _urdf("", "", '<joint name="j2"><parent link="arm"/><child link="ghost"/></joint>'),
            "joint 'j2' names child link 'ghost', which does not exist.",
        ),
        (
            _urdf("", "", '<joint name="j2"><parent link="arm"/><child link="arm"/></joint>'),
            "joint 'j2' connects link 'arm' to itself.",
        ),
        (
            _urdf(
                "",
                "",
                '<link name="t"/><joint name="j2"><parent link="t"/><child link="arm"/></joint>',
            ),
            "link 'arm' has two parents: joints 'j1' and 'j2'",
        ),
        (
            _urdf("", "", '<joint name="j2"><parent link="arm"/><child link="base"/></joint>'),
            r"URDF 'src.urdf' must have exactly one root link .* it has 0 \(none\)\. The joints form a cycle\.",
        ),
        (
            _urdf("", "", '<link name="t"/><link name="u"/>'),
            r"it has 3 \('base', 't', 'u'\)\. Connect the links with joints\.",
        ),
    ],
)
def test_bad_trees_are_refused_with_the_reason(tree, match):
    with pytest.raises(URDFError, match=match):
        check_urdf_tree(tree, "src.urdf")


def test_a_cycle_below_the_root_is_named():
    extra = (
        '<link name="a"/><link name="b"/>'
        '<joint name="ja"><parent link="arm"/><child link="a"/></joint>'
        '<joint name="jb"><parent link="a"/><child link="b"/></joint>'
        '<joint name="jc"><parent link="b"/><child link="a"/></joint>'
    )
    with pytest.raises(
        URDFError,
        match="joint 'jc' closes a cycle: it makes link 'a' \\(already the child of joint 'ja'\\) a child of its own descendant 'b'",
    ):
        check_urdf_tree(_urdf("", "", extra), "src.urdf")
    # a two-link loop detached from the root: every link has one parent, one root
    extra = (
        '<link name="a"/><link name="b"/>'
        '<joint name="ja"><parent link="b"/><child link="a"/></joint>'
        '<joint name="jb"><parent link="a"/><child link="b"/></joint>'
    )
    with pytest.raises(
        URDFError,
        match=r"links \['a', 'b'\] of 'src.urdf' are not reachable from the root link 'base'",
    ):
        check_urdf_tree(_urdf("", "", extra), "src.urdf")


def test_second_parents_below_the_root_and_detached_cycles():
    # arm's second parent c hangs below the root: two parents, not a cycle
    extra = (
        '<link name="c"/><joint name="jc"><parent link="base"/><child link="c"/></joint>'
        '<joint name="j2"><parent link="c"/><child link="arm"/></joint>'
    )
    with pytest.raises(URDFError, match="link 'arm' has two parents: joints 'j1' and 'j2'"):
        check_urdf_tree(_urdf("", "", extra), "src.urdf")
    # arm's second parent sits on a detached two-link loop: the ancestor walk must stop
    extra = (
        '<link name="a"/><link name="b"/>'
        '<joint name="ja"><parent link="b"/><child link="a"/></joint>'
        '<joint name="jb"><parent link="a"/><child link="b"/></joint>'
        '<joint name="j2"><parent link="a"/><child link="arm"/></joint>'
    )
    with pytest.raises(URDFError, match="link 'arm' has two parents: joints 'j1' and 'j2'"):
        check_urdf_tree(_urdf("", "", extra), "src.urdf")


def test_many_roots_are_listed_up_to_five():
    extra = "".join(f'<link name="t{k}"/>' for k in range(1, 7))
    with pytest.raises(
        URDFError, match=r"it has 7 \('base', 't1', 't2', 't3', 't4'\)\. Connect"
    ) as info:
        check_urdf_tree(_urdf("", "", extra), "src.urdf")
    assert "'t5'" not in str(info.value)


def test_an_origin_without_xyz_is_at_zero():
    tight = PhysicalLimits(max_length_m=0.5)
    check_urdf_tree(
        _urdf(_inertial(origin='<origin rpy="0 0 1"/>'), '<origin rpy="1 0 0"/>'), "s", tight
    )


def test_no_link_at_all():
    with pytest.raises(
        URDFError, match=r"URDF 'x.urdf' has no <link>; a robot needs at least one."
    ):
        check_urdf_tree(ET.fromstring('<robot name="r"/>'), "x.urdf")


def test_limits_are_keywords():
    tight = PhysicalLimits(max_mass_kg=2.0, max_inertia_kg_m2=0.05, max_length_m=0.5)
    with pytest.raises(URDFError, match=r"mass 3 kg; the valid range is \[0, 2\] kg"):
        check_urdf_tree(_urdf(_inertial(mass="3")), "s", tight)
    with pytest.raises(
        URDFError, match=r"inertia entry of 0.1 kg m\^2; the valid range is \|I\| <= 0.05"
    ):
        check_urdf_tree(_urdf(_inertial(mass="1")), "s", tight)
    with pytest.raises(URDFError, match=r"beyond 0.5 m"):
        check_urdf_tree(_urdf("", '<origin xyz="0.6 0 0"/>'), "s", tight)
    check_urdf_tree(_urdf("", '<origin xyz="0.5 0 0"/>'), "s", tight)


def test_tiny_inertias_use_a_relative_tolerance():
    # a 1e-12 kg m^2 body: round-off of 1e-22 below zero is fine, 1e-18 is not
    ok = 'ixx="1e-12" ixy="0" ixz="0" iyy="1e-12" iyz="0" izz="-1e-22"'
    check_urdf_tree(_urdf(_inertial(mass="1e-6", inertia=ok)), "s")
    bad = 'ixx="1e-12" ixy="0" ixz="0" iyy="1e-12" iyz="0" izz="-1e-18"'
    with pytest.raises(URDFError, match="not positive semi-definite"):
        check_urdf_tree(_urdf(_inertial(mass="1e-6", inertia=bad)), "s")
    # the triangle inequality with the same relative tolerance
    edge = 'ixx="1e-12" ixy="0" ixz="0" iyy="1e-12" iyz="0" izz="2.0000000000001e-12"'
    check_urdf_tree(_urdf(_inertial(mass="1e-6", inertia=edge)), "s")
    over = 'ixx="1e-12" ixy="0" ixz="0" iyy="1e-12" iyz="0" izz="2.00001e-12"'
    with pytest.raises(URDFError, match="triangle inequality"):
        check_urdf_tree(_urdf(_inertial(mass="1e-6", inertia=over)), "s")


def test_attribute_readers():
    el = ET.fromstring('<o a="2.5" v="1 2 3" w="1 2"/>')
    assert float_attr(el, "a", None, "o") == 2.5
    assert float_attr(el, "missing", 7.0, "o") == 7.0
    assert float_attr(None, "a", 3.0, "o") == 3.0
    with pytest.raises(URDFError, match="o: attribute a is missing"):
        float_attr(None, "a", None, "o")
    v = vector_attr(el, "v", (0, 0, 0), "o")
    assert v.dtype == np.float64 and v.tolist() == [1.0, 2.0, 3.0]
    d = vector_attr(el, "missing", (0, 0, 1), "o")
    assert d.dtype == np.float64 and d.tolist() == [0.0, 0.0, 1.0]
    d = vector_attr(None, "v", (4, 5, 6), "o")
    assert d.dtype == np.float64 and d.tolist() == [4.0, 5.0, 6.0]
    with pytest.raises(URDFError, match=r"o: w='1 2' is not three finite numbers."):
        vector_attr(el, "w", (0, 0, 0), "o")


# ------------------------------------------------------------------------------------------
# Tracking gains and the computed torque
# ------------------------------------------------------------------------------------------


def test_gains_are_float_vectors_and_read_only():
    g = TrackingGains([[4, 9]], [[3, 5]])  # integers, a row: flattened floats
    assert g.lambda0.dtype == np.float64 and g.lambda1.dtype == np.float64
    assert g.lambda0.shape == (2,) and g.lambda1.shape == (2,) and g.n == 2
    assert g.lambda0.tolist() == [4.0, 9.0] and g.lambda1.tolist() == [3.0, 5.0]
    with pytest.raises(ValueError, match="read-only"):
        g.lambda0[0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        g.lambda1[0] = 1.0
    c = TrackingGains.coerce(([1, 2], [3, 4]), 2)
    assert c.lambda0.dtype == np.float64 and c.lambda0.tolist() == [1.0, 2.0]
    assert c.lambda1.dtype == np.float64 and c.lambda1.tolist() == [3.0, 4.0]
    assert TrackingGains.coerce(g, 2) is g
    d = TrackingGains.coerce(None, 3)
    assert d.lambda0.tolist() == [4.0] * 3 and d.lambda1.tolist() == [3.2] * 3
    u = TrackingGains.uniform(2, 9, 6)
    assert u.lambda0.tolist() == [9.0, 9.0] and u.lambda1.tolist() == [6.0, 6.0]
    u = TrackingGains.uniform(2, lambda1=6)
    assert u.lambda0.tolist() == [4.0, 4.0] and u.lambda1.tolist() == [6.0, 6.0]


@pytest.mark.parametrize(
    ("l0", "l1", "match"),
    [
        ([0.0], [1.0], "must be > 0"),
        ([1.0], [0.0], "must be > 0"),
        ([1e-300], [-1e-300], "must be > 0"),
        ([0.5], [-0.5], "must be > 0"),
        ([np.inf], [1.0], r"^tracking gains must be finite\.$"),
        ([1.0], [np.nan], r"^tracking gains must be finite\.$"),
        ([1.0, 2.0], [1.0], "lambda0 has 2 entries and lambda1 1"),
    ],
)
def test_bad_gains_are_refused(l0, l1, match):
    with pytest.raises(ParameterError, match=match):
        TrackingGains(np.array(l0), np.array(l1))


def test_small_positive_gains_are_accepted():
    g = TrackingGains([0.5], [1e-3])
    assert g.lambda0.tolist() == [0.5]
    with pytest.raises(ParameterError, match="tracking gains have 2 entries, the robot 3 joints"):
        TrackingGains.coerce(([1, 2], [3, 4]), 3)


def _mass_matrix_torque(model, q, qd, v, F):
    data = model.createData()
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    return M @ v + pin.nonLinearEffects(model, data, q, qd) + F * qd


def test_scalar_law_with_list_inputs_and_a_shared_data(sr60):
    model = sr60.nominal_model
    F = [1, 1, 2, 3]  # integers in a list: stored as floats
    gains = TrackingGains([4.0, 5.0, 6.0, 7.0], [1.0, 2.0, 3.0, 4.0])
    data = model.createData()
    ctc = ComputedTorque(model, F, gains, data=data)
    assert ctc.data is data and ctc.friction.dtype == np.float64
    q, qd, yr = np.array([0.2, -0.3, 0.05, 0.4]), np.array([0.1, 0.2, -0.3, 0.5]), np.full(4, 0.1)
    v = gains.lambda0 * (yr - q) - gains.lambda1 * qd
    ref = _mass_matrix_torque(model, q, qd, v, np.array(F, float))
    np.testing.assert_allclose(ctc.torque(q, qd, yr), ref, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(outer_loop(gains, q, qd, yr), v, rtol=1e-15)
    np.testing.assert_allclose(ctc.outer_loop(q, qd, yr), v, rtol=1e-15)
    assert ComputedTorque(model, F).data is not data
    with pytest.raises(ParameterError, match="friction has 3 entries, the model 4 joints"):
        ComputedTorque(model, [1.0, 2.0, 3.0])


def test_jacobians_defaults_are_rest_at_the_reference(sr60):
    model = sr60.nominal_model
    ctc = ComputedTorque(model, sr60.friction_nominal)
    q = [0.2, -0.3, 0.05, 0.4]  # a list
    J = ctc.jacobians(q)
    Jx = ctc.jacobians(np.array(q), np.zeros(4), np.array(q))
    for name in ("tau", "dq", "dqd", "dyr"):
        np.testing.assert_allclose(getattr(J, name), getattr(Jx, name), rtol=1e-14, atol=1e-14)
    # at rest on the reference the torque is gravity only
    g = pin.computeGeneralizedGravity(model, model.createData(), np.array(q))
    np.testing.assert_allclose(J.tau, g, rtol=1e-10, atol=1e-10)
    Jl = ctc.jacobians(q, [0.1, 0.0, 0.2, 0.0], [0.0, 0.1, 0.0, 0.1])  # lists everywhere
    Ja = ctc.jacobians(np.array(q), np.array([0.1, 0.0, 0.2, 0.0]), np.array([0.0, 0.1, 0.0, 0.1]))
    np.testing.assert_allclose(Jl.tau, Ja.tau, rtol=1e-14)


def test_batched_law_default_threads_and_output(sr60):
    model = sr60.nominal_model
    F = sr60.friction_nominal
    b = BatchedComputedTorque(model, F)
    assert b.num_threads == 1
    assert BatchedComputedTorque(model, F, num_threads=0).num_threads == 1
    four = BatchedComputedTorque(model, F, num_threads=4)  # the pool holds one Data per thread
    assert four.num_threads == 4
    rng = np.random.default_rng(3)
    q, qd, yr = (rng.normal(size=(4, 5)) * 0.3 for _ in range(3))
    tau = b.torque(q, qd, yr)
    assert tau.shape == (4, 5) and tau.flags.f_contiguous
    v = 4.0 * (yr - q) - 3.2 * qd
    for k in range(5):
        ref = _mass_matrix_torque(model, q[:, k], qd[:, k], v[:, k], F)
        np.testing.assert_allclose(tau[:, k], ref, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(four.torque(q, qd, yr), tau, rtol=1e-13, atol=1e-13)
    out = np.zeros((4, 5), order="F")
    got = b.torque(q, qd, yr, out=out)
    assert got is out
    np.testing.assert_allclose(out, tau, rtol=1e-14)
