"""Computed torque on the nominal plant: the error dynamics are exactly the chosen polynomial."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from scara_robust.errors import ParameterError
from scara_robust.model.ctc import BatchedComputedTorque, ComputedTorque, TrackingGains, outer_loop


def test_default_gains_are_the_papers(sr60):
    g = TrackingGains.uniform(4)
    np.testing.assert_allclose(g.lambda0, 4.0)
    np.testing.assert_allclose(g.lambda1, 3.2)


def test_error_obeys_linear_ode_at_random_states(sr60):
    """qdd = v exactly, so e = y_r - q satisfies e'' + l1 e' + l0 e = 0 for a constant y_r."""
    gains = TrackingGains(np.array([4.0, 9.0, 2.0, 16.0]), np.array([3.2, 4.0, 1.5, 6.0]))
    ctc = ComputedTorque(sr60.nominal_model, sr60.friction_nominal, gains)
    plant = sr60.plant()
    rng = np.random.default_rng(0)
    for _ in range(20):
        q, qd, yr = rng.normal(size=4), rng.normal(size=4), rng.normal(size=4)
        qdd = plant.forward_dynamics(q, qd, ctc.torque(q, qd, yr))
        e, ed, edd = yr - q, -qd, -qdd
        np.testing.assert_allclose(edd + gains.lambda1 * ed + gains.lambda0 * e, 0, atol=1e-9)


def test_nominal_tracking_equals_g0_response(sr60):
    """Simulated nominal closed loop vs the closed-form linear response of G0 to sin(t)."""
    ctc = ComputedTorque(sr60.nominal_model, sr60.friction_nominal)
    model = sr60.nominal_model
    data = model.createData()
    F = sr60.friction_nominal

    def rhs(t, x):
        q, qd = x[:4], x[4:]
        tau = ctc.torque(q, qd, np.full(4, np.sin(t)))
        return np.concatenate([qd, pin.aba(model, data, q, qd, tau - F * qd)])

    t = np.linspace(0, 10, 501)
    sol = solve_ivp(rhs, (0, 10), np.zeros(8), t_eval=t, method="DOP853", rtol=1e-11, atol=1e-12)
    # closed form of y'' + 3.2 y' + 4 y = 4 sin t, y(0) = y'(0) = 0: steady state + transient
    G = 4.0 / (4.0 - 1.0 + 3.2j)
    y_ss = np.abs(G) * np.sin(t + np.angle(G))
    c = -np.abs(G) * np.sin(np.angle(G))
    d = (-np.abs(G) * np.cos(np.angle(G)) + 1.6 * c) / 1.2
    y = y_ss + np.exp(-1.6 * t) * (c * np.cos(1.2 * t) + d * np.sin(1.2 * t))
    for k in range(4):
        np.testing.assert_allclose(sol.y[k], y, atol=1e-6)


def test_bad_gains():
    with pytest.raises(ParameterError, match="Hurwitz"):
        TrackingGains(np.array([4.0, -1.0]), np.array([3.2, 3.2]))
    with pytest.raises(ParameterError, match="entries"):
        TrackingGains(np.array([4.0, 1.0]), np.array([3.2]))
    with pytest.raises(ParameterError, match="finite"):
        TrackingGains(np.array([np.nan]), np.array([3.2]))


def _independent_torque(model, friction, gains, q, qd, yr):
    """tau = M(q) v + h(q, qd) + F qd from CRBA and nonLinearEffects (not RNEA)."""
    data = model.createData()
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    h = pin.nonLinearEffects(model, data, q, qd)
    v = gains.lambda0 * (yr - q) - gains.lambda1 * qd
    return M @ v + h + friction * qd


def test_scalar_and_batched_torque_match_the_mass_matrix_form(sr60):
    gains = TrackingGains(np.array([4.0, 9.0, 2.0, 16.0]), np.array([3.2, 4.0, 1.5, 6.0]))
    model, F = sr60.nominal_model, sr60.friction_nominal
    ctc = ComputedTorque(model, F, gains)
    batched = BatchedComputedTorque(model, F, gains)
    rng = np.random.default_rng(1)
    q, qd, yr = (rng.normal(size=(4, 37)) for _ in range(3))
    tau_b = batched.torque(np.asfortranarray(q), np.asfortranarray(qd), np.asfortranarray(yr))
    for k in range(q.shape[1]):
        ref = _independent_torque(model, F, gains, q[:, k], qd[:, k], yr[:, k])
        np.testing.assert_allclose(ctc.torque(q[:, k], qd[:, k], yr[:, k]), ref, atol=1e-9)
        np.testing.assert_allclose(tau_b[:, k], ref, atol=1e-9)


def test_outer_loop_sign_and_gains():
    gains = TrackingGains(np.array([4.0, 2.0]), np.array([3.0, 1.0]))
    v = outer_loop(gains, np.array([1.0, 0.0]), np.array([0.0, 2.0]), np.array([0.0, 1.0]))
    np.testing.assert_allclose(v, [4.0 * -1.0, 2.0 * 1.0 - 1.0 * 2.0])


@pytest.mark.parametrize("at_rest", [True, False])
def test_jacobians_match_central_differences_of_the_mass_matrix_form(sr60, at_rest):
    gains = TrackingGains(np.array([4.0, 9.0, 2.0, 16.0]), np.array([3.2, 4.0, 1.5, 6.0]))
    model, F = sr60.nominal_model, sr60.friction_nominal
    ctc = ComputedTorque(model, F, gains)
    rng = np.random.default_rng(2)
    q = rng.normal(size=4)
    qd = np.zeros(4) if at_rest else rng.normal(size=4)
    yr = q if at_rest else rng.normal(size=4)
    jac = ctc.jacobians(q, qd, yr)
    np.testing.assert_allclose(jac.tau, _independent_torque(model, F, gains, q, qd, yr), atol=1e-9)
    h = 1e-6
    for name, arg in (("dq", 0), ("dqd", 1), ("dyr", 2)):
        fd = np.zeros((4, 4))
        for k in range(4):
            plus = [np.array(x, dtype=float) for x in (q, qd, yr)]
            minus = [np.array(x, dtype=float) for x in (q, qd, yr)]
            plus[arg][k] += h
            minus[arg][k] -= h
            fd[:, k] = (
                _independent_torque(model, F, gains, *plus)
                - _independent_torque(model, F, gains, *minus)
            ) / (2 * h)
        np.testing.assert_allclose(getattr(jac, name), fd, atol=2e-6, err_msg=name)
