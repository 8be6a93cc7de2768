"""The whole method, end to end: family → cover → H∞ → verification → simulation → files.

:func:`run_design` does the paper's steps 3–5 (linearize every vertex, cover the family, synthesize
and verify the compensators); :func:`run_simulations` does section 3's experiment;
:func:`reproduce` runs both on the bundled SR 60 with Table 1 and writes every file of DESIGN.md.
Each stage is a call into its own module; this module only wires them and keeps the books
(timings, verifications, the ``summary.json`` document).
"""

from __future__ import annotations

import shutil
import tempfile
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import control
import numpy as np
from numpy.typing import NDArray

from ..cases import sr60 as paper
from ..cover import core as cover_mod
from ..errors import ParameterError, ScaraRobustError
from ..io.design import SUMMARY_SCHEMA, ControllerSpec, Design, RobotSpec, save_design
from ..io.files import save_json
from ..io.trajectories import save_trajectories
from ..lti import linearize
from ..lti.tf import tf_coeffs
from ..model.ctc import TrackingGains
from ..model.robot import Robot
from ..model.uncertainty import UncertaintyBox
from ..render.joint_plot import plot_joint_family
from ..synthesis import core as syn

__all__ = [
    "STRUCTURES",
    "DesignResult",
    "Verification",
    "default_box",
    "format_summary",
    "reproduce",
    "run_design",
    "run_simulations",
    "simulate_design",
    "staged_output",
]

STRUCTURES: tuple[str, ...] = ("prefilter", "two-dof")


@dataclass(frozen=True)
class Verification:
    """One independent check of the pipeline and its outcome."""

    name: str
    passed: bool
    detail: str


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
        One :class:`~scara_robust.syn.SynthesisResult` per structure.
    robust_stability
        Per structure: the compensator against every grid vertex and every validation point.
    worst_case
        Per structure: local search for the largest closed-loop pole over the continuous box.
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

    @property
    def passed(self) -> bool:
        """Whether every verification passed."""
        return all(v.passed for v in self.verifications)

    def to_design(self, design_dir: Path) -> Design:
        """The ``design.json`` content, with the URDF path relative to ``design_dir``."""
        controllers = {}
        for s, res in self.synthesis.items():
            controllers[s] = ControllerSpec(
                structure=s,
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
                },
            )
        weights = {
            "W1": tuple(tf_coeffs(w) for w in self.cover.W1),
            "W2": tuple(tf_coeffs(w) for w in self.cover.W2),
            "M": tuple(tf_coeffs(w) for w in self.weights.M),
            "We": tuple(tf_coeffs(w) for w in self.weights.We),
            "Wu": tuple(tf_coeffs(w) for w in self.weights.Wu),
        }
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
            version=_version(),
            extra={
                "cover": {"kind": self.cover.kind, "order": self.cover.order},
                "disturbance": {
                    "model": self.disturbance,
                    "bound": None
                    if self.disturbance_bound is None
                    else list(self.disturbance_bound),
                },
            },
        )


def _version() -> str:
    from .._version import __version__

    return __version__


def default_box(robot: Robot) -> UncertaintyBox:
    """The paper's Table 1 for the bundled SR 60; otherwise the same proportions around the
    robot's own nominal values (payload mass ×[2/3, 4/3], each friction ×[0.4, 1.6]).
    """
    if paper.is_sr60_urdf(robot.urdf_path):
        return paper.table1_box()
    rows: list[tuple[str, float, float, float, str, int | None]] = []
    if robot.payload is not None:
        m = robot.payload.mass_nominal
        rows.append(("m_payload", m, m * 2 / 3, m * 4 / 3, "mass", None))
    for k, f in enumerate(robot.friction_nominal):
        rows.append((f"Fv{k + 1}", float(f), 0.4 * float(f), 1.6 * float(f), "friction", k))
    return UncertaintyBox.from_rows(rows)


class _Stages:
    """Timing and progress of the pipeline's stages (a tqdm bar when ``progress``)."""

    def __init__(self, names: Sequence[str], progress: bool, desc: str) -> None:
        self.timings: dict[str, float] = {}
        self._bar: Any = None
        if progress:
            from tqdm.auto import tqdm

            self._bar = tqdm(total=len(names), desc=desc, unit="stage", leave=True)

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        if self._bar is not None:
            self._bar.set_postfix_str(name)
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.timings[name] = time.perf_counter() - t0
            if self._bar is not None:
                self._bar.update(1)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def run_design(
    robot: Robot,
    box: UncertaintyBox | None = None,
    *,
    levels: int | Sequence[int] = 3,
    structures: Sequence[str] = STRUCTURES,
    gains: TrackingGains | None = None,
    weights: syn.PerformanceWeights | None = None,
    operating_points: Sequence[Sequence[float]] | None = None,
    n_validation: int = 200,
    seed: int = 0,
    cover_order: int = 2,
    cover_omega: NDArray[np.float64] | None = None,
    dscale: bool = True,
    disturbance: str | None = "residual",
    emphasis_growth: float = 2.0,
    emphasis_steps: int = 8,
    worst_case_starts: int = 3,
    progress: bool = False,
) -> DesignResult:
    """Linearize, cover, synthesize and verify (the paper's steps 3–5).

    Parameters
    ----------
    robot
        The arm (with its payload and nominal friction).
    box
        Uncertainty box (default :func:`default_box`).
    levels
        Grid levels per axis (3 = the paper's 243 vertices).
    structures
        Compensator structures to synthesize (``"prefilter"``, ``"two-dof"``).
    gains
        Tracking gains (default the paper's ``lambda0 = 4``, ``lambda1 = 3.2``).
    weights
        ``M``, ``We``, ``Wu`` (default the paper's).
    operating_points
        Configurations to linearize at (default ``q = 0``).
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
        (:func:`~scara_robust.linearize.residual_bound`: gravity mismatch, configuration and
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
        Local worst-case searches over the continuous box, started at the worst vertices.
    progress
        Show a tqdm bar over the stages.
    """
    if cover_omega is None:
        cover_omega = np.geomspace(1e-2, 1e3, 51)
    for s in structures:
        if s not in STRUCTURES:
            raise ParameterError(f"unknown structure '{s}'; choose from {', '.join(STRUCTURES)}.")
    box = default_box(robot) if box is None else box
    robot.check_box(box)
    gains = TrackingGains.coerce(gains, robot.n)
    weights = paper.paper_weights(robot.n) if weights is None else weights
    names = ["linearize", "cover", *[f"synthesis:{s}" for s in structures], "robustness"]
    st = _Stages(names, progress, "design")
    checks: list[Verification] = []
    try:
        with st.stage("linearize"):
            family = linearize.linearize_family(
                robot, box, levels=levels, gains=gains, operating_points=operating_points
            )
            validation = None
            if n_validation > 0:
                validation = linearize.linearize_family(
                    robot,
                    box,
                    params=box.sample(n_validation, seed=seed),
                    gains=gains,
                    operating_points=operating_points,
                )
        checks.append(
            Verification(
                "ctc_alone_stable",
                bool(family.max_real_pole.max() < 0),
                f"computed torque alone: worst vertex pole real part {family.max_real_pole.max():.4g}",
            )
        )
        with st.stage("cover"):
            cov = cover_mod.fit_cover(
                family.G0,
                family.systems,
                order=cover_order,
                omega=cover_omega,
                validation_family=None if validation is None else validation.systems,
            )
        checks.append(
            Verification(
                "cover_grid",
                cov.covered_fraction >= 1.0,
                f"cover: {100 * cov.covered_fraction:.2f}% of vertex x frequency points covered, "
                f"max ratio {cov.max_ratio:.4f}",
            )
        )
        if cov.validation is not None:
            checks.append(
                Verification(
                    "cover_validation",
                    cov.validation.covered_fraction >= 0.98,
                    f"cover on {n_validation} interior samples: "
                    f"{100 * cov.validation.covered_fraction:.2f}% covered, max ratio "
                    f"{cov.validation.max_ratio:.4f}",
                )
            )
        # per joint 1 / (s^2 + lambda1 s + lambda0): G0 = lambda0 x this, and the path of an
        # acceleration disturbance through the nominal loop
        loop = [
            control.tf([1.0], [1.0, l1, l0])
            for l0, l1 in zip(gains.lambda0, gains.lambda1, strict=True)
        ]
        g0_joint = [float(l0) * lp for l0, lp in zip(gains.lambda0, loop, strict=True)]
        dist_bound = _disturbance_bound(robot, box, gains, family, disturbance)
        results: dict[str, syn.SynthesisResult] = {}
        emphasis: dict[str, float] = {}
        dist_scale: dict[str, float] = {}
        for s in structures:
            with st.stage(f"synthesis:{s}"):
                dist = None
                if s == "two-dof" and dist_bound is not None:
                    dist = [float(b) * lp for b, lp in zip(dist_bound, loop, strict=True)]
                res, dist_scale[s], emphasis[s] = _synthesize_stable_on_grid(
                    g0_joint,
                    cov,
                    weights,
                    s,
                    family,
                    dscale=dscale,
                    disturbance=dist,
                    growth=emphasis_growth,
                    max_steps=emphasis_steps,
                )
            results[s] = res
            checks.append(
                Verification(
                    f"synthesis_{s}",
                    bool(
                        res.verified_norm <= res.gamma * (1 + res.verify_tol)
                        and res.closed_loop_max_real_pole < 0
                    ),
                    f"{s}: gamma {res.gamma:.5g}, independent norm {res.verified_norm:.5g}, "
                    f"closed-loop max real pole {res.closed_loop_max_real_pole:.3g}",
                )
            )
        rs: dict[str, syn.RobustStabilityResult] = {}
        rs_val: dict[str, syn.RobustStabilityResult] = {}
        worst: dict[str, Any] = {}
        mu: dict[str, Any] = {}
        with st.stage("robustness"):
            for s, res in results.items():
                rs[s] = syn.robust_stability(res, family.systems, s)
                checks.append(
                    Verification(
                        f"robust_stability_{s}",
                        rs[s].all_stable,
                        f"{s}: {rs[s].stable_vertices}/{rs[s].vertices} vertices stable with K, "
                        f"worst pole real part {rs[s].worst_real_part:.4g}",
                    )
                )
                if validation is not None:
                    rs_val[s] = syn.robust_stability(res, validation.systems, s)
                    checks.append(
                        Verification(
                            f"robust_stability_validation_{s}",
                            rs_val[s].all_stable,
                            f"{s}: {rs_val[s].stable_vertices}/{rs_val[s].vertices} interior "
                            "samples stable with K",
                        )
                    )
                mu[s] = syn.mu_analysis(res)
                worst[s] = _worst_case(robot, box, gains, family, res, s, rs[s], worst_case_starts)
                if worst[s]:
                    top = max(worst[s], key=lambda w: w.max_real_pole)
                    checks.append(
                        Verification(
                            f"worst_case_{s}",
                            bool(top.max_real_pole < 0),
                            f"{s}: worst-case search over the box found max pole real part "
                            f"{top.max_real_pole:.4g} at {np.round(top.p, 4).tolist()}",
                        )
                    )
    finally:
        st.close()
    return DesignResult(
        robot=robot,
        box=box,
        gains=gains,
        levels=levels if isinstance(levels, int) else tuple(levels),
        family=family,
        validation=validation,
        cover=cov,
        weights=weights,
        synthesis=results,
        robust_stability=rs,
        robust_stability_validation=rs_val,
        worst_case=worst,
        mu=mu,
        verifications=tuple(checks),
        disturbance=disturbance,
        disturbance_bound=None if dist_bound is None else tuple(float(b) for b in dist_bound),
        uncertainty_emphasis=emphasis,
        disturbance_scale=dist_scale,
        timings=st.timings,
    )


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


def run_simulations(
    design: DesignResult,
    *,
    params: NDArray[np.float64] | None = None,
    horizon: float = paper.SIM_HORIZON_S,
    x0: Sequence[float] = paper.SIM_X0,
    executor: Any = None,
    progress: bool = False,
) -> dict[str, Any]:
    """Section 3's experiment: every vertex without and with each compensator.

    Returns ``{"without": SimulationResult, "<structure>": SimulationResult, ...}``.
    """
    P = design.family.params[: len(design.family) // max(1, _n_ops(design.family))]
    P = P if params is None else np.asarray(params, dtype=float)
    controllers = {s: res.K for s, res in design.synthesis.items()}
    return _simulate_all(
        design.robot,
        design.box,
        P,
        design.gains,
        controllers,
        horizon=horizon,
        x0=x0,
        executor=executor,
        progress=progress,
    )


def _simulate_all(
    robot: Robot,
    box: UncertaintyBox,
    params: NDArray[np.float64],
    gains: TrackingGains,
    controllers: Mapping[str, Any],
    *,
    horizon: float = paper.SIM_HORIZON_S,
    x0: Sequence[float] = paper.SIM_X0,
    executor: Any = None,
    progress: bool = False,
) -> dict[str, Any]:
    """Simulate ``params`` without compensator and with each of ``controllers`` (by structure)."""
    from ..sim import core as simulate

    runs: list[tuple[str, Any]] = [("without", None), *controllers.items()]
    return {
        name: simulate.simulate_grid(
            robot,
            box,
            params,
            K=K,
            structure=None if K is None else name,  # type: ignore[arg-type]
            gains=gains,
            x0=x0,
            horizon=horizon,
            executor=executor,
            progress=progress,
        )
        for name, K in runs
    }


def _write_simulation_files(
    stage: Path,
    sims: Mapping[str, Any],
    r: NDArray[np.float64],
    y_model: NDArray[np.float64],
    timings: dict[str, float],
    *,
    figure_suffix: str = "",
) -> None:
    """``trajectories.npz`` and the figures 3 and 4 (``joints_without/with.png``) into ``stage``."""
    t0 = time.perf_counter()
    save_trajectories(
        stage / "trajectories.npz",
        without=sims["without"],
        with_={k: v for k, v in sims.items() if k != "without"},
        r=r,
        y_model=y_model,
    )
    t1 = time.perf_counter()
    timings["trajectories"] = t1 - t0
    plot_joint_family(
        sims["without"],
        y_model,
        stage / "joints_without.png",
        title=f"without compensator{figure_suffix.format(3)}",
    )
    with_key = "two-dof" if "two-dof" in sims else next((k for k in sims if k != "without"), None)
    if with_key is not None:
        plot_joint_family(
            sims[with_key],
            y_model,
            stage / "joints_with.png",
            title=f"with the {with_key} compensator{figure_suffix.format(4)}",
        )
    timings["figures"] = time.perf_counter() - t1


def _n_ops(family: linearize.Family) -> int:
    """Number of operating points the family was linearized at."""
    return len({tuple(q) for q in family.q0.tolist()})


# ----------------------------------------------------------------------------------------------
# Output files
# ----------------------------------------------------------------------------------------------


@contextmanager
def staged_output(out_dir: str | Path) -> Iterator[Path]:
    """A staging folder whose files are moved into ``out_dir`` only if the block succeeds.

    ``out_dir`` is created if needed; on failure nothing in it is touched and the staging folder
    is removed, so no half-written result set is left behind.
    """
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ScaraRobustError(
            f"cannot create the output folder '{out}': {exc.strerror}. Pick a writable --out."
        ) from exc
    try:
        stage = Path(tempfile.mkdtemp(prefix=".scara-robust-", dir=out))
    except OSError as exc:
        raise ScaraRobustError(
            f"cannot write into the output folder '{out}': {exc.strerror}. Pick a writable --out."
        ) from exc
    try:
        yield stage
        for f in sorted(stage.iterdir()):
            f.replace(out / f.name)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def summary_document(
    design: DesignResult,
    sims: Mapping[str, Any] | None,
    metrics: Mapping[str, Any] | None,
    timings: Mapping[str, float],
) -> dict[str, Any]:
    """The ``summary.json`` document (schema ``scara-robust/summary/1``)."""
    cov = design.cover
    doc: dict[str, Any] = {
        "schema": SUMMARY_SCHEMA,
        "version": _version(),
        "robot": design.robot.name,
        "grid": {
            "levels": design.levels,
            "vertices": len(design.family),
            "parameters": list(design.box.names),
        },
        "ctc_alone": {
            "worst_real_pole": float(design.family.max_real_pole.max()),
        },
        "cover": {
            "kind": cov.kind,
            "order": cov.order,
            "covered_fraction": cov.covered_fraction,
            "max_ratio": cov.max_ratio,
            "check_points": cov.check.n_points,
            "check_omega_range": [float(cov.check.omega.min()), float(cov.check.omega.max())],
            "conservatism_db": cov.conservatism_db,
            "refits": cov.refits,
            "validation": None
            if cov.validation is None
            else {
                "samples": 0 if design.validation is None else len(design.validation),
                "covered_fraction": cov.validation.covered_fraction,
                "max_ratio": cov.validation.max_ratio,
            },
            "W1": [list(map(list, tf_coeffs(w))) for w in cov.W1],
            "W2": [list(map(list, tf_coeffs(w))) for w in cov.W2],
        },
        "synthesis": {
            s: {
                "gamma": r.gamma,
                "gamma_plain": r.gamma_plain,
                "verified_norm": r.verified_norm,
                "plain_norm": r.plain_norm,
                "order": r.order,
                "dscaling": list(r.dscaling),
                "dk_gammas": list(r.dk_gammas),
                "uncertainty_margin": r.uncertainty_margin,
                "closed_loop_max_real_pole": r.closed_loop_max_real_pole,
                "controller_fastest_pole": float(np.max(np.abs(r.controller_poles)))
                if r.order
                else 0.0,
                "method": r.method,
                "uncertainty_emphasis": design.uncertainty_emphasis.get(s, 1.0),
                "disturbance_scale": design.disturbance_scale.get(s, 0.0),
                "time_s": r.timings.total_s,
            }
            for s, r in design.synthesis.items()
        },
        "robust_stability": {
            s: {
                "stable_vertices": r.stable_vertices,
                "vertices": r.vertices,
                "worst_real_pole": r.worst_real_part,
                "validation_stable": None
                if s not in design.robust_stability_validation
                else design.robust_stability_validation[s].stable_vertices,
                "validation_samples": None
                if s not in design.robust_stability_validation
                else design.robust_stability_validation[s].vertices,
                "mu": _mu_doc(design.mu.get(s)),
                "worst_case_search": [
                    {"max_real_pole": w.max_real_pole, "params": list(map(float, w.p))}
                    for w in design.worst_case.get(s, [])
                ],
            }
            for s, r in design.robust_stability.items()
        },
        "verifications": [
            {"name": v.name, "passed": v.passed, "detail": v.detail} for v in design.verifications
        ],
        "timing_s": dict(timings),
    }
    if metrics is not None:
        from ..sim import core as simulate

        doc["simulation"] = simulate.simulation_summary(metrics)
        if sims is not None:
            doc["simulation"]["diverged"] = {
                k: int(np.count_nonzero(v.diverged)) for k, v in sims.items()
            }
    return doc


def _mu_doc(mu: Any) -> Any:
    if mu is None:
        return None
    out = {}
    for key in ("rs_peak", "rp_peak", "rs_peak_omega", "rp_peak_omega"):
        if hasattr(mu, key):
            out[key] = float(getattr(mu, key))
    return out


def format_summary(doc: Mapping[str, Any]) -> str:
    """A plain-text table of a ``summary.json`` document."""
    lines = []
    g = doc["grid"]
    lines.append(
        f"grid            {g['vertices']} vertices ({g['levels']} levels over {', '.join(g['parameters'])})"
    )
    c = doc["cover"]
    val = c.get("validation")
    lines.append(
        f"cover           {100 * c['covered_fraction']:.2f}% covered on {c['check_points']} vertex x "
        f"frequency points (max ratio {c['max_ratio']:.4f}, conservatism {c['conservatism_db']:.2f} dB)"
    )
    if val:
        lines.append(
            f"                {100 * val['covered_fraction']:.2f}% on {val['samples']} interior samples "
            f"(max ratio {val['max_ratio']:.4f})"
        )
    lines.append("")
    lines.append(
        f"{'structure':<12}{'gamma plain':>13}{'gamma D-K':>12}{'verified':>11}{'order':>7}{'stable':>11}"
    )
    for s, r in doc["synthesis"].items():
        rs = doc["robust_stability"].get(s, {})
        stable = f"{rs.get('stable_vertices', '?')}/{rs.get('vertices', '?')}"
        lines.append(
            f"{s:<12}{r['gamma_plain']:>13.4g}{r['gamma']:>12.4g}{r['verified_norm']:>11.4g}"
            f"{r['order']:>7d}{stable:>11}"
        )
    sim = doc.get("simulation")
    if sim:
        from ..sim import core as simulate

        lines.append("")
        table = getattr(simulate, "format_summary_table", None)
        if table is not None:
            lines.append(table(sim))
        else:
            lines.append(_format_sim(sim))
    lines.append("")
    t = doc["timing_s"]
    lines.append("timing [s]      " + ", ".join(f"{k} {v:.2f}" for k, v in t.items()))
    failed = [v for v in doc["verifications"] if not v["passed"]]
    lines.append(
        "verifications   "
        + (
            "all passed"
            if not failed
            else f"{len(failed)} FAILED: " + "; ".join(v["detail"] for v in failed)
        )
    )
    return "\n".join(lines)


def _format_sim(sim: Mapping[str, Any]) -> str:
    rows = []
    keys = [k for k in sim if isinstance(sim[k], Mapping) and "per_joint" in sim[k]]
    header = f"{'worst RMS error':<16}" + "".join(f"{k:>14}" for k in keys)
    rows.append(header)
    n = len(sim[keys[0]]["per_joint"]) if keys else 0
    for j in range(n):
        rows.append(
            f"{'joint ' + str(j + 1):<16}"
            + "".join(f"{sim[k]['per_joint'][j]['worst_rms_error']:>14.4g}" for k in keys)
        )
    return "\n".join(rows)


def reproduce(
    out_dir: str | Path = "results",
    *,
    levels: int = 3,
    structures: Sequence[str] = STRUCTURES,
    progress: bool = True,
    animation: bool = True,
    echo: Callable[[str], None] | None = print,
) -> dict[str, Any]:
    """Run the paper's case end to end on the bundled SR 60 and write every result file.

    Files (DESIGN.md): ``summary.json``, ``design.json``, ``trajectories.npz``,
    ``joints_without.png``, ``joints_with.png``, ``cover.png``, ``animation.html``. They are
    written into a staging folder and moved into ``out_dir`` only when everything succeeded.

    Returns
    -------
    dict
        The ``summary.json`` document; ``doc["passed"]`` tells whether every verification passed.
    """
    from ..sim import core as simulate

    t0 = time.perf_counter()
    robot = paper.sr60_robot()
    box = paper.table1_box()
    design = run_design(robot, box, levels=levels, structures=structures, progress=progress)
    timings: dict[str, float] = dict(design.timings)
    t_sim = time.perf_counter()
    sims = run_simulations(design, progress=progress)
    timings["simulation"] = time.perf_counter() - t_sim
    first = sims["without"]
    r, y_model = simulate.reference_model_response(first.t, robot.n)
    metrics = {k: simulate.tracking_metrics(v, y_model) for k, v in sims.items()}
    with staged_output(out_dir) as stage:
        save_design(design.to_design(Path(out_dir)), stage / "design.json")
        _write_results(stage, design, sims, r, y_model, animation=animation, timings=timings)
        timings["total"] = time.perf_counter() - t0
        doc = summary_document(design, sims, metrics, timings)
        doc["passed"] = design.passed and _simulation_checks(doc)
        save_json(stage / "summary.json", doc)
    if echo is not None:
        echo(format_summary(doc))
    return doc


def _simulation_checks(doc: dict[str, Any]) -> bool:
    """Record the simulation's verifications in ``doc`` and return whether they passed."""
    sim = doc.get("simulation", {})
    ok = True
    for s in doc["synthesis"]:
        red = sim.get("reduction", {}).get(s)
        diverged = sim.get("diverged", {}).get(s, 0)
        passed = diverged == 0
        detail = f"{s}: {diverged} diverged vertices"
        if red is not None and "worst_rms_error" in red:
            detail += ", worst-RMS reduction per joint " + ", ".join(
                f"{x:.3g}x" for x in red["worst_rms_error"]
            )
        doc["verifications"].append({"name": f"simulation_{s}", "passed": passed, "detail": detail})
        ok = ok and passed
    return ok


def _write_results(
    stage: Path,
    design: DesignResult,
    sims: Mapping[str, Any],
    r: NDArray[np.float64],
    y_model: NDArray[np.float64],
    *,
    animation: bool,
    timings: dict[str, float],
) -> None:
    """trajectories.npz, the figures and the animation into ``stage``."""
    from ..render import cover_plot

    _write_simulation_files(stage, sims, r, y_model, timings, figure_suffix=" (paper's figure {})")
    t1 = time.perf_counter()
    cover_plot.plot_cover(
        design.cover,
        design.family.G0,
        design.family.systems,
        stage / "cover.png",
        reference_w1=paper.PAPER_W1,
        reference_w2=paper.PAPER_W2,
    )
    timings["figures"] += time.perf_counter() - t1
    if animation:
        from ..render import animate

        t2 = time.perf_counter()
        animate.animate_trajectories(stage / "trajectories.npz", stage / "animation.html")
        timings["animation"] = time.perf_counter() - t2


def simulate_design(
    design_path: str | Path,
    out_dir: str | Path,
    *,
    levels: int | Sequence[int] | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Simulate every grid vertex of a saved design without and with each stored compensator.

    Writes ``trajectories.npz``, ``joints_without.png``, ``joints_with.png`` and
    ``simulation.json`` into ``out_dir`` (atomically, all or nothing) and returns the simulation
    summary with a plain-text ``table``.
    """
    from ..io.design import load_design
    from ..realtime.controller import robot_from_design
    from ..sim import core as simulate

    path = Path(design_path)
    d = load_design(path)
    robot = robot_from_design(d, path)
    gains = TrackingGains(np.array(d.lambda0), np.array(d.lambda1))
    grid_levels = d.levels if levels is None else levels
    P = d.box.grid(grid_levels)
    controllers = {s: c.statespace() for s, c in d.controllers.items()}
    sims = _simulate_all(robot, d.box, P, gains, controllers, progress=progress)
    M = d.tf("M") if "M" in d.weights else None
    r, y_model = simulate.reference_model_response(sims["without"].t, robot.n, M=M)
    metrics = {k: simulate.tracking_metrics(v, y_model) for k, v in sims.items()}
    doc = simulate.simulation_summary(metrics)
    doc["diverged"] = {k: int(np.count_nonzero(v.diverged)) for k, v in sims.items()}
    timings: dict[str, float] = {}
    with staged_output(out_dir) as stage:
        _write_simulation_files(stage, sims, r, y_model, timings)
        save_json(stage / "simulation.json", {"schema": SUMMARY_SCHEMA, "simulation": doc})
    doc["table"] = simulate.format_table(metrics)
    return doc
