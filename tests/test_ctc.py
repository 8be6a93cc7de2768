"""Computed torque on the nominal plant: the error dynamics are exactly the chosen polynomial."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from scara_robust.errors import ParameterError
from scara_robust.model.ctc import ComputedTorque, TrackingGains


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
