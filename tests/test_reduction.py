"""Compensator reduction: blocks, minimal realizations, balanced truncation, checks on vertices."""

from __future__ import annotations

import control
import numpy as np
import pytest

from scara_robust.cases import sr60 as paper
from scara_robust.errors import ParameterError
from scara_robust.model.structure import Compensator, coerce_compensator
from scara_robust.synthesis import reduction as rd
from scara_robust.synthesis import robustness as syn


def test_decoupled_blocks_of_a_block_diagonal_system():
    A = np.diag([-1.0, -2.0, -3.0])
    A[0, 1] = 1.0
    B = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])
    C = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 2.0]])
    D = np.zeros((2, 2))
    blocks = rd.decoupled_blocks(A, B, C, D)
    got = sorted((tuple(s), tuple(i), tuple(o)) for s, i, o in blocks)
    assert got == [((0, 1), (0,), (0,)), ((2,), (1,), (1,))]


def test_tracking_peak_against_python_control_interconnection(small_design):
    """``σ̄(M − T)`` with ``T`` from python-control's own feedback interconnection."""
    design, _ = small_design
    comp = coerce_compensator(design.synthesis["two-dof"].K, 4, "two-dof")
    w = np.geomspace(1e-2, 1e2, 60)
    peak = rd.tracking_peak(comp, design.family, design.weights.M, w)
    K = design.synthesis["two-dof"].K
    Mtf = control.append(*[control.ss(m) for m in design.weights.M])
    worst = 0.0
    for G in design.family.systems:
        # q = G y_r, y_r = K_r r + K_q q (positive feedback)
        Kr, Kq = K[:, :4], K[:, 4:]
        T = control.feedback(G, Kq, sign=1) * Kr
        E = Mtf - T
        worst = max(worst, max(np.linalg.norm(E(1j * x), 2) for x in w))
    assert peak == pytest.approx(worst, rel=1e-6)


def test_reduce_refuses_a_plain_ctc():
    with pytest.raises(ParameterError, match="prefilter"):
        rd.reduce_compensator(Compensator.without(2), None, [1, 1])  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def default_design():
    from scara_robust.app import pipeline

    return pipeline.run_design(
        paper.sr60_robot(), paper.table1_box(), n_validation=0, worst_case_starts=0
    )


@pytest.mark.parametrize("structure", ["two-dof", "prefilter"])
def test_sr60_compensator_reduces_and_keeps_the_tracking(default_design, structure):
    """Reference: order 52 (44 minimal); 5 states per joint keep ``K`` within 1 %, but move
    the two-dof closed loop by 0.06 (0.05 rad in the nonlinear loop, as much as the tracking
    error itself): the reduction keeps as many states as the closed loop needs."""
    design = default_design
    comp = coerce_compensator(design.synthesis[structure].K, 4, structure)
    res = rd.reduce_compensator(comp, design.family, design.weights.M)
    assert res.order_before == comp.order
    assert res.order_after <= res.order_minimal < res.order_before
    assert all(4 <= after <= 9 for _, _, after in res.block_orders)
    assert res.order_after <= 34
    assert res.all_stable and res.vertices == 243
    assert res.closed_loop_deviation <= 0.05 * res.tracking_peak_before
    assert abs(res.tracking_loss) <= 0.05
    # the measured errors, re-checked on a denser grid than the one used to choose
    w = np.geomspace(1e-3, 1e4, 700)
    full = design.synthesis[structure].K
    red = res.compensator
    Bred = np.hstack([red.B_r, red.B_q]) if structure == "two-dof" else red.B_r
    Dred = np.hstack([red.D_r, red.D_q]) if structure == "two-dof" else red.D_r
    Kr = control.ss(red.A, Bred, red.C, Dred)
    for j in range(4):
        cols = [j, 4 + j] if structure == "two-dof" else [j]
        Fw = np.atleast_3d(full[j, cols](1j * w))
        Rw = np.atleast_3d(Kr[j, cols](1j * w))
        ref = np.linalg.norm(Fw.reshape(len(cols), -1), axis=0).max()
        err = np.linalg.norm((Fw - Rw).reshape(len(cols), -1), axis=0).max()
        assert err / ref <= 0.0105, (j, err / ref)
    # robust stability of the reduced K through the package's own vertex check
    assert syn.robust_stability(Kr, design.family.systems, structure).all_stable
    assert res.cond_after < 1e-3 * res.cond_before
    if structure == "two-dof":
        assert res.order_before == 52
        assert res.fastest_pole_before > 900
        assert res.tracking_peak_before == pytest.approx(0.172, rel=0.02)
        # the nonlinear loop, a second method: the reduced K tracks like the full one
        from scara_robust.sim import core as simulate

        box = design.box
        q = [
            simulate.simulate_grid(
                design.robot,
                box,
                box.low[None],
                K=k,
                structure=structure,
                horizon=10.0,
                x0=paper.SIM_X0,
                output_dt=0.01,
            ).q[0]
            for k in (full, Kr)
        ]
        assert np.abs(q[0] - q[1]).max() < 0.01


def test_five_states_per_joint_move_the_closed_loop(default_design):
    """Why the reduction keeps more than 5 states: 5 per joint are within 1 % of ``K`` but
    change the closed loop by more than a third of the tracking error peak."""
    design = default_design
    comp = coerce_compensator(design.synthesis["two-dof"].K, 4, "two-dof")
    loose = rd.reduce_compensator(
        comp, design.family, design.weights.M, rd.ReductionSettings(max_tracking_loss=0.9)
    )
    assert all(after <= 6 for _, _, after in loose.block_orders)
    assert max(loose.relative_error) <= 0.01
    assert loose.closed_loop_deviation > 0.3 * loose.tracking_peak_before


@pytest.mark.parametrize("structure", ["two-dof", "prefilter"])
def test_batched_checks_equal_the_per_vertex_references(small_design, structure):
    """The batched stability count equals python-control-built closed loops vertex by vertex
    (``closed_loop_poles``), the second-order plant responses equal the ``2n``-state
    resolvent, and the lazy ``σ̄`` peak equals ``σ̄`` everywhere."""
    design, _ = small_design
    fam = design.family
    comp = coerce_compensator(design.synthesis[structure].K, 4, structure)
    # a compensator that destabilizes some vertices: the count must see them
    wild = Compensator.from_matrices(
        structure, comp.A, *(x for x in rd._matrices(comp)[1:3]), 30 * rd._matrices(comp)[3]
    )
    for c in (comp, wild):
        K = control.ss(*rd._matrices(c))
        ref = sum(
            int(syn.closed_loop_poles(K, G, structure).real.max() < -1e-9) for G in fam.systems
        )
        assert rd._stable_count(c, fam, 1e-9) == ref
    w = np.geomspace(1e-2, 1e3, 50)
    G = rd.plant_responses(fam, w)
    for v in range(len(fam)):  # assembled from the vertex cover's blocks (most vertices)
        sysv = fam.systems[v]
        ref = np.array([sysv(1j * x) for x in w])
        np.testing.assert_allclose(G[v], ref, rtol=1e-9, atol=1e-12)
    F = G - 0.3 * np.eye(4)
    every = np.sqrt(np.linalg.eigvalsh(np.swapaxes(F, -1, -2).conj() @ F)[..., -1].max())
    assert rd._peak(F) == pytest.approx(float(every), rel=1e-12)


def test_stacked_eigvals_split_the_common_zero_pattern():
    """Eigenvalues from the strongly connected components of the stack's zero pattern (two
    coupled blocks that feed a third, one isolated state, a block equal in every matrix)
    equal LAPACK's of each whole matrix."""
    rng = np.random.default_rng(5)
    V, N = 6, 9
    mats = np.zeros((V, N, N))
    a, b, c = [0, 3, 5], [1, 4], [2, 6, 7]
    for blk in (a, b, c):
        mats[:, np.ix_(blk, blk)[0], np.ix_(blk, blk)[1]] = rng.normal(size=(V, len(blk), len(blk)))
    mats[:, np.ix_(b, b)[0], np.ix_(b, b)[1]] = rng.normal(size=(len(b), len(b)))  # the same
    mats[:, np.ix_(c, a)[0], np.ix_(c, a)[1]] = rng.normal(size=(V, 3, 3))  # a feeds c only
    mats[:, 8, 8] = rng.normal(size=V)
    mats[:, 8, a] = rng.normal(size=(V, 3))
    mats[4, np.ix_(a, a)[0], np.ix_(a, a)[1]] = mats[1, np.ix_(a, a)[0], np.ix_(a, a)[1]]
    mats[5, np.ix_(c, c)[0], np.ix_(c, c)[1]] = mats[0, np.ix_(c, c)[0], np.ix_(c, c)[1]]
    got = rd.stacked_eigvals(mats)
    for v in range(V):
        ref = np.linalg.eigvals(mats[v])
        np.testing.assert_allclose(np.sort_complex(got[v]), np.sort_complex(ref), atol=1e-12)
    # a matrix repeated whole: its eigenvalues are LAPACK's of its first copy, bit for bit
    twice = np.concatenate([mats, mats[2:3]])
    np.testing.assert_array_equal(rd.stacked_eigvals(twice)[-1], got[2])
    dense = rng.normal(size=(V, N, N))
    np.testing.assert_allclose(
        np.sort_complex(rd.stacked_eigvals(dense)), np.sort_complex(np.linalg.eigvals(dense))
    )


@pytest.mark.parametrize("structure", ["two-dof", "prefilter"])
def test_one_block_checks_equal_the_assembled_closed_loops(small_design, structure):
    """A choice that lowers one block (the others at their full minimal order) moves that
    block's rows of the closed loop as the Woodbury update says: the same as the closed loops
    of the assembled compensator's response, solved vertex by vertex and frequency."""
    design, _ = small_design
    comp = coerce_compensator(design.synthesis[structure].K, 4, structure)
    w = np.geomspace(1e-2, 1e3, 40)
    full = rd._matrices(comp)
    blocks = rd.decoupled_blocks(*full)
    originals = [
        (full[0][np.ix_(s, s)], full[1][np.ix_(s, i)], full[2][np.ix_(o, s)], full[3][np.ix_(o, i)])
        for s, i, o in blocks
    ]
    cands = [rd._candidates(rd._minimal(m, w, 1e-6), w) for m in originals]
    nu, ny = full[1].shape[1], full[2].shape[0]
    G = rd.plant_responses(design.family, w)
    K_full = rd._assembled_response(blocks, [rd._response(m, w) for m in originals], nu, ny)
    T_full = rd._tracking_loops(K_full, structure, G)
    chk = rd._Checks(blocks, cands, structure, nu, ny, G, T_full, design.family, 1e-9)
    for j, (_, _, outs) in enumerate(blocks):
        if chk.top[j] == 0:
            continue
        for k in (0, chk.top[j] // 2):
            choice = list(chk.top)
            choice[j] = k
            parts = [c[x][2] for c, x in zip(cands, choice, strict=True)]
            T = rd._tracking_loops(rd._assembled_response(blocks, parts, nu, ny), structure, G)
            ref = rd._row_peaks((T - T_full)[..., outs, :])
            np.testing.assert_allclose(chk.block_rows(j, k), ref, rtol=1e-9, atol=1e-12)


def test_distinct_rows_are_numpys_unique_rows_in_order_of_appearance():
    """``distinct_rows`` finds the rows ``np.unique`` finds, listed by first appearance, and
    maps every row to its copy; an empty stack and rows without entries work too."""
    rng = np.random.default_rng(2)
    base = rng.normal(size=(5, 3, 2))
    x = base[rng.integers(0, 5, size=40)]
    first, inverse = rd.distinct_rows(x)
    _, ref_first = np.unique(x.reshape(40, -1), axis=0, return_index=True)
    np.testing.assert_array_equal(first, np.sort(ref_first))
    np.testing.assert_array_equal(x[first][inverse], x)
    assert rd.distinct_rows(np.zeros((0, 4)))[0].size == 0
    np.testing.assert_array_equal(rd.distinct_rows(np.zeros((3, 0)))[1], [0, 0, 0])


def _trivial_cover(A, B, coupling=None):
    """Every vertex on its own: the per-vertex computation the cover replaces."""
    V = A.shape[0]
    return rd.VertexCover((np.arange(B.shape[-1]),), np.arange(V), np.arange(V)[:, None])


def test_vertex_cover_holds_every_distinct_block_of_the_sr60_grid(small_design):
    """The SR 60's vertical joint is its own group; the cover holds each distinct block of
    each group once per group at most, every vertex's blocks are its carriers' (the same
    entries), and the responses assembled from the cover are LAPACK's of every vertex bit for
    bit. A controller that couples the joints leaves one group."""
    fam = small_design[0].family
    cover = rd.VertexCover.of(fam.A, fam.B)
    assert [g.tolist() for g in cover.groups] == [[0, 1, 3], [2]]
    assert 1 < cover.vertices.size < len(fam)
    distinct = []
    for g, J in enumerate(cover.groups):
        st = np.concatenate([J, J + 4])
        blk = fam.A[:, st[:, None], st]
        np.testing.assert_array_equal(blk, blk[cover.vertices][cover.carrier[:, g]])
        distinct.append(np.unique(blk.reshape(len(fam), -1), axis=0).shape[0])
    assert cover.vertices.size == max(distinct)  # a full grid: no vertex more than needed
    w = np.geomspace(1e-2, 1e3, 40)
    got = rd.plant_responses(fam, w)
    np.testing.assert_array_equal(got, rd._plant_responses(fam.A, fam.B, w))
    diag = np.diagonal(got, axis1=-2, axis2=-1)
    np.testing.assert_array_equal(
        cover.expand(np.diagonal(got[cover.vertices], axis1=-2, axis2=-1), diagonal=True), diag
    )
    coupled = rd.VertexCover.of(fam.A, fam.B, np.ones((4, 4), dtype=bool))
    assert len(coupled.groups) == 1 and coupled.trivial


@pytest.mark.parametrize("structure", ["two-dof", "prefilter"])
def test_reduction_on_the_cover_equals_the_reduction_on_every_vertex(
    small_design, structure, monkeypatch
):
    """The reduction checked at the cover's vertices picks the same orders and reports the
    same peaks, deviation and stable count as checked at every vertex."""
    design, _ = small_design
    comp = coerce_compensator(design.synthesis[structure].K, 4, structure)
    fam, M = design.family, design.weights.M
    got = rd.reduce_compensator(comp, fam, M)
    monkeypatch.setattr(rd.VertexCover, "of", staticmethod(_trivial_cover))
    ref = rd.reduce_compensator(comp, fam, M)
    assert got.block_orders == ref.block_orders
    assert (got.stable_vertices, got.vertices) == (ref.stable_vertices, ref.vertices)
    for k in ("tracking_peak_before", "tracking_peak_after", "closed_loop_deviation"):
        assert getattr(got, k) == pytest.approx(getattr(ref, k), rel=1e-12)
    np.testing.assert_array_equal(got.compensator.A, ref.compensator.A)
