"""Disk and delay margins: closed forms, python-control as a second method, the SR 60's loop."""

from __future__ import annotations

import control
import numpy as np
import pinocchio as pin
import pytest

from scara_robust.cases import sr60 as paper
from scara_robust.model.ctc import ComputedTorque
from scara_robust.model.structure import Compensator, coerce_compensator
from scara_robust.synthesis import margins as mg
from scara_robust.synthesis import robustness as syn

W = np.geomspace(1e-3, 1e3, 300)


def _type1(k: float, a: float) -> control.TransferFunction:
    return control.tf([k], [1.0, a, 0.0])


@pytest.mark.parametrize(("k", "a"), [(1.0, 1.0), (4.0, 0.5), (0.3, 2.0)])
def test_siso_disk_margin_matches_the_closed_form(k, a):
    """``L = k / (s (s + a))``: ``|S − 1/2|² = ((ω² + k)² + a²ω²) / (4 ((k − ω²)² + a²ω²))``
    peaks at ``ω² = k`` (the derivative of ``u / ((u − k)² + a² u)`` vanishes there), so
    ``α = 2a / sqrt(a² + 4k)``."""
    dm = mg.disk_margin(_type1(k, a), mg.MarginSettings(omega=W))
    alpha = 2 * a / np.sqrt(a**2 + 4 * k)
    assert dm.loop_at_a_time[0] == pytest.approx(alpha, rel=1e-6)
    assert dm.loop_at_a_time_omega[0] == pytest.approx(np.sqrt(k), rel=1e-3)
    assert dm.multiloop_lower == pytest.approx(alpha, rel=1e-6)
    assert dm.multiloop_upper == pytest.approx(alpha, rel=1e-6)
    lo, hi = mg.disk_gain_margin(alpha)
    assert lo * hi == pytest.approx(1.0)  # balanced: symmetric in dB
    # the destabilizing gain is on the disk's boundary and makes 1 + L f vanish
    f = dm.destabilizing_gains[0]
    s = 1j * dm.multiloop_omega
    assert abs(1 + k / (s * (s + a)) * f) < 1e-6
    # second method: python-control's own disk margin on a dense grid
    dm_ctrl = control.disk_margins(_type1(k, a), np.geomspace(1e-3, 1e3, 20001))[0]
    assert dm_ctrl == pytest.approx(alpha, rel=1e-4)


def test_phase_margin_of_a_disk_margin():
    """``α`` guarantees ``±2 atan(α/2)``; for the reference 0.38 that is 21.5°, ±3.4 dB."""
    assert mg.disk_phase_margin_deg(0.38) == pytest.approx(np.degrees(2 * np.arctan(0.19)))
    assert 20 * np.log10(mg.disk_gain_margin(0.38)[1]) == pytest.approx(3.34, abs=0.01)
    assert mg.disk_gain_margin(2.5)[1] == np.inf


def test_decoupled_loops_have_the_smallest_channel_margin():
    """For a diagonal ``L`` the multiloop margin is exactly the smallest channel margin."""
    L = control.append(control.ss(_type1(1.0, 1.0)), control.ss(_type1(4.0, 0.5)))
    dm = mg.disk_margin(L, mg.MarginSettings(omega=W))
    expected = [2 / np.sqrt(5), 2 * 0.5 / np.sqrt(0.25 + 16)]
    np.testing.assert_allclose(dm.loop_at_a_time, expected, rtol=1e-6)
    assert dm.multiloop_lower == pytest.approx(min(expected), rel=1e-5)
    assert dm.multiloop_upper == pytest.approx(min(expected), rel=1e-5)


def test_coupled_loop_against_python_control():
    """The spinning-body example of Seiler, Packard and Gahinet: multiloop margin well below
    the loop-at-a-time ones; python-control's ``ab13md`` sweep is a second method."""
    P = control.ss([[0, 10], [-10, 0]], np.eye(2), [[1, 10], [-10, 1]], 0)
    K = control.ss([], [], [], [[1, -2], [0, 1]])
    L = P * K
    dm = mg.disk_margin(L, mg.MarginSettings(omega=np.geomspace(1e-2, 1e3, 2000)))
    ref = control.disk_margins(L, np.geomspace(1e-2, 1e3, 20001))[0]
    assert dm.multiloop_lower <= dm.multiloop_upper * (1 + 1e-9)
    assert dm.multiloop_lower == pytest.approx(ref, rel=1e-3)
    assert dm.multiloop_upper < 1.05 * dm.multiloop_lower  # a tight bracket
    assert dm.multiloop_lower < dm.loop_at_a_time.min()
    # the destabilizing perturbation really destabilizes: I + L(jω) F is singular
    Ljw = L(1j * dm.multiloop_omega)
    sv = np.linalg.svd(np.eye(2) + Ljw * dm.destabilizing_gains[None, :], compute_uv=False)
    assert sv[-1] < 1e-6 * sv[0]
    # and its size is the upper end of the bracket
    f = dm.destabilizing_gains
    delta = 2 * (f - 1) / (f + 1)
    np.testing.assert_allclose(np.abs(delta), dm.multiloop_upper, rtol=1e-6)


def test_mu_bracket_never_inverted_on_random_matrices():
    rng = np.random.default_rng(3)
    for _ in range(30):
        M = rng.normal(size=(4, 4)) + 1j * rng.normal(size=(4, 4))
        lo, hi, delta = mg.mu_diagonal_bracket(M)
        assert lo <= hi * (1 + 1e-9)
        assert hi <= np.linalg.norm(M, 2) * (1 + 1e-12)
        assert lo >= np.abs(np.diag(M)).max() * (1 - 1e-9)  # μ ≥ max |M_kk|
        sv = np.linalg.svd(np.eye(4) - M @ np.diag(delta), compute_uv=False)
        assert sv[-1] < 1e-8 * sv[0]
        np.testing.assert_allclose(np.abs(delta), 1 / lo, rtol=1e-9)


def test_balanced_sigma_is_an_upper_bound_of_the_lower_bound():
    rng = np.random.default_rng(5)
    M = rng.normal(size=(50, 3, 3)) + 1j * rng.normal(size=(50, 3, 3))
    bal = mg.balanced_sigma(M)
    for k in range(50):
        lo, _, _ = mg.mu_diagonal_bracket(M[k], starts=2)
        assert lo <= bal[k] * (1 + 1e-9)


@pytest.mark.parametrize(("k", "a"), [(1.0, 1.0), (10.0, 2.0)])
def test_delay_margin_matches_the_closed_form(k, a):
    """``L = k / (s (s + a))``: ``ω_c² = (sqrt(a⁴ + 4k²) − a²) / 2``,
    ``PM = π/2 − atan(ω_c / a)``, delay margin ``PM / ω_c``."""
    wc = np.sqrt((np.sqrt(a**4 + 4 * k**2) - a**2) / 2)
    expected = (np.pi / 2 - np.arctan(wc / a)) / wc
    tau, w = mg.delay_margin(_type1(k, a), mg.MarginSettings(omega=W))
    assert tau == pytest.approx(expected, rel=1e-8)
    assert w == pytest.approx(wc, rel=1e-8)
    # the same delay on two decoupled channels: the smaller one
    L = control.append(control.ss(_type1(k, a)), control.ss(_type1(4 * k, a)))
    tau2, _ = mg.delay_margin(L, mg.MarginSettings(omega=W))
    assert tau2 == pytest.approx(min(expected, mg.delay_margin(_type1(4 * k, a))[0]), rel=1e-8)


def test_no_crossing_means_no_delay_limit():
    assert mg.delay_margin(control.tf([0.5], [1.0, 1.0]))[0] == np.inf


# -- the SR 60 ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def default_design():
    from scara_robust.app import pipeline

    return pipeline.run_design(
        paper.sr60_robot(), paper.table1_box(), n_validation=0, worst_case_starts=0
    )


def _loops(design, structure="two-dof"):
    nominal = design.robot.plant(design.box)
    jac = ComputedTorque(nominal.model, nominal.friction, design.gains).jacobians(
        design.family.q0[0]
    )
    comp = coerce_compensator(design.synthesis[structure].K, design.robot.n, structure)
    cache: dict = {}
    return [
        mg.TorqueLoop.from_closed_loop(A, B, jac, comp, cache=cache)
        for A, B in zip(design.family.A, design.family.B, strict=True)
    ]


def test_plant_recovered_at_the_torque_equals_pinocchio(small_design):
    """The plant from ``tau`` recovered from the closed loop equals ABA's derivatives."""
    design, _ = small_design
    box = design.box
    loops = _loops(design)
    i = len(loops) - 1
    plant = design.robot.plant(box, design.family.params[i])
    data = plant.model.createData()
    q0, z = np.zeros(4), np.zeros(4)
    nominal = design.robot.plant(box)
    tau0 = ComputedTorque(nominal.model, nominal.friction, design.gains).torque(q0, z, q0)
    pin.computeABADerivatives(plant.model, data, q0, z, tau0)
    Minv = np.triu(data.Minv) + np.triu(data.Minv, 1).T
    np.testing.assert_allclose(loops[i].B_p[4:], Minv, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(
        loops[i].A_p[4:, 4:], data.ddq_dv - Minv @ np.diag(plant.friction), atol=1e-9
    )
    np.testing.assert_allclose(loops[i].A_p[4:, :4], data.ddq_dq, atol=1e-9)


@pytest.mark.parametrize("structure", ["two-dof", "prefilter"])
def test_torque_loop_closes_to_the_verified_closed_loop(small_design, structure):
    """Its closed loop has the poles of the real loop ``q = G y_r``, ``y_r = K [r; q]``."""
    design, _ = small_design
    loops = _loops(design, structure)
    for i in (0, len(loops) // 2):
        mine = np.sort_complex(np.linalg.eigvals(loops[i].closed_loop_matrix()))
        ref = np.sort_complex(
            syn.closed_loop_poles(design.synthesis[structure], design.family.systems[i], structure)
        )
        np.testing.assert_allclose(mine, ref, rtol=1e-6, atol=1e-8)


def test_loop_statespaces_match_the_frequency_responses(small_design):
    design, _ = small_design
    loop = _loops(design)[0]
    w = np.array([0.1, 3.0, 40.0])
    Li = np.array([loop.input_loop_statespace()(1j * x) for x in w])
    Lo = np.array([loop.output_loop_statespace()(1j * x) for x in w])
    for mine, ref in ((loop.input_loop(w), Li), (loop.output_loop(w), Lo)):
        for a, b in zip(mine, ref, strict=True):  # K is ill-conditioned: relative to the norm
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-7 * np.abs(b).max())
    # L_i = C P and L_o = P C have the same eigenvalues (det(I + AB) = det(I + BA))
    for a, b in zip(loop.input_loop(w), loop.output_loop(w), strict=True):
        np.testing.assert_allclose(
            np.sort_complex(np.linalg.eigvals(a)), np.sort_complex(np.linalg.eigvals(b)), atol=1e-8
        )


def test_computed_torque_with_proportional_friction_has_a_scalar_loop():
    """Plant ``M q̈ + F q̇ = tau`` with ``F = c M`` under computed torque ``tau = M v + F q̇``,
    ``v = λ0 (y_r − q) − λ1 q̇``: ``I + L = M p(s) (M s² + F s)⁻¹`` with
    ``p = s² + λ1 s + λ0``, so ``S = (s² + c s) / p(s) I`` at both break points, a scalar: every
    channel and the multiloop margin are ``1 / max |S − 1/2|`` of that SISO function."""
    from scara_robust.model.ctc import TorqueJacobians

    rng = np.random.default_rng(0)
    R = rng.normal(size=(3, 3))
    M = R @ R.T + 3 * np.eye(3)
    c, l0, l1 = 0.7, 4.0, 3.2
    F = c * M
    jac = TorqueJacobians(tau=np.zeros(3), dq=-l0 * M, dqd=F - l1 * M, dyr=l0 * M)
    # the closed loop y_r -> [q; qd] this law gives: q̈ = λ0 (y_r − q) − λ1 q̇
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-l0 * np.eye(3), -l1 * np.eye(3)]])
    B = np.vstack([np.zeros((3, 3)), l0 * np.eye(3)])
    loop = mg.TorqueLoop.from_closed_loop(A, B, jac, Compensator.without(3))
    np.testing.assert_allclose(loop.B_p[3:], np.linalg.inv(M), rtol=1e-10)
    dm = mg.loop_margins(loop, mg.MarginSettings(omega=W))
    s = 1j * np.geomspace(1e-3, 1e3, 400001)
    ref = 1 / np.abs((s**2 + c * s) / (s**2 + l1 * s + l0) - 0.5).max()
    for point in (dm.torque, dm.measurement):
        assert point.multiloop_lower == pytest.approx(ref, rel=1e-6)
        assert point.multiloop_upper == pytest.approx(ref, rel=1e-6)
        np.testing.assert_allclose(point.loop_at_a_time, ref, rtol=1e-6)
    assert dm.stable


def test_sr60_default_design_margins(default_design):
    """Reference values measured independently on the SR 60 default design: multiloop disk
    margin at the torque 0.38 nominal, 0.21 at the light, low-friction vertex; joint 4 alone
    16.5° phase margin there."""
    design = default_design
    loops = _loops(design)
    P = design.family.params
    i_nom = int(np.argmin(np.abs(P - design.box.nominal).sum(axis=1)))
    fm = mg.family_margins(loops, loops[i_nom], P)
    assert fm.nominal.stable and fm.worst.stable
    assert fm.nominal.torque.multiloop_lower == pytest.approx(0.38, abs=0.01)
    assert fm.worst.torque.multiloop_lower == pytest.approx(0.21, abs=0.01)
    t = fm.worst.torque
    assert t.multiloop_lower <= t.multiloop_upper <= 1.01 * t.multiloop_lower
    assert fm.worst_params[0] == design.box.low[0]  # the light payload
    np.testing.assert_array_equal(fm.worst_params[[1, 2, 4]], design.box.low[[1, 2, 4]])
    assert mg.disk_phase_margin_deg(t.loop_at_a_time[3]) == pytest.approx(16.5, abs=0.3)
    assert fm.worst_proven
    # the smallest joint-4 margin over the grid (unrefined) is this vertex's, refined below it
    assert t.loop_at_a_time[3] <= fm.loop_at_a_time_min["torque"][3]
    assert t.loop_at_a_time[3] == pytest.approx(fm.loop_at_a_time_min["torque"][3], rel=2e-3)
    # python-control's ab13md sweep at the worst vertex, a second method
    ref = control.disk_margins(loops[fm.worst_index].input_loop_statespace(), t.omega)[0]
    assert ref >= t.multiloop_lower * (1 - 1e-9)
    assert ref == pytest.approx(t.multiloop_lower, rel=2e-3)
    # the delay margin: a common delay below it keeps det(I + L e^{-jωτ}) away from zero
    assert 0.01 < fm.nominal.delay_margin_s < 0.2
    Lc = loops[i_nom].input_loop(np.array([fm.nominal.delay_margin_omega]))[0]
    z = np.exp(-1j * fm.nominal.delay_margin_omega * fm.nominal.delay_margin_s)
    assert abs(np.linalg.det(np.eye(4) + Lc * z)) < 1e-6 * np.linalg.norm(np.eye(4) + Lc * z) ** 4


def _proportional_loop(c: float, compensator: Compensator | None = None, c0: float = 0.7):
    """The arm of the test above under the nominal law (``F0 = c0 M``) with friction ``F = c M``:
    ``q̈ = λ0 (y_r − q) − λ1 q̇ + (c0 − c) q̇``, and for ``K_q = 0`` the scalar
    ``S = (s² + c s) / (s² + (c + λ1 − c0) s + λ0)`` at both break points."""
    from scara_robust.model.ctc import TorqueJacobians

    R = np.random.default_rng(0).normal(size=(3, 3))
    M = R @ R.T + 3 * np.eye(3)
    l0, l1 = 4.0, 3.2
    jac = TorqueJacobians(tau=np.zeros(3), dq=-l0 * M, dqd=(c0 - l1) * M, dyr=l0 * M)
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-l0 * np.eye(3), (c0 - c - l1) * np.eye(3)]])
    B = np.vstack([np.zeros((3, 3)), l0 * np.eye(3)])
    return mg.TorqueLoop.from_closed_loop(A, B, jac, compensator or Compensator.without(3))


def test_family_worst_vertex_is_the_closed_form_one():
    """Vertices with friction ``F = c M`` for several ``c``: each multiloop margin is
    ``1 / max |S − 1/2|`` of the scalar ``S``; the screen's Frobenius bound (√3 times that)
    must be tightened before the worst vertex is proven, and the worst is the smallest."""
    cs = [0.7, 0.2, 1.5, 0.05, 0.9]
    loops = [_proportional_loop(c) for c in cs]
    s = 1j * np.geomspace(1e-3, 1e3, 200001)
    ref = [1 / np.abs((s**2 + c * s) / (s**2 + (c + 2.5) * s + 4.0) - 0.5).max() for c in cs]
    fm = mg.family_margins(loops, loops[0], np.asarray(cs)[:, None])
    assert fm.worst_index == int(np.argmin(ref))
    assert fm.worst_proven
    assert fm.worst.torque.multiloop_lower == pytest.approx(min(ref), rel=1e-6)
    assert fm.nominal.torque.multiloop_lower == pytest.approx(ref[0], rel=1e-6)
    assert fm.worst.measurement.multiloop_lower == pytest.approx(min(ref), rel=1e-6)
    np.testing.assert_allclose(fm.loop_at_a_time_min["torque"], min(ref), rtol=1e-3)


def test_screen_sensitivities_equal_the_inverses_of_the_return_differences():
    """The screen's ``S_i = I + C X`` and ``S_o = I + X C`` (``X = Q⁻¹ Minv``, second-order
    plant) and its general ``2n``-state path both equal ``(I + L)⁻¹`` at each point."""
    import dataclasses

    rng = np.random.default_rng(7)
    A = -np.diag([1.0, 2.0, 5.0]) + 0.2 * rng.normal(size=(3, 3))
    K = Compensator.from_matrices(
        "two-dof",
        A,
        rng.normal(size=(3, 6)),
        rng.normal(size=(3, 3)),
        0.1 * rng.normal(size=(3, 6)),
    )
    loops = [_proportional_loop(c, K) for c in [0.3, 1.1]]
    w = np.geomspace(1e-2, 1e2, 7)
    C = loops[0].effective_controller(w)
    tilted = [dataclasses.replace(lp, A_p=lp.A_p + 1e-300 * np.eye(6)) for lp in loops]
    assert mg._second_order(loops[0]) is not None and mg._second_order(tilted[0]) is None
    for batch in (loops, tilted):
        Mi, So = mg._screen_sensitivities(batch, w, C)
        for k, lp in enumerate(loops):
            Si = np.linalg.inv(np.eye(3) + lp.input_loop(w))
            So_ref = np.linalg.inv(np.eye(3) + lp.output_loop(w))
            np.testing.assert_allclose(Mi[k], Si - 0.5 * np.eye(3), atol=1e-10)
            np.testing.assert_allclose(So[k], np.diagonal(So_ref, axis1=1, axis2=2), atol=1e-10)


def test_rank_one_mu_is_closed_and_the_search_stops_there():
    """``μ(a bᴴ) = Σ |a_k| |b_k|`` for a diagonal complex structure; the upper bound is exact,
    the first start of the lower bound reaches it, and the grid bounds reuse the scalings."""
    rng = np.random.default_rng(11)
    for _ in range(10):
        a = rng.normal(size=4) + 1j * rng.normal(size=4)
        b = rng.normal(size=4) + 1j * rng.normal(size=4)
        M = np.outer(a, b.conj())
        exact = float(np.sum(np.abs(a) * np.abs(b)))
        lo, hi, delta = mg.mu_diagonal_bracket(M, tight=1e-6)
        assert hi == pytest.approx(exact, rel=1e-6)
        assert lo == pytest.approx(exact, rel=1e-6)
        sv = np.linalg.svd(np.eye(4) - M @ np.diag(delta), compute_uv=False)
        assert sv[-1] < 1e-8 * sv[0]
    # a smooth family: every grid bound is at least the lower bound there, the peak is at
    # most ab13md's sweep and equals it where the scalings are ab13md's
    t = np.linspace(0, 1, 40)
    fam = np.array([M * (1 + 0.5 * np.sin(3 * x)) + 0.3 * x * np.eye(4) for x in t])
    ub = mg.mu_upper_grid(fam)
    sweep = np.array([mg._mu_upper(m) for m in fam])
    for k in range(0, 40, 5):
        assert ub[k] >= mg.mu_diagonal_bracket(fam[k], starts=2)[0] * (1 - 1e-9)
    assert ub.max() <= sweep.max() * (1 + 1e-12)
    assert ub.max() == pytest.approx(sweep.max(), rel=1e-6)


def test_lazy_peaks_bound_and_equal_the_balanced_sigma():
    """The lazily tightened bounds of :class:`_Peaks` stay above the balanced ``σ̄`` peak of
    every vertex, equal it once exact, and compute each point at most once."""
    rng = np.random.default_rng(2)
    V, W = 7, 50
    M = rng.normal(size=(V, W, 3, 3)) + 1j * rng.normal(size=(V, W, 3, 3))
    M *= rng.uniform(0.1, 2.0, size=(V, W, 1, 1))
    fro = np.sqrt((np.abs(M) ** 2).sum(axis=(-1, -2)))
    true = mg.balanced_sigma(M).max(axis=1)
    peaks = mg._Peaks(fro, M)
    calls = []
    real = mg.balanced_sigma
    try:
        mg.balanced_sigma = lambda x: calls.append(len(x)) or real(x)
        for floor in np.sort(rng.uniform(0.0, fro.max(), size=12))[::-1]:
            peaks.tighten(rng.choice(V, size=3, replace=False), float(floor))
            assert np.all(peaks.bound >= true * (1 - 1e-12))
            np.testing.assert_allclose(peaks.bound[peaks.exact], true[peaks.exact], rtol=1e-12)
        peaks.tighten(np.arange(V), 0.0)
    finally:
        mg.balanced_sigma = real
    assert peaks.exact.all()
    np.testing.assert_allclose(peaks.bound, true, rtol=1e-12)
    assert sum(calls) == V * W


@pytest.mark.parametrize("structure", ["two-dof", "prefilter"])
def test_screen_at_the_vertex_cover_equals_the_screen_of_every_vertex(small_design, structure):
    """The screen solved at the cover's vertices gives every vertex's ``S − I/2`` (assembled
    where asked), Frobenius bounds and loop-at-a-time margins bit for bit as solved vertex by
    vertex, and ``S − I/2`` equals ``(I + L_i)⁻¹ − I/2`` of the vertex's own loop."""
    from scara_robust.synthesis import reduction as rd

    loops = _loops(small_design[0], structure)
    w = np.geomspace(1e-2, 1e3, 60)
    C = loops[0].effective_controller(w)
    Mi, So = mg._screen_sensitivities(loops, w, C)  # every vertex, one by one
    fro, lat, M = mg._screen(loops, w, chunk=5)
    cover = rd.VertexCover.of(
        np.stack([lp.A_p for lp in loops]), np.stack([lp.B_p for lp in loops]), np.any(C != 0, 0)
    )
    assert cover.vertices.size < len(loops)
    v, k = np.divmod(np.arange(len(loops) * w.size), w.size)  # every (vertex, point) pair
    np.testing.assert_array_equal(M[v, k], Mi[v, k])
    np.testing.assert_array_equal(fro, np.sqrt((Mi.real**2 + Mi.imag**2).sum(axis=(-1, -2))))
    ref_lat = (1.0 / np.abs(np.diagonal(Mi, axis1=-2, axis2=-1)).max(axis=1)).min(axis=0)
    np.testing.assert_array_equal(lat["torque"], ref_lat)
    np.testing.assert_array_equal(
        lat["measurement"], (1.0 / np.abs(So - 0.5).max(axis=1)).min(axis=0)
    )
    for i in (0, len(loops) - 1):
        Si = np.linalg.inv(np.eye(4) + loops[i].input_loop(w))
        np.testing.assert_allclose(Mi[i], Si - 0.5 * np.eye(4), atol=1e-9)


def test_loop_margins_delays_equal_the_delay_margins_of_the_statespace_loop(small_design):
    """The delays of :func:`loop_margins` (the loop's grid values computed once and shared)
    equal :func:`delay_margin` of the loop's own state space, and per channel of the loop that
    channel sees, ``1/S_kk − 1``, evaluated afresh at every point."""
    loop = _loops(small_design[0])[3]
    settings = mg.MarginSettings()
    lm = mg.loop_margins(loop, settings)
    dm, dm_w = mg.delay_margin(loop.input_loop_statespace(), settings)
    assert lm.delay_margin_s == pytest.approx(dm, rel=1e-9)
    assert lm.delay_margin_omega == pytest.approx(dm_w, rel=1e-9)
    for k in range(4):

        def lk(w, k=k):
            s = np.linalg.inv(np.eye(4) + loop.input_loop(np.asarray(w)))[:, k, k]
            return (1.0 / s - 1.0)[:, None, None]

        assert lm.delay_per_channel_s[k] == pytest.approx(mg.delay_margin(lk, settings)[0])
