"""The closed-loop linearization against a reference written here (mutation tests of lti/).

The reference closed loop is ``qdd = ABA_true(q, qd, tau − F_true qd)`` with the computed torque
``tau = M_nom(q) v + h_nom(q, qd) + F_nom qd``, ``v = lambda0 (y_r − q) − lambda1 qd``, from
Pinocchio's ``crba`` and ``nonLinearEffects`` on the nominal model; its Jacobian by central
differences here, at a vertex with a payload, friction and gain mismatch and a bent arm.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from scara_robust.errors import ParameterError, UnstableVertexError
from scara_robust.lti import linearize
from scara_robust.model.ctc import TrackingGains

GAINS = TrackingGains(np.array([4.0, 6.0, 9.0, 5.0]), np.array([3.2, 4.0, 5.0, 3.0]))
Q0 = np.array([0.3, 1.1, 0.04, -0.6])


def _reference_qdd(robot, box, p, x, yr):
    n = robot.n
    q, qd = x[:n], x[n:]
    nom = robot.plant(box)
    true = robot.plant(box, p)
    dn = nom.model.createData()
    M = pin.crba(nom.model, dn, q)
    M = np.triu(M) + np.triu(M, 1).T
    v = GAINS.lambda0 * (yr - q) - GAINS.lambda1 * qd
    tau = M @ v + pin.nonLinearEffects(nom.model, dn, q, qd) + nom.friction * qd
    return pin.aba(true.model, true.model.createData(), q, qd, tau - true.friction * qd)


def _reference_AB(robot, box, p, q0):
    n = robot.n
    z0 = np.concatenate([q0, np.zeros(n), q0])
    J = np.zeros((n, 3 * n))
    for k in range(3 * n):
        h = 1e-6
        zp, zm = z0.copy(), z0.copy()
        zp[k] += h
        zm[k] -= h
        J[:, k] = (
            _reference_qdd(robot, box, p, zp[: 2 * n], zp[2 * n :])
            - _reference_qdd(robot, box, p, zm[: 2 * n], zm[2 * n :])
        ) / (2 * h)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [J[:, :n], J[:, n : 2 * n]]])
    B = np.vstack([np.zeros((n, n)), J[:, 2 * n :]])
    return A, B


@pytest.fixture(scope="module")
def vertex(box):
    return box.high.copy()  # heaviest payload, most friction


@pytest.mark.parametrize("method", ["analytic", "fd"])
def test_jacobians_equal_the_reference(sr60, box, vertex, method):
    A_ref, B_ref = _reference_AB(sr60, box, vertex, Q0)
    sys = linearize.linearize_vertex(sr60, box, vertex, gains=GAINS, q0=Q0, method=method)
    np.testing.assert_allclose(sys.A, A_ref, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(sys.B, B_ref, rtol=1e-5, atol=1e-6)
    assert sys.input_labels == ["yr1", "yr2", "yr3", "yr4"]
    assert sys.output_labels == ["q1", "q2", "q3", "q4"]
    assert sys.state_labels == ["q1", "q2", "q3", "q4", "qd1", "qd2", "qd3", "qd4"]
    np.testing.assert_array_equal(sys.C, np.hstack([np.eye(4), np.zeros((4, 4))]))
    np.testing.assert_array_equal(sys.D, np.zeros((4, 4)))


def test_jacobians_with_own_data_and_list_operating_point(sr60, box, vertex):
    plant, nom = sr60.plant(box, vertex), sr60.plant(box)
    args = (plant, nom.model, nom.friction, GAINS)
    A1, B1 = linearize.closed_loop_jacobians(*args, list(Q0))
    A2, B2 = linearize.closed_loop_jacobians(
        *args, Q0, data_true=plant.model.createData(), data_nom=nom.model.createData()
    )
    np.testing.assert_allclose(A1, A2, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(B1, B2, rtol=1e-13, atol=1e-13)
    A_ref, _ = _reference_AB(sr60, box, vertex, np.zeros(4))
    A0, _ = linearize.closed_loop_jacobians(*args)  # default q0 = 0
    np.testing.assert_allclose(A0, A_ref, rtol=1e-5, atol=1e-6)
    with pytest.raises(
        ParameterError, match=r"operating point q has shape \(3,\), expected \(4,\)"
    ):
        linearize.closed_loop_jacobians(*args, np.zeros(3))
    with pytest.raises(ParameterError, match="unknown linearization method 'exact'"):
        linearize.closed_loop_jacobians(*args, Q0, method="exact")  # type: ignore[arg-type]


def test_offset_is_the_acceleration_at_rest_on_the_reference(sr60, box, vertex):
    plant, nom = sr60.plant(box, vertex), sr60.plant(box)
    off = linearize.closed_loop_offset(plant, nom.model, nom.friction, GAINS, Q0)
    ref = _reference_qdd(sr60, box, vertex, np.concatenate([Q0, np.zeros(4)]), Q0)
    np.testing.assert_allclose(off, ref, rtol=1e-10, atol=1e-12)
    assert np.abs(off).max() > 1e-3  # the payload mismatch shows
    off0 = linearize.closed_loop_offset(plant, nom.model, nom.friction, GAINS)
    ref0 = _reference_qdd(sr60, box, vertex, np.zeros(8), np.zeros(4))
    np.testing.assert_allclose(off0, ref0, rtol=1e-10, atol=1e-12)
    shared = linearize.closed_loop_offset(
        plant, nom.model, nom.friction, GAINS, Q0, data_true=plant.model.createData()
    )
    np.testing.assert_allclose(shared, off, rtol=1e-14)


def test_g0_is_the_per_joint_second_order_loop():
    G = linearize.g0(GAINS)
    for s in (0.0, 0.7j, 3j, 2 + 9j):
        ref = np.diag(GAINS.lambda0 / (s**2 + GAINS.lambda1 * s + GAINS.lambda0))
        np.testing.assert_allclose(G(s) if s != 0 else G.dcgain(), ref, rtol=1e-12, atol=1e-14)
    assert G.state_labels == ["q1", "q2", "q3", "q4", "qd1", "qd2", "qd3", "qd4"]


def test_family_members_in_order_with_their_offsets_and_poles(sr60, box, vertex):
    P = np.array([box.nominal, vertex])
    ops = [Q0, np.zeros(4)]
    fam = linearize.linearize_family(sr60, box, params=P, operating_points=ops, gains=GAINS)
    assert len(fam) == 4 and fam.param_names == box.names
    np.testing.assert_array_equal(fam.params, [box.nominal, box.nominal, vertex, vertex])
    np.testing.assert_array_equal(fam.q0, [Q0, np.zeros(4), Q0, np.zeros(4)])
    for i in range(4):
        A_ref, B_ref = _reference_AB(sr60, box, fam.params[i], fam.q0[i])
        np.testing.assert_allclose(fam.A[i], A_ref, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(fam.B[i], B_ref, rtol=1e-5, atol=1e-6)
        np.testing.assert_array_equal(fam.systems[i].A, fam.A[i])
        assert fam.max_real_pole[i] == pytest.approx(np.linalg.eigvals(A_ref).real.max(), abs=1e-5)
        x = np.concatenate([fam.q0[i], np.zeros(4)])
        off = _reference_qdd(sr60, box, fam.params[i], x, fam.q0[i])
        np.testing.assert_allclose(fam.accel_offset[i], off, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(fam.accel_offset[:2], 0.0, atol=1e-9)  # nominal: qdd = v = 0
    np.testing.assert_allclose(fam.G0.A, linearize.g0(GAINS).A)
    assert set(fam.timings) == {"linearize_s", "statespace_s"}
    assert all(t >= 0 for t in fam.timings.values())


def test_members_with_different_payloads_use_their_own_models(sr60, box):
    m = box.mass_index
    assert m is not None
    light, heavy = box.nominal.copy(), box.nominal.copy()
    light[m], heavy[m] = box.low[m], box.high[m]
    fam = linearize.linearize_family(sr60, box, params=np.array([light, heavy, light]))
    for i, p in enumerate([light, heavy, light]):
        single = linearize.linearize_vertex(sr60, box, p)
        np.testing.assert_allclose(fam.A[i], single.A, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(fam.B[i], single.B, rtol=1e-12, atol=1e-12)
    assert np.abs(fam.B[0] - fam.B[1]).max() > 1e-3


def test_stability_margin_and_the_check(sr60, box):
    fam = linearize.linearize_family(sr60, box, levels=2)
    worst = fam.max_real_pole.max()
    assert worst < 0
    linearize.linearize_family(sr60, box, levels=2, stability_margin=-worst * 0.999)
    with pytest.raises(UnstableVertexError, match="unstable at"):
        linearize.linearize_family(sr60, box, levels=2, stability_margin=-worst)
    fam2 = linearize.linearize_family(
        sr60, box, levels=2, stability_margin=10.0, check_stability=False
    )
    np.testing.assert_array_equal(fam2.max_real_pole, fam.max_real_pole)
    settings = linearize.FamilySettings(levels=2, gains=GAINS)
    fam3 = linearize.linearize_family(sr60, box, settings)
    np.testing.assert_allclose(fam3.G0.A, linearize.g0(GAINS).A)
    assert len(fam3) == 32


def test_unstable_joint_is_the_one_carrying_the_mode():
    n = 3
    for j in range(n):
        A21 = -np.eye(n)
        A21[j, j] = 4.0  # an unstable real mode on joint j
        A = np.block([[np.zeros((n, n)), np.eye(n)], [A21, -np.eye(n)]])
        assert linearize.unstable_joint(A, n) == j


def test_family_inputs_are_checked_before_work(sr60, box):
    with pytest.raises(ParameterError, match=r"operating point \[0.0, 0.0\] must have 4 entries"):
        linearize.linearize_family(sr60, box, levels=2, operating_points=[[0.0, 0.0]])
    with pytest.raises(ParameterError, match="all finite"):
        linearize.linearize_family(sr60, box, levels=2, operating_points=[[0, np.nan, 0, 0]])
    with pytest.raises(
        ParameterError, match=rf"params must have shape \(V, {len(box)}\), got \(1, 3\)"
    ):
        linearize.linearize_family(sr60, box, params=np.zeros(3))
    P = box.grid(2)[:5]
    with pytest.raises(ParameterError, match="10 family members are more than the limit of 9"):
        linearize.linearize_family(sr60, box, params=P, operating_points=[Q0, Q0], max_vertices=9)
    fam = linearize.linearize_family(
        sr60, box, params=P, operating_points=[Q0, Q0], max_vertices=10
    )
    assert len(fam) == 10
    # a grid is sized against the limit divided by the operating points
    with pytest.raises(ParameterError, match="more than the limit"):
        linearize.linearize_family(sr60, box, levels=2, operating_points=[Q0, Q0], max_vertices=63)
    assert (
        len(
            linearize.linearize_family(
                sr60, box, levels=2, operating_points=[Q0, Q0], max_vertices=64
            )
        )
        == 64
    )


def test_offset_and_jacobians_at_an_operating_point_of_a_tilted_arm():
    # on a tilted arm gravity depends on q: the offset and the Jacobians change with q0
    from pathlib import Path

    from scara_robust.model.robot import Plant, load_robot

    robot = load_robot(Path(__file__).parent / "data" / "tilted_rrrp.urdf")
    nom = robot.plant(None)
    true_model = nom.model.copy()
    k = true_model.nbodies - 1
    inertia = true_model.inertias[k]
    true_model.inertias[k] = pin.Inertia(inertia.mass * 1.5, inertia.lever, inertia.inertia)
    plant = Plant(true_model, nom.friction * 1.3, np.zeros(0))
    gains = TrackingGains.uniform(robot.n)
    q0 = np.array([0.4, -0.8, 0.05, 0.3])[: robot.n]
    off = linearize.closed_loop_offset(plant, nom.model, nom.friction, gains, q0)
    off0 = linearize.closed_loop_offset(plant, nom.model, nom.friction, gains)
    # reference: at rest on the reference the law applies the nominal gravity
    g_nom = pin.computeGeneralizedGravity(nom.model, nom.model.createData(), q0)
    ref = pin.aba(true_model, true_model.createData(), q0, np.zeros(robot.n), g_nom)
    np.testing.assert_allclose(off, ref, rtol=1e-10, atol=1e-12)
    assert np.abs(off - off0).max() > 1e-3
    A, _ = linearize.closed_loop_jacobians(plant, nom.model, nom.friction, gains, q0)
    A0, _ = linearize.closed_loop_jacobians(plant, nom.model, nom.friction, gains)
    assert np.abs(A - A0).max() > 1e-4


def test_the_nominal_of_the_box_is_the_reference_model(sr60):
    from scara_robust.model.uncertainty import UncertaintyBox

    # a box whose nominal friction differs from the robot's: its nominal vertex is still G0
    shifted = UncertaintyBox.from_rows([("Fv4", 0.7, 0.5, 0.9, "friction", 3)])
    sys = linearize.linearize_vertex(sr60, shifted)
    G0 = linearize.g0(TrackingGains.uniform(4))
    np.testing.assert_allclose(sys.A, G0.A, atol=1e-9)
    off = linearize.linearize_vertex(sr60, shifted, [0.9])
    assert np.abs(off.A - G0.A).max() > 1e-3


def test_member_limits_count_rows_times_operating_points(sr60, box):
    from scara_robust.model.uncertainty import UncertaintyBox

    P = box.grid(2)[: len(box) + 1]  # one row more than there are parameters
    with pytest.raises(ParameterError, match="more than the limit"):
        linearize.linearize_family(sr60, box, params=P, max_vertices=len(box))
    one = UncertaintyBox.from_rows([("Fv4", 0.0, 0.0, 0.2, "friction", 3)])
    # 2 vertices x 2 operating points = 4 members > 3; the grid gets 3 // 2 = 1 vertex at most
    with pytest.raises(ParameterError, match="more than the limit"):
        linearize.linearize_family(sr60, one, levels=2, operating_points=[Q0, Q0], max_vertices=3)
    fam = linearize.linearize_family(sr60, one, levels=2, operating_points=[Q0, Q0], max_vertices=4)
    assert len(fam) == 4


def test_timings_are_durations_within_the_call(sr60, box):
    import time

    t0 = time.perf_counter()
    fam = linearize.linearize_family(sr60, box, levels=2)
    elapsed = time.perf_counter() - t0
    assert 0 <= fam.timings["linearize_s"] <= elapsed
    assert 0 <= fam.timings["statespace_s"] <= elapsed
