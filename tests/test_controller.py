"""The real-time controller: discrete loop vs the continuous simulation, and bad input."""

from __future__ import annotations

import json

import control
import numpy as np
import pytest

from scara_robust import load_controller
from scara_robust.cases import sr60 as paper
from scara_robust.errors import DesignFileError, ParameterError
from scara_robust.realtime.controller import discretize, run_sampled_loop
from scara_robust.sim import core as simulate


def _loop_error(result, structure, p, dt, horizon=5.0, *, reduced=False):
    """Largest gap between the sampled loop and the continuous simulation of the same K."""
    ctrl = load_controller(result_path(result), structure=structure, dt=dt, reduced=reduced)
    ctrl.reset()
    box = result[0].box
    _, q_discrete = run_sampled_loop(ctrl, result[0].robot.plant(box, p), horizon, x0=paper.SIM_X0)
    if reduced:
        red = result[0].controller_fit[structure].reduction.compensator
        B = np.hstack([red.B_r, red.B_q]) if structure == "two-dof" else red.B_r
        D = np.hstack([red.D_r, red.D_q]) if structure == "two-dof" else red.D_r
        K = control.ss(red.A, B, red.C, D)
    else:
        K = result[0].synthesis[structure].K
    sim = simulate.simulate_grid(
        result[0].robot,
        box,
        p[None, :],
        K=K,
        structure=structure,
        horizon=horizon,
        x0=paper.SIM_X0,
        output_dt=0.01,
    )
    idx = np.round(sim.t / dt).astype(int)
    return np.abs(q_discrete[idx] - sim.q[0]).max(axis=0)


def result_path(small_design):
    return small_design[1]


@pytest.mark.parametrize("structure", ["two-dof", "prefilter"])
@pytest.mark.parametrize("vertex", ["nominal", "corner"])
def test_discrete_loop_matches_continuous_simulation(small_design, structure, vertex):
    """A 2 kHz sampled loop stays within 1e-3 rad (m) of the continuous closed loop."""
    box = small_design[0].box
    p = box.nominal if vertex == "nominal" else box.low.copy()
    err = _loop_error(small_design, structure, p, dt=5e-4)
    assert err.max() < 1e-3, err


def test_discrete_loop_converges_at_first_order(small_design):
    """The gap is the sample-and-hold's half-period delay: halving dt halves it.

    Measured here: 1.1e-3 rad at 1 kHz and 5.4e-4 rad at 2 kHz on the (2 kg, low-friction)
    corner; the same gap appears without compensator, so it is not the discretization of K.
    """
    box = small_design[0].box
    e1 = _loop_error(small_design, "two-dof", box.low.copy(), dt=1e-3).max()
    e2 = _loop_error(small_design, "two-dof", box.low.copy(), dt=5e-4).max()
    assert 1.7 < e1 / e2 < 2.3, (e1, e2)


def test_without_compensator_is_plain_ctc(small_design, sr60):
    _, path = small_design
    ctrl = load_controller(path, structure=None)
    q, qd, r = np.array([0.1, 0.2, 0.05, 0.3]), np.array([0.5, -0.2, 0.1, 0.0]), np.zeros(4)
    from scara_robust.model.ctc import ComputedTorque

    ref = ComputedTorque(sr60.nominal_model, sr60.friction_nominal).torque(q, qd, r)
    np.testing.assert_allclose(ctrl.update(q, qd, r), ref, atol=1e-12)


def test_reset_restores_the_response(small_design):
    _, path = small_design
    ctrl = load_controller(path, structure="two-dof", dt=1e-3)
    q, qd = np.zeros(4), np.zeros(4)
    first = [ctrl.update(q, qd, np.full(4, 0.1)).copy() for _ in range(50)]
    ctrl.reset()
    again = [ctrl.update(q, qd, np.full(4, 0.1)).copy() for _ in range(50)]
    np.testing.assert_array_equal(np.array(first), np.array(again))
    assert np.linalg.norm(first[-1] - first[0]) > 0  # the compensator has dynamics


def test_zoh_and_tustin_agree_at_low_frequency(small_design):
    result, _ = small_design
    from scara_robust.io.design import ControllerSpec

    res = result.synthesis["two-dof"]
    spec = ControllerSpec(
        "two-dof",
        res.A,
        res.B,
        res.C,
        res.D,
        res.input_names,
        res.output_names,
        res.gamma,
        res.verified_norm,
    )
    dt = 1e-3
    for method in ("tustin", "zoh"):
        d = discretize(spec, dt, method=method)
        z = np.exp(1j * 0.5 * dt)
        Hd = d.Cd @ np.linalg.solve(z * np.eye(d.Ad.shape[0]) - d.Ad, d.Bd) + d.Dd
        Hc = res.C @ np.linalg.solve(0.5j * np.eye(res.A.shape[0]) - res.A, res.B) + res.D
        np.testing.assert_allclose(Hd, Hc, rtol=1e-2, atol=1e-3 * np.abs(Hc).max())


def test_bad_controller_input(small_design, tmp_path):
    _, path = small_design
    with pytest.raises(ParameterError, match="largest stable period of this design is"):
        load_controller(path, structure="two-dof", dt=0.1)
    with pytest.raises(ParameterError, match="positive"):
        load_controller(path, structure="two-dof", dt=-1.0)
    with pytest.raises(DesignFileError, match="no 'robust' controller"):
        load_controller(path, structure="robust")
    with pytest.raises(DesignFileError, match="not found"):
        load_controller(tmp_path / "missing.json")


def test_reduced_controller_at_1khz_converges_at_first_order(small_design):
    """The reduced compensator the design stores (load_controller's default): its 1 kHz loop
    on the nonlinear plant matches its continuous closed loop to the first-order sampling
    error (halving dt halves the gap), as the synthesized one does."""
    box = small_design[0].box
    e1 = _loop_error(small_design, "two-dof", box.low.copy(), dt=1e-3, reduced=True).max()
    e2 = _loop_error(small_design, "two-dof", box.low.copy(), dt=5e-4, reduced=True).max()
    assert 1.7 < e1 / e2 < 2.3, (e1, e2)
    assert e1 < 2e-3
    ref = _loop_error(small_design, "two-dof", box.low.copy(), dt=1e-3).max()
    assert e1 == pytest.approx(ref, rel=0.3)  # the same sampling error as the full K


def test_default_controller_is_the_reduced_one_at_the_design_period(small_design, tmp_path):
    result, path = small_design
    ctrl = load_controller(path)
    red = result.controller_fit["two-dof"].reduction
    assert ctrl.compensator.Ad.shape == (red.order_after, red.order_after)
    assert ctrl.dt == 1e-3  # no --dt: 1 ms
    doc = json.loads(path.read_text())
    doc["controllers"]["two-dof"]["sampled"]["dt"] = 4e-3
    assert doc["robot"]["urdf_base"] == "package"  # the bundled SR 60: the copy finds it
    other = tmp_path / "design.json"
    other.write_text(json.dumps(doc))
    assert load_controller(other).dt == 4e-3
    full = load_controller(path, reduced=False)
    assert full.compensator.Ad.shape == (red.order_before, red.order_before)


def test_refusals_leave_the_state_untouched(small_design):
    _, path = small_design
    ctrl = load_controller(path)
    q = np.zeros(4)
    for _ in range(20):
        ctrl.update(q, q, np.full(4, 0.1))
    state = ctrl.state
    for bad in ([np.nan, 0, 0, 0], np.zeros(3), np.zeros((4, 1)), "abc", [0, 0, 0, np.inf]):
        with pytest.raises(ParameterError):
            ctrl.update(bad, q, q)
        with pytest.raises(ParameterError):
            ctrl.update(q, q, bad)
        np.testing.assert_array_equal(ctrl.state, state)
    tau = ctrl.update(q, q, np.full(4, 0.1))
    assert np.all(np.isfinite(tau))


def test_unstable_compensator_is_refused_at_load(small_design, tmp_path):
    _, path = small_design
    doc = json.loads(path.read_text())
    red = doc["controllers"]["two-dof"]["reduced"]
    red["A"] = (np.array(red["A"]) + 5 * np.eye(len(red["A"]))).tolist()
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(DesignFileError, match="edited or is corrupt"):
        load_controller(bad)
    load_controller(bad, reduced=False)  # the synthesized one is still fine
    # a feedforward compensator must be stable itself
    doc = json.loads(path.read_text())
    pre = doc["controllers"]["prefilter"]
    pre["A"] = (np.array(pre["A"]) + 5 * np.eye(len(pre["A"]))).tolist()
    bad.write_text(json.dumps(doc))
    with pytest.raises(DesignFileError, match="compensator is unstable"):
        load_controller(bad, structure="prefilter", reduced=False)


def test_an_unstable_two_dof_mode_is_refused_by_the_closed_loop_check(small_design, tmp_path):
    """H∞ compensators need not be stable, so a two-dof K is not refused for an unstable pole
    (the walk-through notebook's arm has one, 0.0065 ± 2.55j, in a stable loop); what is
    refused is a closed loop that is unstable at some vertex."""
    _, path = small_design
    doc = json.loads(path.read_text())
    spec = doc["controllers"]["two-dof"]
    A = np.array(spec["A"])
    # a tiny unstable mode that no input or output sees: the closed loop keeps it, so the
    # load must refuse it through the closed-loop check, not through an open-loop one
    n = len(A)
    A2 = np.zeros((n + 1, n + 1))
    A2[:n, :n] = A
    A2[n, n] = 0.5
    spec["A"] = A2.tolist()
    spec["B"] = np.vstack(
        [np.array(spec["B"]), np.zeros((1, np.array(spec["B"]).shape[1]))]
    ).tolist()
    spec["C"] = np.hstack(
        [np.array(spec["C"]), np.zeros((np.array(spec["C"]).shape[0], 1))]
    ).tolist()
    bad = tmp_path / "hidden.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(ParameterError, match="unstable"):
        load_controller(bad, reduced=False)


def test_joint_names_in_any_order(small_design):
    """A ROS ``JointState`` comes ordered by name: ``names=`` reorders the arrays in and the
    torques out; mappings by name are read the same; a wrong name set is refused untouched."""
    _, path = small_design
    a = load_controller(path, structure="two-dof", dt=1e-3)
    b = load_controller(path, structure="two-dof", dt=1e-3)
    c = load_controller(path, structure="two-dof", dt=1e-3)
    names = a.joint_names
    assert names == ("joint1", "joint2", "joint3", "joint4")
    order = [2, 0, 3, 1]
    shuffled = [names[i] for i in order]
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, qd, r = (rng.normal(size=4) * 0.3 for _ in range(3))
        tau = a.update(q, qd, r)
        tau_b = b.update(q[order], qd[order], r[order], names=shuffled)
        np.testing.assert_array_equal(tau_b, tau[order])
        by_name = [dict(zip(names, v, strict=True)) for v in (q, qd, r)]
        np.testing.assert_array_equal(c.update(*by_name), tau)
    state = b.state
    with pytest.raises(ParameterError, match=r"missing \['joint2'\]"):
        b.update(q[:3], qd[:3], r[:3], names=shuffled[:3])
    with pytest.raises(ParameterError, match="repeated"):
        b.update(q, qd, r, names=["joint1", "joint1", "joint2", "joint3"])
    with pytest.raises(ParameterError, match=r"unknown \['finger'\]"):
        c.update({**by_name[0], "finger": 0.0}, by_name[1], by_name[2])
    np.testing.assert_array_equal(b.state, state)
