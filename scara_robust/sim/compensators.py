"""A simple stabilizing compensator for tests, demos and benchmarks (not the H-infinity K)."""

from __future__ import annotations

from typing import Literal

import control
import numpy as np

from ..errors import SimulationError

__all__ = ["example_compensator"]


def example_compensator(
    structure: Literal["prefilter", "two-dof"],
    n: int,
    *,
    kp: float = 1.0,
    ki: float = 2.0,
    fast_pole: float = 500.0,
    omega_m: float = 2.0,
    xi: float = 0.8,
) -> control.StateSpace:
    """A simple stabilizing compensator for tests, demos and benchmarks (not the H-infinity K).

    Per joint, ``u = r + kp (M r - q) + ki integral(M r - q)`` (two-dof: PI action on the
    model-following error, which removes the gravity offset) or ``u = r`` (prefilter), then a
    first-order roll-off ``y_r = fast_pole / (s + fast_pole) u`` [rad/s]. The fast pole makes the
    loop stiff for explicit schemes, as an H-infinity compensator usually is. Inputs ``[r; q]``
    (two-dof) or ``r``, output ``y_r``.
    """
    if structure not in ("prefilter", "two-dof"):
        raise SimulationError(f"structure must be 'prefilter' or 'two-dof', got '{structure}'.")
    p = float(fast_pole)
    wm2 = omega_m**2
    if structure == "prefilter":
        A1, Br1, Bq1, C1 = (np.array([[-p]]), np.array([[p]]), np.zeros((1, 1)), np.array([[1.0]]))
    else:
        # states: M's (x1, x2) with y_m = wm^2 x1, integrator xi, filter xf
        A1 = np.array(
            [
                [0.0, 1.0, 0.0, 0.0],
                [-wm2, -2.0 * xi * omega_m, 0.0, 0.0],
                [wm2, 0.0, 0.0, 0.0],
                [p * kp * wm2, 0.0, p * ki, -p],
            ]
        )
        Br1 = np.array([[0.0], [1.0], [0.0], [p]])
        Bq1 = np.array([[0.0], [0.0], [-1.0], [-p * kp]])
        C1 = np.array([[0.0, 0.0, 0.0, 1.0]])
    A = np.kron(np.eye(n), A1)
    Br = np.kron(np.eye(n), Br1)
    Bq = np.kron(np.eye(n), Bq1)
    C = np.kron(np.eye(n), C1)
    B = Br if structure == "prefilter" else np.hstack([Br, Bq])
    D = np.zeros((n, B.shape[1]))
    inputs = [f"r{j + 1}" for j in range(n)]
    if structure == "two-dof":
        inputs += [f"q{j + 1}" for j in range(n)]
    return control.ss(A, B, C, D, inputs=inputs, outputs=[f"yr{j + 1}" for j in range(n)])
