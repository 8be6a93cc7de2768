"""The real-time controller against references written here from the equations.

* Tustin and zero-order-hold discretizations from their definitions (the bilinear substitution
  as the trapezoidal rule on ``x' = A x + B u``; ``expm`` of the augmented matrix for ZOH).
* ZOH is step invariant: from a zero state and a held step, the discrete output equals the
  continuous step response ``C A⁻¹ (e^{A t} − I) B u + D u`` at the sample instants to 1e-9;
  Tustin is not.
* The first sample from a zero state is ``Dd u[0]`` (the output before the state advances).
* The torque is ``M(q) v + h(q, qd) + F qd`` with ``M`` from ``pin.crba``, ``h`` from
  ``pin.nonLinearEffects`` and ``v = lambda0 (y_r − q) − lambda1 qd``: not the package's law.

Only the public API is used (``discretize``, ``RobustController``, ``update``, ``reset``,
``state``, ``dt``).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.linalg import expm

from scara_robust.io.design import ControllerSpec
from scara_robust.model.ctc import TrackingGains
from scara_robust.realtime.controller import RobustController, discretize

N = 4
DT = 2e-3


def _compensator(structure: str, nx: int = 3, seed: int = 0) -> ControllerSpec:
    """A stable, coupled compensator with a direct feedthrough (poles at -5 .. -40 rad/s)."""
    rng = np.random.default_rng(seed)
    nu = 2 * N if structure == "two-dof" else N
    Q, _ = np.linalg.qr(rng.normal(size=(nx, nx)))
    A = Q @ np.diag(-np.linspace(5.0, 40.0, nx)) @ Q.T + 0.5 * rng.normal(size=(nx, nx))
    assert np.all(np.linalg.eigvals(A).real < 0)
    B = rng.normal(size=(nx, nu))
    C = rng.normal(size=(N, nx))
    D = 0.3 * rng.normal(size=(N, nu))
    names_in = tuple(f"u{k}" for k in range(nu))
    names_out = tuple(f"y{k}" for k in range(N))
    return ControllerSpec(structure, A, B, C, D, names_in, names_out, 1.0, 1.0)


def _tustin(spec: ControllerSpec, dt: float) -> tuple[np.ndarray, ...]:
    """Trapezoidal rule on ``x' = A x + B u`` in the shifted state ``w``, written out here.

    ``x[k+1] = x[k] + dt/2 (A x[k] + A x[k+1] + B u[k] + B u[k+1])``; with
    ``w[k] = (I - dt/2 A) x[k] - dt/2 B u[k]``: ``w[k+1] = Ad w[k] + Bd u[k]``,
    ``y[k] = Cd w[k] + Dd u[k]``.
    """
    A, B, C, D = spec.A, spec.B, spec.C, spec.D
    Ii = np.linalg.inv(np.eye(A.shape[0]) - dt / 2 * A)
    Ad = (np.eye(A.shape[0]) + dt / 2 * A) @ Ii
    Bd = dt * Ii @ B  # (I + dt/2 A)(I - dt/2 A)^-1 dt/2 B + dt/2 B
    Cd = C @ Ii
    Dd = D + dt / 2 * C @ Ii @ B
    return Ad, Bd, Cd, Dd


def _zoh(spec: ControllerSpec, dt: float) -> tuple[np.ndarray, ...]:
    """``Ad = e^{A dt}``, ``Bd = ∫_0^dt e^{A s} ds B`` (one ``expm`` of ``[[A, B], [0, 0]]``)."""
    A, B = spec.A, spec.B
    nx, nu = B.shape
    M = np.zeros((nx + nu, nx + nu))
    M[:nx, :nx], M[:nx, nx:] = A, B
    E = expm(M * dt)
    return E[:nx, :nx], E[:nx, nx:], spec.C, spec.D


def _simulate(mats: tuple[np.ndarray, ...], U: np.ndarray) -> np.ndarray:
    """Outputs ``y[k] = Cd x[k] + Dd u[k]`` from a zero state, ``x[k+1] = Ad x[k] + Bd u[k]``."""
    Ad, Bd, Cd, Dd = mats
    x = np.zeros(Ad.shape[0])
    out = []
    for u in U:
        out.append(Cd @ x + Dd @ u)
        x = Ad @ x + Bd @ u
    return np.array(out)


def _outputs(ctrl: RobustController, R: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """``y_r`` per period, recovered from the torque at ``qd = 0`` through ``M`` and ``h``."""
    model = ctrl.robot.nominal_model
    data = model.createData()
    l0 = np.asarray(ctrl.ctc.gains.lambda0)
    out = []
    for r, q in zip(R, Q, strict=True):
        tau = ctrl.update(q, np.zeros(N), r).copy()
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        h = pin.nonLinearEffects(model, data, q, np.zeros(N))
        v = np.linalg.solve(M, tau - h)
        out.append(v / l0 + q)  # v = lambda0 (y_r - q) at qd = 0
    return np.array(out)


def _inputs(structure: str, R: np.ndarray, Q: np.ndarray) -> np.ndarray:
    return np.hstack([R, Q]) if structure == "two-dof" else R


@pytest.mark.parametrize("method", ["tustin", "zoh"])
@pytest.mark.parametrize("structure", ["two-dof", "prefilter"])
def test_discrete_matrices_have_the_reference_transfer_function(structure, method):
    spec = _compensator(structure)
    d = discretize(spec, DT, method=method)
    ref = (_tustin if method == "tustin" else _zoh)(spec, DT)
    assert d.dt == DT and d.method == method and d.structure == structure
    for z in (np.exp(1j * w * DT) for w in (0.0, 1.0, 30.0, 700.0)):
        Hd = d.Cd @ np.linalg.solve(z * np.eye(3) - d.Ad, d.Bd) + d.Dd
        Hr = ref[2] @ np.linalg.solve(z * np.eye(3) - ref[0], ref[1]) + ref[3]
        np.testing.assert_allclose(Hd, Hr, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(
        np.sort_complex(np.linalg.eigvals(d.Ad)),
        np.sort_complex(np.linalg.eigvals(ref[0])),
        rtol=1e-10,
    )


@pytest.mark.parametrize("method", ["tustin", "zoh"])
@pytest.mark.parametrize("structure", ["two-dof", "prefilter"])
def test_update_follows_the_difference_equations(sr60, structure, method):
    spec = _compensator(structure, seed=3)
    ctrl = RobustController(sr60, TrackingGains.uniform(N), discretize(spec, DT, method=method))
    assert ctrl.dt == DT
    rng = np.random.default_rng(7)
    K = 40
    R = rng.normal(size=(K, N)) * 0.3
    Q = rng.normal(size=(K, N)) * 0.3
    ref = _simulate((_tustin if method == "tustin" else _zoh)(spec, DT), _inputs(structure, R, Q))
    ctrl.reset()
    got = _outputs(ctrl, R, Q)
    np.testing.assert_allclose(got, ref, rtol=1e-8, atol=1e-9)
    assert np.abs(ctrl.state).max() > 1e-3  # the state moved
    ctrl.reset()
    np.testing.assert_array_equal(ctrl.state, np.zeros(3))
    np.testing.assert_allclose(_outputs(ctrl, R, Q), ref, rtol=1e-8, atol=1e-9)


@pytest.mark.parametrize("structure", ["two-dof", "prefilter"])
def test_zoh_is_step_invariant_and_tustin_is_not(sr60, structure):
    spec = _compensator(structure, seed=5)
    A, B, C, D = spec.A, spec.B, spec.C, spec.D
    rng = np.random.default_rng(2)
    u = rng.normal(size=B.shape[1])
    K = 60
    t = np.arange(K) * DT
    # the continuous step response from x(0) = 0, from the closed form
    Ai = np.linalg.inv(A)
    y_cont = np.array([C @ Ai @ (expm(A * tk) - np.eye(3)) @ B @ u + D @ u for tk in t])
    R = np.tile(u[:N], (K, 1))
    Q = np.tile(u[N:], (K, 1)) if structure == "two-dof" else np.zeros((K, N))
    errs = {}
    for method in ("zoh", "tustin"):
        ctrl = RobustController(sr60, TrackingGains.uniform(N), discretize(spec, DT, method=method))
        ctrl.reset()
        errs[method] = np.abs(_outputs(ctrl, R, Q) - y_cont).max()
    assert errs["zoh"] < 1e-9, errs
    assert errs["tustin"] > 1e-4, errs


@pytest.mark.parametrize("method", ["tustin", "zoh"])
def test_first_sample_from_a_zero_state_is_the_feedthrough(sr60, method):
    spec = _compensator("two-dof", seed=9)
    d = discretize(spec, DT, method=method)
    ctrl = RobustController(sr60, TrackingGains.uniform(N), d)
    rng = np.random.default_rng(4)
    r, q = rng.normal(size=N), rng.normal(size=N) * 0.2
    u = np.r_[r, q]
    ctrl.reset()
    y0 = _outputs(ctrl, r[None], q[None])[0]
    Dd = spec.D if method == "zoh" else _tustin(spec, DT)[3]
    np.testing.assert_allclose(y0, Dd @ u, rtol=1e-9, atol=1e-10)
    # and the state after it is Bd u[0]
    Bd = (_tustin if method == "tustin" else _zoh)(spec, DT)[1]
    if method == "zoh":
        np.testing.assert_allclose(ctrl.state, Bd @ u, rtol=1e-10, atol=1e-12)


def test_torque_is_the_computed_torque_written_from_the_equations(sr60):
    spec = _compensator("two-dof", seed=1)
    gains = TrackingGains(np.array([4.0, 9.0, 16.0, 2.0]), np.array([3.2, 5.0, 7.0, 1.5]))
    ctrl = RobustController(sr60, gains, discretize(spec, DT, method="zoh"))
    model = sr60.nominal_model
    data = model.createData()
    F = np.asarray(sr60.friction_nominal)
    rng = np.random.default_rng(12)
    x = np.zeros(3)
    ctrl.reset()
    for _ in range(5):
        q, qd, r = rng.normal(size=N) * 0.4, rng.normal(size=N), rng.normal(size=N) * 0.4
        u = np.r_[r, q]
        y_r = spec.C @ x + spec.D @ u
        Ad, Bd, _, _ = _zoh(spec, DT)
        x = Ad @ x + Bd @ u
        v = gains.lambda0 * (y_r - q) - gains.lambda1 * qd
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        tau_ref = M @ v + pin.nonLinearEffects(model, data, q, qd) + F * qd
        np.testing.assert_allclose(ctrl.update(q, qd, r), tau_ref, rtol=1e-9, atol=1e-9)


def test_without_compensator_the_reference_is_r(sr60):
    ctrl = RobustController(sr60, TrackingGains.uniform(N), None)
    assert ctrl.dt is None and ctrl.state.size == 0
    model = sr60.nominal_model
    data = model.createData()
    q, qd, r = np.array([0.1, -0.4, 0.02, 0.7]), np.array([0.3, 0.1, -0.2, 0.5]), np.full(N, 0.2)
    v = 4.0 * (r - q) - 3.2 * qd
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    tau = M @ v + pin.nonLinearEffects(model, data, q, qd) + sr60.friction_nominal * qd
    np.testing.assert_allclose(ctrl.update(q, qd, r), tau, rtol=1e-10, atol=1e-10)
