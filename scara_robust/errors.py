"""Exception hierarchy of scara-robust.

Every error the package raises on purpose derives from :class:`ScaraRobustError` and from the
matching built-in exception, so that ``except ValueError`` keeps working for callers who do not
know this package. Messages say what was wrong *and* how to fix it; the command line prints the
message alone (no traceback) and exits with a non-zero code.
"""

from __future__ import annotations

__all__ = [
    "CoverError",
    "DesignFileError",
    "DivergenceError",
    "InfeasibleSynthesisError",
    "NotScaraError",
    "OutputPathError",
    "ParameterError",
    "RenderError",
    "ScaraRobustError",
    "SimulationError",
    "SynthesisError",
    "URDFError",
    "UnsafePathError",
    "UnstableVertexError",
    "UnsupportedJointError",
    "VerificationError",
    "WorkerError",
]


class ScaraRobustError(Exception):
    """Base class of every error raised on purpose by scara-robust."""


class URDFError(ScaraRobustError, ValueError):
    """The URDF file is missing, unreadable, malformed or describes an unusable robot."""


class UnsupportedJointError(URDFError):
    """The URDF uses a joint type or feature (floating base, mimic joint, ...) we cannot model."""


class NotScaraError(URDFError):
    """The robot is not a SCARA (three parallel revolute axes and one parallel prismatic axis)."""


class UnsafePathError(ScaraRobustError, PermissionError):
    """A path taken from an untrusted file points outside the folders the user allowed."""


class ParameterError(ScaraRobustError, ValueError):
    """An uncertain parameter, a gain or another numeric option is invalid."""


class UnstableVertexError(ScaraRobustError, ArithmeticError):
    """Computed torque alone is unstable at some vertex of the uncertainty grid."""

    def __init__(
        self, message: str, vertex: object = None, poles: object = None, joint: str | None = None
    ) -> None:
        super().__init__(message)
        self.vertex = vertex
        self.poles = poles
        #: Name of the joint the unstable mode lives in, when known.
        self.joint = joint


class CoverError(ScaraRobustError, ValueError):
    """The uncertainty cover cannot be computed or does not cover the family."""


class SynthesisError(ScaraRobustError, ArithmeticError):
    """The H-infinity synthesis problem is ill-posed (assumptions of the solver violated)."""


class InfeasibleSynthesisError(SynthesisError):
    """No controller achieves the requested closed-loop norm."""


class VerificationError(ScaraRobustError, ArithmeticError):
    """A numerical routine's claim (norm, stability, cover) failed an independent re-check."""


class SimulationError(ScaraRobustError, ValueError):
    """The simulation inputs are invalid (sizes, horizon, non-finite reference, ...)."""


class DivergenceError(SimulationError):
    """Every trajectory of a simulation diverged, so there is nothing to report."""


class DesignFileError(ScaraRobustError, ValueError):
    """A design or results file is missing, malformed or of an unknown schema."""


class RenderError(ScaraRobustError, RuntimeError):
    """A figure or an animation could not be produced."""


class WorkerError(ScaraRobustError, RuntimeError):
    """A worker process ended without a result (killed, out of memory, crashed)."""


class OutputPathError(ScaraRobustError, ValueError):
    """An output path would replace an input file, or its folder cannot be written."""
