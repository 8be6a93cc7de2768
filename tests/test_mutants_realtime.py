"""Mutation tests of the controller's discretization checks and construction (public API)."""

from __future__ import annotations

import numpy as np
import pytest

from scara_robust.errors import DesignFileError, ParameterError
from scara_robust.io.design import ControllerSpec
from scara_robust.model.ctc import TrackingGains
from scara_robust.realtime.controller import RobustController, discretize

N = 4


def _spec(structure="two-dof", poles=(-5.0, -50.0), nu=None, ny=N):
    nu = (2 * N if structure == "two-dof" else N) if nu is None else nu
    rng = np.random.default_rng(0)
    A = np.diag(poles) if len(poles) else np.zeros((0, 0))
    nx = A.shape[0]
    return ControllerSpec(
        structure,
        A,
        rng.normal(size=(nx, nu)),
        rng.normal(size=(ny, nx)),
        rng.normal(size=(ny, nu)),
        tuple(f"u{k}" for k in range(nu)),
        tuple(f"y{k}" for k in range(ny)),
        1.0,
        1.0,
    )


def test_the_period_is_checked_against_the_fastest_pole():
    spec = _spec(poles=(-5.0, -50.0))
    # the rule of thumb is opt-in (the sampled loop decides the period): off, 0.022 s passes
    discretize(spec, 0.022)
    discretize(spec, 0.02, max_pole_dt=1.0)  # 50 rad/s * 0.02 s = 1: accepted
    with pytest.raises(ParameterError, match=r"dt \* \|pole\| = 1.1 > 1.0"):
        discretize(spec, 0.022, max_pole_dt=1.0)
    discretize(spec, 0.03, max_pole_dt=1.5)
    with pytest.raises(ParameterError, match=r"fastest pole \(50 rad/s\)"):
        discretize(spec, 0.03, max_pole_dt=1.4)
    # a complex pair: |pole| counts, not the real part
    A = np.array([[-1.0, 40.0], [-40.0, -1.0]])
    osc = ControllerSpec(
        "prefilter", A, np.ones((2, N)), np.ones((N, 2)), np.zeros((N, N)), (), (), 1.0, 1.0
    )
    with pytest.raises(ParameterError, match="too long"):
        discretize(osc, 0.03, max_pole_dt=1.0)


@pytest.mark.parametrize("dt", [0.0, -1e-3, np.nan, np.inf])
def test_bad_periods_are_refused(dt):
    with pytest.raises(ParameterError, match="dt must be a positive number of seconds"):
        discretize(_spec(), dt)


def test_unknown_method_is_refused():
    with pytest.raises(
        ParameterError, match="unknown discretization 'euler'; use 'tustin' or 'zoh'"
    ):
        discretize(_spec(), 1e-3, method="euler")  # type: ignore[arg-type]


@pytest.mark.parametrize("method", ["tustin", "zoh"])
def test_a_static_compensator_is_kept_as_it_is(method):
    spec = _spec(structure="prefilter", poles=())
    d = discretize(spec, 1e-3, method=method)
    assert d.Ad.shape == (0, 0) and d.Bd.shape == (0, N) and d.Cd.shape == (N, 0)
    np.testing.assert_array_equal(d.Dd, spec.D)
    assert d.Dd.dtype == np.float64 and d.Dd.flags.c_contiguous
    assert (d.dt, d.method, d.structure) == (1e-3, method, "prefilter")


def test_discrete_matrices_are_contiguous_floats():
    d = discretize(_spec(), 1e-3)
    for M in (d.Ad, d.Bd, d.Cd, d.Dd):
        assert M.dtype == np.float64 and M.flags.c_contiguous
    assert isinstance(d.dt, float)


def test_static_prefilter_controller_applies_dd(sr60):
    spec = _spec(structure="prefilter", poles=())
    ctrl = RobustController(sr60, TrackingGains.uniform(N), discretize(spec, 1e-3))
    q, r = np.array([0.1, 0.2, 0.0, -0.1]), np.array([0.3, -0.2, 0.01, 0.4])
    ref = RobustController(sr60, TrackingGains.uniform(N), None)
    ref_tau = ref.update(q, np.zeros(N), spec.D @ r).copy()
    np.testing.assert_allclose(ctrl.update(q, np.zeros(N), r), ref_tau, rtol=1e-12)
    assert ctrl.state.size == 0 and ctrl.dt == 1e-3


@pytest.mark.parametrize(
    ("structure", "nu", "ny"),
    [("two-dof", N, N), ("prefilter", 2 * N, N), ("two-dof", 2 * N, N - 1)],
)
def test_a_compensator_of_the_wrong_size_is_refused(sr60, structure, nu, ny):
    spec = _spec(structure=structure, nu=nu, ny=ny)
    d = discretize(spec, 1e-3)
    exp = 2 * N if structure == "two-dof" else N
    with pytest.raises(
        DesignFileError,
        match=rf"the '{structure}' compensator has {nu} inputs and {ny} outputs; expected {exp} and {N}",
    ):
        RobustController(sr60, TrackingGains.uniform(N), d)


def test_the_state_is_a_copy_and_reset_zeroes_it(sr60):
    ctrl = RobustController(sr60, TrackingGains.uniform(N), discretize(_spec(), 1e-3))
    for _ in range(3):
        ctrl.update(np.zeros(N), np.zeros(N), np.ones(N))
    s = ctrl.state
    assert np.abs(s).max() > 0
    s[:] = 0.0
    assert np.abs(ctrl.state).max() > 0  # the copy did not touch the controller
    ctrl.reset()
    np.testing.assert_array_equal(ctrl.state, np.zeros(2))


def test_the_controller_exposes_its_law(sr60):
    gains = TrackingGains([4.0, 5.0, 6.0, 7.0], [1.0, 2.0, 3.0, 4.0])
    ctrl = RobustController(sr60, gains, discretize(_spec(), 1e-3))
    assert ctrl.n == N and ctrl.model.nv == N and ctrl.data is not None
    np.testing.assert_array_equal(ctrl.lambda0, gains.lambda0)
    np.testing.assert_array_equal(ctrl.lambda1, gains.lambda1)
    np.testing.assert_array_equal(ctrl.friction, sr60.friction_nominal)
