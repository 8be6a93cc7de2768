"""Old flat module names (release 0.1) as deprecated aliases of the layered modules.

``import scara_robust.robot`` still works and returns :mod:`scara_robust.model.robot`, with a
``DeprecationWarning`` naming the new place. The package itself never imports these names.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings
from types import ModuleType

__all__ = ["MOVED", "install"]

#: Old module name -> the module that replaced it.
MOVED: dict[str, str] = {
    "animate": "render.animate",
    "cli": "app.cli",
    "controller": "realtime.controller",
    "cover_plot": "render.cover_plot",
    "ctc": "model.ctc",
    "hinf": "synthesis.hinf",
    "linearize": "lti.linearize",
    "paper": "cases.sr60",
    "pipeline": "app.pipeline",
    "robot": "model.robot",
    "simulate": "sim.core",
    "simulate_plot": "render.joint_plot",
    "trajectories": "io.trajectories",
    "uncertainty": "model.uncertainty",
    "urdf_safety": "model.urdf_safety",
}


class _AliasLoader(importlib.abc.Loader):
    def __init__(self, target: str) -> None:
        self.target = target

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        warnings.warn(
            f"{spec.name} moved to {self.target}; import it from there.",
            DeprecationWarning,
            stacklevel=4,
        )
        return importlib.import_module(self.target)

    def exec_module(self, module: ModuleType) -> None:
        """The target module is already executed."""


class _AliasFinder(importlib.abc.MetaPathFinder):
    def find_spec(
        self, fullname: str, path: object = None, target: object = None
    ) -> importlib.machinery.ModuleSpec | None:
        prefix, _, leaf = fullname.rpartition(".")
        if prefix != __package__ or leaf not in MOVED:
            return None
        return importlib.machinery.ModuleSpec(fullname, _AliasLoader(f"{prefix}.{MOVED[leaf]}"))


def install() -> None:
    """Register the aliases (idempotent)."""
    if not any(isinstance(f, _AliasFinder) for f in sys.meta_path):
        sys.meta_path.append(_AliasFinder())
