"""The H∞ verification functions against closed forms and second methods (mutation tests).

``closed_loop`` against python-control's ``lft``; ``hinf_norm`` and ``sweep_norm`` against the
closed-form peak of a second-order system; ``sigma_max_batch`` against ``numpy.linalg.svd``;
``freqresp`` against ``C (jωI − A)⁻¹ B + D`` solved here; ``check_regularity`` on rank-deficient
feedthroughs; the verification predicate (stability, then the norm against γ) on a plant whose
optimal controller and closed-loop norm are known.
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from scara_robust.errors import SynthesisError
from scara_robust.synthesis import hinf


def _second_order(wn: float, zeta: float, k: float = 1.0):
    A = np.array([[0.0, 1.0], [-(wn**2), -2 * zeta * wn]])
    B = np.array([[0.0], [k * wn**2]])
    C = np.array([[1.0, 0.0]])
    D = np.zeros((1, 1))
    return A, B, C, D


def _peak(wn: float, zeta: float, k: float = 1.0) -> tuple[float, float]:
    """Resonance peak and frequency of ``k wn² / (s² + 2 ζ wn s + wn²)`` (ζ < 1/√2)."""
    return k / (2 * zeta * math.sqrt(1 - zeta**2)), wn * math.sqrt(1 - 2 * zeta**2)


@pytest.mark.parametrize(("wn", "zeta", "k"), [(3.0, 0.1, 1.0), (40.0, 0.05, 2.5), (0.7, 0.3, 0.4)])
def test_norms_equal_the_resonance_peak(wn, zeta, k):
    A, B, C, D = _second_order(wn, zeta, k)
    peak, w_peak = _peak(wn, zeta, k)
    g, f = hinf.hinf_norm(A, B, C, D)
    assert g == pytest.approx(peak, rel=1e-7)
    assert f == pytest.approx(w_peak, rel=1e-3)
    s, fs = hinf.sweep_norm(A, B, C, D)
    assert s == pytest.approx(peak, rel=1e-5) and s <= peak * (1 + 1e-12)
    assert fs == pytest.approx(w_peak, rel=1e-3)
    # more refinement is never worse, no refinement is coarser
    s0, _ = hinf.sweep_norm(A, B, C, D, n_points=50, refine=0)
    assert s0 < s


def test_norms_of_a_first_order_lag_peak_at_dc():
    A, B, C, D = np.array([[-2.0]]), np.array([[3.0]]), np.array([[1.0]]), np.zeros((1, 1))
    g, f = hinf.hinf_norm(A, B, C, D)
    assert g == pytest.approx(1.5, rel=1e-9) and f == pytest.approx(0.0, abs=1e-6)
    s, fs = hinf.sweep_norm(A, B, C, D)
    assert s == pytest.approx(1.5, rel=1e-12) and fs == 0.0


def test_norm_at_infinite_frequency_and_of_a_static_gain():
    # (s + 10) / (s + 1): 1 at high frequency, 10 at DC; its inverse peaks at infinity
    A, B, C, D = np.array([[-10.0]]), np.array([[1.0]]), np.array([[-9.0]]), np.array([[1.0]])
    s, fs = hinf.sweep_norm(A, B, C, D, omega_max=1e3)
    assert fs == math.inf and s == pytest.approx(1.0)
    g, _ = hinf.hinf_norm(A, B, C, D)
    assert g == pytest.approx(1.0, rel=1e-9)
    M = np.array([[3.0, 0.0], [0.0, 4.0]])  # sigma_max = 4 (the Frobenius norm is 5)
    z = np.zeros((0, 0))
    assert hinf.hinf_norm(z, np.zeros((0, 2)), np.zeros((2, 0)), M) == (4.0, 0.0)
    # a small dynamic part on a static 2x2 gain: the peak is at infinite frequency
    A, B, C = -np.eye(2), 0.1 * np.eye(2), -0.1 * np.eye(2)  # 4 - 0.01 / (s + 1) on joint 2
    s, fs = hinf.sweep_norm(A, B, C, M)
    assert (s, fs) == (4.0, math.inf)
    assert hinf.hinf_norm(z, np.zeros((0, 0)), np.zeros((0, 0)), np.zeros((0, 0))) == (0.0, 0.0)


def test_norm_of_an_integrator_is_infinite_at_dc():
    one = np.ones((1, 1))
    assert hinf.hinf_norm(np.zeros((1, 1)), one, one, np.zeros((1, 1))) == (math.inf, 0.0)


def test_eigenvalues_are_complex_and_empty_for_no_states():
    e = hinf.eigenvalues(np.zeros((0, 0)))
    assert e.shape == (0,) and e.dtype == np.complex128
    e = hinf.eigenvalues(np.array([[0.0, 1.0], [-4.0, 0.0]]))
    assert e.dtype == np.complex128
    np.testing.assert_allclose(np.sort_complex(e), [-2j, 2j], atol=1e-12)
    e = hinf.eigenvalues(np.array([[-3.0]]))
    assert e.dtype == np.complex128 and e.tolist() == [-3.0 + 0j]


def test_norm_with_a_pole_on_the_axis_is_infinite():
    A = np.array([[0.0, 1.0], [-4.0, 0.0]])  # poles at +-2j
    g, _ = hinf.hinf_norm(A, np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]), np.zeros((1, 1)))
    assert g == math.inf or g > 1e8


@pytest.mark.parametrize(
    "shape", [(6, 1, 1), (6, 1, 4), (6, 4, 1), (6, 2, 2), (6, 2, 5), (6, 5, 2), (6, 3, 3)]
)
def test_sigma_max_batch_equals_the_svd(shape):
    rng = np.random.default_rng(sum(shape))
    F = rng.normal(size=shape) + 1j * rng.normal(size=shape)
    ref = np.linalg.svd(F, compute_uv=False)[:, 0]
    got = hinf.sigma_max_batch(F)
    assert got.dtype == np.float64 and got.shape == (shape[0],)
    np.testing.assert_allclose(got, ref, rtol=1e-12)


def test_sigma_max_batch_of_rank_one_two_by_two():
    F = np.array([[[1.0, 2.0], [2.0, 4.0]], [[0.0, 0.0], [0.0, 0.0]]], dtype=complex)
    np.testing.assert_allclose(hinf.sigma_max_batch(F), [5.0, 0.0], atol=1e-12)


def test_freqresp_and_sigma_max_equal_the_definition():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(4, 4)) - 3 * np.eye(4)
    B, C, D = rng.normal(size=(4, 2)), rng.normal(size=(3, 4)), rng.normal(size=(3, 2))
    omega = np.array([0.0, 0.3, 2.0, 50.0])
    F = hinf.freqresp(A, B, C, D, omega)
    assert F.shape == (4, 3, 2)
    for k, w in enumerate(omega):
        ref = C @ np.linalg.solve(1j * w * np.eye(4) - A, B) + D
        np.testing.assert_allclose(F[k], ref, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(
        hinf.sigma_max(A, B, C, D, omega), np.linalg.svd(F, compute_uv=False)[:, 0], rtol=1e-12
    )
    Fs = hinf.freqresp(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((3, 0)), D, omega)
    assert Fs.shape == (4, 3, 2) and np.iscomplexobj(Fs)
    np.testing.assert_array_equal(Fs, np.broadcast_to(D, (4, 3, 2)))


def _random_plant(seed: int, n=3, nw=2, nz=2, nu=1, ny=1, d22=True):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n)) - 2 * np.eye(n)
    B = rng.normal(size=(n, nw + nu))
    C = rng.normal(size=(nz + ny, n))
    D = rng.normal(size=(nz + ny, nw + nu))
    if not d22:
        D[nz:, nw:] = 0.0
    return A, B, C, D


@pytest.mark.parametrize("d22", [True, False])
def test_closed_loop_equals_python_controls_lft(d22):
    P = _random_plant(3, ny=2, nu=2, d22=d22)
    rng = np.random.default_rng(8)
    K = (
        rng.normal(size=(2, 2)) - 3 * np.eye(2),
        rng.normal(size=(2, 2)),
        rng.normal(size=(2, 2)),
        0.3 * rng.normal(size=(2, 2)),
    )
    Acl, Bcl, Ccl, Dcl = hinf.closed_loop(P, K, nmeas=2, ncon=2)
    assert (
        Acl.shape == (5, 5) and Bcl.shape == (5, 2) and Ccl.shape == (2, 5) and Dcl.shape == (2, 2)
    )
    ref = control.ss(*P).lft(control.ss(*K), 2, 2)  # u = K y
    np.testing.assert_allclose(
        np.sort_complex(np.linalg.eigvals(Acl)), np.sort_complex(control.poles(ref)), rtol=1e-9
    )
    for w in (0.0, 0.5, 7.0):
        got = Ccl @ np.linalg.solve(1j * w * np.eye(5) - Acl, Bcl) + Dcl
        np.testing.assert_allclose(got, ref(1j * w), rtol=1e-9, atol=1e-12)
    # states: the plant's first (the controller's states enter Acl's lower right block)
    np.testing.assert_allclose(
        Acl[3:, 3:],
        K[0] + K[1] @ (P[3][2:, 2:] @ np.linalg.solve(np.eye(2) - K[3] @ P[3][2:, 2:], K[2])),
        rtol=1e-9,
        atol=1e-12,
    )


def test_ill_posed_interconnection_is_refused():
    A, B, C, D = _random_plant(4)
    D[2:, 2:] = 2.0  # D22 = 2
    K = (np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[0.5]]))  # Dk D22 = 1
    with pytest.raises(SynthesisError, match="ill-posed"):
        hinf.closed_loop((A, B, C, D), K, 1, 1)
    K_ok = (K[0], K[1], K[2], np.array([[0.49]]))
    Acl, *_ = hinf.closed_loop((A, B, C, D), K_ok, 1, 1)
    assert Acl.shape == (3, 3)


def test_check_regularity_names_the_deficient_block():
    A, B, C, D = _random_plant(5, nw=2, nz=2, nu=1, ny=1)
    hinf.check_regularity((A, B, C, D), 1, 1)  # random D12, D21 have full rank
    D12 = D.copy()
    D12[:2, 2:] = 0.0
    with pytest.raises(SynthesisError, match="D12"):
        hinf.check_regularity((A, B, C, D12), 1, 1)
    D21 = D.copy()
    D21[2:, :2] = 0.0
    with pytest.raises(SynthesisError, match="D21"):
        hinf.check_regularity((A, B, C, D21), 1, 1)
    # a tiny but non-zero D12 counts as zero relative to the largest entry of D
    tiny = D.copy()
    tiny[:2, 2:] = 1e-12
    with pytest.raises(SynthesisError, match="D12"):
        hinf.check_regularity((A, B, C, tiny), 1, 1)
    tiny[:2, 2:] = 1e-6
    hinf.check_regularity((A, B, C, tiny), 1, 1)
    with pytest.raises(SynthesisError, match="D12"):
        hinf.check_regularity((A, B, C, tiny), 1, 1, rank_tol=1e-5)
    # the threshold scales with the largest entry of D (at least 1)
    A1, B1, C1 = np.array([[-1.0]]), np.ones((1, 2)), np.ones((2, 1))
    unit = np.array([[1.0, 1.5e-9], [1.0, 0.0]])  # max |D| = 1, D12 = 1.5e-9 > 1e-9
    hinf.check_regularity((A1, B1, C1, unit), 1, 1)
    big = np.array([[1e3, 1e-8], [1.0, 0.0]])  # max |D| = 1e3: D12 = 1e-8 <= 1e-9 * 1e3
    with pytest.raises(SynthesisError, match="D12"):
        hinf.check_regularity((A1, B1, C1, big), 1, 1)
    big21 = np.array([[1e3, 1.0], [1e-8, 0.0]])  # D21 = 1e-8
    with pytest.raises(SynthesisError, match="D21"):
        hinf.check_regularity((A1, B1, C1, big21), 1, 1)
    # more control inputs than performance outputs: D12 cannot have full column rank
    wide = _random_plant(6, nw=2, nz=1, nu=2, ny=1)
    with pytest.raises(SynthesisError, match="D12"):
        hinf.check_regularity(wide, 1, 2)
    tall = _random_plant(7, nw=1, nz=2, nu=1, ny=2)
    with pytest.raises(SynthesisError, match="D21"):
        hinf.check_regularity(tall, 2, 1)


def _static_problem():
    """``z = [x; u]``-free static plant: ``z = w + u``, ``y = w``; ``u = -w`` gives norm 0."""
    A = np.array([[-1.0]])
    B = np.array([[1.0, 0.0]])  # w drives the state, u does not
    C = np.array([[1.0], [0.0]])
    D = np.array([[0.0, 1.0], [1.0, 0.0]])  # z = x + u, y = w
    return A, B, C, D


def test_verification_predicate_checks_stability_then_the_norm():
    P = _static_problem()
    prob = hinf._Problem(P, 1, 1, verify_tol=1e-6, stability_tol=1e-8)
    none = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0))
    # u = k w: z = x + k w with x' = -x + w: |1/(s+1) + k| peaks at DC (k > -0.5 ...) as |1 + k|
    ok, norm, pole = prob.check((*none, np.array([[0.5]])), gamma=1.5)
    assert ok and norm == pytest.approx(1.5, rel=1e-9) and pole == pytest.approx(-1.0)
    ok, norm, _ = prob.check((*none, np.array([[0.5]])), gamma=1.5 * (1 - 1e-4))
    assert not ok and norm == pytest.approx(1.5, rel=1e-9)
    ok, _, _ = prob.check((*none, np.array([[0.5]])), gamma=1.5 * (1 + 0.5e-6))
    assert ok
    # a controller with an unstable pole: refused before any norm
    unstable = (np.array([[0.5]]), np.array([[1.0]]), np.array([[1.0]]), np.array([[0.0]]))
    ok, norm, pole = prob.check(unstable, gamma=1e9)
    assert not ok and norm == math.inf and pole == pytest.approx(0.5)
    # a pole within stability_tol of the axis counts as unstable
    marginal = (np.array([[-1e-9]]), np.array([[1.0]]), np.array([[0.0]]), np.array([[0.0]]))
    ok, norm, pole = prob.check(marginal, gamma=1e9)
    assert not ok and norm == math.inf and pole == pytest.approx(-1e-9)
    # a non-finite closed loop is refused
    nan_state = (np.array([[np.nan]]), np.array([[1.0]]), np.array([[1.0]]), np.array([[0.0]]))
    ok, norm, pole = prob.check(nan_state, gamma=1e9)
    assert (ok, norm, pole) == (False, math.inf, math.inf)


def test_verification_predicate_on_a_static_loop_and_at_the_edges():
    # no states at all: the closed loop is the static gain D11 + D12 Dk D21
    P = (np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), np.array([[0.0, 1.0], [1.0, 0.0]]))
    prob = hinf._Problem(P, 1, 1, verify_tol=0.0, stability_tol=1e-8)
    K = (np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[0.7]]))
    ok, norm, pole = prob.check(K, gamma=0.7)
    assert ok and norm == pytest.approx(0.7) and pole == -math.inf
    # exactly at the level (verify_tol = 0) counts as achieved
    Pd = _static_problem()
    prob = hinf._Problem(Pd, 1, 1, verify_tol=0.0, stability_tol=1e-8)
    none = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0))
    _, norm, _ = prob.check((*none, np.array([[0.5]])), gamma=10.0)
    assert prob.check((*none, np.array([[0.5]])), gamma=norm)[0]
    # a pole exactly at -stability_tol is refused
    at_tol = (np.array([[-1e-8]]), np.array([[1.0]]), np.array([[0.0]]), np.array([[0.0]]))
    ok, norm, pole = prob.check(at_tol, gamma=1e9)
    assert not ok and norm == math.inf and pole == -1e-8


def test_verification_predicate_refuses_an_ill_posed_loop():
    A, B, C, D = _static_problem()
    D = D.copy()
    D[1, 1] = 1.0  # D22 = 1
    prob = hinf._Problem((A, B, C, D), 1, 1, verify_tol=1e-6, stability_tol=1e-8)
    K = (np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[1.0]]))
    assert prob.check(K, 10.0) == (False, math.inf, math.inf)


def test_achieved_rejects_a_level_the_solver_claims_but_misses(monkeypatch):
    P = _static_problem()
    prob = hinf._Problem(P, 1, 1, verify_tol=1e-6, stability_tol=1e-8)
    none = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0))
    K = (*none, np.array([[0.5]]))  # closed-loop norm 1.5
    monkeypatch.setattr(prob, "solve", lambda gamma: (K, np.array([1.0, 1.0])))
    assert prob.achieved(1.0) is None
    got = prob.achieved(2.0)
    assert got is not None
    K2, rcond, norm, pole = got
    assert K2 is K and norm == pytest.approx(1.5) and pole == pytest.approx(-1.0)
    np.testing.assert_array_equal(rcond, [1.0, 1.0])
    monkeypatch.setattr(prob, "solve", lambda gamma: None)
    assert prob.achieved(2.0) is None
