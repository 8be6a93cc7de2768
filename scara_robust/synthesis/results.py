"""Results of the synthesis: the compensator, its verified figures and timings."""

from __future__ import annotations

from dataclasses import dataclass, field

import control
import numpy as np
from numpy.typing import NDArray

from .hinf import (
    Array,
)

__all__ = ["JointSynthesis", "SynthesisResult", "SynthesisTimings"]


@dataclass(frozen=True, eq=False)
class JointSynthesis:
    """Result of one per-joint subproblem (diagonal case).

    Attributes
    ----------
    joint : int
        Joint index (0-based).
    K : control.StateSpace
        Per-joint compensator, inputs ``r`` (or ``r, q``), output ``yr``.
    gamma, gamma_opt : float
        Certified level and bisection optimum of the final (scaled) problem.
    gamma_plain, gamma_plain_opt : float
        The same for the plain, unit-scaled problem.
    verified_norm : float
        Independent (``ab13dd``) norm of the final scaled closed loop.
    plain_norm : float
        Norm of the unscaled closed loop with the final ``K``.
    d : float
        D-scaling of this joint's uncertainty channel (1 for the plain problem).
    order : int
        Number of controller states.
    controller_poles : ndarray
        Poles of ``K``.
    closed_loop_max_real_pole : float
        Largest real part of the closed loop with the augmented plant.
    n_solves : int
        Fixed-gamma syntheses performed for this joint (all D–K steps).
    """

    joint: int
    K: control.StateSpace
    gamma: float
    gamma_opt: float
    gamma_plain: float
    gamma_plain_opt: float
    verified_norm: float
    plain_norm: float
    d: float
    order: int
    controller_poles: NDArray[np.complex128]
    closed_loop_max_real_pole: float
    n_solves: int


@dataclass(frozen=True)
class SynthesisTimings:
    """Wall times of :func:`synthesize` [s]."""

    build_s: float
    plain_s: float
    dscale_s: float
    verify_s: float
    total_s: float


@dataclass(frozen=True, eq=False)
class SynthesisResult:
    """The robustifying compensator and its certificates.

    Attributes
    ----------
    structure : str
        ``"prefilter"`` or ``"two-dof"``.
    K : control.StateSpace
        Compensator; inputs ``r1..rn`` (+ ``q1..qn`` for two-dof), outputs ``yr1..yrn``.
    A, B, C, D : ndarray
        ``K``'s realization (plain attributes, for saving).
    input_names, output_names : tuple of str
        ``K``'s signal names.
    gamma : float
        Certified level of the returned controller for the (D-scaled, if ``dscale``) problem:
        the closed loop with the augmented plant is internally stable and its norm is
        ``verified_norm <= gamma (1 + verify_tol)``.
    gamma_opt : float
        Bisection optimum of that problem (``gamma = (1 + gamma_tol) gamma_opt`` up to retries).
    gamma_plain, gamma_plain_opt : float
        The same figures for the paper's plain (unit-scaled) problem; equal to ``gamma``,
        ``gamma_opt`` when ``dscale=False``.
    verified_norm : float
        Closed-loop H-infinity norm recomputed by ``ab13dd`` (scaled problem).
    plain_norm : float
        Norm of the unscaled closed loop ``[wΔ; r] → [zΔ; ze; zu]`` with the returned ``K``.
    uncertainty_margin : float
        ``1 / ‖N11‖∞`` with ``N11`` the closed loop ``wΔ → zΔ``: the closed loop is stable for
        every full-block ``‖Δ‖∞ < uncertainty_margin`` (``inf`` for the prefilter). A value
        ``> 1`` proves robust stability of every plant covered by ``(W1, W2)``.
    dscaling : tuple of float
        D-scaling per joint (one repeated value for ``uncertainty="full"``).
    dk_gammas : tuple of float
        Verified gamma of every D–K iterate (the first one is the plain problem).
    order : int
        Number of states of ``K``.
    controller_poles : ndarray
        Poles of ``K``.
    closed_loop_max_real_pole : float
        Largest real part of the closed loop with the augmented plant.
    per_joint : tuple of JointSynthesis
        Per-joint results (empty when the MIMO problem was solved).
    method : str
        ``"per-joint"`` or ``"mimo"``.
    uncertainty : str
        ``"full"`` or ``"diagonal"`` (structure assumed for ``Δ``).
    plant : control.StateSpace
        The unscaled ``n x n`` augmented plant (inputs ``[wΔ; r; u]``), for :func:`mu_analysis`.
    gamma_tol, verify_tol : float
        Tolerances used.
    timings : SynthesisTimings
        Wall times.
    torque_disk_margin : float or None
        With a torque block (``docs/robust_design.md``): the disk margin at the torque input
        the nominal loop was designed for; ``gamma <= 1`` then certifies it together with the
        performance level.
    performance_level : float or None
        The robust-performance level ``ρ``: the performance norm (``[wΔ; r (; wdist)] →
        [zΔ; ze; zu]``) stays below ``ρ`` for every torque perturbation inside the disk.
    torque_dscaling : tuple of float
        D-scaling of every torque channel.
    torque_peak : float or None
        Peak of the D-scaled torque block alone on the D step's grid (``<= 1``).
    torque_channel_margins : tuple of float
        The disk every torque channel was designed for (``torque_disk_margin`` times the
        channel's ``torque_channel_scale``; the nominal loop tolerates perturbations of channel
        ``k`` up to entry ``k``, all at once); empty without a torque block.
    """

    structure: str
    K: control.StateSpace
    A: Array
    B: Array
    C: Array
    D: Array
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    gamma: float
    gamma_opt: float
    gamma_plain: float
    gamma_plain_opt: float
    verified_norm: float
    plain_norm: float
    uncertainty_margin: float
    dscaling: tuple[float, ...]
    dk_gammas: tuple[float, ...]
    order: int
    controller_poles: NDArray[np.complex128]
    closed_loop_max_real_pole: float
    per_joint: tuple[JointSynthesis, ...]
    method: str
    uncertainty: str
    plant: control.StateSpace = field(repr=False)
    gamma_tol: float
    verify_tol: float
    timings: SynthesisTimings
    torque_disk_margin: float | None = None
    performance_level: float | None = None
    torque_dscaling: tuple[float, ...] = ()
    torque_peak: float | None = None
    torque_channel_margins: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        # frozen is shallow: keep private read-only copies of the arrays as well
        for name in ("A", "B", "C", "D", "controller_poles"):
            arr = np.array(getattr(self, name), copy=True)
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return int(self.D.shape[0])
