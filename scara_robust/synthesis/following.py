"""Model following: a two-dof compensator whose reference part is fixed by the feedback part.

The two-dof compensator ``y_r = K_r r + K_q q`` of the paper's problem chooses its reference
part ``K_r`` freely. In the robust-performance problem (:mod:`.musyn`) the level ``ρ`` that the
torque margin costs loosens the tracking requirement as much as the disturbance rejection, and
the free ``K_r`` then tracks the reference model worse than computed torque alone. The
model-following structure fixes it:

    y_r = F r + K_fb (q − M r),        F = M G0⁻¹ (per joint),

so that on the nominal plant (``q = G0 y_r``) ``q = M r`` exactly for every ``K_fb``: the
feedback only acts on the deviation from the reference model. ``F = I`` when the tracking gains
make ``G0 = M`` (the paper's default). The synthesis designs ``K_fb`` on the plant
:func:`following_plant` (inputs ``u = F r + v``, measurement ``e = q − M r``) and
:func:`assemble_following` gives the two-dof ``K = [F − K_fb M, K_fb]`` (inputs ``[r; q]``).
The closed loop of the original plant with ``K`` equals that of :func:`following_plant` with
``K_fb`` (the same interconnection), which the synthesis re-checks.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import control
import numpy as np

from ..errors import ParameterError
from .hinf import Matrices
from .plant import blockdiag_arrays

__all__ = ["assemble_following", "following_plant", "model_prefilter"]


def model_prefilter(
    G0: Sequence[control.TransferFunction],
    M: Sequence[Any],
    tol: float = 1e-9,
) -> tuple[Matrices, Matrices]:
    """``F = M G0⁻¹`` and ``M`` per joint, as block-diagonal realizations.

    Parameters
    ----------
    G0 : sequence of SISO transfer functions
        The nominal closed loop of every joint (``y_r → q``).
    M : sequence of SISO weights
        The reference model of every joint.
    tol : float, optional
        Tolerance of the pole-zero cancellation in ``M / G0`` (``control.minreal``).

    Returns
    -------
    (F, M) : two ``(A, B, C, D)`` tuples, ``n`` inputs and outputs each

    Raises
    ------
    ParameterError
        ``F`` improper (``G0`` of larger relative degree than ``M``) or unstable (``G0`` with
        zeros in the closed right half-plane).
    """
    if len(G0) != len(M):
        raise ParameterError(f"model following: {len(G0)} joints in G0, {len(M)} in M")
    fs, ms = [], []
    for j, (g, m) in enumerate(zip(G0, M, strict=True)):
        mt = control.tf(m)
        f = control.minreal(mt / control.tf(g), tol=tol, verbose=False)
        num, den = np.trim_zeros(f.num[0][0], "f"), np.trim_zeros(f.den[0][0], "f")
        if num.size > den.size:
            raise ParameterError(
                f"model following: M / G0 of joint {j + 1} is improper (G0 falls off faster "
                "than the reference model M); use a reference model of at least G0's "
                "relative degree, or reference='free'."
            )
        if den.size > 1 and np.roots(den).real.max() >= 0.0:
            raise ParameterError(
                f"model following: M / G0 of joint {j + 1} is unstable (G0 has a zero in the "
                "closed right half-plane); use reference='free'."
            )
        fs.append(control.ss(f))
        ms.append(control.ss(mt))
    return blockdiag_arrays(fs), blockdiag_arrays(ms)


def following_plant(mats: Matrices, n: int, F: Matrices, M: Matrices) -> Matrices:
    """The plant seen by ``K_fb``: ``u = F r + v``, the measurement ``e = q − M r``.

    ``mats`` is a two-dof augmented plant (inputs ``[wΔ (n), r (n), ..., u (n)]``, outputs
    ``[z..., r_meas (n), q (n)]``); the result has the same exogenous inputs and performance
    outputs, the control ``v`` (``n``) and the measurement ``e`` (``n``). States: the plant's,
    then ``F``'s, then ``M``'s.
    """
    A, B, C, D = mats
    AF, BF, CF, DF = F
    AM, BM, CM, DM = M
    nx, nf, nm = A.shape[0], AF.shape[0], AM.shape[0]
    nw, nz = B.shape[1] - n, C.shape[0] - 2 * n
    Er = np.zeros((n, nw))
    Er[:, n : 2 * n] = np.eye(n)
    Bw, Bu = B[:, :nw], B[:, nw:]
    Cz, Cy = C[:nz], C[nz + n :]
    Dzw, Dzu, Dyw, Dyu = D[:nz, :nw], D[:nz, nw:], D[nz + n :, :nw], D[nz + n :, nw:]
    A2 = np.block(
        [
            [A, Bu @ CF, np.zeros((nx, nm))],
            [np.zeros((nf, nx)), AF, np.zeros((nf, nm))],
            [np.zeros((nm, nx + nf)), AM],
        ]
    )
    Bw2 = np.vstack([Bw + Bu @ DF @ Er, BF @ Er, BM @ Er])
    Bv2 = np.vstack([Bu, np.zeros((nf + nm, n))])
    Cz2 = np.hstack([Cz, Dzu @ CF, np.zeros((nz, nm))])
    Ce2 = np.hstack([Cy, Dyu @ CF, -CM])
    Dw = np.vstack([Dzw + Dzu @ DF @ Er, Dyw + Dyu @ DF @ Er - DM @ Er])
    Dv = np.vstack([Dzu, Dyu])
    return A2, np.hstack([Bw2, Bv2]), np.vstack([Cz2, Ce2]), np.hstack([Dw, Dv])


def assemble_following(K: Matrices, F: Matrices, M: Matrices) -> Matrices:
    """The two-dof compensator ``y_r = F r + K_fb (q − M r)`` (inputs ``[r; q]``).

    States: ``K_fb``'s, then ``F``'s, then ``M``'s.
    """
    AK, BK, CK, DK = K
    AF, BF, CF, DF = F
    AM, BM, CM, DM = M
    nk, nf, nm = AK.shape[0], AF.shape[0], AM.shape[0]
    n = DK.shape[0]
    A = np.block(
        [
            [AK, np.zeros((nk, nf)), -BK @ CM],
            [np.zeros((nf, nk)), AF, np.zeros((nf, nm))],
            [np.zeros((nm, nk + nf)), AM],
        ]
    )
    B = np.block([[-BK @ DM, BK], [BF, np.zeros((nf, n))], [BM, np.zeros((nm, n))]])
    C = np.hstack([CK, CF, -DK @ CM])
    D = np.hstack([DF - DK @ DM, DK])
    return A, B, C, D
