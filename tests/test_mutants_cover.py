"""Mutation tests of the cover check: σ̄ bounds, the check's fields, the grid, the errors.

References: ``numpy.linalg.svd`` for σ̄, python-control's own evaluation ``W(jω)`` and
``G(jω)`` for magnitudes and errors, and check grids counted by hand.
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from scara_robust import cover as cv
from scara_robust.cover.check import (
    Ratios,
    check_cover,
    cover_ratios,
    coverage,
    coverage_of_ratios,
    covered_points,
    default_check_omega,
)
from scara_robust.cover.magnitudes import coeff_magnitudes, tf_eval, tf_magnitudes
from scara_robust.cover.sigma import SigmaMax, sigma_max
from scara_robust.errors import CoverError, ParameterError


def _stack(shape, scale, seed):
    rng = np.random.default_rng(seed)
    return scale * (rng.normal(size=shape) + 1j * rng.normal(size=shape))


@pytest.mark.parametrize("pm", [(1, 1), (1, 3), (3, 1), (2, 2), (2, 3), (3, 2), (4, 4)])
def test_sigma_max_is_exact_where_it_decides_and_an_upper_bound_elsewhere(pm):
    # values around 1, where the bounds straddle it
    Z = _stack((7, 9, *pm), 1.2 / (math.sqrt(pm[0]) + math.sqrt(pm[1])), sum(pm))
    true = np.linalg.svd(Z, compute_uv=False)[..., 0]
    assert (true > 1).any() and (true <= 1).any()
    got = sigma_max(Z)
    assert got.shape == (7, 9)
    assert np.all(got >= true * (1 - 1e-12))
    np.testing.assert_array_equal(got <= 1.0, true <= 1.0)  # the decision is exact
    # the bound is the trace or the largest absolute row sum of the Gram matrix
    X = Z if pm[1] <= pm[0] else np.swapaxes(Z, -1, -2)
    G = np.conj(np.swapaxes(X, -1, -2)) @ X
    ub = np.sqrt(np.minimum(np.trace(G, axis1=-2, axis2=-1).real, np.abs(G).sum(-1).max(-1)))
    inexact = np.abs(got - true) > 1e-9 * true
    np.testing.assert_allclose(got[inexact], ub[inexact], rtol=1e-12)
    if min(pm) == 1:
        np.testing.assert_allclose(got, true, rtol=1e-12)
    for axis in (0, 1):
        per = sigma_max(Z, group_axis=axis)
        np.testing.assert_allclose(per.max(axis=axis), true.max(axis=axis), rtol=1e-12)
    s = SigmaMax(Z).exact_maxima(None)
    assert s.values.max() == pytest.approx(true.max(), rel=1e-12)


def test_sigma_max_of_small_matrices_far_from_one():
    Z = _stack((5, 2, 2), 1e-3, 1)  # all covered: bounds only
    got = sigma_max(Z)
    true = np.linalg.svd(Z, compute_uv=False)[..., 0]
    assert np.all(got >= true) and np.all(got < 1)
    Z = _stack((5, 2, 2), 1e3, 2)  # none covered
    got = sigma_max(Z)
    true = np.linalg.svd(Z, compute_uv=False)[..., 0]
    assert np.all(got >= true * (1 - 1e-12)) and np.all(got > 1)
    np.testing.assert_allclose(sigma_max(Z, group_axis=0).max(), true.max(), rtol=1e-12)


def test_covered_points_boundary():
    r = np.array([1.0, 1.0 + 1e-9, 1.0 + 2e-9, 0.5, math.inf])
    np.testing.assert_array_equal(covered_points(r, 1e-9), [True, True, False, True, False])
    np.testing.assert_array_equal(covered_points(r, 0.0), [True, False, False, True, False])


def test_coverage_of_ratios_fields():
    omega = np.array([0.0, 1.0, 10.0, 100.0])
    ratio = np.array([[0.2, 0.9, 1.2, 0.3], [0.4, 1.0, 0.5, 0.7], [0.1, 0.3, 0.2, 0.8]])
    chk = coverage_of_ratios(ratio, omega, 0.0)
    assert chk.covered_fraction == 11 / 12 and not chk.covered
    assert chk.max_ratio == 1.2 and chk.worst_vertex == 0 and chk.worst_omega == 10.0
    assert chk.n_points == 12
    assert chk.dc_max_ratio == 0.4 and chk.hf_max_ratio == 0.8
    np.testing.assert_array_equal(chk.ratio_per_omega, [0.4, 1.0, 1.2, 0.8])
    np.testing.assert_array_equal(chk.omega, omega)
    no_dc = coverage_of_ratios(ratio[:, 1:], omega[1:], 0.5)
    assert math.isnan(no_dc.dc_max_ratio) and no_dc.hf_max_ratio == 0.8
    assert no_dc.covered_fraction == 1.0 and no_dc.covered
    assert (no_dc.worst_vertex, no_dc.worst_omega) == (0, 10.0)


def test_default_check_grid_counted_by_hand():
    fit = np.geomspace(0.1, 100.0, 31)  # 10 points per decade over 3 decades
    w = default_check_omega(fit)
    # 4 x 10 = 40 per decade over 1e-3 .. 1e3 (6 decades): 241 points
    np.testing.assert_allclose(w, np.geomspace(1e-3, 1e3, 241), rtol=1e-12)
    w = default_check_omega(np.r_[0.0, fit], density=1, extend_decades=2.0)
    # max(20, 10) = 20 per decade over min(1e-3, 1e-3) .. max(1e3, 1e4): 7 decades, 141 points
    np.testing.assert_allclose(w, np.geomspace(1e-3, 1e4, 141), rtol=1e-12)
    w = default_check_omega(np.array([5e-4, 5e3]), lower=1.0, upper=10.0, extend_decades=0.5)
    lo, hi = 5e-4 / 10**0.5, 5e3 * 10**0.5
    assert w[0] == pytest.approx(lo) and w[-1] == pytest.approx(hi)
    assert w.size == math.ceil(20 * math.log10(hi / lo)) + 1
    w = default_check_omega(np.array([2.0]), lower=1.0, upper=100.0)  # one point: 20 per decade
    assert w[0] == pytest.approx(0.2) and w[-1] == pytest.approx(100.0)
    assert w.size == math.ceil(20 * math.log10(500.0)) + 1
    with pytest.raises(ParameterError, match="check density must be >= 1, got 0"):
        default_check_omega(fit, density=0)


def test_magnitudes_equal_python_controls_evaluation():
    ws = [
        control.tf([2.0, 1.0], [1.0, 10.0]),
        control.tf([1.0], [0.5, 1.0]),
        control.tf([3.0], [1.0]),
    ]
    omega = np.array([0.0, 0.3, 4.0, 250.0])
    m = tf_magnitudes(ws, omega)
    assert m.shape == (4, 3)
    for k, w in enumerate(ws):
        np.testing.assert_allclose(m[:, k], [abs(w(1j * x)) for x in omega], rtol=1e-12)
    np.testing.assert_allclose(
        tf_eval(np.array([1.0, 0.0]), np.array([1.0, 1.0]), np.array([2.0])), [2j / (2j + 1)]
    )
    c = coeff_magnitudes([((1.0, 1.0), (1.0, 2.0))], np.array([0.0, 1.0]))
    np.testing.assert_allclose(c[:, 0], [0.5, abs((1j + 1) / (1j + 2))])


def test_ratios_with_zero_weights():
    omega = np.array([1.0, 2.0])
    E = np.zeros((2, 2, 1, 1), complex)
    E[0, :, 0, 0] = 0.5
    one = [control.tf([1.0], [1.0])]
    zero = [control.tf([0.0], [1.0])]
    r = cover_ratios(zero, one, E, omega)
    np.testing.assert_array_equal(r, [[np.inf, np.inf], [0.0, 0.0]])  # 0/0 is covered
    assert Ratios(zero, one, E, omega).overall().tolist() == r.tolist()
    r = cover_ratios(one, [control.tf([2.0], [1.0])], E, omega)
    np.testing.assert_allclose(r, [[0.25, 0.25], [0.0, 0.0]])
    # a zero weight on one entry of a 2x2 cover, the error there zero: finite ratios
    E2 = np.zeros((1, 2, 2, 2), complex)
    E2[0, :, 0, 0] = 0.5
    E2[0, :, 1, 0] = 0.25
    w1 = [control.tf([1.0], [1.0]), control.tf([0.0], [1.0])]
    w2 = [control.tf([1.0], [1.0]), control.tf([1.0], [1.0])]
    r = cover_ratios(w1, w2, E2, omega)
    np.testing.assert_allclose(r, [[math.hypot(0.5, 0.25)] * 2], rtol=1e-12)
    chk = coverage(w1, w2, E2, omega, 0.0)
    assert chk.covered and chk.max_ratio == pytest.approx(math.hypot(0.5, 0.25))


def _ss(A, B, C, D):
    return control.ss(
        np.array(A, float), np.array(B, float), np.array(C, float), np.array(D, float)
    )


def test_relative_errors_of_each_kind_from_the_definition():
    G0 = _ss(
        [[-1.0, 0.3], [0.0, -2.0]],
        [[1.0, 0.0], [0.2, 1.0]],
        [[1.0, 0.0], [0.5, 1.0]],
        [[1.0, 0.2], [0.0, 0.8]],
    )
    G1 = _ss(
        [[-1.3, 0.3], [0.1, -2.0]],
        [[1.0, 0.1], [0.2, 1.0]],
        [[1.0, 0.0], [0.5, 1.0]],
        [[1.0, 0.2], [0.0, 0.8]],
    )
    omega = np.array([0.0, 0.5, 3.0])
    for kind in ("output", "input", "additive"):
        E = cv.relative_errors(G0, [G1, G0], omega, kind)
        assert E.shape == (2, 3, 2, 2)
        np.testing.assert_allclose(E[1], 0.0, atol=1e-14)
        for f, w in enumerate(omega):
            g0, g1 = G0(1j * w), G1(1j * w)
            ref = {
                "output": (g1 - g0) @ np.linalg.inv(g0),
                "input": np.linalg.inv(g0) @ (g1 - g0),
                "additive": g1 - g0,
            }[kind]
            np.testing.assert_allclose(E[0, f], ref, rtol=1e-10, atol=1e-14)
    wide = _ss([[-1.0]], [[1.0, 1.0]], [[1.0]], [[0.0, 0.0]])
    assert cv.relative_errors(wide, [wide], omega, "additive").shape == (1, 3, 1, 2)
    with pytest.raises(CoverError, match="G0 is 1x2; multiplicative covers need a square nominal"):
        cv.relative_errors(wide, [wide], omega, "output")
    with pytest.raises(CoverError, match="family member 1 is 1x2 but G0 is 2x2"):
        cv.relative_errors(G0, [G1, wide], omega)


def test_check_cover_refuses_a_cover_of_another_size():
    G0 = _ss([[-1.0]], [[1.0]], [[1.0]], [[1.0]])
    fam = [_ss([[-1.2]], [[1.0]], [[1.0]], [[1.0]])]
    cover = cv.fit_cover(G0, fam)
    assert check_cover(cover, G0, fam).covered
    big = _ss(-np.eye(2), np.eye(2), np.eye(2), np.eye(2))
    with pytest.raises(
        CoverError, match="the family's errors are 2x2 but the cover has 1 W2 and 1 W1 entries"
    ):
        check_cover(cover, big, [big])
    # the default grid is the cover's check grid; a tolerance lets a slightly shrunk cover pass
    c2 = check_cover(cover, G0, fam, omega=cover.check.omega)
    assert c2.max_ratio == cover.check.max_ratio


def test_bounds_are_returned_where_they_already_decide():
    Z = _stack((6, 8, 3, 3), 0.35, 21)
    got = sigma_max(Z)
    G = np.conj(np.swapaxes(Z, -1, -2)) @ Z
    lower = np.sqrt(np.diagonal(G, axis1=-2, axis2=-1).real.max(-1))
    upper = np.sqrt(np.minimum(np.trace(G, axis1=-2, axis2=-1).real, np.abs(G).sum(-1).max(-1)))
    decided = (lower > 1.0) | (upper <= 1.0)
    assert decided.sum() > 5 and (lower > 1.0).sum() > 2
    np.testing.assert_allclose(got[decided], upper[decided], rtol=1e-12)


def test_sigma_max_of_single_frequency_and_three_axis_stacks():
    for shape in [(5, 1, 2, 2), (1, 4, 3, 2), (6, 2, 3)]:
        Z = _stack(shape, 0.5, len(shape))
        true = np.linalg.svd(Z, compute_uv=False)[..., 0]
        got = sigma_max(Z)
        np.testing.assert_array_equal(got <= 1.0, true <= 1.0)
        assert np.all(got >= true * (1 - 1e-12))
        np.testing.assert_allclose(
            sigma_max(Z, group_axis=0).max(axis=0), true.max(axis=0), rtol=1e-12
        )


def test_short_fit_grids_get_their_own_density():
    fit = np.geomspace(1.0, 2.0, 11)  # 10 intervals over 0.301 decades: 133 per decade x 4
    w = default_check_omega(fit, density=1, lower=1.0, upper=2.0, extend_decades=0.0)
    assert w.size == math.ceil(10 / math.log10(2.0) * math.log10(2.0)) + 1 == 11
    w = default_check_omega(
        np.array([1.0, 1.1]), density=1, lower=1.0, upper=10.0, extend_decades=0.0
    )
    per_decade = 1 / math.log10(1.1)  # 24.2 > 20
    assert w.size == math.ceil(per_decade * 1.0) + 1


def test_check_fields_are_floats_for_an_integer_grid():
    chk = coverage_of_ratios(np.array([[0.5, 0.25]]), np.array([0, 3]), 0.0)
    assert chk.omega.dtype == np.float64 and chk.worst_omega == 0.0 and chk.dc_max_ratio == 0.5


def test_zero_weights_with_non_unit_weights_elsewhere():
    omega = np.array([1.0, 2.0])
    w1 = [control.tf([1.0], [1.0]), control.tf([0.0], [1.0])]
    w2 = [control.tf([2.0], [1.0]), control.tf([4.0], [1.0])]
    E = np.zeros((2, 2, 2, 2), complex)
    E[:, :, 0, 0] = 0.5
    E[:, :, 1, 0] = 0.25
    E[1, :, 1, 1] = 0.1  # an error where the weight is zero: not coverable
    r = cover_ratios(w1, w2, E, omega)
    np.testing.assert_allclose(r[0], math.hypot(0.25, 0.0625), rtol=1e-12)
    assert np.all(r[1] == np.inf)
    chk = coverage(w1, w2, E, omega, 0.0)
    assert chk.covered_fraction == 0.5 and chk.max_ratio == math.inf and chk.worst_vertex == 1


def test_zero_weight_with_a_three_by_three_error_keeps_the_maxima_exact():
    omega = np.array([1.0, 2.0, 3.0])
    ones = [control.tf([1.0], [1.0])] * 3
    w1 = [*ones[:2], control.tf([0.0], [1.0])]
    E = _stack((5, 3, 3, 3), 0.2, 8)
    E[..., 2] = 0.0  # nothing where W1 is zero
    ratio = cover_ratios(w1, ones, E, omega)
    true = np.linalg.svd(E[..., :2], compute_uv=False)[..., 0]
    np.testing.assert_allclose(ratio.max(axis=0), true.max(axis=0), rtol=1e-12)


def test_check_cover_passes_the_conditioning_limit_and_checks_both_sizes():
    G0 = _ss([[-1.0, 0.0], [0.0, -1.0]], np.eye(2), np.eye(2), [[1.0, 0.0], [0.0, 0.3]])
    fam = [_ss([[-1.2, 0.0], [0.0, -1.0]], np.eye(2), np.eye(2), [[1.0, 0.0], [0.0, 0.3]])]
    cover = cv.fit_cover(G0, fam)
    check_cover(cover, G0, fam)
    with pytest.raises(CoverError, match=r"reciprocal condition .* < 0.9"):
        check_cover(cover, G0, fam, g0_rcond_min=0.9)
    # one side of the cover of the wrong size
    import dataclasses

    lop = dataclasses.replace(cover, W1=cover.W1[:1])
    with pytest.raises(CoverError, match="but the cover has 2 W2 and 1 W1 entries"):
        check_cover(lop, G0, fam)
    lop = dataclasses.replace(cover, W2=cover.W2[:1])
    with pytest.raises(CoverError, match="but the cover has 1 W2 and 2 W1 entries"):
        check_cover(lop, G0, fam)


def test_non_square_additive_cover_is_checked():
    rng = np.random.default_rng(0)
    A = np.diag([-1.0, -2.0, -5.0])
    B, C = rng.normal(size=(3, 3)), rng.normal(size=(1, 3))
    G0 = control.ss(A, B, C, np.zeros((1, 3)))
    fam = [control.ss(A, B * (1 + 0.2 * rng.normal(size=B.shape)), C, 0 * G0.D) for _ in range(3)]
    res = cv.fit_cover(G0, fam, kind="additive")
    assert len(res.W2) == 1 and len(res.W1) == 3
    assert check_cover(res, G0, fam).covered


def test_relative_errors_name_the_bad_input_and_its_frequency():
    G0 = _ss([[-1.0]], [[1.0]], [[1.0]], [[1.0]])
    with pytest.raises(CoverError, match=r"^G0\[0\] is not a state-space system"):
        cv.relative_errors("plant", [G0], np.array([1.0]))  # type: ignore[arg-type]
    with pytest.raises(CoverError, match=r"^family\[1\] is not a state-space system"):
        cv.relative_errors(G0, [G0, "x"], np.array([1.0]))  # type: ignore[list-item]
    integrator = _ss([[0.0]], [[1.0]], [[1.0]], [[1.0]])
    with pytest.raises(
        CoverError, match="family member 0 has a pole on the imaginary axis at omega = 0 rad/s"
    ):
        cv.relative_errors(G0, [integrator], np.array([0.0, 1.0]))
    with pytest.raises(CoverError, match="G0 has a pole on the imaginary axis at omega = 0 rad/s"):
        cv.relative_errors(integrator, [G0], np.array([0.0, 1.0]))
    derivative = _ss([[-1.0]], [[1.0]], [[-1.0]], [[1.0]])  # s / (s + 1): zero at s = 0
    with pytest.raises(CoverError, match=r"G0\(jω\) is singular .* at omega = 0 rad/s"):
        cv.relative_errors(derivative, [G0], np.array([0.0, 1.0]))
