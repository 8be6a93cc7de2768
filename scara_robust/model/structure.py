"""The compensator structures and the one split of a compensator's inputs.

A robustifying compensator ``K`` produces the computed-torque reference ``y_r``. Its input is the
joint reference ``r`` (``"prefilter"``) or ``[r; q]`` (``"two-dof"``); without a compensator
``y_r = r`` (the ``"without"`` family). :class:`Compensator` holds ``K`` split by input,

    x' = A x + B_r r + B_q q,      y_r = C x + D_r r + D_q q,

and is what the simulation and the real-time controller evaluate.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import control
import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError

__all__ = [
    "FAMILIES",
    "STRUCTURES",
    "Compensator",
    "Family",
    "Structure",
    "check_structure",
    "coerce_compensator",
    "family_key",
    "input_count",
]

#: A compensator structure (one spelling everywhere; ``"two_dof"`` only in npz array names).
Structure = Literal["prefilter", "two-dof"]
#: The compensator structures, in the order they are designed and reported.
STRUCTURES: tuple[Structure, ...] = ("prefilter", "two-dof")
#: A simulated family: computed torque alone (``"without"``) or with a compensator.
Family = Literal["without", "prefilter", "two-dof"]
#: Every family, ``"without"`` first.
FAMILIES: tuple[Family, ...] = ("without", *STRUCTURES)

FloatArray = NDArray[np.float64]


def check_structure(structure: str, *, allow_without: bool = False) -> Family:
    """Return ``structure`` if it is a known structure (or ``"without"`` when allowed).

    Raises
    ------
    ParameterError
        An unknown name, with the valid ones.
    """
    valid = FAMILIES if allow_without else STRUCTURES
    if structure not in valid:
        raise ParameterError(
            f"unknown compensator structure '{structure}'; use one of {', '.join(valid)}."
        )
    return structure  # type: ignore[return-value]


def family_key(structure: str) -> str:
    """``"two-dof"`` -> ``"two_dof"``: the spelling of a family in ``trajectories.npz`` names."""
    return check_structure(structure, allow_without=True).replace("-", "_")


def input_count(structure: str, n: int) -> int:
    """Number of inputs of a ``structure`` compensator for ``n`` joints (``n`` or ``2 n``)."""
    return n if check_structure(structure, allow_without=True) != "two-dof" else 2 * n


@dataclass(frozen=True, eq=False)
class Compensator:
    """A compensator split by input: ``y_r = C x + D_r r + D_q q``, ``x' = A x + B_r r + B_q q``.

    ``B_q = D_q = 0`` for the ``"prefilter"`` structure; the state is empty and ``D_r = I`` for
    ``"without"`` (``y_r = r``). Continuous time unless built from discrete matrices by the
    caller. Build it with :func:`coerce_compensator` or :meth:`from_matrices`.
    """

    structure: Family
    A: FloatArray
    B_r: FloatArray
    B_q: FloatArray
    C: FloatArray
    D_r: FloatArray
    D_q: FloatArray

    @property
    def order(self) -> int:
        """Number of compensator states."""
        return int(self.A.shape[0])

    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.D_r.shape[0])

    @classmethod
    def without(cls, n: int) -> Compensator:
        """No compensator: ``y_r = r`` on ``n`` joints."""
        return cls(
            "without",
            np.zeros((0, 0)),
            np.zeros((0, n)),
            np.zeros((0, n)),
            np.zeros((n, 0)),
            np.eye(n),
            np.zeros((n, n)),
        )

    @classmethod
    def from_matrices(
        cls, structure: str, A: FloatArray, B: FloatArray, C: FloatArray, D: FloatArray
    ) -> Compensator:
        """Split ``(A, B, C, D)`` with input ``r`` (prefilter) or ``[r; q]`` (two-dof).

        Raises
        ------
        ParameterError
            Sizes that do not fit the structure, or non-finite entries.
        """
        s = check_structure(structure)
        A, B, C, D = (np.array(M, dtype=float, ndmin=2) for M in (A, B, C, D))
        n = C.shape[0]
        nk = A.shape[0]
        nu = input_count(s, n)
        if A.shape != (nk, nk) or B.shape != (nk, nu) or C.shape != (n, nk) or D.shape != (n, nu):
            raise ParameterError(
                f"a '{s}' compensator for {n} joints needs A {nk}x{nk}, B {nk}x{nu}, C {n}x{nk}, "
                f"D {n}x{nu}; got A {A.shape}, B {B.shape}, C {C.shape}, D {D.shape}."
            )
        if not all(np.all(np.isfinite(M)) for M in (A, B, C, D)):
            raise ParameterError("the compensator has non-finite entries in its matrices.")
        if s == "prefilter":
            return cls(s, A, B, np.zeros((nk, n)), C, D, np.zeros((n, n)))
        return cls(s, A, B[:, :n], B[:, n:], C, D[:, :n], D[:, n:])


def coerce_compensator(
    K: control.StateSpace | control.TransferFunction | None,
    n: int,
    structure: str | None = None,
) -> Compensator:
    """Check a continuous-time compensator against ``n`` joints and split its inputs.

    Parameters
    ----------
    K
        ``None`` (no compensator: ``y_r = r``) or a continuous-time ``control.StateSpace`` /
        ``TransferFunction`` with ``n`` outputs (``y_r``) and ``n`` (``r``, prefilter) or ``2 n``
        (``[r; q]``, two-dof) inputs.
    n
        Number of joints.
    structure
        ``"without"``, ``"prefilter"`` or ``"two-dof"``; inferred from ``K``'s input count when
        omitted.

    Raises
    ------
    ParameterError
        Sizes that do not match, a discrete-time ``K``, a structure that contradicts ``K``.
    """
    if structure is not None:
        check_structure(structure, allow_without=True)
    if K is None:
        if structure not in (None, "without"):
            raise ParameterError(
                f"structure '{structure}' needs a compensator K; pass K=... or structure=None."
            )
        return Compensator.without(n)
    if structure == "without":
        raise ParameterError("structure 'without' takes no compensator; pass K=None.")
    if isinstance(K, control.TransferFunction):
        K = control.ss(K)
    if not isinstance(K, control.StateSpace):
        raise ParameterError(
            f"K must be a control.StateSpace (or TransferFunction), got {type(K).__name__}."
        )
    if K.dt not in (0, None):
        raise ParameterError(
            f"K is discrete-time (dt={K.dt}); the simulator needs the continuous-time "
            "compensator (the controller module discretizes it for real loops)."
        )
    if K.noutputs != n:
        raise ParameterError(
            f"K has {K.noutputs} outputs, the robot {n} joints: K's output must be y_r (one "
            "entry per joint)."
        )
    if structure is None:
        by_inputs = {n: "prefilter", 2 * n: "two-dof"}
        if K.ninputs not in by_inputs:
            raise ParameterError(
                f"K has {K.ninputs} inputs; expected {n} (r, prefilter) or {2 * n} ([r; q], "
                "two-dof) for this robot."
            )
        structure = by_inputs[K.ninputs]
    expected = input_count(structure, n)
    if K.ninputs != expected:
        raise ParameterError(
            f"structure '{structure}' needs K with {expected} inputs "
            f"({'r' if structure == 'prefilter' else '[r; q]'}), got {K.ninputs}."
        )
    return Compensator.from_matrices(structure, K.A, K.B, K.C, K.D)
