"""The cover checked against references that share no code with the package.

* The ratio ``σ̄(W2⁻¹ E_i W1⁻¹)`` recomputed here from python-control frequency responses and
  ``numpy.linalg.svd``, on a coupled, non-symmetric 2x2 family.
* Between the grid points: the H∞ norm of ``W2⁻¹ (G_i − G0) G0⁻¹ W1⁻¹`` (python-control's
  ``norm``, SLICOT ``ab13dd``), built as a state-space system here.
* The roles of ``W1`` (input side of ``Δ``) and ``W2`` (output side) pinned by families built
  from the definition of the uncertain set, ``G = (I + W2 Δ W1) G0`` etc.
* The tolerance pinned at 1: cases whose true ratio lies between 1.01 and 1.05.
"""

from __future__ import annotations

import dataclasses
import re

import control
import numpy as np
import pytest

from scara_robust import cover as cv
from scara_robust.cover import CoverCheck, CoverResult, CoverSettings

# ------------------------------------------------------------------------------------------
# A coupled, non-symmetric family: G0 biproper with zeros at -2.29, -3.58, -4.28 (so that
# G0^-1 is stable), members with random perturbations of A and B. Its relative errors have
# off-diagonal entries as large as the diagonal ones (|E(j)| ~ [[0.02, 0.11], [0.10, 0.09]]).
# ------------------------------------------------------------------------------------------

A0 = np.array([[-1.0, 0.6, 0.0], [-0.4, -2.0, 0.5], [0.3, 0.0, -4.0]])
B0 = np.array([[1.0, 0.2], [0.0, 1.0], [0.5, -0.3]])
C0 = np.array([[1.0, 0.0, 0.4], [0.2, 1.0, 0.0]])
D0 = np.array([[1.0, 0.1], [-0.2, 0.5]])


def coupled_family(n: int = 12, seed: int = 4) -> tuple[control.StateSpace, list]:
    rng = np.random.default_rng(seed)
    G0 = control.ss(A0, B0, C0, D0)
    fam = [
        control.ss(A0 + 0.3 * rng.normal(size=(3, 3)), B0 + 0.2 * rng.normal(size=(3, 2)), C0, D0)
        for _ in range(n)
    ]
    return G0, fam


@pytest.fixture(scope="module")
def coupled() -> tuple[control.StateSpace, list, CoverResult]:
    G0, fam = coupled_family()
    return G0, fam, cv.fit_cover(G0, fam)


def _response(sys: control.LTI, omega: np.ndarray) -> np.ndarray:
    """``(F, ny, nu)`` from python-control's own frequency response."""
    resp = control.frequency_response(sys, omega, squeeze=False)
    return np.moveaxis(np.asarray(resp.complex), -1, 0)


def _weights(ws: tuple[control.TransferFunction, ...], omega: np.ndarray) -> np.ndarray:
    return np.stack([_response(w, omega)[:, 0, 0] for w in ws], axis=1)  # (F, n)


def independent_ratios(
    G0: control.StateSpace, fam: list, cover: CoverResult, omega: np.ndarray
) -> np.ndarray:
    """``σ̄(W2⁻¹ E_i W1⁻¹)`` ``(V, F)`` from the definition, for an output multiplicative cover."""
    G0w = _response(G0, omega)
    G0inv = np.linalg.inv(G0w)
    w1, w2 = _weights(cover.W1, omega), _weights(cover.W2, omega)
    out = np.empty((len(fam), omega.size))
    for i, g in enumerate(fam):
        E = (_response(g, omega) - G0w) @ G0inv  # (G - G0) G0^-1
        Z = E / w2[:, :, None] / w1[:, None, :]  # diag(1/w2) E diag(1/w1)
        out[i] = np.linalg.svd(Z, compute_uv=False)[:, 0]
    return out


def _inverse(sys: control.StateSpace) -> control.StateSpace:
    """The inverse of a biproper system: ``(A − B D⁻¹ C, B D⁻¹, −D⁻¹ C, D⁻¹)``."""
    Di = np.linalg.inv(np.asarray(sys.D))
    A, B, C = (np.asarray(M) for M in (sys.A, sys.B, sys.C))
    return control.ss(A - B @ Di @ C, B @ Di, -Di @ C, Di)


def _gain(M: np.ndarray) -> control.StateSpace:
    """A static gain as a state-space system without states."""
    p, m = M.shape
    return control.ss(np.zeros((0, 0)), np.zeros((0, m)), np.zeros((p, 0)), M)


def _diag(ws: tuple[control.TransferFunction, ...]) -> control.StateSpace:
    return control.append(*[control.ss(w) for w in ws])


def _cover(W1: list, W2: list, kind: str, omega: np.ndarray) -> CoverResult:
    """A cover with given weights (the other fields are placeholders)."""
    n = np.zeros(omega.size)
    chk = CoverCheck(1.0, 0.0, 0, 0.0, 0, float("nan"), float("nan"), omega, n)
    return CoverResult(
        kind=kind,
        W1=tuple(W1),
        W2=tuple(W2),
        omega_fit=omega,
        bound_fit=(np.ones((omega.size, len(W1))), np.ones((omega.size, len(W2)))),
        covered_fraction=1.0,
        max_ratio=0.0,
        check=chk,
        validation=None,
        conservatism_db=float("nan"),
        conservatism_db_per_entry=(),
        slack_db=float("nan"),
        order=1,
        margin=1.0,
        refits=0,
        refit_log=(),
    )


# ------------------------------------------------------------------------------------------
# The ratio, recomputed
# ------------------------------------------------------------------------------------------


def test_check_equals_the_ratio_recomputed_from_python_control(coupled) -> None:
    G0, fam, res = coupled
    omega = res.check.omega  # includes DC and the high-frequency point
    ratio = independent_ratios(G0, fam, res, omega)
    assert np.allclose(res.check.ratio_per_omega, ratio.max(axis=0), rtol=1e-9, atol=1e-14)
    assert res.max_ratio == pytest.approx(ratio.max(), rel=1e-9)
    assert res.covered_fraction == np.mean(ratio <= 1.0) == 1.0
    # the family is coupled and non-symmetric: the full matrix matters, not only its diagonal
    E = cv.relative_errors(G0, fam, np.array([1.0]))[:, 0]
    assert np.max(np.abs(E[:, 0, 1] - E[:, 1, 0])) > 0.05
    assert np.max(np.abs(E[:, 0, 1])) > np.max(np.abs(E[:, 0, 0]))


def test_check_cover_on_new_members_equals_the_recomputed_ratio(coupled) -> None:
    G0, _, res = coupled
    _, others = coupled_family(n=6, seed=11)  # not fitted: some may lie outside
    omega = np.geomspace(1e-3, 1e4, 97)
    chk = cv.check_cover(res, G0, others, omega)
    ratio = independent_ratios(G0, others, res, omega)
    assert np.allclose(chk.ratio_per_omega, ratio.max(axis=0), rtol=1e-9)
    assert chk.covered_fraction == pytest.approx(np.mean(ratio <= 1.0 + 1e-9))
    worst = np.unravel_index(np.argmax(ratio), ratio.shape)
    assert (chk.worst_vertex, chk.worst_omega) == (worst[0], omega[worst[1]])


def test_cover_holds_between_the_grid_points(coupled) -> None:
    # H-infinity norm of W2^-1 (G_i - G0) G0^-1 W1^-1, a continuous-frequency supremum: it is
    # at least the grid maximum (a sanity check of both) and at most 1 (the cover holds)
    G0, fam, res = coupled
    left, right = _inverse(_diag(res.W2)), _inverse(G0) * _inverse(_diag(res.W1))
    grid = independent_ratios(G0, fam, res, res.check.omega).max(axis=1)
    for g, on_grid in zip(fam, grid, strict=True):
        hinf = float(control.norm(left * (g - G0) * right, p="inf", tol=1e-10))
        assert hinf >= on_grid * (1 - 1e-6)
        assert hinf <= 1.0 + 1e-6


# ------------------------------------------------------------------------------------------
# The tolerance is 1
# ------------------------------------------------------------------------------------------


def test_a_ratio_of_1_03_is_not_covered(coupled) -> None:
    G0, fam, res = coupled
    omega = res.check.omega
    true_max = independent_ratios(G0, fam, res, omega).max()
    c = 1.03 / true_max  # shrink W1 so that the true largest ratio is 1.03
    shrunk = dataclasses.replace(res, W1=tuple(w / c for w in res.W1))
    ratio = independent_ratios(G0, fam, shrunk, omega)
    assert ratio.max() == pytest.approx(1.03, rel=1e-9)
    chk = cv.check_cover(shrunk, G0, fam)
    assert not chk.covered
    assert chk.max_ratio == pytest.approx(1.03, rel=1e-9)
    assert chk.covered_fraction == pytest.approx(np.mean(ratio <= 1.0))
    assert chk.covered_fraction < 1.0


def test_fit_never_returns_a_ratio_between_1_and_1_05() -> None:
    # A coarse fit grid and no margin: the first fit exceeds 1 by 3.8 % between its points.
    # With no refit allowed the weights must be scaled up until the check grid is covered.
    G0, fam = coupled_family()
    res = cv.fit_cover(
        G0,
        fam,
        omega=np.geomspace(1e-2, 1e2, 10),
        settings=CoverSettings(margin=1.0, max_refits=0),
    )
    assert len(res.refit_log) == 1
    first = float(re.search(r"sqrt of max ratio ([0-9.]+)", res.refit_log[0]).group(1))
    assert 1.01 < first < 1.05
    ratio = independent_ratios(G0, fam, res, res.check.omega)
    assert ratio.max() <= 1.0
    assert res.max_ratio == pytest.approx(ratio.max(), rel=1e-9)
    # and the refit loop, when allowed, repairs it the same way: covered, with a refit
    refit = cv.fit_cover(
        G0, fam, omega=np.geomspace(1e-2, 1e2, 10), settings=CoverSettings(margin=1.0)
    )
    assert refit.refits >= 1
    assert independent_ratios(G0, fam, refit, refit.check.omega).max() <= 1.0


# ------------------------------------------------------------------------------------------
# The roles of W1 and W2
# ------------------------------------------------------------------------------------------

# Weights whose swap changes every ratio, and perturbations with ||Δ|| <= 1, the first of them
# of norm exactly 1 and non-symmetric (it couples input 1 into output 0)
W1_ROLE = [control.tf([1.0, 2.0], [1.0, 1.0]), control.tf([4.0], [1.0])]
W2_ROLE = [control.tf([3.0], [1.0]), control.tf([0.5, 0.5], [1.0, 3.0])]
DELTAS = [np.array([[0.0, 1.0], [0.0, 0.0]]), 0.5 * np.array([[0.3, 0.0], [1.0, -0.2]])]


def _members(kind: str) -> tuple[control.StateSpace, list]:
    G0 = control.ss(A0, B0, C0, D0)
    W1, W2 = _diag(tuple(W1_ROLE)), _diag(tuple(W2_ROLE))
    pert = [W2 * _gain(Delta) * W1 for Delta in DELTAS]  # W2 Δ W1
    eye = _gain(np.eye(2))
    if kind == "output":  # (I + W2 Δ W1) G0
        return G0, [(eye + p) * G0 for p in pert]
    if kind == "input":  # G0 (I + W2 Δ W1)
        return G0, [G0 * (eye + p) for p in pert]
    return G0, [G0 + p for p in pert]  # G0 + W2 Δ W1


@pytest.mark.parametrize("kind", ["output", "input", "additive"])
def test_w2_is_the_output_side_and_w1_the_input_side(kind: str) -> None:
    G0, fam = _members(kind)
    omega = np.geomspace(1e-2, 1e3, 31)
    chk = cv.check_cover(_cover(W1_ROLE, W2_ROLE, kind, omega), G0, fam, omega)
    # W2^-1 (W2 Δ W1) W1^-1 = Δ: the first member sits on the boundary at every frequency
    assert np.allclose(chk.ratio_per_omega, 1.0, rtol=1e-9)
    assert chk.covered_fraction == 1.0
    assert chk.worst_vertex == 0
    swapped = cv.check_cover(_cover(W2_ROLE, W1_ROLE, kind, omega), G0, fam, omega)
    assert swapped.max_ratio > 2.0 and swapped.covered_fraction < 1.0


def test_optimum_puts_w2_on_the_rows_and_w1_on_the_columns() -> None:
    # E = e0 e1^T: row 0, column 1. The optimum is X2[0] = X1[1] = 1, the other entries ~0
    E = np.zeros((1, 1, 2, 2), dtype=complex)
    E[0, 0, 0, 1] = 1.0
    opt = cv.optimal_scalings(E)
    assert opt.w2[0, 0] == pytest.approx(1.0, rel=1e-3)
    assert opt.w1[0, 1] == pytest.approx(1.0, rel=1e-3)
    assert opt.w2[0, 1] < 1e-2 and opt.w1[0, 0] < 1e-2
    # one-sided with W2 fixed: X1[1] = |E01|^2 / X2[0]
    one = cv.optimal_scalings(E, w2_fixed=np.array([[2.0, 1.0]]))
    assert one.w1[0, 1] == pytest.approx(0.5, rel=1e-3)
    assert np.array_equal(one.w2, [[2.0, 1.0]])
