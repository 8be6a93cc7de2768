"""H-infinity synthesis of the robustifying compensator (paper section 2; ``docs/paper.md``).

Pipeline of this module::

    weights (M, We, Wu)  +  G0, cover (W1, W2)
        └─► build_augmented_plant (per joint, or MIMO)      [wΔ; r; u] → [zΔ; ze; zu; r (; y)]
              └─► hinfsyn (verified γ iteration, ``hinf.py``)       plain, unit-scaled problem
                    └─► D–K iteration (constant D between the uncertainty and performance
                        channels)                                   less conservative γ
                          └─► SynthesisResult (K, γ, verified norms, poles, margins, timings)

The weights live in :mod:`.weights`, the augmented plant in :mod:`.plant`, the results in
:mod:`.results` and the analysis of a compensator against a family in :mod:`.robustness`.

When ``G0``, ``W1``, ``W2`` and the weights are all diagonal (given per joint), the problem is a
set of independent per-joint problems: the optimum of the stacked problem is the largest per-joint
optimum and a diagonal controller achieves it, so each joint is solved alone (exact and much
faster than the 4x4 problem). A full ``n x n`` ``G0``, ``W1`` or ``W2`` selects the MIMO problem.

D-scaling: the plain problem weighs the uncertainty channel ``wΔ → zΔ`` and the performance
channel ``r → [ze; zu]`` with unit scaling. With a constant ``d > 0`` the scaled problem
``‖diag(d I, I) N diag(I/d, I)‖∞`` is still an upper bound of the structured singular value of
the closed loop for the block structure (uncertainty block, performance block), so ``d`` is free.
A small D–K iteration alternates the synthesis at fixed ``d`` with the choice of ``d`` that
minimises the scaled peak of the current closed loop on a frequency grid; every step's ``γ`` is
the verified norm of a real controller, and the best iterate is kept. With
``uncertainty="full"`` (default: ``Δ`` is a full ``n x n`` block, as the cover's
``σ̄(W2⁻¹ E W1⁻¹) ≤ 1`` implies) one scalar ``d`` is shared by all joints; with
``uncertainty="diagonal"`` (one scalar ``δ_i`` per joint) every joint has its own ``d_i``.
``dscale=False`` gives the paper's plain formulation.
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import control
import numpy as np
import scipy.linalg
import scipy.optimize
from numpy.typing import NDArray

from ..errors import ParameterError, VerificationError
from ..model.structure import STRUCTURES, check_structure
from .following import assemble_following, following_plant, model_prefilter
from .hinf import (
    Array,
    HinfSettings,
    HinfSolution,
    Matrices,
    closed_loop,
    eigenvalues,
    freqresp,
    hinf_norm,
    hinfsyn,
    settings_with,
    sigma_max_batch,
)
from .musyn import RobustLevel, RobustSettings, TorqueLayout, robust_level, skewed_plant
from .plant import (
    TorqueChannel,
    _augmented_plant,
    _check_diagonal_inputs,
    _check_mimo_inputs,
    _scaled,
    _signal_names,
    _ss_arrays,
    _stack_joints,
    build_augmented_plant,
    build_augmented_plant_mimo,
)
from .results import JointSynthesis, SynthesisResult, SynthesisTimings
from .weights import PerformanceWeights, _check_stable, _is_per_joint, _per_joint_tfs

__all__ = ["STRUCTURES", "SynthesisSettings", "synthesize"]


@dataclass
class _Subproblem:
    """One generalized plant of the (possibly split) problem, with its D-scaling map."""

    mats: Matrices
    nmeas: int
    ncon: int
    n_unc: int
    d_index: NDArray[np.int_]  # which entry of the group's d vector scales each zΔ/wΔ channel
    sol: HinfSolution | None = None
    plain: HinfSolution | None = None
    n_solves: int = 0
    base: Matrices | None = None  # the plant without the torque block (with one)
    layout: TorqueLayout | None = None
    robust: RobustLevel | None = None
    follow: tuple[Matrices, Matrices] | None = None  # (F, M) of the model-following structure

    def scaled(self, d: Array) -> Matrices:
        dd = d[self.d_index]
        return _scaled(self.mats, dd, 1.0 / dd)

    def response(self, sol: HinfSolution, omega: Array) -> NDArray[np.complex128]:
        Acl, Bcl, Ccl, Dcl = closed_loop(
            self.mats, (sol.A, sol.B, sol.C, sol.D), self.nmeas, self.ncon
        )
        return freqresp(Acl, Bcl, Ccl, Dcl, omega)


def _scaled_peak(resp: NDArray[np.complex128], n_unc: int, dd: Array) -> float:
    L = np.ones(resp.shape[1])
    R = np.ones(resp.shape[2])
    L[:n_unc] = dd
    R[:n_unc] = 1.0 / dd
    S = resp * L[None, :, None] * R[None, None, :]
    return float(sigma_max_batch(S).max())


def _best_d(
    subs: Sequence[_Subproblem],
    responses: Sequence[NDArray[np.complex128]],
    n_d: int,
    d_start: Array,
    d_bounds: tuple[float, float],
) -> Array:
    """Constant D minimising the largest scaled peak of the current closed loops on the grid."""
    lo, hi = np.log10(d_bounds[0]), np.log10(d_bounds[1])

    def cost(t: Array) -> float:
        d = 10.0 ** np.clip(t, lo, hi)
        return max(
            _scaled_peak(r, s.n_unc, d[s.d_index]) for s, r in zip(subs, responses, strict=True)
        )

    if n_d == 1:
        grid = np.linspace(lo, hi, 25)
        vals = [cost(np.array([t])) for t in grid]
        k = int(np.argmin(vals))
        a, b = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
        res = scipy.optimize.minimize_scalar(
            lambda t: cost(np.array([t])), bounds=(a, b), method="bounded", options={"xatol": 1e-3}
        )
        t_best = float(res.x) if res.fun <= vals[k] else float(grid[k])
        return np.array([10.0**t_best])
    t0 = np.log10(np.clip(d_start, d_bounds[0], d_bounds[1]))
    res = scipy.optimize.minimize(
        cost,
        t0,
        method="Nelder-Mead",
        bounds=[(lo, hi)] * n_d,
        options={"xatol": 1e-3, "fatol": 1e-6, "maxfev": 400 * n_d},
    )
    return np.asarray(10.0 ** np.clip(res.x, lo, hi), float)


def _solve_group(
    subs: Sequence[_Subproblem],
    n_d: int,
    *,
    dscale: bool,
    omega: Array,
    d_bounds: tuple[float, float],
    dk_max_iter: int,
    dk_tol: float,
    hinf_kw: dict[str, Any],
) -> tuple[Array, list[float], float, float]:
    """Plain solve, then D–K iteration for subproblems sharing one D vector. Returns best d."""
    t0 = time.perf_counter()
    sols: list[HinfSolution] = []
    for s in subs:
        sol = hinfsyn(s.mats, s.nmeas, s.ncon, **hinf_kw)
        s.plain = s.sol = sol
        s.n_solves += sol.n_solves
        sols.append(sol)
    t_plain = time.perf_counter() - t0
    history = [max(sol.gamma for sol in sols)]
    best_gamma, best_d, best_sols = history[0], np.ones(n_d), list(sols)
    for _ in range(dk_max_iter if dscale else 0):
        responses = [s.response(sol, omega) for s, sol in zip(subs, sols, strict=True)]
        d = _best_d(subs, responses, n_d, best_d, d_bounds)
        sols = []
        for s, resp in zip(subs, responses, strict=True):
            hint = _scaled_peak(resp, s.n_unc, d[s.d_index])
            sol = hinfsyn(s.scaled(d), s.nmeas, s.ncon, gamma_hint=hint, **hinf_kw)
            s.n_solves += sol.n_solves
            sols.append(sol)
        gamma = max(sol.gamma for sol in sols)
        history.append(gamma)
        improved = gamma < best_gamma * (1.0 - dk_tol)
        if gamma < best_gamma:
            best_gamma, best_d, best_sols = gamma, d.copy(), list(sols)
        if not improved:
            break
    for s, sol in zip(subs, best_sols, strict=True):
        s.sol = sol
    return best_d, history, t_plain, time.perf_counter() - t0 - t_plain


def _assemble_K(
    sols: Sequence[HinfSolution], structure: str, n: int
) -> tuple[Array, Array, Array, Array]:
    """Block-diagonal K from per-joint controllers, inputs ordered r1..rn, q1..qn."""

    A = scipy.linalg.block_diag(*[s.A for s in sols]) if sols else np.zeros((0, 0))
    orders = [s.A.shape[0] for s in sols]
    N = int(sum(orders))
    nin = n if structure == "prefilter" else 2 * n
    B = np.zeros((N, nin))
    C = np.zeros((n, N))
    D = np.zeros((n, nin))
    off = 0
    for j, s in enumerate(sols):
        o = orders[j]
        B[off : off + o, j] = s.B[:, 0]
        D[j, j] = s.D[0, 0]
        if structure == "two-dof":
            B[off : off + o, n + j] = s.B[:, 1]
            D[j, n + j] = s.D[0, 1]
        C[j, off : off + o] = s.C[0]
        off += o
    return A, B, C, D


def _k_names(n: int, structure: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    ins = tuple(f"r{i + 1}" for i in range(n))
    if structure == "two-dof":
        ins += tuple(f"q{i + 1}" for i in range(n))
    return ins, tuple(f"yr{i + 1}" for i in range(n))


def _reduce(sol: HinfSolution, order: int) -> Matrices:
    with warnings.catch_warnings():
        # slycot warns when ``order`` exceeds the minimal order and then uses the minimal one
        warnings.simplefilter("ignore", category=UserWarning)
        K = control.balred(sol.as_statespace(), order, method="truncate")
    return _ss_arrays(K)


@dataclass(frozen=True)
class SynthesisSettings:
    """Tolerances and options of :func:`synthesize` (documented defaults).

    Attributes
    ----------
    gamma_tol : float
        Suboptimality of the returned controller: ``gamma = (1 + gamma_tol) gamma_opt`` (1 %
        keeps the Riccati solutions well conditioned).
    bisect_tol : float
        Relative accuracy of the gamma bisection.
    verify_tol : float
        Relative slack of the independent norm check (``verified_norm <= gamma (1+verify_tol)``).
    stability_tol : float
        Closed-loop poles must have real parts below ``-stability_tol``.
    gamma_max : float
        Levels above this are not tried (:class:`InfeasibleSynthesisError` if none is achieved).
    max_retries : int
        Retries at slightly larger gamma if a final controller fails verification.
    dscale : bool
        Run the D–K iteration after the plain problem; ``False`` gives the paper's plain problem.
    uncertainty : {"full", "diagonal"}
        Structure of ``Δ``: one full block (one shared ``d``) or one scalar per joint (one ``d``
        per joint). Used by the D-scaling only.
    dk_max_iter : int
        Largest number of D–K iterations after the plain solve.
    dk_tol : float
        The iteration stops when gamma improves by less than this fraction.
    d_bounds : (float, float)
        Range searched for ``d``.
    omega : sequence of float or None
        Frequency grid [rad/s] of the D step; ``None``: ``logspace(-3, 4, 200)``.
    method : {"auto", "per-joint", "mimo"}
        ``"auto"`` splits per joint when ``G0``, ``W1``, ``W2`` are given per joint;
        ``"mimo"`` always solves the stacked ``n x n`` problem.
    reduce_order : int or None
        Balanced truncation of each per-joint controller (of the MIMO controller for
        ``method="mimo"``) to this order, re-verified.
    torque_disk_margin : float or None
        Beyond the paper (``docs/robust_design.md``): the balanced multiloop disk margin at the
        torque input the nominal loop must have (e.g. 0.4). The augmented plant then carries the
        torque block of :class:`~.plant.TorqueChannel` (``synthesize(..., torque=...)`` gives
        the gains and the computed-torque Jacobians), and the problem becomes robust
        performance: the smallest level ``ρ`` such that ``‖diag(I, D) N_ρ diag(I, D⁻¹)‖∞ <= 1``
        with one ``d_k`` per torque channel (:mod:`.musyn`). ``gamma`` of the result is then
        the verified level of that normalized problem (``<= 1``) and ``performance_level`` is
        ``ρ``. The D–K of the cover channel is not run (its ``d`` is 1). ``None``: the paper's
        problem.
    rp_level_tol : float
        Relative accuracy of the bisection on ``ρ`` (with ``torque_disk_margin``).
    joint_levels : tuple of float or None
        With ``torque_disk_margin`` and the MIMO problem: the performance outputs (``zΔ``,
        ``ze``, ``zu``) of joint ``j`` are divided by ``joint_levels[j]`` (e.g. each joint's
        optimum of the paper's per-joint problem), so that ``ρ`` is the factor by which every
        joint may exceed its own level. Without it one ``ρ`` bounds all joints together and
        the joints far below the worst one get no performance pressure at all.
    reference : {"free", "model-following"}
        With ``torque_disk_margin`` and the two-dof structure: ``"model-following"`` fixes the
        reference part, ``y_r = F r + K_fb (q − M r)`` with ``F = M G0⁻¹``
        (:mod:`.following`), so that the nominal loop follows the reference model exactly and
        the synthesis designs the feedback ``K_fb`` alone; ``"free"`` lets it choose ``K_r``
        (then the level ``ρ`` loosens the tracking as much as the disturbance rejection).
    torque_channel_scale : tuple of float or None
        With ``torque_disk_margin``: torque channel ``k`` is designed for the disk
        ``torque_disk_margin * torque_channel_scale[k]`` (its output ``zt_k`` scaled), a
        non-uniform disk, e.g. larger on a joint whose inertia the payload changes most.
        ``None``: the same disk on every channel.
    """

    # the solver's tolerances, with the solver's defaults (HinfSettings is their one place)
    gamma_tol: float = HinfSettings.gamma_tol
    bisect_tol: float = HinfSettings.bisect_tol
    verify_tol: float = HinfSettings.verify_tol
    stability_tol: float = HinfSettings.stability_tol
    gamma_max: float = HinfSettings.gamma_max
    max_retries: int = HinfSettings.max_retries
    dscale: bool = True
    uncertainty: str = "full"
    dk_max_iter: int = 6
    dk_tol: float = 0.01
    d_bounds: tuple[float, float] = (1e-3, 1e3)
    omega: Any = None
    method: str = "auto"
    reduce_order: int | None = None
    torque_disk_margin: float | None = None
    rp_level_tol: float = 0.02
    joint_levels: tuple[float, ...] | None = None
    reference: str = "free"
    torque_channel_scale: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if self.torque_channel_scale is not None:
            cs = np.asarray(self.torque_channel_scale, float)
            if cs.ndim != 1 or not np.all(np.isfinite(cs) & (cs > 0)):
                raise ParameterError(
                    f"torque_channel_scale must be positive, got {self.torque_channel_scale}"
                )
            object.__setattr__(self, "torque_channel_scale", tuple(float(x) for x in cs))
        if self.reference not in ("free", "model-following"):
            raise ParameterError(
                f"reference must be 'free' or 'model-following', got {self.reference!r}"
            )
        a = self.torque_disk_margin
        if a is not None and not (np.isfinite(a) and 0.0 < a < 2.0):
            raise ParameterError(
                f"torque_disk_margin must be in (0, 2) (a balanced disk margin), got {a}"
            )
        if self.joint_levels is not None:
            lv = np.asarray(self.joint_levels, float)
            if lv.ndim != 1 or not np.all(np.isfinite(lv) & (lv > 0)):
                raise ParameterError(f"joint_levels must be positive, got {self.joint_levels}")
            object.__setattr__(self, "joint_levels", tuple(float(x) for x in lv))
        if not (0.0 < self.rp_level_tol < 1.0):
            raise ParameterError(f"rp_level_tol must be in (0, 1), got {self.rp_level_tol}")
        if self.uncertainty not in ("full", "diagonal"):
            raise ParameterError(
                f"uncertainty must be 'full' or 'diagonal', got {self.uncertainty!r}"
            )
        if self.method not in ("auto", "per-joint", "mimo"):
            raise ParameterError(
                f"method must be 'auto', 'per-joint' or 'mimo', got {self.method!r}"
            )
        lo, hi = self.d_bounds
        if not (0 < lo < 1 < hi and np.isfinite(hi)):
            raise ParameterError(
                f"d_bounds must satisfy 0 < low < 1 < high < inf, got {self.d_bounds}"
            )
        if self.dk_max_iter < 0 or not (0 <= self.dk_tol < 1):
            raise ParameterError("need dk_max_iter >= 0 and 0 <= dk_tol < 1")
        grid = self.omega_grid()
        if grid.ndim != 1 or grid.size < 2 or np.any(grid < 0):
            raise ParameterError("omega must be a 1-D grid of at least 2 non-negative frequencies")

    def omega_grid(self) -> Array:
        """The D step's frequency grid."""
        if self.omega is None:
            return np.logspace(-3, 4, 200)
        return np.asarray(self.omega, float)

    def hinf(self) -> dict[str, Any]:
        """The options of :func:`~scara_robust.synthesis.hinf.hinfsyn` these settings fix."""
        names = {f.name for f in dataclasses.fields(HinfSettings)}
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name in names}


@dataclass
class _Problem:
    """The validated subproblems of one synthesis and how they share their D-scalings."""

    n: int
    structure: str
    nmeas: int  # measurements per joint
    subs: list[_Subproblem]
    groups: list[tuple[list[_Subproblem], int]]
    plant: control.StateSpace  # the stacked n x n augmented plant
    mimo: bool


def _build_problem(
    G0: Any,
    W1: Any,
    W2: Any,
    weights: PerformanceWeights,
    structure: str,
    disturbance: Any,
    s: SynthesisSettings,
    torque: TorqueChannel | None = None,
) -> _Problem:
    """Validate the inputs and build the per-joint (or MIMO) subproblems."""
    if not isinstance(weights, PerformanceWeights):
        raise ParameterError(
            "weights must be a PerformanceWeights (M, We, Wu per joint); the paper's are "
            "scara_robust.cases.sr60.paper_weights()."
        )
    n = weights.n_joints
    per_joint_input = all(_is_per_joint(x) for x in (G0, W1, W2)) and (
        disturbance is None or _is_per_joint(disturbance)
    )
    if s.method == "per-joint" and not per_joint_input:
        raise ParameterError("method='per-joint' needs G0, W1, W2 given per joint (diagonal)")
    nmeas = 1 if structure == "prefilter" else 2
    full = s.uncertainty == "full"
    n_perf = 3 if disturbance is not None else 2
    if s.method == "mimo" or not per_joint_input:
        plant = build_augmented_plant_mimo(G0, W1, W2, weights, structure, disturbance)
        _check_mimo_inputs(plant, n)
        index = np.zeros(n, int) if full else np.arange(n)
        sub = _Subproblem(_ss_arrays(plant), nmeas * n, n, n, index)
        if torque is not None:
            Pt = build_augmented_plant_mimo(G0, W1, W2, weights, structure, disturbance, torque)
            sub = dataclasses.replace(
                sub,
                mats=_torque_scaled(
                    _joint_scaled(_ss_arrays(Pt), s.joint_levels, n),
                    s.torque_channel_scale,
                    slice(3 * n, 4 * n),
                ),
                base=sub.mats,
                layout=TorqueLayout(n_perf * n, 3 * n, n),
                follow=_follow(G0, weights.M, n, s),
            )
        subs = [sub]
        return _Problem(n, structure, nmeas, subs, [(subs, 1 if full else n)], plant, True)
    G0t, W1t, W2t = (_per_joint_tfs(x, nm, n) for x, nm in ((G0, "G0"), (W1, "W1"), (W2, "W2")))
    _check_diagonal_inputs(G0t, W1t, W2t, weights, structure)
    Dyt: tuple[control.TransferFunction | None, ...] = (None,) * n
    if disturbance is not None:
        Dyt = _per_joint_tfs(disturbance, "disturbance", n)
        for j, dj in enumerate(Dyt):
            assert dj is not None
            _check_stable(
                dj, f"disturbance path of joint {j + 1}", "the disturbance path must be stable"
            )
    subs = []
    for j in range(n):
        P = build_augmented_plant(
            G0t[j], W1t[j], W2t[j], weights.M[j], weights.We[j], weights.Wu[j], structure, Dyt[j]
        )
        sub = _Subproblem(_ss_arrays(P), nmeas, 1, 1, np.zeros(1, int))
        if torque is not None:
            Pt = _augmented_plant(
                G0t[j], W1t[j], W2t[j], weights.M[j], weights.We[j], weights.Wu[j], structure,
                Dyt[j], torque.joint(j),
            )  # fmt: skip
            cs = s.torque_channel_scale
            sub.base = sub.mats
            sub.mats = _torque_scaled(
                _ss_arrays(Pt), None if cs is None else cs[j : j + 1], slice(3, 4)
            )
            sub.layout = TorqueLayout(n_perf, 3, 1)
            sub.follow = _follow([G0t[j]], weights.M[j : j + 1], 1, s)
        subs.append(sub)
    groups = [(subs, 1)] if full else [([sub], 1) for sub in subs]
    ins, outs = _signal_names(n, structure, disturbance is not None)
    plant = control.ss(
        *_stack_joints([sub.mats if sub.base is None else sub.base for sub in subs]),
        inputs=ins,
        outputs=outs,
        name=f"P_{structure}",
    )
    return _Problem(n, structure, nmeas, subs, groups, plant, False)


def _follow(G0: Any, M: Any, n: int, s: SynthesisSettings) -> tuple[Matrices, Matrices] | None:
    """``(F, M)`` of the model-following structure (``s.reference``), else ``None``."""
    if s.reference != "model-following":
        return None
    if not _is_per_joint(G0):
        raise ParameterError(
            "reference='model-following' needs G0 per joint (diagonal): F = M G0^-1 is "
            "formed joint by joint."
        )
    return model_prefilter(_per_joint_tfs(G0, "G0", n), list(M))


def _torque_scaled(mats: Matrices, scale: tuple[float, ...] | None, rows: slice) -> Matrices:
    """The torque outputs ``zt`` (``rows``) times ``scale`` (``torque_channel_scale``)."""
    if scale is None:
        return mats
    A, B, C, D = mats
    c = np.asarray(scale, float)
    if c.size != C[rows].shape[0]:
        raise ParameterError(
            f"torque_channel_scale has {c.size} entries for {C[rows].shape[0]} torque channels"
        )
    C, D = C.copy(), D.copy()
    C[rows] *= c[:, None]
    D[rows] *= c[:, None]
    return A, B, C, D


def _joint_scaled(mats: Matrices, levels: tuple[float, ...] | None, n: int) -> Matrices:
    """Rows ``zΔ_j, ze_j, zu_j`` of a stacked plant divided by ``levels[j]``."""
    if levels is None:
        return mats
    if len(levels) != n:
        raise ParameterError(f"joint_levels has {len(levels)} entries for {n} joints")
    row = np.tile(1.0 / np.asarray(levels, float), 3)
    A, B, C, D = mats
    C, D = C.copy(), D.copy()
    C[: 3 * n] *= row[:, None]
    D[: 3 * n] *= row[:, None]
    return A, B, C, D


@dataclass
class _Solved:
    final: list[HinfSolution]
    d_of_sub: list[Array]
    dk_gammas: tuple[float, ...]
    plain_s: float
    dscale_s: float


def _solve(prob: _Problem, s: SynthesisSettings) -> _Solved:
    """Plain solves and D–K per group, then the optional reduction of every subproblem."""
    if prob.subs[0].layout is not None:
        return _solve_robust(prob, s)
    plain_s = dscale_s = 0.0
    d_of_sub: list[Array] = []
    histories: list[list[float]] = []
    for group, n_d in prob.groups:
        d, hist, tp, tdk = _solve_group(
            group,
            n_d,
            dscale=s.dscale,
            omega=s.omega_grid(),
            d_bounds=s.d_bounds,
            dk_max_iter=s.dk_max_iter,
            dk_tol=s.dk_tol,
            hinf_kw=s.hinf(),
        )
        plain_s += tp
        dscale_s += tdk
        histories.append(hist)
        d_of_sub.extend(d[sub.d_index] for sub in group)
    final: list[HinfSolution] = []
    for sub, dd in zip(prob.subs, d_of_sub, strict=True):
        assert sub.sol is not None
        sol = sub.sol
        if s.reduce_order is not None:
            scaled = _scaled(sub.mats, dd, 1.0 / dd)
            sol = _reverify_reduced(scaled, sub, sol, s.reduce_order, s.verify_tol, s.stability_tol)
        final.append(sol)
    # D-K histories: pad to the longest one with the last value, combine with max over groups.
    length = max(len(h) for h in histories)
    dk_gammas = tuple(max(h[min(i, len(h) - 1)] for h in histories) for i in range(length))
    return _Solved(final, d_of_sub, dk_gammas, plain_s, dscale_s)


def _solve_robust(prob: _Problem, s: SynthesisSettings) -> _Solved:
    """The robust-performance problem of every subproblem (:func:`.musyn.robust_level`)."""
    t0 = time.perf_counter()
    final: list[HinfSolution] = []
    for sub in prob.subs:
        assert sub.layout is not None
        rs = RobustSettings(
            omega=s.omega_grid(),
            d_bounds=s.d_bounds,
            dk_max_iter=s.dk_max_iter,
            level_tol=s.rp_level_tol,
            hinf_kw=s.hinf(),
        )
        if sub.follow is None:
            rl = robust_level(sub.mats, sub.nmeas, sub.ncon, sub.layout, rs)
            sol = rl.solution
        else:
            F, M = sub.follow
            fp = following_plant(sub.mats, sub.ncon, F, M)
            rl = robust_level(fp, sub.ncon, sub.ncon, sub.layout, rs)
            sol = _following_solution(sub, rl, s)
        sub.robust, sub.plain, sub.sol, sub.n_solves = rl, sol, sol, rl.n_solves
        if s.reduce_order is not None:
            scaled = skewed_plant(sub.mats, sub.layout, rl.level, rl.d)
            sol = _reverify_reduced(scaled, sub, sol, s.reduce_order, s.verify_tol, s.stability_tol)
        final.append(sol)
    levels = tuple(max(sub.robust.level for sub in prob.subs if sub.robust) for _ in (0,))
    ones = [np.ones(1) for _ in prob.subs]
    return _Solved(final, ones, levels, time.perf_counter() - t0, 0.0)


def _following_solution(sub: _Subproblem, rl: RobustLevel, s: SynthesisSettings) -> HinfSolution:
    """The two-dof ``K`` of the model-following ``K_fb``, re-checked on the original plant.

    The closed loop of the two-dof plant (scaled to the level and D-scalings found) with the
    assembled ``K`` must be stable with a norm within ``gamma (1 + verify_tol)``: the same
    interconnection as ``K_fb`` on :func:`.following.following_plant`, computed the other way.
    """
    assert sub.follow is not None and sub.layout is not None
    sol = rl.solution
    K = assemble_following((sol.A, sol.B, sol.C, sol.D), *sub.follow)
    P = skewed_plant(sub.mats, sub.layout, rl.level, rl.d)
    return _rechecked(
        P, sub, sol, K, s.verify_tol, s.stability_tol,
        "the model-following compensator fails the check on the two-dof plant (norm {norm:.6g} "
        "vs gamma {gamma:.6g}, max pole real part {pole:.3g})",
    )  # fmt: skip


def _rechecked(
    P: Matrices,
    sub: _Subproblem,
    sol: HinfSolution,
    K: Matrices,
    verify_tol: float,
    stability_tol: float,
    failure: str,
) -> HinfSolution:
    """``sol`` with the controller ``K`` in its place, once the closed loop of ``P`` with ``K``
    is checked: stable and of norm within ``sol.gamma (1 + verify_tol)``, else
    :class:`VerificationError` with ``failure`` (``{norm}``, ``{pole}``, ``{gamma}`` filled)."""
    Acl, Bcl, Ccl, Dcl = closed_loop(P, K, sub.nmeas, sub.ncon)
    pole = float(np.linalg.eigvals(Acl).real.max())
    norm = hinf_norm(Acl, Bcl, Ccl, Dcl)[0] if pole < -stability_tol else float("inf")
    if not norm <= sol.gamma * (1.0 + verify_tol):
        raise VerificationError(failure.format(norm=norm, pole=pole, gamma=sol.gamma))
    return dataclasses.replace(
        sol,
        A=K[0],
        B=K[1],
        C=K[2],
        D=K[3],
        verified_norm=norm,
        closed_loop_max_real_pole=pole,
        controller_poles=eigenvalues(K[0]),
    )


@dataclass
class _Checked:
    K: control.StateSpace
    mats: Matrices
    plain_norms: list[float]
    n11: float
    pole: float
    verified: float
    gamma: float


def _assemble_and_check(prob: _Problem, sv: _Solved, s: SynthesisSettings) -> _Checked:
    """The n x n compensator, its unscaled norms, and the independent check of the stacked loop.

    The stacked closed loop is block diagonal, so its norms are the largest per-joint ones;
    stability of the assembled ``n x n`` loop is rechecked.
    """
    n, structure = prob.n, prob.structure
    if prob.mimo:
        sol = sv.final[0]
        mats: Matrices = (sol.A, sol.B, sol.C, sol.D)
    else:
        mats = _assemble_K(sv.final, structure, n)
    in_names, out_names = _k_names(n, structure)
    K = control.ss(*mats, inputs=list(in_names), outputs=list(out_names), name=f"K_{structure}")
    plain_norms, n11s = [], []
    for sub, sol in zip(prob.subs, sv.final, strict=True):
        base = sub.mats if sub.base is None else sub.base
        cl = closed_loop(base, (sol.A, sol.B, sol.C, sol.D), sub.nmeas, sub.ncon)
        plain_norms.append(hinf_norm(*cl)[0])
        k = sub.n_unc
        n11s.append(hinf_norm(cl[0], cl[1][:, :k], cl[2][:k], cl[3][:k, :k])[0])
    Acl = closed_loop(_ss_arrays(prob.plant), mats, prob.nmeas * n, n)[0]
    pole = float(np.linalg.eigvals(Acl).real.max())
    verified = max(sol.verified_norm for sol in sv.final)
    gamma = max(sol.gamma for sol in sv.final)
    if pole >= -s.stability_tol or not verified <= gamma * (1.0 + s.verify_tol):
        raise VerificationError(
            f"the assembled {n}x{n} closed loop failed the final check (max pole real part "
            f"{pole:.3g}, norm {verified:.6g} vs gamma {gamma:.6g}); increase gamma_tol"
        )
    return _Checked(K, mats, plain_norms, max(n11s), pole, verified, gamma)


def _joint_results(prob: _Problem, sv: _Solved, ck: _Checked) -> tuple[JointSynthesis, ...]:
    if prob.mimo:
        return ()
    kin = ["r", "q"] if prob.structure == "two-dof" else ["r"]
    items = []
    for j, (sub, sol, dd) in enumerate(zip(prob.subs, sv.final, sv.d_of_sub, strict=True)):
        assert sub.plain is not None
        items.append(
            JointSynthesis(
                joint=j,
                K=control.ss(sol.A, sol.B, sol.C, sol.D, inputs=kin, outputs=["yr"]),
                gamma=sol.gamma,
                gamma_opt=sol.gamma_opt,
                gamma_plain=sub.plain.gamma,
                gamma_plain_opt=sub.plain.gamma_opt,
                verified_norm=sol.verified_norm,
                plain_norm=ck.plain_norms[j],
                d=float(dd[0]),
                order=sol.order,
                controller_poles=sol.controller_poles,
                closed_loop_max_real_pole=sol.closed_loop_max_real_pole,
                n_solves=sub.n_solves,
            )
        )
    return tuple(items)


def synthesize(
    G0: Any,
    W1: Any,
    W2: Any,
    weights: PerformanceWeights,
    structure: str = "two-dof",
    *,
    disturbance: Any = None,
    torque: TorqueChannel | None = None,
    settings: SynthesisSettings | None = None,
    **options: Any,
) -> SynthesisResult:
    """Synthesize the robustifying compensator ``K`` (verified, optionally D-scaled).

    Parameters
    ----------
    G0 : sequence of SISO weights, or n x n LTI
        Nominal closed loop from ``y_r`` to ``q`` (stable). Per-joint entries may be
        ``control.TransferFunction``, SISO ``StateSpace`` or ``(num, den)``.
    W1, W2 : sequence of SISO weights, or n x n LTI
        Output multiplicative cover ``G = (I + W2 Δ W1) G0`` (stable; ``W2`` biproper for the
        two-dof structure, since ``wΔ`` is the only disturbance reaching the measured ``y``).
    weights : PerformanceWeights
        ``M``, ``We``, ``Wu`` (the paper's: :func:`scara_robust.cases.sr60.paper_weights`).
    structure : {"prefilter", "two-dof"}, optional
        ``y_r = K r`` or ``y_r = K [r; q]``.
    disturbance : sequence of SISO weights or n x n LTI, optional
        Beyond the paper: the weighted path ``Dy`` of a disturbance ``wdist`` to the joint
        outputs, ``y = G0 u + W2 wΔ + Dy wdist``, added to the performance inputs
        (``[wΔ; r; wdist] → [zΔ; ze; zu]``). The linearized family has no constant
        disturbance, so without it nothing asks the two-dof feedback to keep the sensitivity
        small at DC, and it may amplify the gravity mismatch the linearization drops. ``None``
        is the paper's formulation.
    torque : TorqueChannel, optional
        Beyond the paper: the torque-input channel (gains and computed-torque Jacobians) whose
        disk margin ``settings.torque_disk_margin`` (default: the channel's ``alpha``) the
        nominal loop must keep; the problem becomes robust performance (:mod:`.musyn`,
        ``docs/robust_design.md``). With ``method="per-joint"`` (the default for diagonal
        inputs) every joint sees only the diagonal of the Jacobians, which is exact only when
        they are diagonal; ``method="mimo"`` uses the coupled channel.
    settings : SynthesisSettings, optional
        Tolerances and options (defaults: ``SynthesisSettings()``).
    **options
        Single fields of :class:`SynthesisSettings` overriding ``settings`` (e.g.
        ``dscale=False``, ``method="mimo"``, ``reduce_order=8``).

    Returns
    -------
    SynthesisResult
        Verified compensator and figures.

    Raises
    ------
    ParameterError
        Invalid options, sizes, improper or unstable weights.
    SynthesisError
        ``D12``/``D21`` rank deficient (e.g. ``Wu`` strictly proper, ``W2`` strictly proper
        with the two-dof structure), zeros on the imaginary axis.
    InfeasibleSynthesisError
        No level up to ``gamma_max`` achieved.
    VerificationError
        The final controller fails the independent check (also after order reduction).
    """
    t_start = time.perf_counter()
    check_structure(structure)
    s = settings_with(SynthesisSettings, settings, options, "synthesis")
    if s.torque_disk_margin is not None and torque is None:
        raise ParameterError(
            "torque_disk_margin needs the torque channel: synthesize(..., torque="
            "TorqueChannel(lambda0, lambda1, jacobians=(J_q, J_qd, J_yr)))"
        )
    if s.reference != "free" and (torque is None or structure != "two-dof"):
        raise ParameterError(
            "reference='model-following' is for the robust two-dof design: give the torque "
            "channel (synthesize(..., torque=TorqueChannel(...))) and structure='two-dof'."
        )
    if torque is not None:
        if not isinstance(torque, TorqueChannel):
            raise ParameterError(f"torque must be a TorqueChannel, got {type(torque).__name__}")
        if s.torque_disk_margin is None:
            s = dataclasses.replace(s, torque_disk_margin=torque.alpha)
        elif torque.alpha != s.torque_disk_margin:
            torque = dataclasses.replace(torque, alpha=s.torque_disk_margin)
        if torque.n_joints != weights.n_joints:
            raise ParameterError(
                f"the torque channel has {torque.n_joints} joints, the weights {weights.n_joints}"
            )
    prob = _build_problem(G0, W1, W2, weights, structure, disturbance, s, torque)
    t_build = time.perf_counter() - t_start
    sv = _solve(prob, s)
    t_v = time.perf_counter()
    ck = _assemble_and_check(prob, sv, s)
    per_joint = _joint_results(prob, sv, ck)
    t_verify = time.perf_counter() - t_v
    Ka, Kb, Kc, Kd = ck.mats
    plain_sols = [sub.plain for sub in prob.subs if sub.plain is not None]
    if prob.mimo:
        dscaling = tuple(float(x) for x in sv.d_of_sub[0])
    else:
        dscaling = tuple(float(x[0]) for x in sv.d_of_sub)
    return SynthesisResult(
        structure=structure,
        K=ck.K,
        A=Ka,
        B=Kb,
        C=Kc,
        D=Kd,
        input_names=tuple(ck.K.input_labels),
        output_names=tuple(ck.K.output_labels),
        gamma=float(ck.gamma),
        gamma_opt=float(max(sol.gamma_opt for sol in sv.final)),
        gamma_plain=float(max(p.gamma for p in plain_sols)),
        gamma_plain_opt=float(max(p.gamma_opt for p in plain_sols)),
        verified_norm=float(ck.verified),
        plain_norm=float(max(ck.plain_norms)),
        uncertainty_margin=float(1.0 / ck.n11) if ck.n11 > 0 else float("inf"),
        dscaling=dscaling,
        dk_gammas=sv.dk_gammas,
        order=int(Ka.shape[0]),
        controller_poles=eigenvalues(Ka),
        closed_loop_max_real_pole=ck.pole,
        per_joint=per_joint,
        method="mimo" if prob.mimo else "per-joint",
        uncertainty=s.uncertainty,
        plant=prob.plant,
        gamma_tol=s.gamma_tol,
        verify_tol=s.verify_tol,
        torque_disk_margin=s.torque_disk_margin,
        performance_level=_level(prob, lambda r: r.level),
        torque_dscaling=tuple(
            float(x) for sub in prob.subs if sub.robust is not None for x in sub.robust.d
        ),
        torque_peak=_level(prob, lambda r: r.torque_peak),
        torque_channel_margins=_channel_margins(s, weights.n_joints),
        timings=SynthesisTimings(
            build_s=t_build,
            plain_s=sv.plain_s,
            dscale_s=sv.dscale_s,
            verify_s=t_verify,
            total_s=time.perf_counter() - t_start,
        ),
    )


def _channel_margins(s: SynthesisSettings, n: int) -> tuple[float, ...]:
    """The disk of every torque channel (empty without a torque block)."""
    if s.torque_disk_margin is None:
        return ()
    c = s.torque_channel_scale or (1.0,) * n
    return tuple(float(s.torque_disk_margin * x) for x in c)


def _level(prob: _Problem, what: Any) -> float | None:
    """Largest ``what(robust)`` over the subproblems, ``None`` without a torque block."""
    vals = [float(what(sub.robust)) for sub in prob.subs if sub.robust is not None]
    return max(vals) if vals else None


def _reverify_reduced(
    P: Matrices,
    s: _Subproblem,
    sol: HinfSolution,
    order: int,
    verify_tol: float,
    stability_tol: float,
) -> HinfSolution:
    """Balanced truncation of ``sol`` to ``order``, re-verified on the scaled plant ``P``."""
    if order < 0:
        raise ParameterError(f"reduce_order must be >= 0, got {order}")
    if order >= sol.order:
        return sol
    return _rechecked(
        P, s, sol, _reduce(sol, order), verify_tol, stability_tol,
        f"the controller reduced to order {order} gives a closed-loop norm {{norm:.6g}} (max "
        f"pole real part {{pole:.3g}}) above gamma = {{gamma:.6g}}; use a larger reduce_order "
        "or none",
    )  # fmt: skip
