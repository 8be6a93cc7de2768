"""The controller-fit step of a design: margins at the torque, reduction, the sampled loop.

After the synthesis, every compensator is

* analysed at the physical torque input and at the position measurement (disk margins of the
  nominal plant and of the worst grid vertex, delay margins: :mod:`scara_robust.synthesis.margins`),
* made minimal, balanced and reduced to the lowest order that keeps every vertex stable and the
  tracking (:mod:`scara_robust.synthesis.reduction`),
* discretized and checked in the sampled loop at every vertex: the largest stable period, and
  the design period ``dt`` when one was asked for (:mod:`scara_robust.realtime.sampled`).

:func:`fit_controllers` returns one :class:`ControllerFit` per structure; the pipeline turns
:func:`fit_checks` into verifications, :func:`summary_sections` into ``summary.json`` sections
and :meth:`ControllerFit.design_record` into ``design.json`` fields of each controller.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import control
import numpy as np

from ..io.files import to_plain
from ..lti.linearize import Family, linearize_vertex
from ..model.ctc import ComputedTorque, TrackingGains
from ..model.robot import Robot
from ..model.structure import Compensator, coerce_compensator
from ..model.uncertainty import UncertaintyBox
from ..realtime.sampled import (
    LargestStableDt,
    PlantSteps,
    SampledSettings,
    SampledStability,
    largest_stable_dt,
    sampled_stability,
)
from ..render.robustness_plot import MuCurve, RobustnessData, plot_robustness, robustness_data
from ..synthesis import margins as mg
from ..synthesis.reduction import (
    ReductionResult,
    ReductionSettings,
    reduce_compensator,
)

__all__ = [
    "ControllerFit",
    "fit_checks",
    "fit_controllers",
    "mu_curves",
    "robustness_figure_data",
    "summary_sections",
    "write_robustness_png",
]


@dataclass(frozen=True, eq=False)
class ControllerFit:
    """What the controller-fit step found for one structure.

    Attributes
    ----------
    structure
        ``"prefilter"`` or ``"two-dof"``.
    margins
        Disk and delay margins of the synthesized compensator's loop.
    reduction
        The reduced compensator and its cost.
    stable_dt
        Largest stable period of the reduced compensator's sampled loop.
    at_dt
        The sampled loop at the design period (``None`` without one).
    dt
        The design period [s] or ``None``.
    timings
        Seconds spent per step, wall clock (``margins_s``, ...) and process CPU
        (``margins_cpu_s``, ...).
    """

    structure: str
    margins: mg.FamilyMargins
    reduction: ReductionResult
    stable_dt: LargestStableDt
    at_dt: SampledStability | None
    dt: float | None
    timings: Mapping[str, float]

    def design_record(self) -> dict[str, Any]:
        """Fields added to the controller's entry of ``design.json`` (all additive)."""
        c = self.reduction.compensator
        two = c.structure == "two-dof"
        B = np.hstack([c.B_r, c.B_q]) if two else c.B_r
        D = np.hstack([c.D_r, c.D_q]) if two else c.D_r
        return {
            "reduced": {
                "A": to_plain(c.A),
                "B": to_plain(B),
                "C": to_plain(c.C),
                "D": to_plain(D),
                **self.reduction.to_dict(),
            },
            "sampled": {
                "dt": self.dt,
                "largest_stable_dt": _finite(self.stable_dt.dt),
                "method": self.stable_dt.method,
                "delay": self.stable_dt.delay,
            },
        }


def _finite(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def fit_controllers(
    robot: Robot,
    box: UncertaintyBox,
    gains: TrackingGains,
    family: Family,
    synthesis: Mapping[str, Any],
    M: Sequence[control.TransferFunction],
    dt: float | None = None,
) -> dict[str, ControllerFit]:
    """Margins, reduction and the sampled loop of every synthesized compensator.

    Parameters
    ----------
    robot, box, gains
        The arm, the box and the tracking gains of the design.
    family
        The grid family (``y_r → q`` at every vertex).
    synthesis
        One :class:`~scara_robust.synthesis.core.SynthesisResult` per structure.
    M
        Reference model per joint.
    dt
        Design period [s] (``design --dt``), or ``None``.
    """
    nominal = robot.plant(box)
    q0 = family.q0[0]
    jac = ComputedTorque(nominal.model, nominal.friction, gains).jacobians(q0)
    i_nom = _nominal_index(box, family)
    # the plants at the torque, recovered once: each compensator is then swapped in
    plain = Compensator.without(robot.n)
    plants = [
        mg.TorqueLoop.from_closed_loop(A, B, jac, plain)
        for A, B in zip(family.A, family.B, strict=True)
    ]
    nominal_plant = (
        plants[i_nom]
        if i_nom is not None
        else mg.TorqueLoop.from_closed_loop(
            *_nominal_closed_loop(robot, box, gains, family), jac, plain
        )
    )
    reduction = ReductionSettings()
    steps = PlantSteps()  # the plants' discretizations at the scanned periods, shared
    out = {}
    for s, res in synthesis.items():
        t = [(time.perf_counter(), time.process_time())]
        comp = coerce_compensator(res.K, robot.n, s)
        loops = _with_compensator(plants, comp)
        nominal_loop = (
            loops[i_nom] if i_nom is not None else _with_compensator([nominal_plant], comp)[0]
        )
        margins = mg.family_margins(loops, nominal_loop, family.params)
        t.append((time.perf_counter(), time.process_time()))
        # the vertices' responses at the cover's vertices only (VertexCover), in the reduction
        red = reduce_compensator(comp, family, M, reduction)
        t.append((time.perf_counter(), time.process_time()))
        rloops = _with_compensator(plants, red.compensator)
        settings = SampledSettings()
        stable_dt = largest_stable_dt(rloops, red.compensator, settings, steps=steps)
        at_dt = None if dt is None else sampled_stability(rloops, red.compensator, dt, settings)
        t.append((time.perf_counter(), time.process_time()))
        out[s] = ControllerFit(
            structure=s,
            margins=margins,
            reduction=red,
            stable_dt=stable_dt,
            at_dt=at_dt,
            dt=dt,
            timings=_step_timings(t),
        )
    return out


def _step_timings(t: Sequence[tuple[float, float]]) -> dict[str, float]:
    """``{step}_s`` (wall) and ``{step}_cpu_s`` (process CPU) of the steps between the
    ``(perf_counter, process_time)`` marks ``t``."""
    out = {}
    for k, step in enumerate(("margins", "reduction", "sampled")):
        out[f"{step}_s"] = t[k + 1][0] - t[k][0]
        out[f"{step}_cpu_s"] = t[k + 1][1] - t[k][1]
    return out


def _with_compensator(plants: Sequence[mg.TorqueLoop], comp: Compensator) -> list[mg.TorqueLoop]:
    """The loops of ``plants`` closed by ``comp`` (one frequency-response cache for them all)."""
    cache: dict[bytes, Any] = {}
    return [dataclasses.replace(p, compensator=comp, cache=cache) for p in plants]


def _nominal_index(box: UncertaintyBox, family: Family) -> int | None:
    """The grid member at the box's nominal vector (odd levels have one), else ``None``."""
    hits = np.flatnonzero(np.all(np.isclose(family.params, box.nominal[None, :]), axis=1))
    return int(hits[0]) if hits.size else None


def _nominal_closed_loop(
    robot: Robot, box: UncertaintyBox, gains: TrackingGains, family: Family
) -> tuple[Any, Any]:
    G = linearize_vertex(robot, box, gains=gains, q0=family.q0[0])
    return np.asarray(G.A), np.asarray(G.B)


def fit_checks(fits: Mapping[str, ControllerFit]) -> list[tuple[str, bool, str]]:
    """``(name, passed, detail)`` of the step's verifications."""
    out = []
    for s, f in fits.items():
        red = f.reduction
        out.append(
            (
                f"reduced_{s}",
                red.all_stable,
                f"{s}: compensator reduced from {red.order_before} to {red.order_after} states "
                f"(minimal {red.order_minimal}), {red.stable_vertices}/{red.vertices} vertices "
                f"stable, tracking peak {red.tracking_peak_before:.4g} -> "
                f"{red.tracking_peak_after:.4g}",
            )
        )
        m = f.margins
        out.append(
            (
                f"margins_{s}",
                bool(m.nominal.stable and m.worst.stable),
                f"{s}: multiloop disk margin at the torque {m.nominal.torque.multiloop_lower:.3g} "
                f"nominal, {m.worst.torque.multiloop_lower:.3g} at the worst vertex",
            )
        )
        if f.at_dt is not None:
            out.append(
                (
                    f"sampled_{s}",
                    f.at_dt.stable,
                    f"{s}: sampled loop at dt = {f.at_dt.dt:g} s, largest spectral radius "
                    f"{f.at_dt.max_radius:.6g} over {f.at_dt.radius.size} vertices; largest "
                    f"stable dt {f.stable_dt.dt:.4g} s",
                )
            )
    return out


def summary_sections(
    fits: Mapping[str, ControllerFit], param_names: Sequence[str]
) -> dict[str, Any]:
    """``disk_margins``, ``controller_order`` and ``largest_stable_dt`` of ``summary.json``."""
    return {
        "disk_margins": {s: f.margins.to_dict(param_names) for s, f in fits.items()},
        "controller_order": {s: f.reduction.to_dict() for s, f in fits.items()},
        "largest_stable_dt": {
            s: {
                **f.stable_dt.to_dict(),
                "design_dt": f.dt,
                "stable_at_design_dt": None if f.at_dt is None else f.at_dt.stable,
            }
            for s, f in fits.items()
        },
    }


def robustness_figure_data(design: Any, structure: str | None = None) -> RobustnessData | None:
    """The data of ``robustness.png`` for a :class:`~.pipeline.DesignResult`: the two-dof
    compensator when there is one (else the first), nominal plant and worst vertex."""
    fits = design.controller_fit
    if not fits:
        return None
    s = structure or ("two-dof" if "two-dof" in fits else next(iter(fits)))
    fm = fits[s].margins
    family = design.family
    i_nom = _nominal_index(design.box, family)
    nominal = (
        family.systems[i_nom]
        if i_nom is not None
        else linearize_vertex(design.robot, design.box, gains=design.gains, q0=family.q0[0])
    )
    comp = coerce_compensator(design.synthesis[s].K, design.robot.n, s)
    weights = {
        "W1": design.cover.W1,
        "W2": design.cover.W2,
        "We": design.weights.We,
        "Wu": design.weights.Wu,
        "M": design.weights.M,
    }
    return robustness_data([nominal, family.systems[fm.worst_index]], comp, weights, fm)


def mu_curves(design: Any) -> list[MuCurve]:
    """The certificates' μ upper bounds over frequency, per structure and joint group
    (``1/k(ω)``: below 1 the loop is stable over the box at that frequency)."""
    certs = getattr(design, "certificates", None)
    if certs is None:
        return []
    out: list[MuCurve] = []
    for s, c in certs.certificates.items():
        name = "computed torque" if s == "without" else s
        for g in c.result.groups:
            w = np.asarray(g.omega, dtype=float)
            keep = np.isfinite(w) & (w > 0)
            if keep.sum() >= 2:
                out.append((f"{name} {'+'.join(g.joints)}", w[keep], g.mu_upper[keep], None))
    return out


def write_robustness_png(design: Any, path: Path) -> bool:
    """Draw ``robustness.png`` for a design (σ of S, T, KS, disk margins, the certificates'
    μ); ``False`` when the design has no controller fit to draw."""
    data = robustness_figure_data(design)
    if data is None:
        return False
    plot_robustness(data, path, mu_curves=mu_curves(design) or None)
    return True
