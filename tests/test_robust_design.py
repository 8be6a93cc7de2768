"""The robust two-dof design of the SR 60 (``docs/robust_design.md``, issue 11 item 5).

References independent of the code under test: Pinocchio's ``crba`` for the inertia ratios,
the balanced disk's closed-form gain range, stability of the vertex loops with the torque
scaled inside that range (eigenvalues of the loop rebuilt from the linearization), and the
reference model's response from ``scipy.signal.lsim``.
"""

from __future__ import annotations

import itertools

import numpy as np
import pinocchio as pin
import pytest
import scipy.signal

from scara_robust.app import robust_target
from scara_robust.app.commands._common import ROBUST_STABILITY_MARGIN, ROBUST_TORQUE_DISK_MARGIN
from scara_robust.app.pipeline import DesignSettings, _nominal_jacobians, run_design
from scara_robust.app.simulations import run_simulations
from scara_robust.app.summary import summary_document
from scara_robust.cases import sr60
from scara_robust.errors import ParameterError
from scara_robust.io import schema
from scara_robust.model.structure import coerce_compensator
from scara_robust.synthesis import margins as mg
from scara_robust.synthesis.margins import disk_gain_margin


def _crba_ratio(robot, box, params):
    nominal = robot.plant(box)
    vertex = robot.plant(box, params)
    q = np.zeros(robot.n)
    Mn = pin.crba(nominal.model, nominal.model.createData(), q)
    Mv = pin.crba(vertex.model, vertex.model.createData(), q)
    return np.diag(Mn @ np.linalg.inv(Mv))


def test_channel_disks_cover_the_payloads_gain_change_and_the_target():
    robot, box = sr60.sr60_robot(), sr60.table1_box()
    gains = sr60.sr60_case().gains
    lo, hi = robust_target.channel_gain_range(robot, box, gains, np.zeros(4))
    light, heavy = np.array(box.nominal, float), np.array(box.nominal, float)
    light[0], heavy[0] = box.parameters[0].low, box.parameters[0].high
    x = np.stack([np.ones(4), _crba_ratio(robot, box, light), _crba_ratio(robot, box, heavy)])
    np.testing.assert_allclose(hi, x.max(axis=0), rtol=1e-9)
    np.testing.assert_allclose(lo, x.min(axis=0), rtol=1e-9)
    assert hi[3] == pytest.approx(1.5, abs=0.01)  # the payload is most of joint 4's inertia
    target = 0.4
    alpha = robust_target.torque_channel_margins(robot, box, gains, np.zeros(4), target)
    g_lo, g_hi = disk_gain_margin(target)
    for k in range(4):
        a_lo, a_hi = disk_gain_margin(float(alpha[k]))
        # the channel's disk holds the target disk's gains times the payload's gain change,
        # with equality on the side that binds
        assert a_hi >= hi[k] * g_hi * (1 - 1e-12) and a_lo <= lo[k] * g_lo * (1 + 1e-12)
        assert min(a_hi / (hi[k] * g_hi), lo[k] * g_lo / a_lo) == pytest.approx(1.0, abs=1e-9)


def test_robust_options_are_checked():
    with pytest.raises(ParameterError, match="joint_emphasis"):
        DesignSettings(torque_disk_margin=0.4, joint_emphasis=(1.0, -2.0))
    with pytest.raises(ParameterError, match="disturbance_emphasis"):
        DesignSettings(torque_disk_margin=0.4, disturbance_emphasis=0.0)
    with pytest.raises(ParameterError, match="joint_emphasis has 2 entries for 4 joints"):
        run_design(sr60.sr60_robot(), torque_disk_margin=0.4, joint_emphasis=(1.0, 2.0), levels=2)


def _rms_reduction(sims, t):
    # M = G0 = 4 / (s^2 + 3.2 s + 4) on every joint, r = sin t, zero initial state
    lam0, lam1 = sr60.CTC_LAMBDA0, sr60.CTC_LAMBDA1
    _, y, _ = scipy.signal.lsim(([lam0], [1.0, lam1, lam0]), np.sin(t), t)
    worst = {k: np.sqrt(np.mean((v.q - y[None, :, None]) ** 2, axis=1)).max(axis=0)
             for k, v in sims.items()}  # fmt: skip
    return worst["without"] / worst["two-dof"]


def _tolerates_torque_gains(design, alpha):
    """Every vertex stays stable with each torque channel scaled by a gain of the disk
    ``alpha`` (all 16 corners of the gain box): a sampled check of the margin claimed."""
    jac = _nominal_jacobians(design.robot, design.box, design.gains, design.family)
    comp = coerce_compensator(design.synthesis["two-dof"].K, 4, "two-dof")
    g = disk_gain_margin(alpha)
    worst = -np.inf
    for A, B in zip(design.family.A, design.family.B, strict=True):
        loop = mg.TorqueLoop.from_closed_loop(A, B, jac, comp)
        n, c = 4, loop.compensator
        Kx = np.hstack([loop.J_q + loop.J_yr @ c.D_q, loop.J_qd])
        for gains in itertools.product(g, repeat=n):
            Bg = loop.B_p @ np.diag(gains)  # tau -> G tau at the plant's input
            top = np.hstack([loop.A_p + Bg @ Kx, Bg @ loop.J_yr @ c.C])
            bottom = np.hstack([c.B_q @ np.eye(n, 2 * n), c.A])
            worst = max(worst, np.linalg.eigvals(np.vstack([top, bottom])).real.max())
    return worst


@pytest.mark.slow
def test_sr60_robust_design_meets_both_targets_and_keeps_five_times_the_reduction():
    target, k_target = ROBUST_TORQUE_DISK_MARGIN, ROBUST_STABILITY_MARGIN
    design = run_design(
        sr60.sr60_robot(),
        structures=("two-dof",),
        torque_disk_margin=target,
        stability_margin=k_target,
        n_validation=50,
    )
    assert design.passed, [v.name for v in design.failed]
    res = design.synthesis["two-dof"]
    assert res.gamma <= 1.0 + 1e-9 and res.torque_channel_margins[3] > target
    # the worst vertex's multiloop disk margin at the torque, measured after the synthesis
    fm = design.controller_fit["two-dof"].margins
    assert fm.worst.torque.multiloop_lower >= target
    # ... and checked by sampling inside it: every vertex with every corner of its gains
    assert _tolerates_torque_gains(design, 0.999 * target) < 0.0
    # the certificate over the box and the configuration range
    assert design.certificates is not None and design.certificates.configuration
    cert = design.certificates.certificates["two-dof"]
    assert cert.k_lower >= k_target and cert.configuration_range
    # summary.json states what the synthesis was made for
    doc = summary_document(design, None, None, dict(design.timings))
    schema.validate(doc, schema.SUMMARY_SCHEMA)
    rob = doc["synthesis"]["two-dof"]["robust"]
    assert rob["torque_disk_margin"] == target
    assert rob["torque_channel_margins"] == pytest.approx(list(res.torque_channel_margins))
    assert any("robust two-dof design" in note for note in design.notes)
    # the nonlinear worst-vertex RMS reduction of the paper's experiment, every joint
    sims = run_simulations(design)
    red = _rms_reduction(sims, sims["without"].t)
    assert np.all(red >= 5.0), red


def test_command_line_robust_options(capsys, monkeypatch, tmp_path):
    import argparse

    from scara_robust.app import cli
    from scara_robust.app.commands._common import robust_targets

    def ns(**kw):
        base = dict(torque_disk_margin=None, stability_margin=None, robust=False)
        base.update(kw)
        return argparse.Namespace(**base)

    got = robust_targets(ns(robust=True, joint_emphasis="2", disturbance_emphasis=3.0), 4)
    assert got == {
        "torque_disk_margin": ROBUST_TORQUE_DISK_MARGIN,
        "stability_margin": ROBUST_STABILITY_MARGIN,
        "joint_emphasis": (2.0, 2.0, 2.0, 2.0),
        "disturbance_emphasis": 3.0,
    }
    assert robust_targets(ns(robust=True, torque_disk_margin=0.3), 4)["torque_disk_margin"] == 0.3
    with pytest.raises(ParameterError, match="has 3 values"):
        robust_targets(ns(robust=True, joint_emphasis="1,2,3"), 4)
    # --robust designs the two-dof structure unless --structure says otherwise
    import scara_robust.app.commands.design as design_cmd

    seen = {}
    monkeypatch.setattr(
        design_cmd, "run_design", lambda r, b, s, **kw: seen.setdefault("s", s) and 1 / 0
    )
    parser = cli.build_parser()
    urdf0 = str(sr60.sr60_urdf_path())
    for extra, want in (([], ("two-dof",)), (["--structure", "both"], ("prefilter", "two-dof"))):
        seen.clear()
        args = parser.parse_args(
            ["design", urdf0, "--out", str(tmp_path / "x.json"), "--robust", *extra]
        )
        with pytest.raises(ZeroDivisionError):
            design_cmd.run(args)
        assert set(seen["s"].structures) == set(want) and seen["s"].torque_disk_margin == 0.4
    # the emphasis without a robust design: one message of the package, no traceback
    urdf = str(sr60.sr60_urdf_path())
    argv = ["design", urdf, "--out", "/nonexistent-dir/x/design.json", "--joint-emphasis", "2"]
    assert cli.main(argv) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--robust or --torque-disk-margin" in err[0], err
