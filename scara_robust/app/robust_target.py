"""The disk each torque channel of the robust design is made for (``docs/robust_design.md``).

The target is a multiloop disk margin ``α`` at the torque input of every grid vertex. The
synthesis designs the nominal loop; a vertex's arm differs from it. At the operating point the
vertex's plant is the nominal one with the torque multiplied by ``X = M̂ M_v⁻¹`` (``M̂`` the
nominal inertia computed torque uses, ``M_v`` the vertex's): a multiplicative perturbation at the
very point where the margin is measured, whose diagonal ``X_kk`` is a gain change of channel
``k``. A payload that is most of joint 4's inertia makes ``X_44`` 1.5 on the SR 60's light
vertex, a gain change that alone uses up a disk of 0.4. So channel ``k`` is designed for the
disk whose gains cover ``X_kk`` times the target disk's gains, over the mass extremes of the
box:

    (2 + α_k) / (2 − α_k) = max_v X_kk (2 + α) / (2 − α),
    (2 − α_k) / (2 + α_k) = min_v X_kk (2 − α) / (2 + α),      α_k the larger of the two.

Friction changes damping, not gain, and is left to the measurement at every vertex that
follows the synthesis.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..model.ctc import ComputedTorque, TrackingGains
from ..model.robot import Robot
from ..model.uncertainty import UncertaintyBox

__all__ = ["channel_gain_range", "torque_channel_margins"]

#: the largest disk a channel is designed for (a balanced disk margin is below 2)
MAX_CHANNEL_MARGIN = 1.9


def _inertia(robot: Robot, box: UncertaintyBox, params: NDArray[np.float64], gains: TrackingGains,
             q0: NDArray[np.float64]) -> NDArray[np.float64]:  # fmt: skip
    """The mass matrix at ``q0`` of the plant at ``params`` (from computed torque's ``J_yr``)."""
    plant = robot.plant(box, params)
    jac = ComputedTorque(plant.model, plant.friction, gains).jacobians(q0)
    return np.asarray(jac.dyr, dtype=float) / np.asarray(gains.lambda0, dtype=float)[None, :]


def channel_gain_range(
    robot: Robot, box: UncertaintyBox, gains: TrackingGains, q0: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Smallest and largest ``X_kk = (M̂ M_v⁻¹)_kk`` over the mass parameters' extremes.

    Returns ones when the box has no mass parameter.
    """
    n = robot.n
    lo, hi = np.ones(n), np.ones(n)
    nominal = np.asarray(box.nominal, dtype=float)
    Mn = _inertia(robot, box, nominal, gains, q0)
    for i, par in enumerate(box.parameters):
        if par.kind != "mass":
            continue
        for value in (par.low, par.high):
            p = nominal.copy()
            p[i] = value
            X = np.diag(Mn @ np.linalg.inv(_inertia(robot, box, p, gains, q0)))
            lo, hi = np.minimum(lo, X), np.maximum(hi, X)
    return lo, hi


def torque_channel_margins(
    robot: Robot,
    box: UncertaintyBox,
    gains: TrackingGains,
    q0: NDArray[np.float64],
    target: float,
) -> NDArray[np.float64]:
    """The disk ``α_k`` of every torque channel (module docstring), at most 1.9."""
    lo, hi = channel_gain_range(robot, box, gains, q0)
    g = (2.0 + target) / (2.0 - target)
    up, down = hi * g, lo / g
    a_up = 2.0 * (up - 1.0) / (up + 1.0)
    a_down = 2.0 * (1.0 - down) / (1.0 + down)
    return np.minimum(np.maximum(np.maximum(a_up, a_down), target), MAX_CHANNEL_MARGIN)
