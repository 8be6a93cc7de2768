"""Batched nonlinear simulation: accuracy against solve_ivp, determinism, compensators,
divergence, bad input, outputs and scale-out."""

from __future__ import annotations

import concurrent.futures
import dataclasses
import functools
import json
import multiprocessing
import os
import warnings

import control
import numpy as np
import pytest

from scara_robust.cases import sr60 as paper
from scara_robust.errors import DivergenceError, SimulationError
from scara_robust.io.trajectories import load_trajectories, save_trajectories
from scara_robust.model.uncertainty import UncertaintyBox
from scara_robust.render.joint_plot import plot_joint_family
from scara_robust.sim import core as simulate

from .pixels import coloured_fraction, panel_frames

# The paper's initial state x(0) = [0, 0, 0, 0, 1, 1, 1, 0] (the simulation layer's own default is
# the arm at rest).
simulate_grid = functools.partial(simulate.simulate_grid, x0=paper.SIM_X0)
simulate_reference = functools.partial(simulate.simulate_reference, x0=paper.SIM_X0)
check_accuracy = functools.partial(simulate.check_accuracy, x0=paper.SIM_X0)

STRUCTURES = ("without", "prefilter", "two-dof")


def _K(structure: str, **kw: float) -> control.StateSpace | None:
    return None if structure == "without" else simulate.example_compensator(structure, 4, **kw)


@pytest.fixture(scope="module")
def three_vertices(box):
    """Nominal vertex and two opposite corners of Table 1."""
    return np.array([box.nominal, box.low, box.high])


# ----------------------------------------------------------------------------------------------
# accuracy and determinism
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("structure", STRUCTURES)
def test_batched_matches_tight_solve_ivp(sr60, box, three_vertices, structure):
    # Reference: one DOP853 solve per vertex at rtol 1e-10 (simulate_reference). The test
    # compensator's 50 rad/s roll-off keeps the reference affordable; the stiff case is below.
    K = _K(structure, fast_pole=50.0)
    res = simulate_grid(sr60, box, three_vertices, K=K)
    q_ref, _ = simulate_reference(sr60, box, three_vertices, res.t, K=K, rtol=1e-10)
    err = np.abs(res.q - q_ref).max(axis=1)  # (3 vertices, 4 joints), rad or m
    assert err.max() < 1e-6, err
    assert res.n_diverged == 0
    assert res.t[-1] == pytest.approx(paper.SIM_HORIZON_S)


@pytest.mark.parametrize("structure", ["prefilter", "two-dof"])
def test_stiff_compensator_is_integrated_exactly(sr60, box, three_vertices, structure):
    # A 1000 rad/s pole: classical RK4 at the robot's step (10 ms) would be unstable
    # (|h lambda| = 10 > 2.8); the exponential scheme takes it in its linear part.
    K = _K(structure, fast_pole=1000.0)
    P = three_vertices[1:]
    res = simulate_grid(sr60, box, P, K=K, horizon=2.0)
    assert res.dt >= 0.005
    q_ref, _ = simulate_reference(sr60, box, P, res.t, K=K, rtol=1e-10)
    assert np.abs(res.q - q_ref).max() < 1e-6
    with pytest.raises(DivergenceError):
        simulate_grid(sr60, box, P, K=K, horizon=2.0, method="rk4", dt=0.01)


def test_check_accuracy_reports_the_deviation(sr60, box, three_vertices):
    res = simulate_grid(sr60, box, three_vertices, horizon=5.0)
    rep = check_accuracy(res, sr60, box, [0, 2], tolerance=1e-6)
    assert rep.ok and rep.max_error.shape == (2, 4)
    coarse = simulate_grid(sr60, box, three_vertices, horizon=5.0, dt=0.05, order=3)
    rep2 = check_accuracy(coarse, sr60, box, [2], tolerance=1e-6)
    assert not rep2.ok  # a coarse low-order run is caught


def test_runs_are_bit_identical(sr60, box):
    P = box.grid(2)[::5]
    K = _K("two-dof")
    a = simulate_grid(sr60, box, P, K=K, horizon=3.0)
    b = simulate_grid(sr60, box, P, K=K, horizon=3.0)
    assert np.array_equal(a.q, b.q) and np.array_equal(a.qd, b.qd)
    # at the same step, a vertex's result does not depend on the batch it is simulated in (the
    # automatic step does: it follows the fastest pole of the batch)
    c = simulate_grid(sr60, box, P[2:4], K=K, horizon=3.0, dt=a.dt)
    assert np.array_equal(c.q, a.q[2:4])


def test_nominal_vertex_follows_the_linear_closed_loop(sr60, box):
    # On the nominal plant computed torque is exact: q = G0 y_r = M r plus the response to x0.
    res = simulate_grid(sr60, box, box.nominal[None], horizon=10.0)
    _, y_model = simulate.reference_model_response(res.t, 4)
    G0 = control.ss([[0, 1], [-4, -3.2]], [[0], [4]], [[1, 0]], [[0]])
    free = control.initial_response(G0, res.t, [0.0, 1.0]).outputs
    expected = y_model + np.outer(free, [1.0, 1.0, 1.0, 0.0])
    # joint 3 is offset by nothing at the nominal payload (gravity is compensated exactly)
    assert np.abs(res.q[0] - expected).max() < 1e-7


# ----------------------------------------------------------------------------------------------
# compensators
# ----------------------------------------------------------------------------------------------


def test_two_dof_compensator_reduces_the_worst_rms_error(sr60, box):
    P = box.grid(2)
    base = simulate_grid(sr60, box, P)
    comp = simulate_grid(sr60, box, P, K=_K("two-dof"))
    assert comp.structure == "two-dof"
    _, ym = simulate.reference_model_response(base.t, 4)
    m0 = simulate.tracking_metrics(base, ym)
    m1 = simulate.tracking_metrics(comp, ym)
    red = simulate.compare(m0, m1)
    assert all(x > 1.2 for x in red.worst_rms_error), red
    # the integral action removes joint 3's gravity offset
    assert abs(m0.per_joint[2].final_offset) > 0.2
    assert abs(m1.per_joint[2].final_offset) < 0.5 * abs(m0.per_joint[2].final_offset)


def test_structure_is_inferred_or_checked():
    n = 4
    pre = simulate.coerce_compensator(_K("prefilter"), n)
    two = simulate.coerce_compensator(_K("two-dof"), n)
    assert (pre.structure, two.structure) == ("prefilter", "two-dof")
    assert simulate.coerce_compensator(None, n).structure == "without"
    assert np.array_equal(two.B_q, np.asarray(_K("two-dof").B)[:, n:])
    with pytest.raises(SimulationError, match="needs K with 4 inputs"):
        simulate.coerce_compensator(_K("two-dof"), n, "prefilter")
    with pytest.raises(SimulationError, match="8 inputs"):
        simulate.coerce_compensator(_K("prefilter"), n, "two-dof")
    with pytest.raises(SimulationError, match="needs a compensator"):
        simulate.coerce_compensator(None, n, "two-dof")


@pytest.mark.parametrize(
    "K, match",
    [
        (control.ss(-np.eye(2), np.ones((2, 12)), np.ones((4, 2)), np.zeros((4, 12))), "12 inputs"),
        (control.ss(-np.eye(2), np.ones((2, 4)), np.ones((3, 2)), np.zeros((3, 4))), "3 outputs"),
        (
            control.ss(-np.eye(2), np.ones((2, 4)), np.ones((4, 2)), np.zeros((4, 4)), 0.01),
            "discrete",
        ),
        ("not a system", "StateSpace"),
    ],
)
def test_bad_compensator_is_refused(sr60, box, K, match):
    with pytest.raises(SimulationError, match=match):
        simulate_grid(sr60, box, box.nominal[None], K=K, horizon=1.0)


# ----------------------------------------------------------------------------------------------
# bad input and divergence
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"x0": [0.0] * 7}, "x0 has 7 entries"),
        ({"x0": [0.0, 0, 0, np.nan, 1, 1, 1, 0]}, "non-finite"),
        ({"horizon": 0.0}, "horizon"),
        ({"horizon": -1.0}, "horizon"),
        (
            {"reference": lambda t: np.array([np.sin(t), 0, np.inf if t > 0.5 else 0, 0])},
            "not finite",
        ),
        ({"reference": lambda t: np.zeros(3)}, "4 joint positions"),
        ({"dt": -0.01}, "dt"),
        ({"method": "euler"}, "unknown method"),
    ],
)
def test_bad_input_is_refused(sr60, box, kwargs, match):
    with pytest.raises(SimulationError, match=match):
        simulate_grid(sr60, box, box.nominal[None], **{"horizon": 1.0, **kwargs})


def test_bad_params_are_refused(sr60, box):
    with pytest.raises(SimulationError, match="params must have shape"):
        simulate_grid(sr60, box, np.zeros((2, 3)), horizon=1.0)


def _friction_box() -> UncertaintyBox:
    # nominal friction on joint 4 of 40 N m s/rad: at the 0 end, computed torque injects
    # -40 N m s/rad of damping into a joint with about 0.25 kg m^2: unstable.
    return UncertaintyBox.from_rows(
        [("m4", 3.0, 2.0, 4.0, "mass", None), ("Fv4", 40.0, 0.0, 40.0, "friction", 3)]
    )


def test_diverging_vertex_is_marked_and_the_others_finish(sr60, tmp_path):
    fbox = _friction_box()
    P = np.array([[3.0, 40.0], [3.0, 0.0], [2.0, 40.0]])
    res = simulate_grid(sr60, fbox, P, horizon=1.0, divergence_bound=50.0)
    assert res.diverged.tolist() == [False, True, False]
    t_div = res.diverged_at[1]
    assert 0 < t_div < 1.0 and np.isnan(res.diverged_at[[0, 2]]).all()
    assert np.isfinite(res.q[[0, 2]]).all()
    after = res.t > t_div
    assert np.isnan(res.q[1, after]).all() and np.isfinite(res.q[1, ~after]).all()
    _, ym = simulate.reference_model_response(res.t, 4)
    m = simulate.tracking_metrics(res, ym)
    assert m.diverged_vertices == (1,) and m.diverged == 1
    assert all(np.isfinite(j.worst_rms_error) for j in m.per_joint)
    doc = simulate.simulation_summary({"without": m})
    assert doc["without"]["diverged"] == 1 and doc["without"]["diverged_at_s"] == [t_div]
    assert "1 of 3 vertices diverged" in simulate.format_table({"without": m})
    png = plot_joint_family(res, ym, tmp_path / "div.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    frames = panel_frames(png)
    assert len(frames) == 4  # one panel per joint, each with the family drawn
    for frame in frames:
        assert coloured_fraction(png, frame) > 0.003  # curves drawn (a blank panel: 0)
    with pytest.raises(DivergenceError, match="every one of the 1 vertices"):
        simulate_grid(sr60, fbox, P[1:2], horizon=1.0, divergence_bound=50.0)


# ----------------------------------------------------------------------------------------------
# reference model, metrics, files
# ----------------------------------------------------------------------------------------------


def test_reference_model_response_is_exact():
    t = np.linspace(0.0, 20.0, 20001)
    r, ym = simulate.reference_model_response(t, 4)
    np.testing.assert_allclose(r, np.sin(t)[:, None] * np.ones(4), atol=1e-15)
    # closed form of wm^2 / (s^2 + 2 xi wm s + wm^2) driven by sin(t) from rest (wm 2, xi 0.8):
    # steady state |M(j)| sin(t + arg M(j)) plus the free response fixing y(0) = y'(0) = 0
    Mj = 4.0 / (-1.0 + 3.2j + 4.0)
    a, ph = abs(Mj), np.angle(Mj)
    sig, wd = 1.6, np.sqrt(4.0 - 1.6**2)
    y0, yd0 = -a * np.sin(ph), -a * np.cos(ph)
    c1 = y0
    c2 = (yd0 + sig * c1) / wd
    exact = a * np.sin(t + ph) + np.exp(-sig * t) * (c1 * np.cos(wd * t) + c2 * np.sin(wd * t))
    np.testing.assert_allclose(ym, exact[:, None] * np.ones(4), atol=1e-10)
    # per-joint (num, den) and transfer functions give the same
    _, ym2 = simulate.reference_model_response(
        t[:200], 4, M=[control.tf([4.0], [1.0, 3.2, 4.0])] * 4
    )
    np.testing.assert_allclose(ym2, ym[:200], atol=1e-12)


def test_metrics_on_known_trajectories(sr60, box):
    res = simulate_grid(sr60, box, box.grid(2)[:3], horizon=1.0)
    _, ym = simulate.reference_model_response(res.t, 4)
    offsets = np.array([0.1, -0.3, 0.2])
    q = ym[None] + offsets[:, None, None] * np.array([1.0, 2.0, 3.0, 4.0])
    fake = dataclasses.replace(res, q=q)
    m = simulate.tracking_metrics(fake, ym)
    for j, jm in enumerate(m.per_joint):
        assert jm.worst_rms_error == pytest.approx(0.3 * (j + 1))
        assert jm.max_spread == pytest.approx(0.5 * (j + 1))
        assert jm.final_offset == pytest.approx(-0.3 * (j + 1))
        assert jm.worst_vertex == 1
    assert [jm.unit for jm in m.per_joint] == ["rad", "rad", "m", "rad"]
    half = dataclasses.replace(fake, q=ym[None] + 0.5 * (q - ym[None]), structure="two-dof")
    red = simulate.compare(m, simulate.tracking_metrics(half, ym))
    assert red.worst_rms_error == pytest.approx((2.0,) * 4)
    assert red.max_spread == pytest.approx((2.0,) * 4)


def test_trajectories_file_and_figures(sr60, box, tmp_path):
    P = box.grid(2)[:4]
    fams = {s: simulate_grid(sr60, box, P, K=_K(s), horizon=2.0) for s in STRUCTURES}
    r, ym = simulate.reference_model_response(fams["without"].t, 4)
    path = save_trajectories(
        tmp_path / "trajectories.npz",
        without=fams["without"],
        with_={"prefilter": fams["prefilter"], "two-dof": fams["two-dof"]},
        r=r,
        y_model=ym,
        include_qd=True,
    )
    d = load_trajectories(path)
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind
    T = fams["without"].t.size
    assert d["t"].shape == (T,) and d["params"].shape == (4, 5)
    assert d["param_names"].tolist() == list(box.names)
    for key in ("q_without", "q_with", "q_with_prefilter", "q_with_two_dof", "qd_without"):
        assert d[key].shape == (4, T, 4), key
    assert np.array_equal(d["q_with"], fams["two-dof"].q)
    assert np.array_equal(d["q_with_prefilter"], fams["prefilter"].q)
    assert d["r"].shape == d["y_model"].shape == (T, 4)
    assert d["payload_mass"].tolist() == P[:, 0].tolist()
    assert str(d["urdf"]) == str(sr60.urdf_path)
    for name in ("joints_without.png", "joints_with.png"):
        fam = fams["without"] if "without" in name else fams["two-dof"]
        png = plot_joint_family(fam, ym, tmp_path / name)
        assert png.read_bytes()[:4] == b"\x89PNG"
        frames = panel_frames(png)
        assert len(frames) == 4
        for frame in frames:
            assert coloured_fraction(png, frame) > 0.003  # curves drawn (a blank panel: 0)
    with pytest.raises(SimulationError, match="other time grid"):
        short = simulate_grid(sr60, box, P, horizon=1.0)
        save_trajectories(
            tmp_path / "x.npz", without=fams["without"], with_={"two-dof": short}, r=r, y_model=ym
        )


def test_summary_section_follows_the_contract(sr60, box):
    P = box.grid(2)[:2]
    fams = {s: simulate_grid(sr60, box, P, K=_K(s), horizon=1.0) for s in STRUCTURES}
    _, ym = simulate.reference_model_response(fams["without"].t, 4)
    metrics = {k: simulate.tracking_metrics(v, ym) for k, v in fams.items()}
    doc = simulate.simulation_summary(metrics)
    for s in STRUCTURES:
        per = doc[s]["per_joint"]
        assert len(per) == 4
        assert {"worst_rms_error", "max_spread", "final_offset"} <= set(per[0])
    assert set(doc["reduction"]) == {"prefilter", "two-dof"}
    table = simulate.format_summary_table(doc)
    assert table == simulate.format_table(metrics)
    assert "two-dof" in table and "joint4" in table


# ----------------------------------------------------------------------------------------------
# scale-out
# ----------------------------------------------------------------------------------------------


def test_process_pool_gives_identical_results(sr60, box):
    P = box.grid(2)[::4]
    K = _K("two-dof")
    single = simulate_grid(sr60, box, P, K=K, horizon=2.0)
    ctx = multiprocessing.get_context("spawn")  # OpenMP in the parent does not survive fork
    with concurrent.futures.ProcessPoolExecutor(2, mp_context=ctx) as pool:
        split = simulate_grid(sr60, box, P, K=K, horizon=2.0, executor=pool, chunk_size=3)
    assert np.array_equal(single.q, split.q)
    assert np.array_equal(single.y_r, split.y_r)
    assert np.array_equal(single.diverged_at, split.diverged_at, equal_nan=True)


def test_a_reference_that_does_not_pickle_works_with_a_process_pool(sr60, box):
    P = box.grid(2)[::8]
    ref = lambda t: 0.5 * np.sin(2.0 * t)  # noqa: E731 - a closure, as users write them
    single = simulate_grid(sr60, box, P, horizon=1.0, reference=ref)
    ctx = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(2, mp_context=ctx) as pool:
        split = simulate_grid(sr60, box, P, horizon=1.0, reference=ref, executor=pool)
    assert np.array_equal(single.q, split.q)
    np.testing.assert_allclose(single.r[:, 0], 0.5 * np.sin(2.0 * single.t), atol=1e-15)


def test_dask_cluster_gives_identical_results(sr60, box):
    distributed = pytest.importorskip(
        "dask.distributed",
        reason="dask[distributed] is an optional extra: pip install 'dask[distributed]'",
    )
    P = box.grid(2)[1::5]
    single = simulate_grid(sr60, box, P, horizon=2.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with (
            distributed.LocalCluster(
                n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
            ) as cluster,
            distributed.Client(cluster) as client,
        ):
            split = simulate_grid(sr60, box, P, horizon=2.0, executor=client, chunk_size=2)
    assert np.array_equal(single.q, split.q)


def test_step_check_halves_a_too_coarse_step(sr60, box, three_vertices):
    K = _K("two-dof")
    kw = {"K": K, "horizon": 5.0, "output_dt": 0.04, "max_dt": 0.04, "step_factor": 10.0}
    unchecked = simulate_grid(sr60, box, three_vertices, step_tolerance=None, **kw)
    assert unchecked.dt == pytest.approx(0.04) and np.isnan(unchecked.step_error_estimate)
    checked = simulate_grid(sr60, box, three_vertices, step_tolerance=1e-9, **kw)
    assert checked.dt <= 0.01 and checked.step_error_estimate <= 1e-9
    q_ref, _ = simulate_reference(sr60, box, three_vertices, checked.t, K=K)
    assert np.abs(checked.q - q_ref).max() < 1e-8


def test_step_check_on_the_main_run_equals_the_check_on_its_own(sr60, box, three_vertices):
    # kept results: the main run is the check's coarse run; streamed: the check runs first,
    # alone (its coarse run a batch of the pilot vertices only): the same step, the same estimate
    settings = simulate.SimulationSettings(horizon=3.0, x0=tuple(paper.SIM_X0))
    fams = _families()
    kept = simulate.simulate_families(sr60, box, three_vertices, fams, settings=settings)
    streamed = simulate.simulate_families(
        sr60, box, three_vertices, fams, settings=settings, sink=lambda *chunk: None
    )
    from scara_robust.parallel import ParallelSettings

    chunked = simulate.simulate_families(
        sr60, box, three_vertices, fams, settings=settings, parallel=ParallelSettings(chunk_size=1)
    )
    for s in STRUCTURES:
        assert kept[s].dt == streamed[s].dt == chunked[s].dt
        est, ref = kept[s].step_error_estimate, streamed[s].step_error_estimate
        assert 0 < est < 3e-7 and est == pytest.approx(ref, rel=1e-6)
        assert chunked[s].step_error_estimate == pytest.approx(est, rel=1e-6)


def test_a_compensator_that_does_not_read_q_advances_once_for_every_vertex():
    # the prefilter's states see r only: advanced once for all rows, they must be what the
    # full product of every row gives (and q, qd and Pinocchio's [q | qd | v] too)
    from scara_robust.sim.exponential import output_matrix
    from scara_robust.sim.steps import DenseSteps

    comp = simulate.coerce_compensator(_K("prefilter", fast_pole=200.0), 4, "prefilter")
    assert comp.order > 0 and not np.any(comp.B_q)
    a, L, it, g, lv = _level_of(comp)
    p, N = 6, L.shape[0]
    rng = np.random.default_rng(3)
    z = rng.normal(size=(32, N))
    z[:, 8:] = rng.normal(size=N - 8)  # the same compensator states in every row
    gs = [rng.normal(size=(32, 4)) for _ in range(p)]
    first = lv.start + 2
    full = DenseSteps(a, it, g.lambda0, p, None, first, np.empty((32, 4 + N)))
    shared = DenseSteps(a, it, g.lambda0, p, z[0, 8:].copy(), first, np.empty((32, 12)))
    _step_both(full, shared, z, gs, range(first, first + 7))
    np.testing.assert_allclose(shared.s, full.s[:, :8], rtol=1e-12, atol=1e-12)
    assert shared.xs is not None
    np.testing.assert_allclose(shared.xs[7], full.s[0, 8:], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(shared.out[:, :12], full.out[:, :12], rtol=1e-12, atol=1e-12)
    # [q | qd | v] of the product is the new state's, v = lambda0 (y_r - q) - lambda1 qd
    Cz = output_matrix(comp)
    yr = full.output_yr(first + 7, np.ascontiguousarray(Cz.T), np.zeros(4))
    yr0 = comp.D_r @ lv.R[3 * (first + 7 - lv.start)]
    v = g.lambda0 * (yr + yr0 - full.s[:, :4]) - g.lambda1 * full.s[:, 4:8]
    np.testing.assert_allclose(full.out[:, :4], full.s[:, :4], rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(full.out[:, 8:12], v, rtol=1e-11, atol=1e-11)
    assert np.array_equal(shared.slots, full.slots)  # the g slots are left alone


def test_per_joint_amplitudes_and_transfer_function_compensator(sr60, box):
    ref = simulate.SineReference(amplitude=(1.0, 0.5, 0.1, 1.0))
    # a transfer-function prefilter (structure inferred from its 4 inputs)
    K = control.tf(
        [[[20.0] if i == j else [0.0] for j in range(4)] for i in range(4)],
        [[[1.0, 20.0] if i == j else [1.0] for j in range(4)] for i in range(4)],
    )
    res = simulate_grid(sr60, box, box.nominal[None], K=K, reference=ref, horizon=2.0)
    assert res.structure == "prefilter"
    np.testing.assert_allclose(res.r, np.outer(np.sin(res.t), ref.amplitude), atol=1e-15)
    q_ref, _ = simulate_reference(sr60, box, box.nominal[None], res.t, K=K, reference=ref)
    assert np.abs(res.q - q_ref).max() < 1e-6


# ----------------------------------------------------------------------------------------------
# families together, the step check, streaming, memory, Dask with a compensator
# ----------------------------------------------------------------------------------------------


def _families(**kw):
    return {s: _K(s, **kw) for s in STRUCTURES}


def test_families_in_one_batch_match_solve_ivp_each(sr60, box, three_vertices):
    fams = simulate.simulate_families(
        sr60,
        box,
        three_vertices[1:],
        _families(fast_pole=50.0),
        settings=simulate.SimulationSettings(horizon=6.0, x0=tuple(paper.SIM_X0)),
    )
    assert list(fams) == list(STRUCTURES)
    for s, res in fams.items():
        assert res.structure == s
        q_ref, _ = simulate_reference(sr60, box, three_vertices[1:], res.t, K=_K(s, fast_pole=50.0))
        assert np.abs(res.q - q_ref).max() < 1e-6, s
        # the nominal vector's own response, the reference of the uncertainty-only figures
        q_nom, _ = simulate_reference(sr60, box, box.nominal[None], res.t, K=_K(s, fast_pole=50.0))
        assert np.abs(res.q_nominal - q_nom[0]).max() < 1e-6


def test_dense_families_of_one_shape_share_a_product_bit_for_bit(
    sr60, box, three_vertices, monkeypatch
):
    # computed torque alone and the prefilter (states q, qd only) are one batched product;
    # each family's numbers must be what its own product gives, to the last bit
    from scara_robust.sim import steps

    fams = {"without": None, "prefilter": _K("prefilter", fast_pole=50.0)}
    settings = simulate.SimulationSettings(horizon=2.0, x0=tuple(paper.SIM_X0))
    built = []
    monkeypatch.setattr(steps._DenseGroup, "__init__", _spy(steps._DenseGroup.__init__, built))
    grouped = simulate.simulate_families(sr60, box, three_vertices, fams, settings=settings)
    assert built  # every level's two families were grouped
    monkeypatch.setattr(steps, "_stackable", lambda a, b: False)
    alone = simulate.simulate_families(sr60, box, three_vertices, fams, settings=settings)
    for s in fams:
        np.testing.assert_array_equal(grouped[s].q, alone[s].q)
        np.testing.assert_array_equal(grouped[s].y_r, alone[s].y_r)


def _chunk(q, div):
    from scara_robust.sim.integrator import ChunkOutput

    return ChunkOutput(({"q": q},), (np.asarray(div, dtype=float),), 0.0, 0.0, 0)


def test_step_difference_counts_a_divergence_in_one_run_only():
    q = np.zeros((3, 5, 2))
    fine = q.copy()
    fine[2] += 1e-3
    nan = np.nan
    assert simulate.step_difference(_chunk(q, [nan] * 3), _chunk(fine, [nan] * 3)) == 1e-3
    # vertex 2 diverged in both runs: left out
    assert simulate.step_difference(_chunk(q, [nan, nan, 1.0]), _chunk(fine, [nan, nan, 2.0])) == 0
    # vertex 1 diverged in one run only: the coarse step cannot be trusted
    assert simulate.step_difference(_chunk(q, [nan, 1.0, nan]), _chunk(q, [nan] * 3)) == np.inf
    assert simulate.step_difference(_chunk(q, [nan] * 3), _chunk(q, [nan, 1.0, nan])) == np.inf
    # every vertex diverged in both: nothing a finer step would change
    assert simulate.step_difference(_chunk(q, [1.0] * 3), _chunk(q, [2.0] * 3)) == 0.0


def test_step_check_halves_when_one_run_diverges(sr60, box, monkeypatch):
    # the step check's reaction to "diverged in one run only" (inf): halve, then accept
    from scara_robust.sim import runner

    answers = iter([np.inf, 1e-9])
    monkeypatch.setattr(runner, "step_difference", lambda coarse, fine: next(answers))
    res = simulate_grid(sr60, box, box.nominal[None], horizon=2.0)
    base = simulate_grid(sr60, box, box.nominal[None], horizon=2.0, step_tolerance=None)
    assert res.dt == base.dt / 2 and res.step_error_estimate == 1e-9
    assert res.n_evaluations > 1.7 * base.n_evaluations


@pytest.mark.parametrize("structure", STRUCTURES)
def test_evaluation_count_is_the_schedules(sr60, box, three_vertices, structure):
    from scara_robust.sim import runner

    res = simulate_grid(sr60, box, three_vertices, K=_K(structure), horizon=3.0)
    plan = runner._plan(
        sr60,
        box,
        three_vertices,
        {structure: _K(structure)},
        None,
        simulate.SimulationSettings(horizon=3.0),
    )
    sched = runner._schedule(plan, simulate.SimulationSettings(horizon=3.0), res.dt)
    assert res.n_evaluations == sched.n_evaluations  # counted calls == the formula


def test_memory_estimate_refuses_before_allocating(sr60, box):
    with pytest.raises(SimulationError, match=r"GiB of trajectories.*KiB per vertex.*limit"):
        simulate_grid(sr60, box, box.grid(2), horizon=20.0, memory_limit=1_000_000)
    need = simulate.estimate_memory(3125, 1001, 4, 3, 3)
    assert need == 2 * 8 * 3 * 3 * (3125 + 16) * 1001 * 4  # the documented formula


def test_streamed_chunks_equal_the_in_memory_run_and_its_metrics(sr60, box):
    P = box.grid(2)[::3]
    settings = simulate.SimulationSettings(horizon=2.0, x0=tuple(paper.SIM_X0))
    K = _families()
    whole = simulate.simulate_families(sr60, box, P, K, settings=settings)
    got: dict[str, list] = {s: [] for s in STRUCTURES}
    accs = {}

    def sink(rows, signals, diverged_at, nominal):
        for s in STRUCTURES:
            got[s].append((rows, signals[s]["q"]))
            if s not in accs:
                _, ym = simulate.reference_model_response(whole[s].t, 4)
                accs[s] = simulate.MetricsAccumulator(ym, nominal[s])
            accs[s].add(rows.start, signals[s]["q"], diverged_at[s])

    par = simulate.ParallelSettings(chunk_size=4) if hasattr(simulate, "ParallelSettings") else None
    from scara_robust.parallel import ParallelSettings

    streamed = simulate.simulate_families(
        sr60,
        box,
        P,
        K,
        settings=settings,
        parallel=par or ParallelSettings(chunk_size=4),
        sink=sink,
    )
    _, ym = simulate.reference_model_response(whole["without"].t, 4)
    for s in STRUCTURES:
        assert streamed[s].q.shape[0] == 0  # nothing kept
        rows = np.concatenate([np.arange(r.start, r.stop) for r, _ in got[s]])
        assert rows.tolist() == list(range(len(P)))
        q = np.concatenate([q for _, q in got[s]])
        assert np.array_equal(q, whole[s].q)
        m_stream = accs[s].result(s, sr60.joint_names, tuple(j.type for j in sr60.joints))
        assert m_stream == simulate.tracking_metrics(whole[s], ym)


def test_uncertainty_only_metrics_on_known_trajectories(sr60, box):
    res = simulate_grid(sr60, box, box.grid(2)[:3], horizon=1.0)
    _, ym = simulate.reference_model_response(res.t, 4)
    nominal = ym + 0.05
    offsets = np.array([0.1, -0.3, 0.2])
    q = nominal[None] + offsets[:, None, None] * np.array([1.0, 2.0, 3.0, 4.0])
    fake = dataclasses.replace(res, q=q, q_nominal=nominal)
    m = simulate.tracking_metrics(fake, ym)
    for j, jm in enumerate(m.per_joint):
        assert jm.worst_rms_to_nominal == pytest.approx(0.3 * (j + 1))
        assert jm.max_error_to_nominal == pytest.approx(0.3 * (j + 1))
        assert jm.max_spread == pytest.approx(0.5 * (j + 1))
    doc = simulate.simulation_summary({"without": m})
    assert doc["without"]["per_joint"][0]["worst_rms_to_nominal"] == pytest.approx(0.3)


def test_dask_cluster_with_a_compensator_gives_every_array_bit_for_bit(sr60, box):
    pytest.importorskip("dask.distributed", reason="dask[distributed] is an optional extra")
    from scara_robust.parallel import ParallelSettings

    P = box.grid(2)[::3]
    settings = simulate.SimulationSettings(horizon=2.0, x0=tuple(paper.SIM_X0))
    K = _families()
    single = simulate.simulate_families(sr60, box, P, K, settings=settings)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        split = simulate.simulate_families(
            sr60,
            box,
            P,
            K,
            settings=settings,
            parallel=ParallelSettings(scheduler="local:2", chunk_size=3),
        )
    for s in STRUCTURES:
        a, b = single[s], split[s]
        for field in dataclasses.fields(a):
            x, y = getattr(a, field.name), getattr(b, field.name)
            if field.name == "timings":
                continue
            if isinstance(x, np.ndarray):
                assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=True), field.name
            else:
                assert x == y or (x != x and y != y), field.name


def _cli(*args: str) -> None:
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, "-m", "scara_robust", *args], capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, proc.stderr


@pytest.fixture(scope="module")
def compact_design(tmp_path_factory):
    """A 2-level design of the compact example arm, made by the command line."""
    from pathlib import Path

    examples = Path(__file__).resolve().parents[1] / "examples"
    design = tmp_path_factory.mktemp("compact") / "design.json"
    _cli(
        "design",
        str(examples / "compact_scara.urdf"),
        "--payload",
        str(examples / "compact_payload.json"),
        "--box",
        str(examples / "compact_box.toml"),
        "--levels",
        "2",
        "--validation",
        "20",
        "--quiet",
        "--out",
        str(design),
    )
    return design


def test_cli_simulate_on_a_local_cluster_is_bit_identical(tmp_path, compact_design):
    # the same design simulated in one process and on a LocalCluster of 2 workers through the
    # command line: every array of the full-rate trajectories.npz equal bit for bit
    pytest.importorskip("dask.distributed", reason="dask[distributed] is an optional extra")
    common = ("--quiet", "--full-rate", "--levels", "2")
    _cli("simulate", str(compact_design), "--out", str(tmp_path / "one"), *common)
    _cli(
        "simulate",
        str(compact_design),
        "--out",
        str(tmp_path / "dask"),
        "--scheduler",
        "local:2",
        "--chunk-size",
        "5",
        *common,
    )
    a = load_trajectories(tmp_path / "one" / "trajectories.npz")
    b = load_trajectories(tmp_path / "dask" / "trajectories.npz")
    assert set(a) == set(b) and {"q_with_two_dof", "q_with_prefilter", "q_without"} <= set(a)
    for key in a:
        assert a[key].dtype == b[key].dtype, key
        if a[key].dtype.kind == "f":
            assert np.array_equal(a[key], b[key], equal_nan=True), key
        else:
            assert np.array_equal(a[key], b[key]), key
    assert a["q_without"].dtype == np.float64 and a["t"].size == 1001
    one = json.loads((tmp_path / "one" / "simulation.json").read_text())
    two = json.loads((tmp_path / "dask" / "simulation.json").read_text())
    assert one == two


def test_streamed_design_simulation_gives_the_in_memory_files(
    tmp_path, compact_design, monkeypatch
):
    from scara_robust.app import simulations
    from scara_robust.io.trajectories import TrajectoryFormat
    from scara_robust.parallel import ParallelSettings

    fmt = TrajectoryFormat.full_rate()
    whole = simulations.simulate_design(compact_design, tmp_path / "whole", progress=False, fmt=fmt)
    monkeypatch.setattr(simulations, "STREAM_VERTICES", 0)
    monkeypatch.setattr(simulations, "FIGURE_VERTICES", 8)
    streamed = simulations.simulate_design(
        compact_design,
        tmp_path / "streamed",
        progress=False,
        fmt=fmt,
        parallel=ParallelSettings(chunk_size=7),
    )
    assert streamed["table"] == whole["table"]
    a = load_trajectories(tmp_path / "whole" / "trajectories.npz")
    b = load_trajectories(tmp_path / "streamed" / "trajectories.npz")
    for key in ("q_without", "q_with_prefilter", "q_with_two_dof", "t", "r", "y_model"):
        assert np.array_equal(a[key], b[key]), key
    for name in ("joints_without.png", "joints_with.png", "simulation.json"):
        assert (tmp_path / "streamed" / name).stat().st_size > 1000
    doc_a = json.loads((tmp_path / "whole" / "simulation.json").read_text())
    doc_b = json.loads((tmp_path / "streamed" / "simulation.json").read_text())
    assert doc_a == doc_b  # the metrics from the stream are the in-memory ones


def test_numerical_divergence_is_not_reported_as_the_loop_diverging(sr60, box, monkeypatch):
    # order 8 Adams at the checked step (10 ms, with the robot loop's start-up fine up to 2 s)
    # is unstable at the m4 = 2 kg, Fv4 = 0.8 vertex (the explicit method's stability region,
    # not the closed loop: every vertex is stable, see the design's verifications); the run
    # must notice, halve every step and finish
    from scara_robust.sim import runner

    found: list[list[int]] = []
    original = runner._spurious_divergence

    def spy(*args):
        found.append(original(*args))
        return found[-1]

    monkeypatch.setattr(runner, "_spurious_divergence", spy)
    P = box.grid(3)[[0, 2]]
    opts = {"order": 8, "settle_time": 2.0, "x0": paper.SIM_X0}
    res = simulate_grid(sr60, box, P, horizon=6.0, **opts)
    assert not res.diverged.any()
    # P_run row 2 = the second vertex (row 0: nominal): the main run goes first, at the
    # unchecked 20 ms, then 10 ms (the step check's choice), then none at 5 ms
    assert found == [[2], [2], []]
    checked = simulate_grid(sr60, box, P, horizon=3.0, **opts)
    assert res.dt == checked.dt / 2  # one halving beyond the step check's choice
    ref = simulate_grid(sr60, box, P, x0=paper.SIM_X0, horizon=6.0, dt=0.0025)
    assert np.abs(res.q - ref.q).max() < 1e-6


def _one_process_run(sr60, box, P, horizon):
    """Settings, families and the one-process, one-thread run the forked runs must equal
    (skips without ``os.fork`` or a second core)."""
    from scara_robust.parallel import ParallelSettings

    if not hasattr(os, "fork") or (os.cpu_count() or 1) < 2:
        pytest.skip("needs os.fork and two cores")
    settings = simulate.SimulationSettings(horizon=horizon, x0=tuple(paper.SIM_X0))
    K = _families()
    one = simulate.simulate_families(
        sr60, box, P, K, settings=settings, parallel=ParallelSettings(num_threads=1)
    )
    return settings, K, one


def test_large_in_process_runs_split_across_forked_children_bit_for_bit(sr60, box, monkeypatch):
    # a large default run is cut between this process and a forked child per further core;
    # the arrays are those of the one-process run (here forced on a small grid)
    from scara_robust.sim import runner

    P = box.grid(2)[::3]
    settings, K, one = _one_process_run(sr60, box, P, 2.0)
    calls = []

    class Spy(runner.ForkExecutor):
        def __init__(self, workers: int) -> None:
            calls.append(workers)
            super().__init__(workers)

    monkeypatch.setattr(runner, "FORK_MIN_ROWS", 1)
    monkeypatch.setattr(runner, "ForkExecutor", Spy)
    split = simulate.simulate_families(sr60, box, P, K, settings=settings)
    assert calls and calls[0] >= 2
    for s in STRUCTURES:
        a, b = one[s], split[s]
        assert np.array_equal(a.q, b.q, equal_nan=True) and np.array_equal(a.qd, b.qd)
        assert np.array_equal(a.diverged_at, b.diverged_at, equal_nan=True)


def test_batched_mismatch_matches_pinocchio_vertex_by_vertex(sr60, box):
    # g = ABA_i(q, qd, RNEA_nom(q, qd, v) + (F_nom - F_i) qd) - v of every row of every family,
    # against Pinocchio called vertex by vertex; every call returns new arrays (the integrator
    # keeps the last ones as its history)
    import pinocchio as pin

    from scara_robust.model.ctc import TrackingGains
    from scara_robust.sim.batch import BatchSpec, ClosedLoopBatch, fingerprint
    from scara_robust.sim.exponential import output_matrix
    from scara_robust.sim.runner import compensators

    comps = compensators(4, {s: _K(s) for s in STRUCTURES})
    gains = TrackingGains.uniform(4)
    spec = BatchSpec(sr60, box, comps, gains, 1, fingerprint(sr60))
    P = box.grid(2)[::7]  # several payload masses, not sorted
    batch = ClosedLoopBatch(spec, P)
    rng = np.random.default_rng(5)
    zs = [rng.normal(size=(batch.V, N)) for N in batch.sizes]
    yr0s = [rng.normal(size=4) for _ in comps]
    first = batch.g(zs, yr0s)
    kept = [g.copy() for g in first]
    batch.g([z + 1.0 for z in zs], yr0s)
    nominal = sr60.plant(box)
    inv = batch.unsort()
    for f, comp in enumerate(comps):
        assert np.array_equal(first[f], kept[f])  # not overwritten by the next call
        for i, p in enumerate(P):
            z = zs[f][inv[i]]
            q, qd = z[:4], z[4:8]
            v = gains.lambda0 * (output_matrix(comp) @ z + yr0s[f] - q) - gains.lambda1 * qd
            plant = sr60.plant(box, p)
            tau = pin.rnea(nominal.model, nominal.model.createData(), q, qd, v)
            tau = tau + (nominal.friction - plant.friction) * qd
            qdd = pin.aba(plant.model, plant.model.createData(), q, qd, tau)
            np.testing.assert_allclose(first[f][inv[i]], qdd - v, rtol=1e-12, atol=1e-9)


def _choose(seconds_of: dict[int, list[float]], calls: int, **kw):
    """Drive a two-candidate thread choice for ``calls`` calls; ``seconds_of[t]`` cycles."""
    from scara_robust.sim.batch import _ThreadChoice

    tc = _ThreadChoice(None, 1000, **kw)
    tc.candidates, tc.best, tc.samples = (1, 2), 1, {1: [], 2: []}
    count = {1: 0, 2: 0}
    picks = []
    for _ in range(calls):
        th = tc.pick()
        s = seconds_of[th]
        tc.record(th, s[count[th] % len(s)])
        count[th] += 1
        picks.append(th)
    return tc, picks


def test_thread_choice_probes_rarely_once_two_threads_won():
    # a probe costs four one-thread calls; after two threads won, the next one comes 8 x 256
    # calls later (the watchdog sees a later load); one thread is re-probed twice as late each time
    w = _warmup()
    tc, picks = _choose({1: [1.0], 2: [0.5]}, 2000)
    assert tc.best == 2 and picks[w : w + 8].count(1) == 4 and picks[w + 8 :].count(1) == 0
    tc, picks = _choose({1: [0.5], 2: [1.0]}, 2000)
    assert tc.best == 1 and picks[w + 8 :].count(2) == 4 * 2  # 512, then 1024 calls later


def _warmup() -> int:
    import inspect

    from scara_robust.sim.batch import _ThreadChoice

    return int(inspect.signature(_ThreadChoice).parameters["warmup"].default)


def test_thread_choice_survives_one_preempted_call_and_falls_back_under_load():
    # two threads twice as fast; one call in forty preempted (8x a one-thread call)
    tc, picks = _choose({1: [1.0], 2: [0.5] * 39 + [8.0]}, 200, period=1000)
    assert tc.best == 2 and picks[-100:] == [2] * 100
    # a lasting load: every two-thread call after the probe is 10x slower -> one thread
    tc, picks = _choose({1: [1.0], 2: [0.5] * 4 + [10.0] * 100}, 60, period=1000)
    assert tc.best == 1 and picks[-30:] == [1] * 30
    # the streak, not the first slow call, decides
    first_slow = _warmup() + 8  # warm-up, then the probe's 8 alternating calls
    assert picks[first_slow : first_slow + 3] == [2, 2, 2] and picks[first_slow + 3] == 1


def _step_both(x, y, z, gs, points, each=lambda: None):
    """Load the state ``z`` and the ``g`` history ``gs`` into both steppers and step both
    through ``points``, calling ``each()`` after every step."""
    x.load(z, gs)
    y.load(z, gs)
    for i in points:
        x.step(i)
        y.step(i)
        each()


def _level_of(comp, p=6):
    from scara_robust.model.ctc import TrackingGains
    from scara_robust.sim.exponential import linear_part, output_matrix
    from scara_robust.sim.schedule import build_schedule
    from scara_robust.sim.steps import AdamsLevel

    g = TrackingGains.uniform(4)
    L, Bf = linear_part(comp, g.lambda0, g.lambda1)
    sched = build_schedule(1.0, 0.02, 0.02, 2, simulate.IntegratorSettings(), None, 4)
    lv, N = sched.levels[-1], L.shape[0]
    Cz, Iq, Iqd = output_matrix(comp), np.eye(4, N), np.eye(4, N, 4)
    l0, l1 = g.lambda0[:, None], g.lambda1[:, None]
    it = np.ascontiguousarray(np.vstack([Iq, Iqd, l0 * (Cz - Iq) - l1 * Iqd]).T)
    return AdamsLevel(L, Bf, comp.D_r, lv, p), L, it, g, lv


def _drop_states(comp, states):
    """``comp`` without the compensator states ``states`` (blocks of unequal sizes)."""
    keep = np.setdiff1d(np.arange(comp.A.shape[0]), states)
    return dataclasses.replace(
        comp,
        A=comp.A[np.ix_(keep, keep)],
        B_r=comp.B_r[keep],
        B_q=comp.B_q[keep],
        C=comp.C[:, keep],
    )


@pytest.mark.parametrize("dropped", [(), (0, 1, 9)])
def test_per_joint_blocks_step_as_the_dense_product(dropped):
    # a per-joint compensator: one block per joint (of equal sizes, or not: padded); the
    # stacked per-joint product must give what the dense product gives, state and
    # Pinocchio's [q | qd | v] alike
    from scara_robust.sim.steps import BlockSteps, DenseSteps, joint_blocks

    comp = _drop_states(simulate.coerce_compensator(_K("two-dof"), 4, "two-dof"), list(dropped))
    a, L, it, g, lv = _level_of(comp)
    blocks = joint_blocks(L, 4)
    assert blocks is not None and [list(b[:2]) for b in blocks] == [[j, 4 + j] for j in range(4)]
    sizes = sorted(b.size for b in blocks)
    assert sizes == ([6, 6, 6, 6] if not dropped else [4, 5, 6, 6])
    assert sorted(np.concatenate(blocks)) == list(range(L.shape[0]))
    assert BlockSteps.fits(a, blocks, it)
    rng = np.random.default_rng(5)
    N = L.shape[0]
    z, gs = rng.normal(size=(32, N)), [rng.normal(size=(32, 4)) for _ in range(6)]
    first = lv.start + 3
    dense = DenseSteps(a, it, g.lambda0, 6, None, first, np.empty((32, 4 + N)))
    block = BlockSteps(a, it, g.lambda0, 6, blocks, first, np.empty((32, 12)))

    def same_outputs():
        np.testing.assert_allclose(block.out, dense.out[:, :12], rtol=1e-12, atol=1e-12)

    _step_both(dense, block, z, gs, range(first, first + 9), same_outputs)
    np.testing.assert_allclose(block.standard(), dense.standard(), rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(block.slot(2), dense.slot(2))
    block.put_standard(z)  # the round trip through the block layout is exact
    assert np.array_equal(block.standard(), z)
    # a coupling between joints 1 and 2 merges their blocks: no per-joint split
    coupled = dataclasses.replace(comp, A=comp.A.copy())
    coupled.A[0, -1] = 1e-3
    assert joint_blocks(_level_of(coupled)[1], 4) is None
    # and an input map or an exp(hL) that is not exactly block diagonal is refused
    leaky = it.copy()
    leaky[-1, 8] = 1e-300  # joint 4's last state into joint 1's v
    assert not BlockSteps.fits(a, blocks, leaky)
    a.ET[0, -1] = 1e-300
    assert not BlockSteps.fits(a, blocks, it)


def test_simulation_by_blocks_matches_solve_ivp_and_the_dense_run(
    sr60, box, three_vertices, monkeypatch
):
    from scara_robust.sim import steps

    K = _K("two-dof", fast_pole=50.0)
    dense = simulate_grid(sr60, box, three_vertices, K=K)
    built = []
    monkeypatch.setattr(steps, "BLOCK_SAVING", 0)  # the example is too small to pay otherwise
    monkeypatch.setattr(steps, "BLOCK_MIN_ROWS", 0)  # and three vertices are few
    monkeypatch.setattr(steps.BlockSteps, "load", _spy(steps.BlockSteps.load, built))
    blocked = simulate_grid(sr60, box, three_vertices, K=K)
    assert len(built) >= 2  # the start-up levels and the main level ran by blocks
    np.testing.assert_allclose(blocked.q, dense.q, rtol=0, atol=1e-12)
    q_ref, _ = simulate_reference(sr60, box, three_vertices, blocked.t, K=K, rtol=1e-10)
    assert np.abs(blocked.q - q_ref).max() < 1e-6


def _spy(fn, calls):
    @functools.wraps(fn)
    def wrapped(*args, **kwargs):
        calls.append(args)
        return fn(*args, **kwargs)

    return wrapped


def test_a_diverging_vertex_by_blocks_is_handled_as_by_the_dense_product(sr60, monkeypatch):
    # the block layout's reset of a dead row, its refresh and its zeroed slots must give the
    # dense product's run: the same divergence time, the others' trajectories
    from scara_robust.sim import steps

    fbox = _friction_box()
    P = np.array([[3.0, 40.0], [3.0, 0.0], [2.0, 40.0]])
    K = _K("two-dof", fast_pole=50.0)
    kw = dict(K=K, horizon=1.0, divergence_bound=50.0)
    dense = simulate_grid(sr60, fbox, P, **kw)
    built = []
    monkeypatch.setattr(steps, "BLOCK_SAVING", 0)
    monkeypatch.setattr(steps, "BLOCK_MIN_ROWS", 0)
    monkeypatch.setattr(steps.BlockSteps, "load", _spy(steps.BlockSteps.load, built))
    blocked = simulate_grid(sr60, fbox, P, **kw)
    assert built
    assert dense.diverged.tolist() == blocked.diverged.tolist() == [False, True, False]
    np.testing.assert_array_equal(blocked.diverged_at, dense.diverged_at)
    np.testing.assert_allclose(blocked.q, dense.q, rtol=0, atol=1e-12)  # NaN where dense is


def test_streamed_metrics_keep_no_chunk_alive():
    # the accumulator keeps a few numbers per vertex, not the chunks it was given: ten chunks
    # of 64 vertices x 1001 samples (2 MB each) must leave well under one chunk allocated
    import tracemalloc

    T, n = 1001, 4
    ym = np.zeros((T, n))
    acc = simulate.MetricsAccumulator(ym, np.zeros((T, n)))
    rng = np.random.default_rng(0)
    chunks = [rng.normal(size=(64, T, n)) for _ in range(10)]
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        for k, q in enumerate(chunks):
            acc.add(64 * k, q, np.full(64, np.nan))
        kept = tracemalloc.get_traced_memory()[0] - base
    finally:
        tracemalloc.stop()
    assert kept < chunks[0].nbytes / 4, kept
    m = acc.result("without", ("j1", "j2", "j3", "j4"), ("revolute",) * 4)
    last = np.concatenate(chunks)[:, -1, :]
    for j, pj in enumerate(m.per_joint):
        worst = last[np.argmax(np.abs(last[:, j])), j]  # the signed largest final error
        assert pj.final_offset == pytest.approx(worst)


def test_a_streamed_large_run_goes_through_forked_children_a_core_at_a_time(sr60, box, monkeypatch):
    # a streamed default run: its chunks run in forked children, at most one per core at a
    # time, and reach the sink in row order, bit for bit the one-process chunks
    from scara_robust.sim import runner

    P = box.grid(2)[::2]
    settings, K, whole = _one_process_run(sr60, box, P, 1.0)
    out, alive, most = [], [0], [0]

    class Spy(runner.ForkExecutor):
        def submit(self, fn, /, *args, **kwargs):
            alive[0] += 1
            most[0] = max(most[0], alive[0])
            call = super().submit(fn, *args, **kwargs)
            result = call.result

            def counted():
                alive[0] -= 1
                return result()

            call.result = counted
            return call

    def sink(rows, signals, diverged_at, nominal):
        out.append((rows, {s: signals[s]["q"].copy() for s in STRUCTURES}))

    monkeypatch.setattr(runner, "FORK_MIN_ROWS", 1)
    monkeypatch.setattr(runner, "STREAM_CHUNK", 2)
    monkeypatch.setattr(runner, "ForkExecutor", Spy)
    simulate.simulate_families(sr60, box, P, K, settings=settings, sink=sink)
    assert len(out) >= 3 and most[0] == 2  # two children out at a time, never more
    rows = np.concatenate([np.arange(r.start, r.stop) for r, _ in out])
    assert rows.tolist() == list(range(len(P)))  # every vertex once, in order
    for s in STRUCTURES:
        q = np.concatenate([sig[s] for _, sig in out])
        assert np.array_equal(q, whole[s].q, equal_nan=True)


def test_run_chunks_keeps_at_most_its_window_out():
    from concurrent.futures import Future

    from scara_robust.parallel import run_chunks

    out, log = [], []

    class Recording:
        def submit(self, fn, *args):
            fut = Future()
            fut.set_result(fn(*args))
            out.append(args[0])
            log.append(len(out) - len(taken))
            return fut

    taken: list[int] = []
    res = run_chunks(
        Recording(),
        lambda x: x * x,
        [(i,) for i in range(7)],
        on_result=lambda i, r: taken.append(r),
        window=3,
    )
    assert taken == [i * i for i in range(7)] and res == [None] * 7
    assert max(log) == 3 and out == list(range(7))
    log.clear(), out.clear(), taken.clear()
    run_chunks(
        Recording(), lambda x: x, [(i,) for i in range(5)], on_result=lambda i, r: taken.append(r)
    )
    assert log == [1, 2, 3, 4, 5]  # no window: every task submitted before the first is taken
