"""scara-robust: robust computed-torque control of SCARA robots, built around Pinocchio.

The public API is reachable from here, imported on first use (:mod:`scara_robust._lazy`), so
``import scara_robust`` stays fast:

>>> import scara_robust
>>> scara_robust.DesignSettings(levels=2).levels
2
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from . import _compat, _lazy
from ._version import __version__
from .errors import ScaraRobustError

if TYPE_CHECKING:
    from .app.pipeline import DesignResult, DesignSettings, run_design
    from .app.reproduce import reproduce
    from .app.simulations import run_simulations, simulate_design
    from .io.design import Design, load_design, save_design
    from .model.robot import Robot, load_robot
    from .model.uncertainty import UncertaintyBox, load_box_file
    from .realtime.controller import RobustController, load_controller

#: Public name -> import path, resolved on first access.
_PUBLIC = {
    "Design": "scara_robust.io.design:Design",
    "DesignResult": "scara_robust.app.pipeline:DesignResult",
    "DesignSettings": "scara_robust.app.pipeline:DesignSettings",
    "LoadOptions": "scara_robust.model.robot:LoadOptions",
    "Payload": "scara_robust.model.payload:Payload",
    "Robot": "scara_robust.model.robot:Robot",
    "SimulateOptions": "scara_robust.app.simulations:SimulateOptions",
    "get_case": "scara_robust.cases:get_case",
    "RobustController": "scara_robust.realtime.controller:RobustController",
    "UncertaintyBox": "scara_robust.model.uncertainty:UncertaintyBox",
    "load_box_file": "scara_robust.model.uncertainty:load_box_file",
    "load_controller": "scara_robust.realtime.controller:load_controller",
    "load_design": "scara_robust.io.design:load_design",
    "load_robot": "scara_robust.model.robot:load_robot",
    "reproduce": "scara_robust.app.reproduce:reproduce",
    "run_design": "scara_robust.app.pipeline:run_design",
    "run_simulations": "scara_robust.app.simulations:run_simulations",
    "save_design": "scara_robust.io.design:save_design",
    "simulate_design": "scara_robust.app.simulations:simulate_design",
}

__all__ = [
    "Design",
    "DesignResult",
    "DesignSettings",
    "LoadOptions",
    "Payload",
    "Robot",
    "RobustController",
    "ScaraRobustError",
    "SimulateOptions",
    "UncertaintyBox",
    "__version__",
    "get_case",
    "load_box_file",
    "load_controller",
    "load_design",
    "load_robot",
    "reproduce",
    "run_design",
    "run_simulations",
    "save_design",
    "simulate_design",
]

__getattr__ = _lazy.module_getattr(__name__, _PUBLIC)


def __dir__() -> list[str]:
    return sorted({*globals(), *_PUBLIC})


_compat.install()
