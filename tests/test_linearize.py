"""Closed-loop linearization: analytic vs finite differences, nominal = G0, stability."""

from __future__ import annotations

import numpy as np
import pytest

from scara_robust.cases import sr60 as paper
from scara_robust.errors import ParameterError, UnstableVertexError
from scara_robust.lti import linearize
from scara_robust.model.ctc import TrackingGains
from scara_robust.model.uncertainty import UncertaintyBox


def test_nominal_vertex_is_g0(sr60, box):
    sys = linearize.linearize_vertex(sr60, box)
    G0 = linearize.g0(TrackingGains.uniform(4))
    np.testing.assert_allclose(sys.A, G0.A, atol=1e-9)
    np.testing.assert_allclose(sys.B, G0.B, atol=1e-9)
    # and G0 is diag(4 / (s^2 + 3.2 s + 4)) as the paper writes
    for s in (0.3j, 2j, 1 + 5j):
        np.testing.assert_allclose(G0(s), np.eye(4) * 4 / (s**2 + 3.2 * s + 4), atol=1e-12)
    assert sys.input_labels == ["yr1", "yr2", "yr3", "yr4"]
    assert sys.output_labels == ["q1", "q2", "q3", "q4"]


@pytest.mark.parametrize("q0", [None, [0.3, 1.2, 0.05, -0.7], [0.0, -np.pi / 2, 0.0, 0.0]])
def test_analytic_matches_finite_differences(sr60, box, q0):
    for p in box.grid(2)[[0, 7, 19, 31]]:
        a = linearize.linearize_vertex(sr60, box, p, q0=q0, method="analytic")
        f = linearize.linearize_vertex(sr60, box, p, q0=q0, method="fd")
        np.testing.assert_allclose(a.A, f.A, atol=1e-6)
        np.testing.assert_allclose(a.B, f.B, atol=1e-6)


def test_ctc_alone_is_stable_with_margin_at_every_vertex(sr60, box):
    fam = linearize.linearize_family(sr60, box, levels=3)
    assert len(fam) == 243
    assert fam.max_real_pole.max() < -0.05
    # joint 3 is decoupled and only sees the friction and mass mismatch
    assert np.all(np.abs(fam.A[:, 2, [0, 1, 3, 4, 5, 7]]) < 1e-12)


def test_family_with_several_operating_points(sr60, box):
    ops = [[0, q2, 0, 0] for q2 in (-np.pi / 2, 0.0, np.pi / 2)]
    fam = linearize.linearize_family(sr60, box, levels=2, operating_points=ops)
    assert len(fam) == 96
    assert fam.q0.shape == (96, 4)


def test_unstable_vertex_is_named(sr60):
    # over-compensating friction on joint 4 (3 N m s/rad that is not there) destabilizes computed torque (docs/paper.md §3 item 4)
    wild = UncertaintyBox.from_rows([("Fv4", 3.0, 0.0, 3.0, "friction", 3)])
    with pytest.raises(UnstableVertexError, match=r"Fv4=0, .*poles") as info:
        linearize.linearize_family(sr60, wild, levels=3)
    assert info.value.poles is not None and info.value.poles.real.max() > 0


def test_bad_operating_point(sr60, box):
    with pytest.raises(ParameterError, match="4 entries"):
        linearize.linearize_family(sr60, box, levels=1, operating_points=[[0, 0]])


def test_affine_offset_is_the_gravity_mismatch(sr60, box):
    """On the SR 60 only joint 3 has an offset: (m_true - m_nom) g / (m3 + m_true).

    A heavier payload than modelled sags (positive q3 points down), a lighter one rises.
    """
    fam = linearize.linearize_family(sr60, box, levels=3)
    m_true = fam.params[:, 0]
    m3, m_nom, g = paper.LINK_MASSES[2], box.nominal[0], 9.81
    expected = (m_true - m_nom) * g / (m3 + m_true)
    np.testing.assert_allclose(fam.accel_offset[:, 2], expected, atol=1e-9)
    np.testing.assert_allclose(fam.accel_offset[:, [0, 1, 3]], 0, atol=1e-9)


def test_residual_bound(sr60, box):
    corners = box.grid(2)
    bound = linearize.residual_bound(sr60, box, corners, n_samples=50)
    # it contains the gravity offset of joint 3 (the largest is the 2 kg corner: 9.81 / 5)
    assert bound[2] == pytest.approx(9.81 / 5, rel=1e-9)
    assert np.all(bound[[0, 1, 3]] > 0.05)
    # the nominal closed loop is exactly linear: no residual at all
    assert np.all(linearize.residual_bound(sr60, box, box.nominal[None], n_samples=50) < 1e-9)
    # a smaller envelope misses less
    small = linearize.residual_bound(
        sr60, box, corners, n_samples=50, q_amplitude=0.1, qd_amplitude=0.1
    )
    assert np.all(small[[0, 1, 3]] < bound[[0, 1, 3]])


def test_distributed_linearization_is_bit_identical(sr60):
    pytest.importorskip("dask.distributed", reason="dask[distributed] is an optional extra")
    import warnings

    from scara_robust.parallel import ParallelSettings

    box = paper.table1_box()
    P = box.grid(2)
    here = linearize.linearize_family(sr60, box, params=P)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        there = linearize.linearize_distributed(
            sr60, box, P, ParallelSettings(scheduler="local:2", chunk_size=5)
        )
    for key in ("params", "q0", "A", "B", "max_real_pole", "accel_offset"):
        assert np.array_equal(getattr(here, key), getattr(there, key)), key
    assert len(there.systems) == len(here.systems) == len(P)


def test_operating_point_members_equal_single_point_linearizations(sr60, box):
    # a linearization that ignored its operating point would give the q = 0 plant everywhere
    ops = [[0.0, -np.pi / 2, 0.0, 0.0], [0.4, 1.0, 0.05, -0.7]]
    P = box.grid(2)[[0, 13, 31]]
    fam = linearize.linearize_family(sr60, box, params=P, operating_points=ops)
    assert len(fam) == 6
    for i, (p, q0) in enumerate(zip(fam.params, fam.q0, strict=True)):
        single = linearize.linearize_vertex(sr60, box, p, q0=q0)
        np.testing.assert_allclose(fam.A[i], single.A, atol=1e-12)
        np.testing.assert_allclose(fam.B[i], single.B, atol=1e-12)
    # and the operating point matters: the elbow at -pi/2 couples joints 1 and 2 differently
    at_zero = linearize.linearize_vertex(sr60, box, P[0])
    assert np.abs(fam.A[0] - at_zero.A).max() > 1e-3


def test_unstable_vertex_names_the_joint_and_the_gains_that_fix_it(sr60):
    from scara_robust.lti import gains as G

    wild = UncertaintyBox.from_rows([("Fv4", 3.0, 0.0, 3.0, "friction", 3)])
    with pytest.raises(UnstableVertexError, match="joint 'joint4'") as info:
        linearize.linearize_family(sr60, wild, levels=3)
    assert info.value.joint == "joint4"
    with pytest.raises(
        UnstableVertexError, match=r"Smallest gains that fix it: bandwidth raised on joint4"
    ) as info:
        G.linearize_stable_family(sr60, wild)
    choice = G.stabilizing_gains(sr60, wild)
    assert choice.scale[:3] == (1.0, 1.0, 1.0) and choice.scale[3] > 1
    # the gains it gives work, with margin; a 10 % smaller bandwidth on joint 4 does not
    fam = linearize.linearize_family(sr60, wild, levels=3, gains=choice.gains)
    assert fam.max_real_pole.max() < -choice.margin
    # the closed form: over-compensated friction 3 N m s/rad on D44 needs lambda1 > 3 / D44
    smaller = TrackingGains(
        choice.gains.lambda0 * [1, 1, 1, 0.81], choice.gains.lambda1 * [1, 1, 1, 0.9]
    )
    fam = linearize.linearize_family(sr60, wild, levels=3, gains=smaller, check_stability=False)
    assert fam.max_real_pole.max() >= -choice.margin


@pytest.mark.parametrize(("l0", "l1"), [(1e12, 3.2), (4.0, 1e9)])
def test_gains_beyond_any_sample_rate_are_refused(sr60, box, l0, l1):
    from scara_robust.lti import gains as G

    with pytest.raises(ParameterError, match="valid range is 0 < lambda0 <= 1e\\+08"):
        G.check_gains(TrackingGains.uniform(4, l0, l1))


def test_family_size_is_refused_before_work(sr60, box):
    with pytest.raises(ParameterError, match="more than the limit"):
        linearize.linearize_family(sr60, box, levels=1000)
    with pytest.raises(ParameterError, match="more than the limit of 100"):
        linearize.linearize_family(
            sr60, box, levels=3, max_vertices=100, operating_points=[[0, 0, 0, 0]]
        )
