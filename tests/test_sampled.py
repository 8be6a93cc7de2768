"""The sampled loop: ZOH plant, discretized compensator, optional delay, largest stable period."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import cont2discrete

from scara_robust.cases import sr60 as paper
from scara_robust.errors import ParameterError
from scara_robust.model.ctc import ComputedTorque, TorqueJacobians
from scara_robust.model.structure import Compensator, coerce_compensator
from scara_robust.realtime import sampled as sp
from scara_robust.synthesis import margins as mg
from scara_robust.synthesis.reduction import reduce_compensator


def _pd_loop(kp: float, kd: float) -> mg.TorqueLoop:
    """Unit mass ``q̈ = tau`` under ``tau = kp (y_r − q) − kd q̇``."""
    jac = TorqueJacobians(
        tau=np.zeros(1), dq=np.array([[-kp]]), dqd=np.array([[-kd]]), dyr=np.array([[kp]])
    )
    A = np.array([[0.0, 1.0], [-kp, -kd]])
    B = np.array([[0.0], [kp]])
    return mg.TorqueLoop.from_closed_loop(A, B, jac, Compensator.without(1))


@pytest.mark.parametrize(("kp", "kd"), [(4.0, 3.2), (100.0, 4.0)])
def test_sampled_pd_loop_matches_jurys_test(kp, kd):
    """ZOH of the double integrator, ``Φ = [[1, T], [0, 1]]``, ``Γ = [T²/2, T]``: the closed loop
    ``z² − (2 − kp T²/2 − kd T) z + (1 − kd T + kp T²/2)`` is stable (Jury) for
    ``T < min(2 / kd, 2 kd / kp)``."""
    loop = _pd_loop(kp, kd)
    expected = min(2 / kd, 2 * kd / kp)
    res = sp.largest_stable_dt(
        [loop], Compensator.without(1), sp.SampledSettings(delay=False, bisect_steps=40)
    )
    assert res.dt == pytest.approx(expected, rel=1e-6)
    assert res.first_unstable_dt == pytest.approx(expected, rel=1e-6)
    # the characteristic polynomial itself at one period
    T = 0.5 * expected
    A = sp.sampled_closed_loop(loop, sp.discretize(Compensator.without(1), T))
    poly = np.poly(A)
    np.testing.assert_allclose(
        poly, [1.0, -(2 - kp * T**2 / 2 - kd * T), 1 - kd * T + kp * T**2 / 2], atol=1e-12
    )


def test_one_sample_delay_shortens_the_period():
    """With the torque applied one period late the loop has a third pole:
    ``z (z² − 2z + 1) + (kp T²/2 + kd T) z + (kp T²/2 − kd T) = 0``, checked against the
    characteristic polynomial; the stable range shrinks."""
    kp, kd = 4.0, 3.2
    loop = _pd_loop(kp, kd)
    T = 0.1
    A = sp.sampled_closed_loop(loop, sp.discretize(Compensator.without(1), T), delay=True)
    a, b = kp * T**2 / 2, kd * T
    np.testing.assert_allclose(np.poly(A), [1.0, -2.0, 1.0 + a + b, a - b], atol=1e-12)
    fast = sp.largest_stable_dt([loop], Compensator.without(1), sp.SampledSettings(delay=False))
    slow = sp.largest_stable_dt([loop], Compensator.without(1), sp.SampledSettings(delay=True))
    assert slow.dt < fast.dt


def test_zoh_of_the_plant_equals_scipy(small_design):
    design, _ = small_design
    nominal = design.robot.plant(design.box)
    jac = ComputedTorque(nominal.model, nominal.friction, design.gains).jacobians(np.zeros(4))
    loop = mg.TorqueLoop.from_closed_loop(
        design.family.A[3], design.family.B[3], jac, Compensator.without(4)
    )
    Phi, Gam = sp._zoh(loop.A_p, loop.B_p, 2e-3)
    ref = cont2discrete((loop.A_p, loop.B_p, np.eye(8), np.zeros((8, 4))), 2e-3, method="zoh")
    np.testing.assert_allclose(Phi, ref[0], atol=1e-12)
    np.testing.assert_allclose(Gam, ref[1], atol=1e-12)


def test_zoh_by_joint_group_equals_the_zoh_of_each_plant(small_design):
    """The stacked plants discretized by joint group, each distinct block once, equal the exact
    ZOH of each whole plant (scipy's ``cont2discrete``) to rounding, with exact zeros between
    the groups; a plant whose states are not ``[q; qd]`` is discretized whole."""
    design, _ = small_design
    nominal = design.robot.plant(design.box)
    jac = ComputedTorque(nominal.model, nominal.friction, design.gains).jacobians(np.zeros(4))
    loops = [
        mg.TorqueLoop.from_closed_loop(A, B, jac, Compensator.without(4))
        for A, B in zip(design.family.A, design.family.B, strict=True)
    ]
    A, B = np.stack([lp.A_p for lp in loops]), np.stack([lp.B_p for lp in loops])
    blocks = sp._PlantBlocks.of(A, B)
    assert len(blocks.parts) == 2 and blocks.parts[1][2].shape[0] < len(loops)
    for dt in (1e-3, 0.05):
        Phi, Gam = blocks.zoh(dt)
        for v in (0, 5, len(loops) - 1):
            ref = cont2discrete((A[v], B[v], np.eye(8), np.zeros((8, 4))), dt, method="zoh")
            np.testing.assert_allclose(Phi[v], ref[0], rtol=1e-13, atol=1e-15)
            np.testing.assert_allclose(Gam[v], ref[1], rtol=1e-13, atol=1e-15)
        assert not Phi[:, 2, [0, 1, 3, 4, 5, 7]].any() and not Gam[:, [0, 1, 3, 4, 5, 7], 2].any()
    odd = np.stack([np.diag([-1.0, -2.0, -3.0])] * 2)
    Phi, Gam = sp._PlantBlocks.of(odd, np.ones((2, 3, 1))).zoh(0.1)
    np.testing.assert_allclose(Phi, np.stack([np.diag(np.exp([-0.1, -0.2, -0.3]))] * 2))
    np.testing.assert_allclose(Gam[0, :, 0], (1 - np.exp([-0.1, -0.2, -0.3])) / [1, 2, 3])


def test_bad_periods_are_refused():
    for bad in (0.0, -1.0, float("nan"), float("inf"), True, "1e-3"):
        with pytest.raises(ParameterError, match="positive number of seconds"):
            sp.check_dt(bad)
    with pytest.raises(ParameterError, match="no vertex"):
        sp.sampled_stability([], Compensator.without(1), 1e-3)


@pytest.fixture(scope="module")
def default_design():
    from scara_robust.app import pipeline

    return pipeline.run_design(
        paper.sr60_robot(), paper.table1_box(), n_validation=0, worst_case_starts=0
    )


def test_sr60_largest_stable_period(default_design):
    """Reference: the sampled loop (ZOH plant, one-sample delay) is stable up to dt ≈ 25 ms at
    every vertex; the reduced, discretized controller keeps that and is stable at 1 kHz."""
    fit = default_design.controller_fit["two-dof"]
    res = fit.stable_dt
    assert res.delay and res.method == "tustin"
    assert 0.02 < res.dt < 0.035
    assert res.first_unstable_dt == pytest.approx(res.dt, rel=1e-3)
    design = default_design
    nominal = design.robot.plant(design.box)
    jac = ComputedTorque(nominal.model, nominal.friction, design.gains).jacobians(np.zeros(4))
    red = fit.reduction.compensator
    loops = [
        mg.TorqueLoop.from_closed_loop(A, B, jac, red)
        for A, B in zip(design.family.A, design.family.B, strict=True)
    ]
    assert sp.sampled_stability(loops, red, 1e-3).stable
    assert sp.sampled_stability(loops, red, 0.98 * res.dt).stable
    assert not sp.sampled_stability(loops, red, 1.02 * res.dt).stable
    # the full-order compensator has about the same boundary (the reduction costs little)
    full = coerce_compensator(design.synthesis["two-dof"].K, 4, "two-dof")
    full_loops = [
        mg.TorqueLoop.from_closed_loop(A, B, jac, full)
        for A, B in zip(design.family.A, design.family.B, strict=True)
    ]
    assert sp.sampled_stability(full_loops, full, 0.95 * res.dt).stable
    # as dt -> 0 the sampled loop tends to the continuous one: radius -> exp(dt max Re(pole))
    dt = 1e-4
    rad = sp.sampled_stability(loops[:1], red, dt, sp.SampledSettings(delay=False)).max_radius
    cont = np.linalg.eigvals(loops[0].closed_loop_matrix()).real.max()
    assert rad == pytest.approx(np.exp(dt * cont), abs=1e-6)


def test_reduction_keeps_the_prefilter_sampled_loop(default_design):
    """The prefilter is outside the loop: its sampled loop is computed torque's alone."""
    design = default_design
    nominal = design.robot.plant(design.box)
    jac = ComputedTorque(nominal.model, nominal.friction, design.gains).jacobians(np.zeros(4))
    comp = coerce_compensator(design.synthesis["prefilter"].K, 4, "prefilter")
    red = reduce_compensator(comp, design.family, design.weights.M).compensator
    loops = [
        mg.TorqueLoop.from_closed_loop(A, B, jac, red)
        for A, B in zip(design.family.A, design.family.B, strict=True)
    ]
    plain = [
        mg.TorqueLoop.from_closed_loop(A, B, jac, Compensator.without(4))
        for A, B in zip(design.family.A, design.family.B, strict=True)
    ]
    a = sp.sampled_stability(loops, red, 0.05)
    b = sp.sampled_stability(plain, Compensator.without(4), 0.05)
    # the compensator's own (stable) poles join the loop's: the radius is the larger of both
    assert a.max_radius == pytest.approx(max(b.max_radius, a.compensator_radius), rel=1e-9)


@pytest.mark.parametrize("structure", ["prefilter", "two-dof"])
@pytest.mark.parametrize("delay", [False, True])
def test_batched_radii_equal_the_eigenvalues_of_each_loop_matrix(structure, delay):
    """The batched radii (the prefilter's states split off as a diagonal block) equal
    ``max |eig|`` of each vertex's full loop matrix, and ``largest_stable_dt`` agrees with a
    plain scan-and-bisect over those full matrices."""
    rng = np.random.default_rng(3)
    A = np.diag([-0.3, -0.5]) + 0.05 * rng.normal(size=(2, 2))  # slower than the loops
    nin = 1 if structure == "prefilter" else 2
    K = Compensator.from_matrices(
        structure, A, rng.normal(size=(2, nin)), rng.normal(size=(1, 2)), 0.2 * np.ones((1, nin))
    )
    loops = [_pd_loop(kp, kd) for kp, kd in [(4.0, 3.2), (9.0, 2.0), (25.0, 6.0)]]
    settings = sp.SampledSettings(delay=delay)

    def full(dt: float) -> np.ndarray:
        disc = sp.discretize(K, dt)
        mats = [sp.sampled_closed_loop(lp, disc, delay=delay) for lp in loops]
        return np.array([np.abs(np.linalg.eigvals(m)).max() for m in mats])

    for dt in (1e-3, 0.05, 0.3):
        res = sp.sampled_stability(loops, K, dt, settings)
        np.testing.assert_allclose(res.radius, full(dt), rtol=1e-10)
        assert res.worst_vertex == int(np.argmax(full(dt)))
    lo, hi = None, None
    for dt in settings.grid:
        if full(dt).max() >= 1 - settings.radius_margin:
            hi = dt
            break
        lo = dt
    for _ in range(settings.bisect_steps):
        mid = np.sqrt(lo * hi)
        lo, hi = (mid, hi) if full(mid).max() < 1 - settings.radius_margin else (lo, mid)
    res = sp.largest_stable_dt(loops, K, settings)
    assert res.dt == pytest.approx(lo, rel=1e-12)
    assert res.first_unstable_dt == pytest.approx(hi, rel=1e-12)
    assert res.worst_vertex == int(np.argmax(full(hi)))


def test_shared_plant_steps_give_the_same_periods():
    """One :class:`PlantSteps` for two compensators on the same plants gives what each gets
    alone, and another family's plants are discretized afresh, never taken from it."""
    rng = np.random.default_rng(4)
    A = np.diag([-0.3, -0.5]) + 0.05 * rng.normal(size=(2, 2))
    K = Compensator.from_matrices(
        "two-dof", A, 0.1 * rng.normal(size=(2, 2)), rng.normal(size=(1, 2)), 0.1 * np.ones((1, 2))
    )
    loops = [_pd_loop(kp, kd) for kp, kd in [(4.0, 3.2), (9.0, 2.0)]]
    other = [_pd_loop(kp, kd) for kp, kd in [(25.0, 6.0), (16.0, 1.0)]]
    steps = sp.PlantSteps()
    for fam in (loops, other, loops):
        for spec in (Compensator.without(1), K):
            a = sp.largest_stable_dt(fam, spec, steps=steps)
            b = sp.largest_stable_dt(fam, spec)
            assert np.isfinite(a.dt)
            np.testing.assert_equal(
                (a.dt, a.first_unstable_dt, a.worst_vertex),
                (b.dt, b.first_unstable_dt, b.worst_vertex),
            )
            np.testing.assert_array_equal(a.max_radius, b.max_radius)


def test_scan_from_1ms_finds_what_the_scan_from_the_grids_first_finds(default_design):
    """On the SR 60 (both structures) the scan that starts at 1 ms reports the period, the first
    unstable one and the worst vertex of the scan of the whole grid, with the same radii at the
    periods both scanned and NaN below 1 ms."""
    design = default_design
    nominal = design.robot.plant(design.box)
    jac = ComputedTorque(nominal.model, nominal.friction, design.gains).jacobians(np.zeros(4))
    for fit in design.controller_fit.values():
        red = fit.reduction.compensator
        loops = [
            mg.TorqueLoop.from_closed_loop(A, B, jac, red)
            for A, B in zip(design.family.A, design.family.B, strict=True)
        ]
        got = sp.largest_stable_dt(loops, red)
        ref = sp.largest_stable_dt(loops, red, sp.SampledSettings(scan_from=None))
        assert (got.dt, got.first_unstable_dt, got.worst_vertex) == (
            ref.dt,
            ref.first_unstable_dt,
            ref.worst_vertex,
        )
        below = got.grid < 1e-3
        assert below.sum() == 4 and np.isnan(got.max_radius[below]).all()
        np.testing.assert_array_equal(got.max_radius[~below], ref.max_radius[~below])


def test_a_loop_unstable_at_1ms_is_scanned_from_the_grids_first_period():
    """A stiff PD loop (Jury: stable for ``T < 2 kd / kp = 0.5 ms``) is unstable where the scan
    starts: the periods below are scanned and the boundary is Jury's, as with the whole grid;
    a loop unstable at the grid's first period has no stable period."""
    kp, kd = 16000.0, 4.0
    settings = sp.SampledSettings(delay=False, bisect_steps=40)
    res = sp.largest_stable_dt([_pd_loop(kp, kd)], Compensator.without(1), settings)
    assert res.dt == pytest.approx(2 * kd / kp, rel=1e-5)  # radius_margin moves it by 1e-6
    assert np.isfinite(res.max_radius[: settings.scan_start]).all()
    stiff = sp.largest_stable_dt([_pd_loop(1e7, kd)], Compensator.without(1), settings)
    assert np.isnan(stiff.dt) and stiff.first_unstable_dt == settings.grid[0]


def test_blas_limit_holds_inside_the_block_on_every_call():
    """``limit_blas_threads`` (which the sampled loop runs under) keeps every BLAS library that
    ``threadpoolctl`` finds afresh at one thread inside the block and restores it after, on the
    first call and on the later ones that reuse the library scan, also after a new import."""
    import sys
    import types

    from threadpoolctl import threadpool_info

    from scara_robust.parallel import limit_blas_threads

    def blas() -> dict[str, int]:
        return {
            i["filepath"]: i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"
        }

    before = blas()
    for k in range(3):
        if k == 2:  # a new module: the libraries are scanned again
            sys.modules["_blas_probe_module"] = types.ModuleType("_blas_probe_module")
        try:
            with limit_blas_threads(1):
                assert set(blas().values()) <= {1}
                assert blas().keys() == before.keys()
            assert blas() == before
        finally:
            sys.modules.pop("_blas_probe_module", None)
    with limit_blas_threads(None):
        assert blas() == before
