"""The step schedule: the main step, the graded start-up levels and the output sampling.

The main step ``h`` divides the output interval, which divides the horizon. The exponential
Adams method starts on a fine level ``h / 2^L`` and doubles its step level by level; level
``l`` (step ``h_l``) runs at least up to ``startup_grading * h_l`` (fast compensator transients
at ``t = 0``), and the two levels below the main step up to ``settle_time / 2`` and
``settle_time`` (the robot loop's start-up transient). A level hands every other one of its
last points to the next, so a doubling costs no extra evaluation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import SimulationError
from .reference import Reference, sample_reference
from .settings import IntegratorSettings

__all__ = [
    "Level",
    "Schedule",
    "build_schedule",
    "count_evaluations",
    "output_times",
    "startup_level_count",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Level:
    """One step size of the schedule.

    Attributes
    ----------
    h
        Step [s].
    start, end
        First and last point index (time ``index * h``); ``start`` is known when the level
        begins (0 on the finest level).
    out_every
        A point whose index is a multiple of this is an output sample.
    R
        The reference at every ``1/sub`` of the level's steps, from ``start * h``:
        ``(sub (end - start) + 1, n)``.
    """

    h: float
    start: int
    end: int
    out_every: int
    R: FloatArray


@dataclass(frozen=True, eq=False)
class Schedule:
    """Every level, finest first (the last is the main step), and the output grid."""

    levels: tuple[Level, ...]
    sub: int
    dt: float
    n_steps: int
    n_out: int
    output_dt: float
    method: str
    order: int
    iterations: int

    @property
    def t_out(self) -> FloatArray:
        """``(n_out,)`` output times [s]."""
        out: FloatArray = np.arange(self.n_out, dtype=float) * self.output_dt
        return out

    @property
    def n_evaluations(self) -> int:
        """Evaluations of the closed loop per vertex (each one RNEA and one ABA)."""
        return count_evaluations(self)

    def halved(self, reference: Reference | None, n: int) -> Schedule:
        """The same schedule (same level end times) with every step halved."""
        levels = tuple(
            _level(lv.h / 2.0, 2 * lv.start, 2 * lv.end, 2 * lv.out_every, self.sub, reference, n)
            for lv in self.levels
        )
        return Schedule(
            levels,
            self.sub,
            self.dt / 2.0,
            2 * self.n_steps,
            self.n_out,
            self.output_dt,
            self.method,
            self.order,
            self.iterations,
        )


def count_evaluations(s: Schedule) -> int:
    """Evaluations per vertex that :func:`~scara_robust.sim.integrator.integrate` makes."""
    if s.method != "etdab":
        return 4 * s.n_steps
    p = s.order
    first = s.levels[0]
    total = 1 + s.iterations * (p - 1) + (first.end - (p - 1))
    total += sum(lv.end - lv.start for lv in s.levels[1:])
    return total - 1  # no evaluation after the last step


def _level(
    h: float, start: int, end: int, every: int, sub: int, reference: Reference | None, n: int
) -> Level:
    times = (sub * start + np.arange(sub * (end - start) + 1)) * (h / sub)
    return Level(h, start, end, every, sample_reference(reference, n, times))


def startup_level_count(dt: float, rho: float, settings: IntegratorSettings) -> int:
    """Start-up levels ``L`` so that ``(dt / 2^L) rho <= startup_resolution``."""
    if settings.startup_levels is not None:
        return int(settings.startup_levels)
    ratio = dt * rho / settings.startup_resolution
    return max(0, math.ceil(math.log2(ratio))) if ratio > 1 else 0


def output_times(horizon: float, output_dt: float) -> FloatArray:
    """The output times [s]: ``output_dt`` rounded so that it divides ``horizon``."""
    n_out = max(1, math.ceil(horizon / output_dt - 1e-9))
    out: FloatArray = np.arange(n_out + 1, dtype=float) * (horizon / n_out)
    return out


def build_schedule(
    horizon: float,
    output_dt: float,
    dt_max: float,
    levels: int,
    settings: IntegratorSettings,
    reference: Reference | None,
    n: int,
) -> Schedule:
    """The schedule over ``[0, horizon]`` with main step at most ``dt_max`` [s].

    ``levels`` start-up levels (``etdab`` only); see the module docstring.
    """
    n_out = max(1, math.ceil(horizon / output_dt - 1e-9))
    out_dt = horizon / n_out
    every = max(1, math.ceil(out_dt / dt_max - 1e-9))
    h = out_dt / every
    S = n_out * every
    if settings.method != "etdab":
        lv = _level(h, 0, S, every, 2, reference, n)
        return Schedule((lv,), 2, h, S, n_out + 1, out_dt, settings.method, 0, 0)
    p, c, Ts = settings.order, settings.startup_grading, settings.settle_time
    out: list[Level] = []
    start = 0
    for k in range(levels, 0, -1):  # level with step h / 2^k, finest first
        hk = h / 2.0**k
        tau = c * hk
        if k <= 2 and Ts > 0:  # the robot loop's transient: h/4 up to Ts/2, h/2 up to Ts
            tau = max(tau, Ts / k)
        end = max(2 * math.ceil(tau / (2 * hk) - 1e-9), 2 * (p - 1), start + p - 1)
        end += end % 2
        last = S * 2**k
        if end >= last:
            out.append(_level(hk, start, last, every * 2**k, 3, reference, n))
            return Schedule(tuple(out), 3, h, S, n_out + 1, out_dt, "etdab", p, _iters(settings))
        out.append(_level(hk, start, end, every * 2**k, 3, reference, n))
        start = end // 2
    if not levels and S < p - 1:
        raise SimulationError(
            f"the Adams method's start needs at least {p - 1} steps, got {S}; lower dt or "
            "use method='etdrk4'."
        )
    out.append(_level(h, start, S, every, 3, reference, n))
    return Schedule(tuple(out), 3, h, S, n_out + 1, out_dt, "etdab", p, _iters(settings))


def _iters(settings: IntegratorSettings) -> int:
    return int(settings.startup_iterations)
