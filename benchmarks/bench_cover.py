"""Benchmark of the uncertainty cover on the SR 60 family of ``reproduce`` (243 4x4 vertices).

Prints, never asserts. Every figure is printed beside its baseline, both measured in this run:

* frequency responses: python-control's ``frequency_response`` system by system vs.
  :func:`scara_robust.cover.batch_freqresp`;
* per-frequency optimum: ``min tr X1 + tr X2  s.t. [X1 E_i^H; E_i X2] ⪰ 0`` for every vertex,
  as one cvxpy problem compiled once with a complex ``cp.Parameter`` per vertex and solved with
  Clarabel at a few frequencies (only the parameter values change between them), vs.
  :func:`scara_robust.cover.optimal_scalings` on every fit frequency; the optimal traces are
  compared;
* the cover stage of ``reproduce`` (fit grid, order, the 200 interior validation samples):
  :func:`scara_robust.cover.fit_cover` against the 1 s target, with its stage timings, and the
  time the same number of per-frequency optima would take with the compiled cvxpy problem.

Run: ``python benchmarks/bench_cover.py [--baseline-freqs 2] [--repeat 3]``
"""

from __future__ import annotations

import argparse
import os
import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

from scara_robust import cover as cv
from scara_robust.cases import sr60 as paper
from scara_robust.cover import fit as cover_fit
from scara_robust.lti import linearize

#: The cover stage of ``reproduce``: its fit grid [rad/s] and the target [s].
REPRODUCE_FIT_OMEGA = np.geomspace(1e-2, 1e3, 51)
STAGE_TARGET_S = 1.0


def _best(fn: Callable[[], Any], repeat: int) -> tuple[float, Any]:
    best, out = float("inf"), None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


class CompiledTraceSDP:
    """The per-frequency optimum as one cvxpy problem, compiled once (DPP, complex parameters)."""

    def __init__(self, n_vertices: int, p: int, m: int) -> None:
        import cvxpy as cp

        self.cp = cp
        self.x1 = cp.Variable(m, nonneg=True)
        self.x2 = cp.Variable(p, nonneg=True)
        self.E = [cp.Parameter((p, m), complex=True) for _ in range(n_vertices)]
        cons = [cp.bmat([[cp.diag(self.x1), e.H], [e, cp.diag(self.x2)]]) >> 0 for e in self.E]
        self.problem = cp.Problem(cp.Minimize(cp.sum(self.x1) + cp.sum(self.x2)), cons)
        assert self.problem.is_dcp(dpp=True)

    def solve(self, E_f: np.ndarray) -> tuple[float, float]:
        """Optimal trace and solve time [s] for the vertices' errors ``E_f`` ``(V, p, m)``."""
        for par, val in zip(self.E, E_f, strict=True):
            par.value = val
        t = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # Clarabel's "may be inaccurate"
            self.problem.solve(solver=self.cp.CLARABEL)
        return float(self.problem.value), time.perf_counter() - t


def _family() -> tuple[Any, list, list, float]:
    t = time.perf_counter()
    arm = paper.sr60_robot()
    box = paper.table1_box()
    fam = linearize.linearize_family(arm, box, levels=3)
    t_lin = time.perf_counter() - t
    val = linearize.linearize_family(arm, box, params=box.sample(200, seed=0))
    return fam.G0, list(fam.systems), list(val.systems), t_lin


def _bench_freqresp(fam: list, omega: np.ndarray, repeat: int) -> None:
    t_ours, R = _best(lambda: cv.batch_freqresp(fam, omega), repeat)

    def baseline() -> np.ndarray:
        return np.stack([np.moveaxis(g.frequency_response(omega).complex, -1, 0) for g in fam])

    t_base, Rb = _best(baseline, 1)
    err = float(np.max(np.abs(np.asarray(R) - Rb)))
    print(
        f"\nfrequency responses {len(fam)} x {omega.size}: python-control {t_base:.3f} s, "
        f"batch_freqresp {t_ours:.4f} s -> {t_base / t_ours:.0f}x; max |diff| {err:.1e}"
    )


def _bench_optimum(E: np.ndarray, n_baseline: int, repeat: int) -> float:
    """Prints the comparison; returns the compiled cvxpy problem's solve time per frequency."""
    t_opt, opt = _best(lambda: cv.optimal_scalings(E), repeat)
    ours = (opt.w1**2).sum(axis=1) + (opt.w2**2).sum(axis=1)
    V, F, p, m = E.shape
    t = time.perf_counter()
    sdp = CompiledTraceSDP(V, p, m)
    t_build = time.perf_counter() - t
    sel = np.linspace(5, F - 1, n_baseline).round().astype(int)
    results = [sdp.solve(E[:, f]) for f in sel]  # the first call compiles
    t_compile = sdp.problem.compilation_time or 0.0
    ref = np.array([r[0] for r in results])
    t_solve = np.array([r[1] for r in results])
    per_cvx = float(np.median(t_solve[1:] if t_solve.size > 1 else t_solve))
    per_ours = t_opt / F
    rel = np.abs(ours[sel] - ref) / ref
    print(
        f"\nper-frequency optimum ({V} vertices, {p}x{m}): cvxpy + Clarabel, built in "
        f"{t_build:.2f} s, compiled once ({t_compile:.2f} s), {per_cvx:.2f} s per frequency "
        f"(median of {sel.size}); optimal_scalings {per_ours * 1e3:.2f} ms per frequency "
        f"({F} in {t_opt:.3f} s) -> {per_cvx / per_ours:.0f}x"
    )
    print(
        f"  optimal trace, ours vs cvxpy: max relative difference {rel.max():.1e} "
        f"(ours is a strictly feasible iterate, within gap_tol = "
        f"{cv.ScalingSettings().gap_tol:g} of the optimum); ours - cvxpy: "
        + ", ".join(f"{d:+.1e}" for d in (ours[sel] - ref) / ref)
    )
    return per_cvx


def _count_optima() -> tuple[list[int], Callable[[], None]]:
    """Count the per-frequency optima ``fit_cover`` solves (wraps its ``optimal_scalings``)."""
    counts: list[int] = []
    original = cover_fit.optimal_scalings

    def counting(E: np.ndarray, **kw: Any) -> cv.OptimalScalings:
        counts.append(np.shape(E)[1])
        return original(E, **kw)

    cover_fit.optimal_scalings = counting  # type: ignore[assignment]

    def restore() -> None:
        cover_fit.optimal_scalings = original  # type: ignore[assignment]

    return counts, restore


def _bench_stage(G0: Any, fam: list, val: list, per_cvx: float, repeat: int) -> cv.CoverResult:
    def stage() -> cv.CoverResult:
        return cv.fit_cover(G0, fam, omega=REPRODUCE_FIT_OMEGA, validation_family=val)

    t_stage, res = _best(stage, repeat)
    c0 = time.process_time()
    counts, restore = _count_optima()
    try:
        stage()
    finally:
        restore()
    cpu = time.process_time() - c0
    n_opt = sum(counts)
    print(
        f"\ncover stage of reproduce ({len(fam)} vertices, {len(val)} validation samples, order "
        f"{res.order}, {REPRODUCE_FIT_OMEGA.size} fit frequencies): {t_stage:.3f} s wall (best of "
        f"{repeat}), {cpu:.3f} s CPU; target {STAGE_TARGET_S:.1f} s -> "
        f"{'met' if t_stage <= STAGE_TARGET_S else 'NOT met'}"
    )
    print("  stage timings [s]: " + ", ".join(f"{k} {v:.3f}" for k, v in res.timings.items()))
    print(
        f"  it solves {n_opt} per-frequency optima in {len(counts)} batches; with the compiled "
        f"cvxpy problem those alone would take {n_opt * per_cvx:.0f} s"
    )
    return res


def _print_cover(res: cv.CoverResult) -> None:
    assert res.validation is not None
    print(
        f"  covered {res.covered_fraction:.4f} of {res.check.n_points} points "
        f"({res.check.omega.size} check frequencies incl. DC and {res.check.omega.max():g} rad/s), "
        f"max ratio {res.max_ratio:.10f}, DC {res.check.dc_max_ratio:.2e}, "
        f"HF {res.check.hf_max_ratio:.3f}; refits {res.refits}"
    )
    print(
        f"  validation: covered {res.validation.covered_fraction:.4f}, "
        f"max ratio {res.validation.max_ratio:.10f}"
    )
    print(
        f"  conservatism (median gap to the per-frequency optimum) {res.conservatism_db:.3f} dB, "
        f"per joint {', '.join(f'{c:.2f}' for c in res.conservatism_db_per_entry)}; "
        f"median slack {res.slack_db:.2f} dB"
    )
    print("\n|W1,kk W2,kk| ours / paper:")
    print(paper.compare_with_paper(res).to_markdown())


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--baseline-freqs", type=int, default=2, help="frequencies for cvxpy (>= 1)")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    G0, fam, val, t_lin = _family()
    print(
        f"SR 60 family: {len(fam)} vertices, {fam[0].nstates} states, "
        f"{fam[0].noutputs}x{fam[0].ninputs}; {len(val)} validation samples; linearized in "
        f"{t_lin:.3f} s"
    )
    print(
        f"cpu count {os.cpu_count()}, load average {os.getloadavg()[0]:.2f} "
        "(wall-clock timings; other processes inflate them, the ratios are from this run)"
    )
    w_ext = np.concatenate([[0.0], REPRODUCE_FIT_OMEGA, [cv.CoverSettings().hf_omega]])
    _bench_freqresp(fam, w_ext, args.repeat)
    per_cvx = _bench_optimum(cv.relative_errors(G0, fam, w_ext), args.baseline_freqs, args.repeat)
    res = _bench_stage(G0, fam, val, per_cvx, args.repeat)
    _print_cover(res)


if __name__ == "__main__":
    main()
