"""scara-robust: robust computed-torque control of SCARA robots, built around Pinocchio."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from . import _compat
from ._version import __version__
from .errors import ScaraRobustError

if TYPE_CHECKING:
    from .realtime.controller import RobustController


__all__ = ["ScaraRobustError", "__version__", "load_controller"]

_compat.install()


def load_controller(
    design_path: Any, structure: str | None = "two-dof", dt: float = 1e-3, **kwargs: Any
) -> RobustController:
    """Build the real-time controller of a ``design.json`` (see :mod:`scara_robust.realtime.controller`)."""
    from .realtime.controller import load_controller as _load

    return _load(design_path, structure=structure, dt=dt, **kwargs)
