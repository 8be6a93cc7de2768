"""scara-robust: robust computed-torque control of SCARA robots, built around Pinocchio."""

from __future__ import annotations

from .errors import ScaraRobustError

__version__ = "0.1.0"

__all__ = ["ScaraRobustError", "__version__"]
