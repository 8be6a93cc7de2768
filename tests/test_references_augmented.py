"""The augmented plant against its textbook block formula, evaluated block by block.

With output multiplicative uncertainty ``y = (I + W2 Δ W1) G0 u`` pulled out as
``zΔ = W1 G0 u``, ``wΔ = Δ zΔ``, and the tracking, control and disturbance channels, the
generalized plant from ``[wΔ; r; (wdist;) u]`` to ``[zΔ; ze; zu; r (; y)]`` is::

    [ 0        0      (0)        W1 G0  ]
    [ -We W2   We M   (-We Dy)   -We G0 ]
    [ 0        0      (0)        Wu     ]
    [ 0        I      (0)        0      ]
    [ W2       0      (Dy)       G0     ]   (two-dof only)

Each block is evaluated here with python-control at ``s = jω`` and the matrix assembled with
``numpy.block``; ``build_augmented_plant`` must give the same response at every frequency.
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from scara_robust import synthesis as sy

OMEGA = (0.0, 0.05, 0.8, 4.0, 60.0)


def _at(sys, w: float) -> np.ndarray:
    return np.atleast_2d(np.asarray(sys(1j * w), dtype=complex))


def _reference(G0, W1, W2, M, We, Wu, structure, w, Dy=None):
    g0, w1, w2, m, we, wu = (_at(x, w) for x in (G0, W1, W2, M, We, Wu))
    n = g0.shape[0]
    Z, eye = np.zeros((n, n)), np.eye(n)
    cols = [
        [Z, w1 @ g0],
        [-we @ w2, -we @ g0],
        [Z, wu],
        [Z, Z],
        [w2, g0],
    ]
    middle = [[Z], [we @ m], [Z], [eye], [Z]]
    if Dy is not None:
        d = _at(Dy, w)
        middle = [[Z, Z], [we @ m, -we @ d], [Z, Z], [eye, Z], [Z, d]]
    rows = [[c[0], *mid, c[1]] for c, mid in zip(cols, middle, strict=True)]
    if structure == "prefilter":
        rows = rows[:4]
    return np.block(rows)


def _siso_blocks():
    G0 = control.tf([4.0], [1.0, 3.2, 4.0])
    W1 = control.tf([0.5, 0.1], [1.0, 2.0])
    W2 = control.tf([0.2, 1.0], [0.05, 1.0])
    M = control.tf([9.0], [1.0, 4.2, 9.0])
    We = control.tf([0.5, 2.0], [1.0, 0.02])
    Wu = control.tf([0.1, 0.01], [0.001, 1.0])
    return G0, W1, W2, M, We, Wu


@pytest.mark.parametrize("structure", ["prefilter", "two-dof"])
def test_siso_augmented_plant_is_the_block_formula(structure):
    blocks = _siso_blocks()
    P = sy.build_augmented_plant(*blocks, structure)
    assert P.ninputs == 3 and P.noutputs == (4 if structure == "prefilter" else 5)
    for w in OMEGA:
        np.testing.assert_allclose(
            _at(P, w), _reference(*blocks, structure, w), rtol=1e-9, atol=1e-12
        )


@pytest.mark.parametrize("structure", ["prefilter", "two-dof"])
def test_siso_augmented_plant_with_a_disturbance_path(structure):
    blocks = _siso_blocks()
    Dy = control.tf([0.3], [1.0, 0.5])
    P = sy.build_augmented_plant(*blocks, structure, Dy=Dy)
    assert P.ninputs == 4
    for w in OMEGA:
        ref = _reference(*blocks, structure, w, Dy=Dy)
        np.testing.assert_allclose(_at(P, w), ref, rtol=1e-9, atol=1e-12)


def _mimo_blocks():
    # a coupled, non-symmetric G0 and coupled W2; diagonal M, We, Wu as in the paper
    A = np.array([[-1.0, 0.5], [-0.3, -2.0]])
    G0 = control.ss(
        A, np.array([[1.0, 0.2], [0.0, 1.0]]), np.array([[1.0, 0.0], [0.4, 1.0]]), np.zeros((2, 2))
    )
    W1 = control.ss(
        -3.0 * np.eye(2), np.eye(2), np.array([[0.5, 0.1], [0.0, 0.4]]), 0.1 * np.eye(2)
    )
    W2 = control.ss(
        -np.eye(2),
        np.array([[1.0, 0.3], [0.0, 1.0]]),
        0.2 * np.eye(2),
        np.array([[0.3, 0.05], [0.0, 0.2]]),
    )

    def diag(*tfs):
        return control.append(*[control.ss(t) for t in tfs])

    M = diag(control.tf([9.0], [1.0, 4.2, 9.0]), control.tf([4.0], [1.0, 3.0, 4.0]))
    We = diag(control.tf([0.5, 2.0], [1.0, 0.02]), control.tf([0.4, 1.0], [1.0, 0.01]))
    Wu = diag(control.tf([0.1, 0.01], [0.001, 1.0]), control.tf([0.2, 0.01], [0.002, 1.0]))
    return G0, W1, W2, M, We, Wu


@pytest.mark.parametrize("structure", ["prefilter", "two-dof"])
def test_mimo_augmented_plant_is_the_block_formula(structure):
    blocks = _mimo_blocks()
    P = sy.build_augmented_plant(*blocks, structure)
    assert P.ninputs == 6 and P.noutputs == (8 if structure == "prefilter" else 10)
    for w in OMEGA:
        np.testing.assert_allclose(
            _at(P, w), _reference(*blocks, structure, w), rtol=1e-9, atol=1e-12
        )
    # the coupling is in the formula: W1 G0 is not diagonal
    assert abs(_at(P, 1.0)[0, 5]) > 1e-3
