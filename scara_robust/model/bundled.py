"""Robot descriptions shipped with the package."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["BUNDLED_ROBOTS", "bundled_urdf"]

#: Name -> URDF file under ``scara_robust/data``.
BUNDLED_ROBOTS: dict[str, str] = {"bosch_sr60": "bosch_sr60.urdf"}


def bundled_urdf(name: str = "bosch_sr60") -> Path:
    """Path of a bundled URDF (default: the Bosch Turboscara SR 60, RRTR)."""
    return Path(str(resources.files("scara_robust") / "data" / BUNDLED_ROBOTS[name]))
