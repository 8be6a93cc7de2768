"""The design run: linearize every vertex, cover the family, synthesize and verify K.

:func:`run_design` does the paper's steps 3–5 as named steps (linearize → cover → synthesize →
robustness); each step returns its result and the verifications are computed from those results.
The knobs travel in :class:`DesignSettings`. The rest of an end-to-end run sits beside this
module: :mod:`.simulations`, :mod:`.summary`, :mod:`.staging` and :mod:`.reproduce`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Literal

import control
import numpy as np
from numpy.typing import NDArray
from tqdm.auto import tqdm

from .. import _lazy
from .. import cover as cover_mod
from .. import synthesis as syn
from .._version import __version__
from ..cases import Case, resolve_case
from ..errors import ParameterError
from ..io.design import ControllerSpec, Design, RobotSpec
from ..lti import gains as gains_mod
from ..lti import linearize
from ..lti.tf import tf_coeffs
from ..model.ctc import ComputedTorque, TorqueJacobians, TrackingGains
from ..model.robot import Robot
from ..model.structure import coerce_compensator
from ..model.uncertainty import MAX_GRID_VERTICES, UncertaintyBox
from ..parallel import ForkedCall, ParallelSettings, limit_blas_threads
from ..realtime.sampled import check_dt
from ..synthesis import certificate as cert_mod
from ..synthesis import margins as margins_mod
from ..synthesis.plant import TorqueChannel
from . import robust_target
from .controller_fit import ControllerFit, fit_checks, fit_controllers
from .setting import resolve_setting

__all__ = [
    "STRUCTURES",
    "DesignResult",
    "DesignSettings",
    "Verification",
    "default_box",
    "run_design",
]

STRUCTURES: tuple[str, ...] = ("prefilter", "two-dof")

#: Names that moved to their own modules (deprecated aliases, resolved on first use).
_MOVED = {
    "format_summary": "scara_robust.app.summary:format_summary",
    "summary_document": "scara_robust.app.summary:summary_document",
    "run_simulations": "scara_robust.app.simulations:run_simulations",
    "simulate_design": "scara_robust.app.simulations:simulate_design",
    "staged_output": "scara_robust.app.staging:staged_output",
    "reproduce": "scara_robust.app.reproduce:reproduce",
}
__getattr__ = _lazy.module_getattr(__name__, _MOVED, deprecated=True)

#: Share of the interior samples the cover must hold at.
COVER_VALIDATION_MIN = 0.98


@dataclass(frozen=True)
class Verification:
    """One independent check of the pipeline and its outcome."""

    name: str
    passed: bool
    detail: str


@dataclass(frozen=True, eq=False)
class DesignSettings:
    """The knobs of :func:`run_design`; the defaults are the paper's problem plus our checks.

    Attributes
    ----------
    levels
        Grid levels per axis (3 = the paper's 243 vertices), one int or one per parameter.
    structures
        Compensator structures to synthesize (``"prefilter"``, ``"two-dof"``).
    gains
        Tracking gains (default the case's: the paper's ``lambda0 = 4`` [1/s^2],
        ``lambda1 = 3.2`` [1/s]); ``"auto"`` raises the bandwidth of the joints that need it
        until computed torque is stable with margin at every vertex
        (:func:`~scara_robust.lti.gains.stabilizing_gains`).
    weights
        ``M``, ``We``, ``Wu`` (default the case's; ``M`` follows the gains, ``M = G0``).
    case
        Name of the case that supplies the defaults (``"sr60-ismcr2018"``); default: the case
        recognised from the URDF's content, else the defaults derived from the arm
        (:mod:`scara_robust.cases`).
    force
        Design even if the robot is not a SCARA.
    max_vertices
        Refuse, before any work, a grid with more vertices than this.
    operating_points
        Configurations to linearize at [rad or m per joint] (default ``q = 0``).
    n_validation
        Random interior parameter vectors on which the cover and the robust stability are
        re-checked.
    seed
        Seed of those samples.
    cover_order
        Order of each diagonal cover weight.
    cover_omega
        Fit grid of the cover [rad/s]; default 51 points from 1e-2 to 1e3 rad/s. Starting the
        fit at 1e-3 puts weight poles near 0.004 rad/s, which the compensator inherits
        (closed-loop time constants of minutes); from 1e-2 the slowest closed-loop pole is ten
        times faster at the same coverage. The verification grid is always wider and denser,
        down to DC.
    dscale
        Run the D–K scaling step after the plain synthesis.
    disturbance
        Beyond the paper, for the two-dof structure: ``"residual"`` (default) adds a
        disturbance channel ``y += b_k / (s^2 + lambda1 s + lambda0) wdist`` whose size ``b_k``
        is what the linearization misses on the grid corners over the reference envelope
        (:func:`~scara_robust.lti.linearize.residual_bound`: gravity mismatch, configuration and
        velocity dependence); ``"offset"`` uses only the constant gravity-mismatch offset;
        ``None`` is the paper's formulation. The prefilter cannot act on a disturbance and is
        always designed as in the paper.
    emphasis_growth, emphasis_steps
        The cover's small-gain condition is not enforced by the paper's problem (γ ≫ 1), so a
        two-dof K may destabilize a vertex. When it does, the disturbance channel is divided by
        ``emphasis_growth`` (three times, then dropped), and if that is not enough the
        uncertainty channel is emphasized (``W1 → β W1``, ``β`` multiplied by
        ``emphasis_growth``, at most ``emphasis_steps`` times), re-synthesizing each time until
        every grid vertex is stable. The interior samples stay an independent check. Both
        factors are reported.
    worst_case_starts
        Local searches for the largest closed-loop pole over the continuous box, started at
        the worst vertices (default none: superseded by the certificate, which proves what
        such a search can only fail to disprove).
    certificate
        The robust-stability certificate of every structure (and of computed torque alone):
        ``"configuration"`` (default) over the box and every frozen configuration the inertia
        depends on, within the joints' limits (the repeated-real D–G LMI: about 10 s per
        structure on a loaded two-core machine; the prefilter, a stable feedforward filter,
        reuses computed torque's bracket), ``"frozen"`` over the box at the operating point
        only (SLICOT ``ab13md``, about 2 s per structure), or ``"off"``
        (:func:`~scara_robust.synthesis.certificate.certify_design`).
    parallel
        Where the linearization's chunks run (:class:`~scara_robust.parallel.ParallelSettings`:
        a Dask scheduler or ``local:N``); default in this process. Bit-identical either way.
    dt
        Control period [s] the controller is made for (``design --dt``): the reduced,
        discretized compensator must keep every vertex stable in the sampled loop at it (a
        verification), and ``load_controller`` uses it by default. Margins, reduction and the
        largest stable period are computed either way (:mod:`.controller_fit`).
    torque_disk_margin
        Beyond the paper (``docs/robust_design.md``): the multiloop disk margin at the torque
        input every grid vertex must keep (e.g. 0.4). The two-dof compensator is then the
        robust-performance design of :mod:`~scara_robust.synthesis.musyn` (MIMO, the coupled
        torque channel of the nominal loop; 2 D steps per level and the level to 5 %: one
        MIMO solve takes seconds); if a vertex falls short, the design margin is
        raised by the shortfall and the design repeated (at most ``emphasis_steps`` times).
        The worst vertex's margin is a verification. ``None``: the paper's problem.
    stability_margin
        Target of the certified stability margin (``k_lower`` of the certificate: the box
        scaled by ``k`` is still stable), a verification of every structure when set.
    joint_emphasis
        With ``torque_disk_margin``: per joint, how much more performance the robust design
        asks of that joint (its level, the joint's optimum of the paper's problem, is divided
        by it). ``None``: the case's choice (the SR 60's is tuned, ``docs/robust_design.md``),
        else 1 for every joint.
    disturbance_emphasis
        With ``torque_disk_margin``: the disturbance channel is multiplied by this, so that
        the robust level bounds mostly the rejection of what the uncertainty does. ``None``:
        the case's choice, else 1.
    """

    levels: int | tuple[int, ...] = 3
    structures: tuple[str, ...] = STRUCTURES
    gains: TrackingGains | Literal["auto"] | None = None
    weights: syn.PerformanceWeights | None = None
    case: str | None = None
    force: bool = False
    max_vertices: int = MAX_GRID_VERTICES
    operating_points: tuple[tuple[float, ...], ...] | None = None
    n_validation: int = 200
    seed: int = 0
    cover_order: int = 2
    cover_omega: NDArray[np.float64] | None = None
    dscale: bool = True
    disturbance: str | None = "residual"
    emphasis_growth: float = 2.0
    emphasis_steps: int = 8
    worst_case_starts: int = 0
    parallel: ParallelSettings | None = None
    certificate: str = "configuration"
    dt: float | None = None
    torque_disk_margin: float | None = None
    stability_margin: float | None = None
    joint_emphasis: tuple[float, ...] | None = None
    disturbance_emphasis: float | None = None

    def __post_init__(self) -> None:
        levels = self.levels
        if isinstance(levels, (Sequence, np.ndarray)) and not isinstance(levels, str):
            levels = tuple(_count("levels", v, 1) for v in levels)
        else:
            levels = _count("levels", levels, 1)
        object.__setattr__(self, "levels", levels)
        structures = (self.structures,) if isinstance(self.structures, str) else self.structures
        structures = tuple(structures)
        for s in structures:
            if s not in STRUCTURES:
                raise ParameterError(
                    f"unknown structure '{s}'; choose from {', '.join(STRUCTURES)}."
                )
        object.__setattr__(self, "structures", structures)
        if self.operating_points is not None:
            ops = tuple(tuple(float(v) for v in q) for q in self.operating_points)
            object.__setattr__(self, "operating_points", ops)
        for name in ("n_validation", "worst_case_starts", "emphasis_steps"):
            object.__setattr__(self, name, _count(name, getattr(self, name), 0))
        if isinstance(self.gains, str) and self.gains != "auto":
            raise ParameterError(
                f"gains must be TrackingGains, 'auto' or None, got {self.gains!r}."
            )
        if self.certificate not in ("configuration", "frozen", "off"):
            raise ParameterError(
                f"unknown certificate '{self.certificate}'; use 'configuration', 'frozen' or 'off'."
            )
        if self.dt is not None:
            object.__setattr__(self, "dt", check_dt(self.dt))
        if self.torque_disk_margin is not None and not (0.0 < self.torque_disk_margin < 2.0):
            raise ParameterError(
                f"torque_disk_margin must be in (0, 2) (a balanced disk margin), got "
                f"{self.torque_disk_margin}."
            )
        if self.joint_emphasis is not None:
            je = np.asarray(self.joint_emphasis, dtype=float)
            if je.ndim != 1 or not np.all(np.isfinite(je) & (je > 0.0)):
                raise ParameterError(
                    f"joint_emphasis must be positive numbers, one per joint, got "
                    f"{self.joint_emphasis}."
                )
            object.__setattr__(self, "joint_emphasis", tuple(float(x) for x in je))
        de = self.disturbance_emphasis
        if de is not None and not (math.isfinite(de) and de > 0.0):
            raise ParameterError(f"disturbance_emphasis must be > 0, got {de}.")
        if self.stability_margin is not None and not self.stability_margin > 0.0:
            raise ParameterError(f"stability_margin must be > 0, got {self.stability_margin}.")
        if self.disturbance not in (None, "residual", "offset"):
            raise ParameterError(
                f"unknown disturbance model '{self.disturbance}'; use 'residual', 'offset' or None."
            )

    @property
    def fit_omega(self) -> NDArray[np.float64]:
        """The cover's fit grid [rad/s] (``cover_omega`` or its default)."""
        if self.cover_omega is None:
            return np.geomspace(1e-2, 1e3, 51)
        return np.asarray(self.cover_omega, dtype=float)


def _count(name: str, value: Any, minimum: int) -> int:
    """``value`` as an int >= ``minimum`` (booleans and non-integers refused)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ParameterError(f"{name} must be an integer >= {minimum}, got {value!r}.")
    return int(value)


@dataclass(frozen=True, eq=False)
class DesignResult:
    """Everything the design stage produced.

    Attributes
    ----------
    robot, box, gains
        Inputs.
    levels
        Grid levels per axis.
    family, validation
        Linearized closed loops at the grid vertices and at random interior points.
    cover
        The fitted and verified uncertainty cover.
    weights
        The performance weights ``M``, ``We``, ``Wu``.
    synthesis
        One :class:`~scara_robust.synthesis.results.SynthesisResult` per structure.
    robust_stability
        Per structure: the compensator against every grid vertex.
    robust_stability_validation
        Per structure: the compensator against every validation point.
    worst_case
        Per structure: local search for the largest closed-loop pole over the continuous box
        (empty unless ``worst_case_starts`` asks for it).
    mu
        Per structure: structured singular value bounds (robust stability / performance).
    verifications
        Every independent check made, passed or not.
    disturbance, disturbance_bound
        The disturbance model of the two-dof design and its size per joint [rad/s^2 or m/s^2].
    uncertainty_emphasis, disturbance_scale
        Per structure, how far the two-dof synthesis had to back off for every grid vertex to be
        stable: the factor ``β`` on ``W1`` (1: the plain cover) and the factor on the
        disturbance channel (1: full size, 0: the paper's problem).
    timings
        Seconds per stage.
    case
        The case that supplied the defaults (:mod:`scara_robust.cases`).
    notes
        One sentence per default the run chose (case, box, gains, ``M``).
    certificates
        The robust-stability certificates and worst-case gains
        (:class:`~scara_robust.synthesis.certificate.DesignCertificates`; ``None``: off).
    controller_fit
        Per structure: margins at the torque, the reduced compensator, the sampled loop
        (:class:`~.controller_fit.ControllerFit`).
    """

    robot: Robot
    box: UncertaintyBox
    gains: TrackingGains
    levels: int | tuple[int, ...]
    family: linearize.Family
    validation: linearize.Family | None
    cover: cover_mod.CoverResult
    weights: syn.PerformanceWeights
    synthesis: Mapping[str, syn.SynthesisResult]
    robust_stability: Mapping[str, syn.RobustStabilityResult]
    robust_stability_validation: Mapping[str, syn.RobustStabilityResult]
    worst_case: Mapping[str, Any]
    mu: Mapping[str, Any]
    verifications: tuple[Verification, ...]
    disturbance: str | None = None
    disturbance_bound: tuple[float, ...] | None = None
    uncertainty_emphasis: Mapping[str, float] = field(default_factory=dict)
    disturbance_scale: Mapping[str, float] = field(default_factory=dict)
    timings: Mapping[str, float] = field(default_factory=dict)
    case: Case | None = None
    notes: tuple[str, ...] = ()
    certificates: cert_mod.DesignCertificates | None = None
    controller_fit: Mapping[str, ControllerFit] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        """Whether every verification passed."""
        return all(v.passed for v in self.verifications)

    @property
    def failed(self) -> tuple[Verification, ...]:
        """The verifications that failed."""
        return tuple(v for v in self.verifications if not v.passed)

    def _repr_markdown_(self) -> str:
        """What a notebook shows: the verdict, the cover and one row per compensator."""
        n = len(self.verifications)
        verdict = (
            f"all {n} verifications passed"
            if self.passed
            else f"{len(self.failed)} of {n} verifications FAILED: "
            + "; ".join(v.detail for v in self.failed)
        )
        cov = self.cover
        lines = [
            f"**Design for {self.robot.name}**: {len(self.family)} vertices over "
            f"{', '.join(self.box.names)}; {verdict}.",
            "",
            f"Cover: {100 * cov.covered_fraction:.2f} % of the vertex × frequency points "
            f"(max ratio {cov.max_ratio:.4g}), conservatism {cov.conservatism_db:.2f} dB.",
            "",
            "| structure | γ plain | γ after D–K | verified norm | order | vertices stable |",
            "|---|---|---|---|---|---|",
        ]
        for s, res in self.synthesis.items():
            rs = self.robust_stability.get(s)
            stable = "–" if rs is None else f"{rs.stable_vertices}/{rs.vertices}"
            lines.append(
                f"| {s} | {res.gamma_plain:.4g} | {res.gamma:.4g} | {res.verified_norm:.4g} | "
                f"{res.order} | {stable} |"
            )
        return "\n".join(lines)

    def to_design(self, design_dir: Path) -> Design:
        """The ``design.json`` content, with the URDF path relative to ``design_dir``."""
        controllers = {
            s: _controller_spec(s, res, self.controller_fit.get(s))
            for s, res in self.synthesis.items()
        }
        weights = {
            "W1": tuple(tf_coeffs(w) for w in self.cover.W1),
            "W2": tuple(tf_coeffs(w) for w in self.cover.W2),
            "M": tuple(tf_coeffs(w) for w in self.weights.M),
            "We": tuple(tf_coeffs(w) for w in self.weights.We),
            "Wu": tuple(tf_coeffs(w) for w in self.weights.Wu),
        }
        bound = None if self.disturbance_bound is None else list(self.disturbance_bound)
        return Design(
            robot=RobotSpec.from_robot(self.robot, design_dir),
            box=self.box,
            levels=self.levels,
            n_vertices=len(self.family),
            lambda0=tuple(float(v) for v in self.gains.lambda0),
            lambda1=tuple(float(v) for v in self.gains.lambda1),
            operating_point_q=tuple(float(v) for v in self.family.q0[0]),
            operating_point_qd=(0.0,) * self.robot.n,
            weights=weights,
            controllers=controllers,
            version=__version__,
            extra={
                "cover": {"kind": self.cover.kind, "order": self.cover.order},
                "disturbance": {"model": self.disturbance, "bound": bound},
                "case": None if self.case is None else self.case.name,
                "notes": list(self.notes),
                **({} if self.case is None else {"simulation": _simulation_record(self.case)}),
            },
        )


def _simulation_record(case: Case) -> dict[str, Any]:
    """The case's simulation setting as stored in ``design.json`` (``simulate`` reads it)."""
    ref = case.reference
    return {
        "reference": {
            "kind": "offset_sine",
            "offset": list(ref.offset),
            "amplitude": list(ref.amplitude),
            "omega": ref.omega,
        },
        "x0": list(case.x0),
        "horizon": case.horizon_s,
    }


def _controller_spec(
    structure: str, res: syn.SynthesisResult, fit: ControllerFit | None = None
) -> ControllerSpec:
    """One synthesized compensator as stored in ``design.json`` (with its reduced form)."""
    return ControllerSpec(
        structure=structure,
        A=np.asarray(res.A, dtype=float),
        B=np.asarray(res.B, dtype=float),
        C=np.asarray(res.C, dtype=float),
        D=np.asarray(res.D, dtype=float),
        inputs=tuple(res.input_names),
        outputs=tuple(res.output_names),
        gamma=float(res.gamma),
        verified_norm=float(res.verified_norm),
        extra={
            "gamma_plain": float(res.gamma_plain),
            "dscaling": [float(d) for d in res.dscaling],
            "order": int(res.order),
            **({} if fit is None else fit.design_record()),
        },
    )


def default_box(robot: Robot) -> UncertaintyBox:
    """The box :func:`run_design` uses without one: the case's (Table 1 for the SR 60,
    recognised by its content), else the defaults derived from the arm
    (:func:`~scara_robust.model.defaults.default_box`)."""
    return resolve_case(robot).box


class _StageClock:
    """Times the stages of a run (and shows them in a tqdm bar when ``progress``)."""

    def __init__(self, names: Sequence[str], progress: bool, desc: str) -> None:
        self._timings: dict[str, float] = {}
        self._bar: Any = None
        if progress:
            self._bar = tqdm(total=len(names), desc=desc, unit="stage", leave=True)

    @property
    def timings(self) -> dict[str, float]:
        """Seconds per stage measured so far (a copy)."""
        return dict(self._timings)

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        """Time the block as stage ``name``."""
        if self._bar is not None:
            self._bar.set_postfix_str(name)
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self._timings[name] = time.perf_counter() - t0
            if self._bar is not None:
                self._bar.update(1)

    def record(self, name: str, seconds: float, *, stage: bool = True) -> None:
        """Stage ``name`` took ``seconds`` elsewhere (in a child process); ``stage=False``:
        work beside the stages (not a step of the bar)."""
        self._timings[name] = seconds
        if self._bar is not None and stage:
            self._bar.update(1)

    def close(self) -> None:
        """Close the progress bar."""
        if self._bar is not None:
            self._bar.close()


@dataclass(frozen=True)
class _Linearized:
    """The grid family and the interior-sample family of the linearize step."""

    family: linearize.Family
    validation: linearize.Family | None


@dataclass(frozen=True)
class _Synthesized:
    """The synthesize step: one compensator per structure and how far each backed off."""

    results: dict[str, syn.SynthesisResult]
    disturbance_scale: dict[str, float]
    emphasis: dict[str, float]
    disturbance_bound: NDArray[np.float64] | None


@dataclass(frozen=True)
class LinearizedDesign:
    """What is known right after the linearization: the arm, its box, the tracking gains and
    the grid family (enough to simulate computed torque alone)."""

    robot: Robot
    box: UncertaintyBox
    gains: TrackingGains
    family: linearize.Family


@dataclass(frozen=True)
class SynthesizedDesign(LinearizedDesign):
    """What is known before the robustness stages: what a simulation needs, and the cover."""

    synthesis: dict[str, syn.SynthesisResult]
    cover: cover_mod.CoverResult


@dataclass(frozen=True)
class LateDesign(SynthesizedDesign):
    """What the late stages add (the controller fit and the certificates): what
    ``robustness.png`` needs (:func:`~.controller_fit.write_robustness_png`)."""

    weights: syn.PerformanceWeights
    controller_fit: Mapping[str, ControllerFit]
    certificates: cert_mod.DesignCertificates | None


def _may_fork(settings: DesignSettings) -> bool:
    """Whether the late stages may run in a forked child (not next to a Dask client)."""
    return settings.parallel is None or not settings.parallel.distributed


def _late_stages(
    draft: SynthesizedDesign,
    lin: _Linearized,
    weights: syn.PerformanceWeights,
    settings: DesignSettings,
    computed_torque: cert_mod.DesignCertificates | None = None,
) -> tuple[_Robustness, Any, dict[str, float]]:
    """The robustness and controller stages and their seconds (no progress bar: this may run
    in a child process).

    The certificates (the largest part) are made in a forked child of their own while this
    process does the rest of the robustness stage and the controller stage (both cores; see
    :func:`_may_fork`). ``robustness`` is its own time plus the wait for the certificates.
    """
    robot, box, gains = draft.robot, draft.box, draft.gains
    t0 = time.perf_counter()
    with ForkedCall(
        lambda: _certificates(draft, lin, weights, settings, computed_torque),
        inline=not _may_fork(settings),
    ) as certifying:
        robust = _robustness_step(robot, box, gains, lin, draft.synthesis, settings)
        t1 = time.perf_counter()
        fits = fit_controllers(
            robot, box, gains, lin.family, draft.synthesis, weights.M, settings.dt
        )
        t2 = time.perf_counter()
        robust = replace(robust, certificates=certifying.result())
    waited = time.perf_counter() - t2
    return robust, fits, {"robustness": t1 - t0 + waited, "controller": t2 - t1}


def _late_then(
    draft: SynthesizedDesign,
    lin: _Linearized,
    weights: syn.PerformanceWeights,
    settings: DesignSettings,
    computed_torque: cert_mod.DesignCertificates | None,
    after_late: Callable[[LateDesign], None] | None,
) -> tuple[_Robustness, Any, dict[str, float]]:
    """:func:`_late_stages`, then ``after_late`` on their results (its seconds as
    ``"after_late"``)."""
    robust, fits, secs = _late_stages(draft, lin, weights, settings, computed_torque)
    if after_late is not None:
        t = time.perf_counter()
        fields_ = {f.name: getattr(draft, f.name) for f in fields(draft)}
        after_late(
            LateDesign(
                **fields_, weights=weights, controller_fit=fits, certificates=robust.certificates
            )
        )
        secs = {**secs, "after_late": time.perf_counter() - t}
    return robust, fits, secs


def _certify_settings(settings: DesignSettings) -> cert_mod.CertifySettings:
    return cert_mod.CertifySettings(configuration=settings.certificate == "configuration")


def _computed_torque_certificate(
    lin: LinearizedDesign, weights: syn.PerformanceWeights, settings: DesignSettings
) -> cert_mod.DesignCertificates | None:
    """The part of the certificates no compensator enters (the LFT's check and computed
    torque alone): made beside the cover and the synthesis (``None``: certificates off)."""
    if settings.certificate == "off":
        return None
    return cert_mod.certify_computed_torque(
        lin.robot,
        lin.box,
        gains=lin.gains,
        reference_model=weights.M,
        q0=lin.family.q0[0],
        settings=_certify_settings(settings),
    )


def _certificates(
    draft: SynthesizedDesign,
    lin: _Linearized,
    weights: syn.PerformanceWeights,
    settings: DesignSettings,
    computed_torque: cert_mod.DesignCertificates | None = None,
) -> cert_mod.DesignCertificates | None:
    """The design's certificates (``None`` when ``settings.certificate`` is ``"off"``), from
    :func:`_computed_torque_certificate`'s part when given."""
    if settings.certificate == "off" or not draft.synthesis:
        return None
    return cert_mod.certify_design(
        draft.robot,
        draft.box,
        {s: res.K for s, res in draft.synthesis.items()},
        gains=draft.gains,
        reference_model=weights.M,
        q0=lin.family.q0[0],
        settings=_certify_settings(settings),
        precomputed=computed_torque,
    )


@dataclass(frozen=True)
class _Robustness:
    """The robustness step, per structure."""

    vertices: dict[str, syn.RobustStabilityResult]
    validation: dict[str, syn.RobustStabilityResult]
    worst_case: dict[str, list[Any]]
    mu: dict[str, Any]
    certificates: cert_mod.DesignCertificates | None = None


def run_design(
    robot: Robot,
    box: UncertaintyBox | None = None,
    settings: DesignSettings | None = None,
    *,
    progress: bool = False,
    alongside: Callable[[SynthesizedDesign], None] | None = None,
    after_linearization: Callable[[LinearizedDesign], None] | None = None,
    after_late: Callable[[LateDesign], None] | None = None,
    **overrides: Any,
) -> DesignResult:
    """Linearize, cover, synthesize and verify (the paper's steps 3–5).

    Parameters
    ----------
    robot
        The arm (with its payload and nominal friction).
    box
        Uncertainty box (default :func:`default_box`).
    settings
        The knobs (default :class:`DesignSettings`).
    progress
        Show a tqdm bar over the stages.
    alongside
        Called with the synthesized compensators (:class:`SynthesizedDesign`) while the
        robustness and controller stages run in a forked child process (on a machine with
        ``os.fork`` and without a Dask scheduler; otherwise before those stages, in this
        process): what ``reproduce`` simulates meanwhile. The result is the same either way.
    after_linearization
        Called in this process with the grid family and the gains
        (:class:`LinearizedDesign`) as soon as they are known, before the cover: where
        ``reproduce`` forks the simulation of computed torque alone, which needs no
        compensator, so that it runs beside the cover and the synthesis.
    after_late
        Called with the late stages' results (:class:`LateDesign`) where they were made (in
        the forked child of ``alongside``, else here), before they come back: where
        ``reproduce`` draws ``robustness.png`` while this process still writes its own files.
        Its seconds are ``timings["after_late"]``.
    **overrides
        Fields of :class:`DesignSettings` to replace, e.g. ``run_design(robot, levels=2)``.

    Returns
    -------
    DesignResult
        Every stage's result; ``result.passed`` tells whether every verification passed.
    """
    settings = _with_overrides(settings, overrides)
    setting = resolve_setting(
        robot,
        box,
        case=settings.case,
        gains=settings.gains,
        weights=settings.weights,
        force=settings.force,
        family=_family_settings(settings, None),
    )
    robot, box, gains, weights = setting.robot, setting.box, setting.gains, setting.weights
    settings = _robust_choices(settings, setting.case, robot.n)
    synthesis_names = [f"synthesis:{s}" for s in settings.structures]
    names = ["linearize", "cover", *synthesis_names, "robustness", "controller"]
    clock = _StageClock(names, progress, "design")
    blas = (settings.parallel or ParallelSettings()).blas_threads
    try:
        # small matrices throughout: BLAS threads only contend (ParallelSettings.blas_threads)
        with limit_blas_threads(blas):
            with clock.stage("linearize"):
                lin = _linearize_step(robot, box, gains, settings)
            linearized = LinearizedDesign(robot, box, gains, lin.family)
            with ForkedCall(
                lambda: _computed_torque_certificate(linearized, weights, settings),
                inline=not _may_fork(settings),
            ) as ctc:  # beside the cover and the synthesis
                if after_linearization is not None:
                    after_linearization(linearized)
                with clock.stage("cover"):
                    cov = _cover_step(lin, settings)
                syn_step = _synthesis_step(
                    robot, box, gains, lin.family, cov, weights, settings, clock
                )
                computed_torque = ctc.result()
            draft = SynthesizedDesign(robot, box, gains, lin.family, syn_step.results, cov)

            def late() -> tuple[_Robustness, Any, dict[str, float]]:
                return _late_then(draft, lin, weights, settings, computed_torque, after_late)

            if alongside is None:
                robust, fits, late_s = late()
            else:  # the late stages in a forked child while ``alongside`` runs here
                with ForkedCall(late, inline=not _may_fork(settings)) as child:
                    alongside(draft)
                    robust, fits, late_s = child.result()
            for name, seconds in late_s.items():
                clock.record(name, seconds, stage=name != "after_late")
    finally:
        clock.close()
    checks = _verifications(settings, lin, cov, syn_step, robust, fits)
    bound = syn_step.disturbance_bound
    return DesignResult(
        robot=robot,
        box=box,
        gains=gains,
        levels=settings.levels,
        family=lin.family,
        validation=lin.validation,
        cover=cov,
        weights=weights,
        synthesis=syn_step.results,
        robust_stability=robust.vertices,
        robust_stability_validation=robust.validation,
        worst_case=robust.worst_case,
        mu=robust.mu,
        verifications=checks,
        disturbance=settings.disturbance,
        disturbance_bound=None if bound is None else tuple(float(b) for b in bound),
        uncertainty_emphasis=syn_step.emphasis,
        disturbance_scale=syn_step.disturbance_scale,
        timings=clock.timings,
        case=setting.case,
        notes=(*setting.notes, *_robust_notes(settings)),
        certificates=robust.certificates,
        controller_fit=fits,
    )


def _robust_choices(settings: DesignSettings, case: Case, n: int) -> DesignSettings:
    """``joint_emphasis`` and ``disturbance_emphasis`` of a robust design: the user's, else the
    case's, else neutral; checked against the number of joints."""
    if settings.torque_disk_margin is None:
        return settings
    je = settings.joint_emphasis or case.robust_joint_emphasis or (1.0,) * n
    if len(je) != n:
        raise ParameterError(
            f"joint_emphasis has {len(je)} entries for {n} joints; give one per joint."
        )
    de = settings.disturbance_emphasis or case.robust_disturbance_emphasis or 1.0
    return replace(settings, joint_emphasis=tuple(je), disturbance_emphasis=float(de))


def _robust_notes(settings: DesignSettings) -> tuple[str, ...]:
    """What the robust design chose (empty for the paper's problem)."""
    if settings.torque_disk_margin is None or "two-dof" not in settings.structures:
        return ()
    je = ", ".join(f"{x:.3g}" for x in settings.joint_emphasis or ())
    return (
        f"robust two-dof design for a torque disk margin of {settings.torque_disk_margin:g} at "
        f"every vertex: model following, joint emphasis ({je}), disturbance emphasis "
        f"{settings.disturbance_emphasis:g} (docs/robust_design.md).",
    )


def _verifications(
    settings: DesignSettings,
    lin: _Linearized,
    cov: cover_mod.CoverResult,
    syn_step: _Synthesized,
    robust: _Robustness,
    fits: Mapping[str, ControllerFit],
) -> tuple[Verification, ...]:
    """Every stage's verifications, in the order of the stages."""
    return (
        _ctc_check(lin.family),
        *_cover_checks(cov, settings.n_validation),
        *(_synthesis_check(s, res) for s, res in syn_step.results.items()),
        *_robustness_checks(robust),
        *(Verification(*c) for c in fit_checks(fits)),
        *_target_checks(settings, fits, robust.certificates),
    )


def _with_overrides(
    settings: DesignSettings | None, overrides: Mapping[str, Any]
) -> DesignSettings:
    """``settings`` (default :class:`DesignSettings`) with the named fields replaced."""
    base = DesignSettings() if settings is None else settings
    if not isinstance(base, DesignSettings):
        raise ParameterError(
            f"settings must be a DesignSettings, got {type(base).__name__}; pass knobs as "
            "DesignSettings(levels=..., ...) or as keywords of run_design."
        )
    known = {f.name for f in fields(DesignSettings)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ParameterError(
            f"run_design got unknown option(s) {', '.join(unknown)}; the options are the fields "
            f"of DesignSettings: {', '.join(sorted(known))}."
        )
    return replace(base, **overrides) if overrides else base


def _family_settings(
    settings: DesignSettings, gains: TrackingGains | None
) -> linearize.FamilySettings:
    return linearize.FamilySettings(
        levels=settings.levels,
        gains=gains,
        operating_points=settings.operating_points,
        max_vertices=settings.max_vertices,
    )


def _linearize_step(
    robot: Robot, box: UncertaintyBox, gains: TrackingGains, settings: DesignSettings
) -> _Linearized:
    """Closed-loop linearization at every grid vertex and at the random interior samples."""
    par = settings.parallel
    if par is not None and par.distributed:
        ops = settings.operating_points
        grid = box.grid(settings.levels, max_vertices=settings.max_vertices)
        fam = linearize.linearize_distributed(
            robot, box, grid, par, gains=gains, operating_points=ops
        )
        val = None
        if settings.n_validation > 0:
            samples = box.sample(settings.n_validation, seed=settings.seed)
            val = linearize.linearize_distributed(
                robot, box, samples, par, gains=gains, operating_points=ops
            )
        return _Linearized(fam, val)
    fam_settings = _family_settings(settings, gains)
    family = gains_mod.linearize_stable_family(robot, box, fam_settings)
    validation = None
    if settings.n_validation > 0:
        validation = linearize.linearize_family(
            robot,
            box,
            fam_settings,
            params=box.sample(settings.n_validation, seed=settings.seed),
        )
    return _Linearized(family, validation)


def _cover_step(lin: _Linearized, settings: DesignSettings) -> cover_mod.CoverResult:
    """The uncertainty cover of the grid family, checked on the interior samples too."""
    return cover_mod.fit_cover(
        lin.family.G0,
        lin.family.systems,
        omega=settings.fit_omega,
        settings=cover_mod.CoverSettings(order=settings.cover_order),
        validation_family=None if lin.validation is None else lin.validation.systems,
    )


def _nominal_loops(gains: TrackingGains) -> list[control.TransferFunction]:
    """Per joint ``1 / (s^2 + lambda1 s + lambda0)``: ``G0 = lambda0`` times it, and the path
    of an acceleration disturbance through the nominal loop."""
    return [
        control.tf([1.0], [1.0, l1, l0])
        for l0, l1 in zip(gains.lambda0, gains.lambda1, strict=True)
    ]


def _synthesis_step(
    robot: Robot,
    box: UncertaintyBox,
    gains: TrackingGains,
    family: linearize.Family,
    cov: cover_mod.CoverResult,
    weights: syn.PerformanceWeights,
    settings: DesignSettings,
    clock: _StageClock,
) -> _Synthesized:
    """One verified compensator per structure (each timed as ``synthesis:<structure>``)."""
    loop = _nominal_loops(gains)
    g0_joint = [float(l0) * lp for l0, lp in zip(gains.lambda0, loop, strict=True)]
    dist_bound = _disturbance_bound(robot, box, gains, family, settings.disturbance)
    results: dict[str, syn.SynthesisResult] = {}
    emphasis: dict[str, float] = {}
    dist_scale: dict[str, float] = {}
    for s in settings.structures:
        with clock.stage(f"synthesis:{s}"):
            dist = None
            if s == "two-dof" and dist_bound is not None:
                dist = [float(b) * lp for b, lp in zip(dist_bound, loop, strict=True)]
            if s == "two-dof" and settings.torque_disk_margin is not None:
                results[s], dist_scale[s], emphasis[s] = _synthesize_torque_target(
                    robot, box, gains, family, g0_joint, cov, weights, dist, settings
                )
                continue
            results[s], dist_scale[s], emphasis[s] = _synthesize_stable_on_grid(
                g0_joint,
                cov,
                weights,
                s,
                family,
                dscale=settings.dscale,
                disturbance=dist,
                growth=settings.emphasis_growth,
                max_steps=settings.emphasis_steps,
            )
    return _Synthesized(results, dist_scale, emphasis, dist_bound)


def _nominal_jacobians(
    robot: Robot, box: UncertaintyBox, gains: TrackingGains, family: linearize.Family
) -> TorqueJacobians:
    nominal = robot.plant(box)
    return ComputedTorque(nominal.model, nominal.friction, gains).jacobians(family.q0[0])


def _worst_torque_margin(
    K: control.StateSpace, structure: str, family: linearize.Family, jac: TorqueJacobians
) -> float:
    """Smallest multiloop disk margin at the torque over the grid (lower bound, margins.py)."""
    comp = coerce_compensator(K, family.A[0].shape[1] // 2, structure)
    cache: dict[bytes, Any] = {}
    loops = [
        margins_mod.TorqueLoop.from_closed_loop(A, B, jac, comp, cache=cache)
        for A, B in zip(family.A, family.B, strict=True)
    ]
    fm = margins_mod.family_margins(loops, loops[0], family.params)
    return float(min(fm.worst.torque.multiloop_lower, fm.nominal.torque.multiloop_lower))


def _synthesize_torque_target(
    robot: Robot,
    box: UncertaintyBox,
    gains: TrackingGains,
    family: linearize.Family,
    g0_joint: Sequence[control.TransferFunction],
    cov: cover_mod.CoverResult,
    weights: syn.PerformanceWeights,
    dist: Sequence[control.TransferFunction] | None,
    settings: DesignSettings,
) -> tuple[syn.SynthesisResult, float, float]:
    """The two-dof robust-performance design whose torque margin holds at every grid vertex.

    Model following (``y_r = F r + K_fb (q − M r)``); every joint's level is its optimum of the
    paper's problem divided by ``joint_emphasis``; the disturbance channel is multiplied by
    ``disturbance_emphasis``; torque channel ``k`` is designed for ``c α_k``
    (:func:`.robust_target.torque_channel_margins`). The synthesis certifies the nominal loop;
    the vertices' margins are measured (:func:`_worst_torque_margin`) and the common factor
    ``c`` (1 first) moved by the ratio of the target to the worst vertex's margin, up while a
    vertex falls short, down while the worst one is more than ``_MARGIN_SLACK`` above the target
    (a margin bought with performance), at most ``emphasis_steps`` times. The result is the
    design with the smallest ``c`` whose every vertex met the target (else the last one).
    """
    target = float(settings.torque_disk_margin or 0.0)
    jac = _nominal_jacobians(robot, box, gains, family)
    # each joint's own optimum of the paper's problem: the robust level is a factor over it
    ref = syn.synthesize(g0_joint, cov.W1, cov.W2, weights, "two-dof", disturbance=dist)
    emphasis = settings.joint_emphasis or (1.0,) * robot.n
    levels = tuple(j.gamma / e for j, e in zip(ref.per_joint, emphasis, strict=True))
    de = settings.disturbance_emphasis or 1.0
    dist = None if dist is None else [de * d for d in dist]
    channel = robust_target.torque_channel_margins(robot, box, gains, family.q0[0], target)
    c, best, out = 1.0, None, None
    for _ in range(settings.emphasis_steps + 1):
        scale = tuple(float(x) for x in np.minimum(c * channel, _MAX_CHANNEL) / target)
        out = _synthesize_stable_on_grid(
            g0_joint, cov, weights, "two-dof", family,
            dscale=settings.dscale, disturbance=dist, growth=settings.emphasis_growth,
            max_steps=settings.emphasis_steps, joint_levels=levels, torque_scale=scale,
            torque=TorqueChannel.from_jacobians(gains, jac, target),
        )  # fmt: skip
        worst = _worst_torque_margin(out[0].K, "two-dof", family, jac)
        if worst >= target and (best is None or c < best[0]):
            best = (c, out)
        if target <= worst <= target * (1.0 + _MARGIN_SLACK):
            break
        c_next = c * (1.02 * target / max(worst, 1e-3) if worst < target else target / worst)
        if (best is not None and c_next >= best[0]) or np.all(c * channel >= _MAX_CHANNEL):
            break
        c = c_next
    assert out is not None
    return out if best is None else best[1]


#: how far above the target the worst vertex's torque margin may stay before the design
#: factor is lowered (relative)
_MARGIN_SLACK = 0.05
_MAX_CHANNEL = robust_target.MAX_CHANNEL_MARGIN


def _robustness_step(
    robot: Robot,
    box: UncertaintyBox,
    gains: TrackingGains,
    lin: _Linearized,
    results: Mapping[str, syn.SynthesisResult],
    settings: DesignSettings,
) -> _Robustness:
    """Each compensator against every vertex and sample, μ bounds (the certificates are
    :func:`_certificates`)."""
    out = _Robustness({}, {}, {}, {})
    for s, res in results.items():
        out.vertices[s] = syn.robust_stability(res, lin.family.systems, s)
        if lin.validation is not None:
            out.validation[s] = syn.robust_stability(res, lin.validation.systems, s)
        out.mu[s] = syn.mu_analysis(res)
        out.worst_case[s] = _worst_case(
            robot, box, gains, lin.family, res, s, out.vertices[s], settings.worst_case_starts
        )
    return out


# The verifications, computed from the steps' results -----------------------------------------


def _ctc_check(family: linearize.Family) -> Verification:
    worst = family.max_real_pole.max()
    return Verification(
        "ctc_alone_stable",
        bool(worst < 0),
        f"computed torque alone: worst vertex pole real part {worst:.4g}",
    )


def _cover_checks(cov: cover_mod.CoverResult, n_validation: int) -> list[Verification]:
    checks = [
        Verification(
            "cover_grid",
            cov.covered_fraction >= 1.0,
            f"cover: {100 * cov.covered_fraction:.2f}% of vertex x frequency points covered, "
            f"max ratio {cov.max_ratio:.4f}",
        )
    ]
    if cov.validation is not None:
        checks.append(
            Verification(
                "cover_validation",
                cov.validation.covered_fraction >= COVER_VALIDATION_MIN,
                f"cover on {n_validation} interior samples: "
                f"{100 * cov.validation.covered_fraction:.2f}% covered, max ratio "
                f"{cov.validation.max_ratio:.4f}",
            )
        )
    return checks


def _synthesis_check(structure: str, res: syn.SynthesisResult) -> Verification:
    return Verification(
        f"synthesis_{structure}",
        bool(
            res.verified_norm <= res.gamma * (1 + res.verify_tol)
            and res.closed_loop_max_real_pole < 0
        ),
        f"{structure}: gamma {res.gamma:.5g}, independent norm {res.verified_norm:.5g}, "
        f"closed-loop max real pole {res.closed_loop_max_real_pole:.3g}",
    )


def _robustness_checks(robust: _Robustness) -> list[Verification]:
    checks = []
    for s, rs in robust.vertices.items():
        checks.append(
            Verification(
                f"robust_stability_{s}",
                rs.all_stable,
                f"{s}: {rs.stable_vertices}/{rs.vertices} vertices stable with K, "
                f"worst pole real part {rs.worst_real_part:.4g}",
            )
        )
        if s in robust.validation:
            val = robust.validation[s]
            checks.append(
                Verification(
                    f"robust_stability_validation_{s}",
                    val.all_stable,
                    f"{s}: {val.stable_vertices}/{val.vertices} interior samples stable with K",
                )
            )
        if robust.worst_case[s]:
            top = max(robust.worst_case[s], key=lambda w: w.max_real_pole)
            checks.append(
                Verification(
                    f"worst_case_{s}",
                    bool(top.max_real_pole < 0),
                    f"{s}: worst-case search over the box found max pole real part "
                    f"{top.max_real_pole:.4g} at {np.round(top.p, 4).tolist()}",
                )
            )
    return checks + _certificate_checks(robust.certificates)


def _target_checks(
    settings: DesignSettings,
    fits: Mapping[str, ControllerFit],
    certs: cert_mod.DesignCertificates | None,
) -> list[Verification]:
    """The user's robustness targets (``torque_disk_margin``, ``stability_margin``), if set."""
    out = []
    a = settings.torque_disk_margin
    if a is not None and "two-dof" in fits:
        m = fits["two-dof"].margins
        worst = min(m.worst.torque.multiloop_lower, m.nominal.torque.multiloop_lower)
        out.append(
            Verification(
                "target_torque_disk_margin",
                bool(worst >= a),
                f"two-dof: multiloop disk margin at the torque {worst:.3g} at the worst vertex "
                f"(target {a:g})",
            )
        )
    k = settings.stability_margin
    if k is not None and certs is not None and not certs.skipped:
        for s, c in certs.certificates.items():
            if s != "without":
                out.append(
                    Verification(
                        f"target_stability_margin_{s}",
                        bool(c.k_lower >= k),
                        f"{s}: certified stability margin {c.k_lower:.4g} (target {k:g})",
                    )
                )
    return out


def _certificate_checks(certs: cert_mod.DesignCertificates | None) -> list[Verification]:
    """Each structure's certificate survives its sampled check and covers the box (k >= 1)."""
    if certs is None:
        return []
    if certs.skipped:
        # no exact parametric model of this arm: nothing is certified, nothing is contradicted
        # (the grid and the interior samples remain the checks); said, not failed
        return [
            Verification(
                "certificate",
                True,
                f"not certified: {certs.skipped}; stability rests on the grid and the samples",
            )
        ]
    out = [
        Verification(f"certificate_{s}", False, f"{s}: no certificate: {why}")
        for s, why in certs.failures.items()
        if s != "without"
    ]
    for s, c in certs.certificates.items():
        if s == "without":
            continue
        chk = c.check
        covers = c.k_lower >= 1.0
        note = (
            ""
            if certs.box_symmetric
            else " (the box is not symmetric about its nominal: the certificate's box, normalized "
            "by the larger half-width, holds unphysical points such as negative frictions, so "
            "k < 1 does not fail the design; the physical box is checked on the grid and samples)"
        )
        out.append(
            Verification(
                f"certificate_{s}",
                bool(chk.passed and (covers or not certs.box_symmetric)),
                f"{s}: stable for {c.k_lower:.4g}x the box (destabilized at {c.k_upper:.4g}x, "
                f"{c.frequency:.3g} rad/s); {chk.samples} samples inside, {chk.unstable} "
                f"unstable; destabilizing point real part {chk.destabilizing_real_part:.2g}" + note,
            )
        )
    return out


# Design logic of the synthesis and robustness steps -------------------------------------------


def _synthesize_stable_on_grid(
    g0_joint: Sequence[control.TransferFunction],
    cov: cover_mod.CoverResult,
    weights: syn.PerformanceWeights,
    structure: str,
    family: linearize.Family,
    *,
    dscale: bool,
    disturbance: Sequence[control.TransferFunction] | None,
    growth: float,
    max_steps: int,
    torque: TorqueChannel | None = None,
    joint_levels: tuple[float, ...] | None = None,
    torque_scale: tuple[float, ...] | None = None,
) -> tuple[syn.SynthesisResult, float, float]:
    """Synthesize K; for the two-dof structure, back off until every grid vertex is stable.

    The paper's problem does not enforce the cover's small-gain condition (γ ≫ 1), so a two-dof
    K can destabilize a vertex. First the disturbance channel is halved (down to nothing, the
    paper's problem), then the uncertainty channel is emphasized (``W1 → β W1``).

    Returns
    -------
    (result, disturbance_scale, beta)
    """
    if growth <= 1.0 or max_steps < 0:
        raise ParameterError("emphasis_growth must be > 1 and emphasis_steps >= 0.")

    def solve(alpha: float, beta: float) -> syn.SynthesisResult:
        W1 = cov.W1 if beta == 1.0 else tuple(beta * w for w in cov.W1)
        dist = None
        if structure == "two-dof" and disturbance is not None and alpha > 0:
            dist = [alpha * d for d in disturbance]
        if torque is not None:  # the coupled torque channel needs the MIMO problem
            return syn.synthesize(
                g0_joint, W1, cov.W2, weights, structure, disturbance=dist, torque=torque,
                method="mimo", dk_max_iter=2, rp_level_tol=0.05, joint_levels=joint_levels,
                reference="model-following", torque_channel_scale=torque_scale,
            )  # fmt: skip
        return syn.synthesize(
            g0_joint, W1, cov.W2, weights, structure, dscale=dscale, disturbance=dist
        )

    def stable(res: syn.SynthesisResult) -> bool:
        return syn.robust_stability(res, family.systems, structure).all_stable

    if structure != "two-dof":
        return solve(0.0, 1.0), 0.0, 1.0
    alphas = [1.0 / growth**k for k in range(4)] + [0.0] if disturbance is not None else [0.0]
    for alpha in alphas:
        res = solve(alpha, 1.0)
        if stable(res):
            return res, alpha, 1.0
    beta = 1.0
    for _ in range(max_steps):
        beta *= growth
        res = solve(0.0, beta)
        if stable(res):
            break
    return res, 0.0, beta


def _disturbance_bound(
    robot: Robot,
    box: UncertaintyBox,
    gains: TrackingGains,
    family: linearize.Family,
    kind: str | None,
    floor: float = 1e-3,
) -> NDArray[np.float64] | None:
    """Size of the disturbance channel per joint (see :func:`run_design`), at least ``floor``."""
    if kind is None:
        return None
    if kind == "offset":
        b = np.abs(family.accel_offset).max(axis=0)
    elif kind == "residual":
        b = linearize.residual_bound(robot, box, box.corners(), gains=gains, q0=family.q0[0])
    else:
        raise ParameterError(
            f"unknown disturbance model '{kind}'; use 'residual', 'offset' or None."
        )
    return np.maximum(b, floor)


def _worst_case(
    robot: Robot,
    box: UncertaintyBox,
    gains: TrackingGains,
    family: linearize.Family,
    res: syn.SynthesisResult,
    structure: str,
    rs: syn.RobustStabilityResult,
    n_starts: int,
) -> list[Any]:
    """Local searches for the largest closed-loop pole, started from the worst vertices of ``rs``."""
    if n_starts <= 0:
        return []
    order = np.argsort(-rs.max_real_pole)[:n_starts]
    q0 = family.q0[0]

    def plant(p: NDArray[np.float64]) -> control.StateSpace:
        return linearize.linearize_vertex(
            robot, box, np.clip(p, box.low, box.high), gains=gains, q0=q0
        )

    bounds = list(zip(box.low.tolist(), box.high.tolist(), strict=True))
    out = []
    for i in order:
        out.append(syn.worst_case_pole(plant, res, structure, family.params[int(i)], bounds))
    return out
