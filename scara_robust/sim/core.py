"""The simulation's public API under its former module name (``scara_robust.simulate``).

Everything here is re-exported from :mod:`scara_robust.sim`; import it from there.
"""

from __future__ import annotations

import control

from ..errors import ParameterError, SimulationError
from ..model.structure import Compensator
from ..model.structure import coerce_compensator as _coerce
from . import *  # noqa: F403
from . import __all__ as _all

__all__ = list(_all)


def coerce_compensator(  # type: ignore[no-redef]
    K: control.StateSpace | control.TransferFunction | None,
    n: int,
    structure: str | None = None,
) -> Compensator:
    """:func:`scara_robust.model.structure.coerce_compensator`, raising ``SimulationError``."""
    try:
        return _coerce(K, n, structure)
    except ParameterError as exc:
        raise SimulationError(str(exc)) from exc
