"""Robot descriptions shipped with the package."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["BUNDLED_ROBOTS", "EARLIER_SHA256", "bundled_urdf", "is_earlier_bundled"]

#: Name -> URDF file under ``scara_robust/data``.
BUNDLED_ROBOTS: dict[str, str] = {"bosch_sr60": "bosch_sr60.urdf"}

#: sha256 of earlier releases of the bundled files whose *content* is unchanged (only comments
#: were edited), so that design files made with them still load.
EARLIER_SHA256: dict[str, tuple[str, ...]] = {
    "bosch_sr60": ("4824888ea1c89c92dfce48dabeeafb967120007e57d5f9f6026bd48f982f0039",),
}


def is_earlier_bundled(path: Path | None, sha256: str) -> bool:
    """Whether ``sha256`` is an earlier release of the bundled file at ``path``."""
    if path is None:
        return False
    for name in BUNDLED_ROBOTS:
        if Path(path).resolve() == bundled_urdf(name).resolve():
            return sha256 in EARLIER_SHA256.get(name, ())
    return False


def bundled_urdf(name: str = "bosch_sr60") -> Path:
    """Path of a bundled URDF (default: the Bosch Turboscara SR 60, RRTR)."""
    return Path(str(resources.files("scara_robust") / "data" / BUNDLED_ROBOTS[name]))
