"""Tests of the H-infinity synthesis (``scara_robust.synthesis`` and ``scara_robust.hinf``).

Independent checks use python-control's ``lft`` for the closed loop (not the package's own
interconnection code) and a dense frequency sweep for the norm (not SLICOT ``ab13dd``, which the
package uses to verify itself).
"""

from __future__ import annotations

from dataclasses import replace

import control
import numpy as np
import pytest

from scara_robust import synthesis as sy
from scara_robust.cases import sr60 as paper
from scara_robust.errors import (
    InfeasibleSynthesisError,
    ParameterError,
    SynthesisError,
    VerificationError,
)
from scara_robust.synthesis import hinf
from scara_robust.synthesis.plant import _blockdiag

NORM_TOL = 1e-3  # the contract: independent norm <= reported gamma within 0.1 %


def _independent_check(result: sy.SynthesisResult, scaled: bool = True) -> tuple[float, float]:
    """(max closed-loop pole real part, swept norm) with python-control's lft."""
    n = result.n_joints
    nmeas = n if result.structure == "prefilter" else 2 * n
    P = result.plant
    if scaled:
        d = np.asarray(result.dscaling)
        L = np.diag(np.concatenate([d, np.ones(P.noutputs - n)]))
        R = np.diag(np.concatenate([1.0 / d, np.ones(P.ninputs - n)]))
        P = control.ss(P.A, P.B @ R, L @ P.C, L @ P.D @ R)
    K = control.ss(result.A, result.B, result.C, result.D)
    CL = P.lft(K, nu=n, ny=nmeas)
    pole = float(np.linalg.eigvals(CL.A).real.max())
    A, B, C, D = (np.asarray(M, float) for M in (CL.A, CL.B, CL.C, CL.D))
    norm, _ = hinf.sweep_norm(A, B, C, D, omega_min=1e-4, omega_max=1e4, n_points=400)
    return pole, norm


def _weighted_floor(j: int) -> float:
    """||We W2||_inf of joint j: the prefilter cannot touch the wΔ -> ze entry (-We W2)."""
    We = control.tf(*paper.paper_We()[j])
    W2 = control.tf(*paper.PAPER_W2[j])
    s = control.ss(We * W2)
    return hinf.sweep_norm(*(np.asarray(M, float) for M in (s.A, s.B, s.C, s.D)))[0]


@pytest.fixture(scope="module")
def paper_problem() -> tuple:
    W1, W2 = paper.paper_cover_weights()
    w = paper.paper_weights()
    return w.M, W1, W2, w  # G0 = M (docs/paper.md section 3, item 1)


@pytest.fixture(scope="module")
def results(paper_problem: tuple) -> dict:
    G0, W1, W2, w = paper_problem
    out = {}
    for st in sy.STRUCTURES:
        out[st, True] = sy.synthesize(G0, W1, W2, w, st, dscale=True)
        out[st, False] = sy.synthesize(G0, W1, W2, w, st, dscale=False)
    return out


# --------------------------------------------------------------------------------------------
# Verified closed loops on the paper's problem (regression: known solver failures)
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("structure", sy.STRUCTURES)
@pytest.mark.parametrize("dscale", [False, True])
def test_paper_problem_internally_stable_and_normed(results: dict, structure: str, dscale: bool):
    # Regression: python-control's hinfsyn returned, on this problem, a two-dof controller with a
    # closed-loop pole at +5.1 (joint 1) and, via sb10ad, a prefilter controller reported at
    # gamma 52 whose true closed-loop norm is 207. Ours must be stable and correctly normed.
    r = results[structure, dscale]
    pole, norm = _independent_check(r, scaled=True)
    assert pole < 0
    assert r.closed_loop_max_real_pole < 0
    assert norm <= r.gamma * (1 + NORM_TOL)
    assert r.verified_norm <= r.gamma * (1 + NORM_TOL)
    # the swept norm and ab13dd agree (the sweep can only underestimate)
    assert norm == pytest.approx(r.verified_norm, rel=2e-3)
    # unscaled closed loop as well
    pole_u, norm_u = _independent_check(r, scaled=False)
    assert pole_u < 0
    assert norm_u == pytest.approx(r.plain_norm, rel=2e-3)
    # gamma is (1 + gamma_tol) gamma_opt up to retries
    assert r.gamma_opt <= r.gamma <= r.gamma_opt * (1 + r.gamma_tol) ** 2 * (1 + 1e-9)
    # interface contract
    n = 4
    assert r.K.ninputs == (n if structure == "prefilter" else 2 * n)
    assert r.K.noutputs == n
    assert r.input_names[:n] == ("r1", "r2", "r3", "r4")
    assert r.output_names == ("yr1", "yr2", "yr3", "yr4")
    assert list(r.K.input_labels) == list(r.input_names)
    assert r.order == r.A.shape[0] == sum(j.order for j in r.per_joint)
    assert np.allclose(np.asarray(r.K.A), r.A) and np.allclose(np.asarray(r.K.D), r.D)
    with pytest.raises(ValueError):
        r.A[0, 0] = 1.0  # results are immutable, arrays included


@pytest.mark.parametrize("structure", sy.STRUCTURES)
def test_paper_joint1_subproblem_closed_loop(paper_problem: tuple, structure: str):
    # The single subproblem on which python-control's hinfsyn returned an unstable closed loop.
    G0, W1, W2, w = paper_problem
    P = sy.build_augmented_plant(G0[0], W1[0], W2[0], w.M[0], w.We[0], w.Wu[0], structure)
    nmeas = 1 if structure == "prefilter" else 2
    sol = hinf.hinfsyn(P, nmeas, 1)
    CL = P.lft(sol.as_statespace(), nu=1, ny=nmeas)
    assert np.linalg.eigvals(CL.A).real.max() < 0
    swept = hinf.sweep_norm(*(np.asarray(M, float) for M in (CL.A, CL.B, CL.C, CL.D)))[0]
    assert swept <= sol.gamma * (1 + NORM_TOL)
    assert sol.gamma_lower <= sol.gamma_opt <= sol.gamma


def test_prefilter_gamma_is_the_analytic_floor(results: dict):
    # Known optimum of the paper's plain prefilter problem: the entry wΔ -> ze is -We W2 and
    # does not depend on K, so gamma >= ||We W2||_inf; K = 1 (with G0 = M) reaches it exactly
    # on joints 1 and 2 because the columns [0; -We W2; 0] and [W1 M; 0; Wu] are orthogonal and
    # ||[W1 M; Wu]||_inf ~ 40 < ||We W2||_inf ~ 200. A mis-normed solver (gamma 52) fails here.
    r = results["prefilter", False]
    for j in (0, 1):
        floor = _weighted_floor(j)
        pj = r.per_joint[j]
        assert pj.verified_norm >= floor * (1 - 1e-6)
        assert pj.gamma_plain_opt == pytest.approx(floor, rel=2e-3)


def test_dscaling_reduces_gamma_and_keeps_plain_reachable(results: dict):
    for st in sy.STRUCTURES:
        plain, scaled = results[st, False], results[st, True]
        assert plain.dscaling == (1.0,) * 4
        assert plain.gamma == plain.gamma_plain
        assert scaled.gamma_plain == pytest.approx(plain.gamma, rel=1e-9)
        assert scaled.gamma <= plain.gamma
        assert scaled.dk_gammas[0] == pytest.approx(plain.gamma, rel=1e-9)
        assert scaled.gamma == pytest.approx(min(scaled.dk_gammas), rel=1e-12)
        # one shared d for a full uncertainty block
        assert len(set(scaled.dscaling)) == 1


def test_two_dof_never_worse_than_prefilter_paper(results: dict):
    # A two-dof compensator can ignore q, so its optimum is <= the prefilter optimum.
    pre, two = results["prefilter", False], results["two-dof", False]
    for a, b in zip(pre.per_joint, two.per_joint, strict=True):
        assert b.gamma_plain_opt <= a.gamma_plain_opt * (1 + 2e-3)


def _random_problem(seed: int, n: int = 1):
    rng = np.random.default_rng(seed)
    G0, W1, W2, M, We, Wu = [], [], [], [], [], []
    for _ in range(n):
        wn, z = rng.uniform(1, 5), rng.uniform(0.4, 1.0)
        G0.append(control.tf([wn**2], [1, 2 * z * wn, wn**2]))
        wm = rng.uniform(1, 4)
        M.append(control.tf([wm**2], [1, 1.6 * wm, wm**2]))
        a, b = rng.uniform(0.05, 1), rng.uniform(2, 20)
        W1.append(control.tf([rng.uniform(0.2, 1), a * rng.uniform(0.05, 0.3)], [1, a]))
        W2.append(control.tf([rng.uniform(0.2, 1), rng.uniform(0.01, 0.5)], [1, b]))
        We.append(control.tf([rng.uniform(10, 500)], [1, rng.uniform(0.1, 4)]))
        g, c = rng.uniform(1, 50), rng.uniform(5, 50)
        Wu.append(control.tf([g, 2 * g * c / 20, g * (c / 20) ** 2], [1, 2 * c, c * c]))
    return G0, W1, W2, sy.PerformanceWeights(M=tuple(M), We=tuple(We), Wu=tuple(Wu))


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_two_dof_never_worse_than_prefilter_random(seed: int):
    G0, W1, W2, w = _random_problem(seed)
    pre = sy.synthesize(G0, W1, W2, w, "prefilter", dscale=False)
    two = sy.synthesize(G0, W1, W2, w, "two-dof", dscale=False)
    assert two.gamma_plain_opt <= pre.gamma_plain_opt * (1 + 2e-3)
    for r in (pre, two):
        pole, norm = _independent_check(r)
        assert pole < 0 and norm <= r.gamma * (1 + NORM_TOL)


# --------------------------------------------------------------------------------------------
# Known optimal gamma
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("a", [-1.0, 0.0, 1.0, 2.0])
def test_known_optimum_normalized_coprime_factor(a: float):
    # Robust stabilization of normalized coprime factors (McFarlane & Glover 1990; Skogestad &
    # Postlethwaite, Multivariable Feedback Control, 2nd ed., eqs. (9.66)-(9.69)):
    #   min_K ||[I; K] (I - G K)^-1 [I, G]||_inf = sqrt(1 + rho(X Z)),
    # X, Z the stabilizing solutions of the control and filter Riccati equations of G. For
    # G = 1/(s - a): 2 a X - X^2 + 1 = 0, so X = Z = a + sqrt(a^2 + 1) and
    #   gamma_opt = sqrt(1 + (a + sqrt(a^2 + 1))^2)   (sqrt(2) for the integrator a = 0).
    x = a + np.sqrt(a * a + 1)
    exact = np.sqrt(1 + x * x)
    # inputs [w1; w2; u], outputs [z1 = y; z2 = u; y]; x' = a x + w2 + u, y = x + w1
    A = np.array([[a]])
    B = np.array([[0.0, 1.0, 1.0]])
    C = np.array([[1.0], [0.0], [1.0]])
    D = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    sol = hinf.hinfsyn(control.ss(A, B, C, D), 1, 1, gamma_tol=0.0)
    assert sol.gamma_opt == pytest.approx(exact, rel=3e-3)
    assert sol.verified_norm <= sol.gamma * (1 + NORM_TOL)
    assert sol.verified_norm >= exact * (1 - 1e-6)  # nothing beats the optimum
    assert sol.closed_loop_max_real_pole < 0


# --------------------------------------------------------------------------------------------
# MIMO path agrees with the per-joint split
# --------------------------------------------------------------------------------------------


def test_mimo_agrees_with_per_joint():
    G0, W1, W2, w = _random_problem(7, n=2)
    pj = sy.synthesize(G0, W1, W2, w, "two-dof", dscale=False)
    mi = sy.synthesize(G0, W1, W2, w, "two-dof", dscale=False, method="mimo")
    assert mi.method == "mimo" and pj.method == "per-joint"
    assert mi.gamma_opt == pytest.approx(pj.gamma_opt, rel=3e-3)
    pole, norm = _independent_check(mi)
    assert pole < 0 and norm <= mi.gamma * (1 + NORM_TOL)


def test_mimo_dk_iteration_improves_and_verifies():
    G0, W1, W2, w = _random_problem(9, n=2)
    # D-K is a local method: the MIMO iteration (non-diagonal K) takes another path than the
    # per-joint one (measured: 4.02 vs 3.66 after convergence on this seed), so only the plain
    # optima must agree; both iterations must improve on them and stay verified.
    pj = sy.synthesize(G0, W1, W2, w, "two-dof")
    mi = sy.synthesize(G0, W1, W2, w, "two-dof", method="mimo")
    assert mi.gamma_plain_opt == pytest.approx(pj.gamma_plain_opt, rel=3e-3)
    assert mi.gamma < 0.8 * mi.gamma_plain and pj.gamma < 0.8 * pj.gamma_plain
    pole, norm = _independent_check(mi)
    assert pole < 0 and norm <= mi.gamma * (1 + NORM_TOL)


def test_diagonal_uncertainty_gets_per_joint_scaling(paper_problem, results):
    # One d per joint (diagonal Δ) has more freedom than one shared d (full Δ).
    G0, W1, W2, w = paper_problem
    for st in sy.STRUCTURES:
        diag = sy.synthesize(G0, W1, W2, w, st, uncertainty="diagonal")
        assert diag.uncertainty == "diagonal" and len(set(diag.dscaling)) == 4
        assert diag.gamma <= results[st, True].gamma * 1.01
        pole, norm = _independent_check(diag)
        assert pole < 0 and norm <= diag.gamma * (1 + NORM_TOL)


def test_full_mimo_blocks_select_mimo_problem():
    G0, W1, W2, w = _random_problem(8, n=2)
    # a coupled (non-diagonal) cover weight W2
    W2m = control.ss(
        control.tf(
            [[W2[0].num[0][0], [0.05]], [[0.02], W2[1].num[0][0]]],
            [[W2[0].den[0][0], [1, 3]], [[1, 4], W2[1].den[0][0]]],
        )
    )
    r = sy.synthesize(G0, W1, W2m, w, "two-dof", dscale=False)
    assert r.method == "mimo" and r.per_joint == ()
    pole, norm = _independent_check(r)
    assert pole < 0 and norm <= r.gamma * (1 + NORM_TOL)


# --------------------------------------------------------------------------------------------
# Robust stability, mu, worst case
# --------------------------------------------------------------------------------------------


def _covered_family(G0, W1, W2, count: int, seed: int = 0, coupled: bool = True):
    """Plants (I + W2 Δ W1) G0 with random stable Δ, ||Δ||_inf <= 1 (full 4x4 block)."""
    rng = np.random.default_rng(seed)
    n = len(G0)
    G0m = _blockdiag([control.ss(g) for g in G0])
    W1m = _blockdiag([control.ss(g) for g in W1])
    W2m = _blockdiag([control.ss(g) for g in W2])
    family = []
    for k in range(count):
        Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
        if not coupled:
            Q = np.diag(rng.choice([-1.0, 1.0], n))
        a = rng.uniform(0.1, 20)
        allpass = control.ss(control.tf([-1, a], [1, a]))  # |.| = 1 on the axis
        delta = control.ss(np.zeros((0, 0)), np.zeros((0, n)), np.zeros((n, 0)), 0.999 * Q)
        if k % 2:
            delta = delta * control.append(*([allpass] * n))
        family.append(control.minreal(G0m + W2m * delta * W1m * G0m, verbose=False))
    return family


@pytest.mark.parametrize("structure", sy.STRUCTURES)
def test_robust_stability_on_covered_family(paper_problem, results, structure):
    # Small-gain theorem: uncertainty_margin > 1 (||N11||_inf < 1) implies a stable loop for
    # every plant of the cover, coupled or not.
    G0, W1, W2, _ = paper_problem
    r = results[structure, True]
    assert r.uncertainty_margin > 1
    family = _covered_family(G0, W1, W2, 8)
    rs = sy.robust_stability(r, family, structure)
    assert rs.vertices == 8 and rs.all_stable
    assert rs.worst_real_part < 0 and rs.max_real_pole.shape == (8,)
    # nominal loop q = G0 y_r, y_r = K [r; q] (the public interconnection contract)
    G0m = _blockdiag([control.ss(g) for g in G0])
    poles = sy.closed_loop_poles(r.K, G0m, structure)
    assert poles.real.max() < 0


def test_robust_stability_detects_unstable_vertex(results):
    two_dof = results["two-dof", True]
    good = control.ss(control.tf([4.0], [1, 3.2, 4.0]))
    bad = control.ss(control.tf([1.0], [1, -1.0]))  # open-loop unstable and q not fed back ...
    fam_ok = [control.append(good, good, good, good)]
    fam_bad = [control.append(good, good, good, bad)]
    assert sy.robust_stability(None, fam_ok, "two-dof").all_stable
    # the two-dof design stabilizes its own nominal plant, and names the unstable vertex
    assert sy.robust_stability(two_dof, fam_ok, "two-dof").all_stable
    with_k = sy.robust_stability(two_dof, fam_ok + fam_bad, "two-dof")
    assert with_k.vertices == 2 and bool(with_k.stable[0])
    res = sy.robust_stability(None, fam_ok + fam_bad, "two-dof")
    assert res.stable_vertices == 1 and res.worst_vertex == 1
    assert res.worst_real_part == pytest.approx(1.0)
    # ... but the prefilter can never stabilize it (feedforward only)
    pre = sy.robust_stability(results["prefilter", True], fam_bad, "prefilter")
    assert not pre.all_stable


def test_mu_bounds(results):
    r = results["two-dof", True]
    mu = sy.mu_analysis(r, omega=np.logspace(-2, 3, 40))
    # full block: the RS bound is sigma_max(N11), whose peak is 1/uncertainty_margin
    assert mu.rs_peak <= 1.0 / r.uncertainty_margin * (1 + 1e-6)
    assert mu.rs_peak > 0.5 / r.uncertainty_margin
    # mu <= sigma_max(D N D^-1) for the constant D of the synthesis <= verified scaled norm
    assert mu.rp_peak <= r.verified_norm * (1 + NORM_TOL)
    assert np.all(mu.rp >= mu.rs - 1e-9)
    diag = sy.mu_analysis(r, omega=np.logspace(-2, 3, 20), uncertainty="diagonal")
    full20 = sy.mu_analysis(r, omega=np.logspace(-2, 3, 20))
    assert np.all(diag.rs <= full20.rs * (1 + 1e-6))
    assert np.all(diag.rp <= full20.rp * (1 + 1e-3))


def test_worst_case_pole_search():
    # p -> plant with damping p; unstable for p < 0. Computed torque alone (K = None).
    def plant(p):
        g = control.ss(control.tf([1.0], [1, p[0], 1.0]))
        return control.append(g, g)

    res = sy.worst_case_pole(plant, None, "two-dof", [0.8], [(-0.3, 1.0)])
    assert res.start_max_real_pole == pytest.approx(-0.4)
    assert res.max_real_pole == pytest.approx(0.15, abs=1e-3)  # at p = -0.3
    assert res.p[0] == pytest.approx(-0.3, abs=1e-3)
    with pytest.raises(ParameterError):
        sy.worst_case_pole(plant, None, "two-dof", [2.0], [(-0.3, 1.0)])


def test_order_reduction_is_reverified(paper_problem):
    # Measured: 8 states per joint keep the norm below gamma; 4 do not (rejected, not returned).
    G0, W1, W2, w = paper_problem
    full = sy.synthesize(G0, W1, W2, w, "two-dof", dscale=False)
    red = sy.synthesize(G0, W1, W2, w, "two-dof", dscale=False, reduce_order=8)
    assert red.order <= 4 * 8 < full.order
    pole, norm = _independent_check(red)
    assert pole < 0 and norm <= red.gamma * (1 + NORM_TOL)
    with pytest.raises(VerificationError, match="reduce_order"):
        sy.synthesize(G0, W1, W2, w, "two-dof", dscale=False, reduce_order=4)


# --------------------------------------------------------------------------------------------
# Bad input
# --------------------------------------------------------------------------------------------


def test_unstable_weight_rejected():
    w = paper.paper_weights()
    with pytest.raises(ParameterError, match="not stable"):
        sy.PerformanceWeights(M=w.M, We=(((1.0,), (1.0, -1.0)), *w.We[1:]), Wu=w.Wu)
    with pytest.raises(ParameterError, match="not stable"):  # integrator: pole on the axis
        sy.PerformanceWeights(M=w.M, We=(((1.0,), (1.0, 0.0)), *w.We[1:]), Wu=w.Wu)


def test_improper_weight_rejected():
    w = paper.paper_weights()
    with pytest.raises(ParameterError, match="improper"):
        sy.PerformanceWeights(M=w.M, We=w.We, Wu=(((1.0, 2.0, 3.0, 4.0), (1.0, 2.0)), *w.Wu[1:]))


def test_unstable_g0_rejected(paper_problem):
    _, W1, W2, w = paper_problem
    G0 = [control.tf([1.0], [1.0, -1.0, 1.0])] * 4
    with pytest.raises(ParameterError, match="G0 of joint 1"):
        sy.synthesize(G0, W1, W2, w, "two-dof")


def test_rank_deficient_d12(paper_problem):
    G0, W1, W2, w = paper_problem
    bad = sy.PerformanceWeights(M=w.M, We=w.We, Wu=(control.tf([1.0], [1.0, 1.0]),) * 4)
    with pytest.raises(SynthesisError, match="D12"):
        sy.synthesize(G0, W1, W2, bad, "prefilter")


def test_rank_deficient_d21_two_dof_only(paper_problem):
    G0, W1, _, w = paper_problem
    W2 = [control.tf([0.5], [1.0, 2.0])] * 4  # strictly proper: measured q is noise-free
    with pytest.raises(SynthesisError, match="D21"):
        sy.synthesize(G0, W1, W2, w, "two-dof", dscale=False)
    r = sy.synthesize(G0, W1, W2, w, "prefilter", dscale=False)  # D21 = [0 1]: fine
    assert r.closed_loop_max_real_pole < 0


def test_generic_rank_checks():
    A = -np.eye(1)
    B = np.array([[1.0, 1.0]])
    C = np.array([[1.0], [1.0]])
    with pytest.raises(SynthesisError, match="D12"):
        hinf.hinfsyn((A, B, C, np.zeros((2, 2))), 1, 1)
    with pytest.raises(SynthesisError, match="D21"):
        hinf.hinfsyn((A, B, C, np.array([[0.0, 1.0], [0.0, 0.0]])), 1, 1)


def test_infeasible_problem(paper_problem):
    G0, W1, W2, w = paper_problem
    with pytest.raises(InfeasibleSynthesisError, match="gamma_max"):
        sy.synthesize(G0, W1, W2, w, "prefilter", dscale=False, gamma_max=100.0)
    P = sy.build_augmented_plant(G0[0], W1[0], W2[0], w.M[0], w.We[0], w.Wu[0], "prefilter")
    with pytest.raises(InfeasibleSynthesisError, match="requested gamma"):
        hinf.hinfsyn(P, 1, 1, gamma=150.0)  # below the floor ||We W2|| ~ 203


def test_verification_rejects_bad_solver_output(paper_problem, monkeypatch):
    # If sb10fd returned destabilizing controllers, hinfsyn must not return them.
    G0, W1, W2, w = paper_problem
    P = sy.build_augmented_plant(G0[0], W1[0], W2[0], w.M[0], w.We[0], w.Wu[0], "two-dof")
    real = hinf.slycot.sb10fd

    def fake(*args, **kwargs):
        Ak, Bk, Ck, Dk, rcond = real(*args, **kwargs)
        return Ak + 50.0 * np.eye(Ak.shape[0]), Bk, Ck, Dk, rcond

    monkeypatch.setattr(hinf.slycot, "sb10fd", fake)
    with pytest.raises((InfeasibleSynthesisError, VerificationError)):
        hinf.hinfsyn(P, 2, 1, gamma_max=1e4)


def test_bad_options(paper_problem):
    G0, W1, W2, w = paper_problem
    with pytest.raises(ParameterError, match="structure"):
        sy.synthesize(G0, W1, W2, w, "feedback")
    with pytest.raises(ParameterError, match="entries"):
        sy.synthesize(G0[:3], W1, W2, w, "two-dof")
    with pytest.raises(ParameterError, match="uncertainty"):
        sy.synthesize(G0, W1, W2, w, "two-dof", uncertainty="real")
    # a misspelt option is named, with the fields that exist; a settings object of another
    # kind is refused; the same for the solver
    with pytest.raises(ParameterError, match=r"unknown synthesis option\(s\) dscal;.*dscale"):
        sy.synthesize(G0, W1, W2, w, "two-dof", dscal=False)
    with pytest.raises(ParameterError, match="settings must be a SynthesisSettings"):
        sy.synthesize(G0, W1, W2, w, "two-dof", settings=hinf.HinfSettings())
    with pytest.raises(ParameterError, match=r"unknown hinfsyn option\(s\) gamma_tole"):
        hinf.hinfsyn(control.ss(-1, 1, 1, 0), 1, 1, gamma_tole=0.1)
    s = sy.SynthesisSettings(dscale=False, gamma_tol=0.05)
    assert hinf.settings_with(sy.SynthesisSettings, s, {"dscale": True}, "x") == replace(
        s, dscale=True
    )


def test_weights_from_coefficients_match_paper():
    w = paper.paper_weights()
    coeffs = w.coefficients()
    assert len(coeffs["We"]) == 4
    again = sy.PerformanceWeights(M=coeffs["M"], We=coeffs["We"], Wu=coeffs["Wu"])
    for a, b in zip(again.Wu, w.Wu, strict=True):
        assert np.allclose(a.num[0][0], b.num[0][0]) and np.allclose(a.den[0][0], b.den[0][0])


# --------------------------------------------------------------------------------------------
# Beyond the paper: the disturbance channel
# --------------------------------------------------------------------------------------------


def test_disturbance_channel_keeps_low_frequency_sensitivity_small():
    """Without a DC disturbance in the problem, the two-dof feedback is free to amplify one.

    Joint 3 of the paper's problem (printed weights, G0 = M): the plain design's sensitivity
    1/|1 - G0 Kq| at DC is far above 1; with a disturbance path b/(s^2 + 3.2 s + 4) of the
    size of the SR 60's gravity mismatch (b = 1.962 m/s^2) it must be small, at a modest cost
    in gamma, and the result must still be verified.
    """
    import control

    from scara_robust import synthesis
    from scara_robust.cases import sr60 as paper

    W1, W2 = paper.paper_cover_weights()
    G0 = [control.tf(*m) for m in paper.paper_M()]
    weights = paper.paper_weights()
    dist = [control.tf([b], [1.0, 3.2, 4.0]) for b in (0.5, 0.5, 1.962, 0.5)]
    plain = synthesis.synthesize(G0, W1, W2, weights, "two-dof", dscale=False)
    with_d = synthesis.synthesize(G0, W1, W2, weights, "two-dof", dscale=False, disturbance=dist)
    assert with_d.verified_norm <= with_d.gamma * (1 + with_d.verify_tol)
    assert with_d.closed_loop_max_real_pole < 0
    assert "wdist3" in with_d.plant.input_labels

    def s_dc(res, j):
        Kq = res.per_joint[j].K[0, 1]
        return 1.0 / abs(1.0 - (G0[j] * Kq)(1e-6j))

    assert s_dc(plain, 2) > 5.0
    assert s_dc(with_d, 2) < 0.05
    assert with_d.gamma < 1.5 * plain.gamma
    mu = synthesis.mu_analysis(with_d)
    assert mu.rp_peak <= with_d.verified_norm * 1.01
