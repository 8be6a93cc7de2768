"""The torque disk-margin channel and the robust-performance synthesis (``synthesis/musyn.py``).

References are independent of the code under test: the closed-form loop of one computed-torque
joint, the torque loop of :mod:`scara_robust.synthesis.margins` (built from the closed loop and
the Jacobians, not from the augmented plant), and re-computed norms.
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from scara_robust.app.pipeline import DesignSettings
from scara_robust.errors import ParameterError
from scara_robust.model.ctc import TorqueJacobians
from scara_robust.model.structure import coerce_compensator
from scara_robust.synthesis import (
    PerformanceWeights,
    SynthesisResult,
    SynthesisSettings,
    synthesize,
)
from scara_robust.synthesis import margins as mg
from scara_robust.synthesis.following import assemble_following, following_plant, model_prefilter
from scara_robust.synthesis.hinf import closed_loop, freqresp, hinf_norm
from scara_robust.synthesis.musyn import TorqueLayout, skewed_peak, skewed_plant
from scara_robust.synthesis.plant import (
    TorqueChannel,
    _ss_arrays,
    build_augmented_plant,
    build_augmented_plant_mimo,
)

L0, L1 = 4.0, 3.2
OMEGA = np.geomspace(1e-2, 1e3, 400)


def tc1(alpha: float) -> TorqueChannel:
    return TorqueChannel([L0], [L1], alpha)


def _g0() -> control.TransferFunction:
    return control.tf([L0], [1.0, L1, L0])


def _weights(n: int = 1, we_gain: float = 30.0) -> PerformanceWeights:
    M = [control.tf([9.0], [1.0, 4.2, 9.0])] * n
    We = [control.tf([we_gain], [1.0, 0.05])] * n
    Wu = [control.tf([0.05], [1.0])] * n
    return PerformanceWeights(M=M, We=We, Wu=Wu)


def _siso_plant(alpha: float, kq: float) -> tuple[np.ndarray, np.ndarray]:
    """wt -> zt of the plant with the static K = [0.7, kq], and the closed form alpha (S - 1/2)."""
    W1 = control.tf([0.2, 0.1], [1.0, 1.0])
    W2 = control.tf([1.0, 2.0], [1.0, 3.0])
    w = _weights()
    P = build_augmented_plant_mimo([_g0()], [W1], [W2], w, "two-dof", None, tc1(alpha))
    assert P.input_labels == ["wd", "r", "wt", "u"]
    assert P.output_labels == ["zd", "ze", "zu", "zt", "r_meas", "y"]
    K = (np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), np.array([[0.7, kq]]))
    F = freqresp(*closed_loop(_ss_arrays(P), K, 2, 1), OMEGA)
    s = 1j * OMEGA
    L = (L0 * (1.0 - kq) + L1 * s) / s**2  # the loop broken at the torque, closed form
    return F[:, 3, 2], alpha * (1.0 / (1.0 + L) - 0.5)


@pytest.mark.parametrize("kq", [0.3, -0.5, 0.9])
def test_torque_channel_is_the_scaled_sensitivity_of_the_closed_form_loop(kq: float) -> None:
    got, want = _siso_plant(0.5, kq)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)


def test_unit_norm_of_the_channel_is_the_disk_margin_of_margins_py() -> None:
    # the normalization: ||alpha (S - 1/2)|| = alpha / disk margin, the disk margin measured
    # by synthesis/margins.py on the same scalar loop
    kq = 0.6
    got, _ = _siso_plant(1.0, kq)
    L = control.tf([L1, L0 * (1.0 - kq)], [1.0, 0.0, 0.0])
    dm = mg.disk_margin(L)
    assert dm.multiloop_lower == pytest.approx(1.0 / np.abs(got).max(), rel=1e-3)


def _coupled_case() -> tuple[TorqueJacobians, np.ndarray, np.ndarray]:
    Mh = np.array([[2.0, 0.8], [0.8, 1.0]])
    Fh = np.diag([0.5, 0.3])
    l0, l1 = np.diag([L0, 5.0]), np.diag([L1, 4.0])
    jac = TorqueJacobians(tau=np.zeros(2), dq=-Mh @ l0, dqd=Fh - Mh @ l1, dyr=Mh @ l0)
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-l0, -l1]])
    B = np.vstack([np.zeros((2, 2)), l0])
    return jac, A, B


def test_coupled_channel_matches_the_torque_loop_of_margins_py() -> None:
    jac, A, B = _coupled_case()
    lam0, lam1 = np.array([L0, 5.0]), np.array([L1, 4.0])
    tc = TorqueChannel(lam0, lam1, 0.5, (jac.dq, jac.dqd, jac.dyr))
    assert tc.coupled
    G0 = [control.tf([a], [1.0, b, a]) for a, b in zip(lam0, lam1, strict=True)]
    W1 = [control.tf([0.2, 0.1], [1.0, 1.0])] * 2
    W2 = [control.tf([1.0, 2.0], [1.0, 3.0])] * 2
    P = build_augmented_plant_mimo(G0, W1, W2, _weights(2), "two-dof", None, tc)
    # a dynamic, coupled feedback part K_q, so that nothing is diagonal
    Kq = control.ss([[-2.0]], [[1.0, 0.5]], [[0.4], [-0.3]], [[0.2, 0.1], [-0.1, 0.3]])
    Kr = np.eye(2)
    Km = (
        Kq.A,
        np.hstack([np.zeros((1, 2)), Kq.B]),
        Kq.C,
        np.hstack([Kr, Kq.D]),
    )
    F = freqresp(*closed_loop(_ss_arrays(P), Km, 4, 2), OMEGA)
    K = control.ss(*Km, inputs=["r1", "r2", "q1", "q2"], outputs=["yr1", "yr2"])
    loop = mg.TorqueLoop.from_closed_loop(A, B, jac, coerce_compensator(K, 2, "two-dof"))
    S = np.linalg.inv(np.eye(2)[None] + loop.input_loop(OMEGA))
    np.testing.assert_allclose(F[:, 6:8, 4:6], 0.5 * (S - 0.5 * np.eye(2)), atol=1e-10)


def test_torque_channel_rejects_bad_input() -> None:
    with pytest.raises(ParameterError, match="alpha"):
        TorqueChannel([L0], [L1], 2.5)
    with pytest.raises(ParameterError, match="lambda0"):
        TorqueChannel([L0, 1.0], [L1], 0.4)
    with pytest.raises(ParameterError, match="jacobians"):
        TorqueChannel([L0], [L1], 0.4, (np.eye(2), np.eye(2), np.eye(2)))
    w = _weights()
    wrong = control.tf([5.0], [1.0, L1, 5.0])
    with pytest.raises(ParameterError, match="not the nominal computed-torque loop"):
        build_augmented_plant_mimo(
            [wrong], [([0.1], [1.0])], [([1.0], [1.0])], w, "two-dof", None, tc1(0.4)
        )
    with pytest.raises(ParameterError, match="needs the torque channel"):
        synthesize([_g0()], [([0.1], [1.0])], [([1.0], [1.0])], w, torque_disk_margin=0.4)


def _siso_problem() -> tuple[list[control.TransferFunction], list, list, PerformanceWeights]:
    W1 = [control.tf([0.3, 0.3], [1.0, 6.0])]
    W2 = [control.tf([1.0, 1.0], [1.0, 2.0])]
    return [_g0()], W1, W2, _weights(we_gain=200.0)


def _measured_margin(res: SynthesisResult) -> float:
    """Disk margin of the synthesized loop at the torque, by margins.py (closed form plant)."""
    kq = (res.A, res.B[:, 1:2], res.C, res.D[:, 1:2])

    def loop(omega: np.ndarray) -> np.ndarray:
        s = 1j * np.asarray(omega, float)
        Kq = freqresp(*kq, np.asarray(omega, float))[:, 0, 0]
        # L = (lambda0 (1 - K_q) + lambda1 s) / s^2, the closed form of one joint
        return ((L0 * (1.0 - Kq) + L1 * s) / s**2)[:, None, None]

    return float(mg.disk_margin(loop).multiloop_lower)


@pytest.mark.slow
def test_robust_synthesis_meets_the_torque_target_and_states_the_performance_level() -> None:
    G0, W1, W2, w = _siso_problem()
    plain = synthesize(G0, W1, W2, w, dscale=False)
    target = 1.4
    assert _measured_margin(plain) < target  # the target is active: the test can fail
    res = synthesize(G0, W1, W2, w, torque=TorqueChannel([L0], [L1]), torque_disk_margin=target)
    assert res.torque_disk_margin == target
    assert res.gamma <= 1.0 + 1e-9
    assert _measured_margin(res) >= target * (1 - 1e-3)
    # robust performance: the nominal performance norm, recomputed on the paper's plant, is
    # below the level rho (it is the value at delta = 0 of the robust bound)
    P = build_augmented_plant(G0[0], W1[0], W2[0], w.M[0], w.We[0], w.Wu[0], "two-dof")
    Km = (res.A, res.B, res.C, res.D)
    perf = hinf_norm(*closed_loop(_ss_arrays(P), Km, 2, 1))[0]
    assert res.performance_level is not None
    assert perf <= res.performance_level * (1 + 1e-3)
    assert res.plain_norm == pytest.approx(perf, rel=1e-6)
    # the price of the margin: the robust level is above the plain optimum
    assert res.performance_level >= plain.gamma * (1 - 1e-3)


def _coupled_problem(alpha: float) -> tuple:
    """The coupled two-joint arm's synthesis inputs and its torque channel of disk ``alpha``."""
    jac, A, B = _coupled_case()
    lam0, lam1 = np.array([L0, 5.0]), np.array([L1, 4.0])
    G0 = [control.tf([a], [1.0, b, a]) for a, b in zip(lam0, lam1, strict=True)]
    W1 = [control.tf([0.3, 0.3], [1.0, 6.0])] * 2
    W2 = [control.tf([1.0, 1.0], [1.0, 2.0])] * 2
    w = _weights(2, we_gain=200.0)
    tc = TorqueChannel(lam0, lam1, alpha, (jac.dq, jac.dqd, jac.dyr))
    return jac, A, B, G0, W1, W2, w, tc


@pytest.mark.slow
def test_mimo_robust_synthesis_meets_the_multiloop_target_measured_by_margins_py() -> None:
    jac, A, B, G0, W1, W2, w, tc = _coupled_problem(0.4)

    def multiloop(res: SynthesisResult) -> float:
        comp = coerce_compensator(res.K, 2, "two-dof")
        loop = mg.TorqueLoop.from_closed_loop(A, B, jac, comp)
        return float(mg.loop_margins(loop).torque.multiloop_lower)

    plain = synthesize(G0, W1, W2, w, method="mimo", dscale=False)
    target = 1.3
    assert multiloop(plain) < target  # the target is active
    res = synthesize(G0, W1, W2, w, torque=tc, torque_disk_margin=target, method="mimo")
    assert res.gamma <= 1.0 + 1e-9 and res.torque_disk_margin == target
    assert len(res.torque_dscaling) == 2
    assert multiloop(res) >= target * (1 - 1e-3)


def test_design_settings_check_the_targets() -> None:
    assert DesignSettings().torque_disk_margin is None  # the paper's problem by default
    assert DesignSettings(torque_disk_margin=0.4, stability_margin=1.5).stability_margin == 1.5
    with pytest.raises(ParameterError, match="torque_disk_margin"):
        DesignSettings(torque_disk_margin=2.0)
    with pytest.raises(ParameterError, match="stability_margin"):
        DesignSettings(stability_margin=0.0)


def test_skewed_plant_scales_the_closed_loop_as_the_bound_says() -> None:
    # the closed loop of the scaled plant is diag(I, D) [N_pp/rho, N_pt; N_tp/rho, N_tt]
    # diag(I, 1/D), entry by entry, for a static controller (the scaling commutes with K)
    W1 = control.tf([0.2, 0.1], [1.0, 1.0])
    W2 = control.tf([1.0, 2.0], [1.0, 3.0])
    P = _ss_arrays(
        build_augmented_plant_mimo([_g0()], [W1], [W2], _weights(), "two-dof", None, tc1(0.5))
    )
    lay = TorqueLayout(2, 3, 1)
    K = (np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), np.array([[0.7, 0.3]]))
    rho, d = 7.0, np.array([2.5])
    N = freqresp(*closed_loop(P, K, 2, 1), OMEGA)
    Ns = freqresp(*closed_loop(skewed_plant(P, lay, rho, d), K, 2, 1), OMEGA)
    want = N.copy()
    want[:, :, :2] /= rho
    want[:, 3, :] *= 2.5
    want[:, :, 2] /= 2.5
    np.testing.assert_allclose(Ns, want, rtol=1e-9, atol=1e-12)
    sv = np.linalg.svd(want, compute_uv=False)[:, 0].max()
    assert skewed_peak(N, lay, rho, d) == pytest.approx(sv, rel=1e-9)


def test_joint_levels_are_checked() -> None:
    assert SynthesisSettings(joint_levels=[2, 3]).joint_levels == (2.0, 3.0)
    with pytest.raises(ParameterError, match="joint_levels"):
        SynthesisSettings(joint_levels=(1.0, -1.0))
    with pytest.raises(ParameterError, match="rp_level_tol"):
        SynthesisSettings(rp_level_tol=0.0)
    with pytest.raises(ParameterError, match="torque_disk_margin"):
        SynthesisSettings(torque_disk_margin=2.0)


# --- model following (synthesis/following.py) ---------------------------------------------


def _following_case() -> tuple[np.ndarray, tuple, tuple, tuple, PerformanceWeights, list]:
    """The coupled two-joint plant with M != G0, so that F = M / G0 is dynamic."""
    jac, _, _ = _coupled_case()
    lam0, lam1 = np.array([L0, 5.0]), np.array([L1, 4.0])
    tc = TorqueChannel(lam0, lam1, 0.5, (jac.dq, jac.dqd, jac.dyr))
    G0 = [control.tf([a], [1.0, b, a]) for a, b in zip(lam0, lam1, strict=True)]
    W1 = [control.tf([0.2, 0.1], [1.0, 1.0])] * 2
    W2 = [control.tf([1.0, 2.0], [1.0, 3.0])] * 2
    w = _weights(2)
    P = _ss_arrays(build_augmented_plant_mimo(G0, W1, W2, w, "two-dof", None, tc))
    F, M = model_prefilter(G0, list(w.M))
    return P, F, M, (jac, lam0, lam1), w, G0


def test_model_prefilter_is_m_over_g0() -> None:
    _, F, M, _, w, G0 = _following_case()
    f = freqresp(*F, OMEGA)
    m = freqresp(*M, OMEGA)
    for j in range(2):
        want = (w.M[j] / G0[j])(1j * OMEGA)  # python-control's own transfer-function algebra
        np.testing.assert_allclose(f[:, j, j], want, rtol=1e-9)
        np.testing.assert_allclose(m[:, j, j], w.M[j](1j * OMEGA), rtol=1e-9)
    assert np.abs(f[:, 0, 1]).max() == 0.0


def test_following_compensator_tracks_the_reference_model_exactly_whatever_k_fb() -> None:
    P, F, M, _, _, _ = _following_case()
    rng = np.random.default_rng(3)
    A = -np.diag(rng.uniform(1.0, 5.0, 3))
    Kfb = (A, rng.normal(size=(3, 2)), rng.normal(size=(2, 3)), 0.3 * rng.normal(size=(2, 2)))
    K = assemble_following(Kfb, F, M)
    # the same compensator from python-control's block algebra: [F - K_fb M, K_fb]
    kfb = control.ss(*Kfb)
    ref = control.ss(*F) - kfb * control.ss(*M)
    want = np.concatenate([ref(1j * OMEGA), kfb(1j * OMEGA)], axis=1)
    got = freqresp(*K, OMEGA)
    np.testing.assert_allclose(got, np.moveaxis(want, -1, 0), rtol=1e-9, atol=1e-12)
    # nominal plant: q = M r, so r -> ze = We (M r - q) vanishes (inputs wd 0:2, r 2:4)
    cl = closed_loop(P, K, 4, 2)
    Fcl = freqresp(*cl, OMEGA)
    assert np.abs(Fcl[:, 2:4, 2:4]).max() < 1e-9
    # and the closed loop through following_plant with K_fb is the same interconnection
    fp = following_plant(P, 2, F, M)
    np.testing.assert_allclose(freqresp(*closed_loop(fp, Kfb, 2, 2), OMEGA), Fcl, atol=1e-9)


@pytest.mark.slow
def test_model_following_robust_synthesis_keeps_the_margin_and_tracks_m() -> None:
    jac, A, B, G0, W1, W2, w, tc = _coupled_problem(1.3)
    res = synthesize(G0, W1, W2, w, torque=tc, method="mimo", reference="model-following")
    assert res.gamma <= 1.0 + 1e-9
    comp = coerce_compensator(res.K, 2, "two-dof")
    loop = mg.TorqueLoop.from_closed_loop(A, B, jac, comp)
    assert mg.loop_margins(loop).torque.multiloop_lower >= 1.3 * (1 - 1e-3)
    Pn = _ss_arrays(build_augmented_plant_mimo(G0, W1, W2, w, "two-dof"))
    Fcl = freqresp(*closed_loop(Pn, (res.A, res.B, res.C, res.D), 4, 2), OMEGA)
    assert np.abs(Fcl[:, 2:4, 2:4]).max() < 1e-7  # r -> ze: the nominal loop follows M


def test_model_following_is_checked() -> None:
    G0, W1, W2, w = _siso_problem()
    with pytest.raises(ParameterError, match="reference must be"):
        SynthesisSettings(reference="model")
    with pytest.raises(ParameterError, match="robust two-dof design"):
        synthesize(G0, W1, W2, w, reference="model-following")
    with pytest.raises(ParameterError, match="torque_channel_scale must be positive"):
        SynthesisSettings(torque_channel_scale=(1.0, 0.0))
    with pytest.raises(ParameterError, match="torque_channel_scale has 2 entries for 1"):
        synthesize(G0, W1, W2, w, torque=tc1(0.5), method="mimo", torque_channel_scale=(1.0, 2.0))
    steep = control.tf([8.0], [1.0, 6.0, 12.0, 8.0])  # relative degree 3 > M's 2
    with pytest.raises(ParameterError, match="improper"):
        model_prefilter([steep], [w.M[0]])
    nonmin = control.tf([-1.0, 4.0], [1.0, 3.2, 4.0])  # a zero at s = 4
    with pytest.raises(ParameterError, match="unstable"):
        model_prefilter([nonmin], [w.M[0]])


@pytest.mark.slow
def test_torque_channel_scale_designs_a_larger_disk_on_that_channel() -> None:
    # |alpha c_k (S_kk - 1/2)| <= 1 follows from the D-scaled bound: the loop-at-a-time disk
    # margin of channel k, measured by margins.py, is at least alpha c_k
    jac, A, B, G0, W1, W2, w, tc = _coupled_problem(0.6)
    res = synthesize(G0, W1, W2, w, torque=tc, method="mimo", torque_channel_scale=(1.0, 2.2))
    assert res.torque_channel_margins == pytest.approx((0.6, 1.32))
    comp = coerce_compensator(res.K, 2, "two-dof")
    lat = mg.loop_margins(mg.TorqueLoop.from_closed_loop(A, B, jac, comp)).torque
    alphas = np.asarray(lat.loop_at_a_time)
    assert alphas[0] >= 0.6 * (1 - 1e-3) and alphas[1] >= 1.32 * (1 - 1e-3)
    # the uniform design of the same level does not give channel 2 that disk: the scale acts
    uni = synthesize(G0, W1, W2, w, torque=tc, method="mimo")
    lat_u = mg.loop_margins(
        mg.TorqueLoop.from_closed_loop(A, B, jac, coerce_compensator(uni.K, 2, "two-dof"))
    ).torque
    assert np.asarray(lat_u.loop_at_a_time)[1] < 1.32
