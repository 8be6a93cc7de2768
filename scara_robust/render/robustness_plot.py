"""``robustness.png``: the compensator's loop against its weights, the disk margins, μ bounds.

Panels (the nominal plant solid, the worst grid vertex thin):

1. ``σ̄(S)``, ``S = (I − G K_q)⁻¹`` the sensitivity of the compensator's feedback loop, and
   ``σ̄(M − T_r)`` the tracking error from ``r``, against ``1 / |We_k|`` per joint,
2. ``σ̄(T)``, ``T = I − S``, against ``1 / |W1_k W2_k|`` (the cover: robust stability asks
   ``|W1 T W2| < 1``),
3. ``σ̄(K S)`` from ``r`` to the compensator output ``y_r`` against ``1 / |Wu_k|``,
4. the disk margin over frequency at the torque input and at the measurement:
   ``α(ω) = 1 / μ(S − I/2)`` (multiloop, upper bound of μ: a guaranteed margin) and the
   loop-at-a-time ``1 / |S_kk − 1/2|`` of each joint,
5. optionally, μ bounds over frequency given by the caller as ``(label, omega, upper, lower)``
   curves (e.g. a real-parametric certificate), drawn as a band between the bounds.

The data come from :func:`robustness_data`; this module only computes frequency responses and
draws.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import control
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, LogLocator, NullLocator
from numpy.typing import NDArray

from ..errors import RenderError
from ..model.structure import Compensator
from ..synthesis.margins import FamilyMargins, LoopMargins
from .cover_plot import _GRID, _decade_label
from .figures import axes_figure, fix_ticks, new_figure, panel_grid, write_figure

__all__ = [
    "MuCurve",
    "RobustnessData",
    "RobustnessFigureSettings",
    "plot_robustness",
    "robustness_data",
    "robustness_figure",
]

FloatArray = NDArray[np.float64]
#: ``(label, omega [rad/s], upper, lower)`` of a μ bound over frequency (``lower`` may be None).
MuCurve = tuple[str, Any, Any, Any]

_JOINT_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink")


@dataclass(frozen=True)
class RobustnessFigureSettings:
    """Look of :func:`robustness_figure`: resolution [1/in], one panel's cell [in], columns."""

    dpi: float = 120.0
    panel_size_in: tuple[float, float] = (5.5, 3.0)
    n_cols: int = 2


@dataclass(frozen=True, eq=False)
class RobustnessData:
    """What :func:`robustness_figure` draws.

    Attributes
    ----------
    omega
        Frequencies [rad/s].
    S, T, KS, E
        ``(2, W)`` largest singular values of the sensitivity, the complementary sensitivity,
        ``r → y_r`` and the tracking error ``M − T_r``, for the nominal plant (row 0) and the
        worst vertex (row 1).
    inv_We, inv_W, inv_Wu
        ``(W, n)`` ``1/|We_k|``, ``1/|W1_k W2_k|``, ``1/|Wu_k|``.
    margins
        The disk margins (nominal and worst vertex).
    structure
        The compensator structure.
    """

    omega: FloatArray
    S: FloatArray
    T: FloatArray
    KS: FloatArray
    E: FloatArray
    inv_We: FloatArray
    inv_W: FloatArray
    inv_Wu: FloatArray
    margins: FamilyMargins
    structure: str


def _resp(sys: Any, w: FloatArray) -> NDArray[np.complex128]:
    """``(W, p, m)`` frequency response of a ``control`` LTI or of ``(A, B, C, D)``."""
    if isinstance(sys, tuple):
        A, B, C, D = sys
        if A.shape[0] == 0:
            return np.broadcast_to(D.astype(complex), (w.size, *D.shape)).copy()
        X = np.linalg.solve(1j * w[:, None, None] * np.eye(A.shape[0]) - A, B.astype(complex))
        return np.asarray(C @ X + D, dtype=complex)
    r = np.asarray(sys(1j * w))
    return r.reshape(w.size) if r.ndim == 1 else np.moveaxis(r, -1, 0)


def _siso_mag(tfs: Sequence[Any], w: FloatArray) -> FloatArray:
    return np.stack([np.abs(np.asarray(control.tf(t)(1j * w)).reshape(-1)) for t in tfs], axis=1)


def _sig(F: Any) -> FloatArray:
    out: FloatArray = np.linalg.norm(F, 2, axis=(-2, -1))
    return out


def robustness_data(
    plants: Sequence[control.StateSpace],
    compensator: Compensator,
    weights: dict[str, Sequence[Any]],
    margins: FamilyMargins,
    omega: FloatArray | None = None,
) -> RobustnessData:
    """The curves of :func:`robustness_figure`.

    Parameters
    ----------
    plants
        ``(nominal, worst vertex)`` linearizations ``y_r → q`` (``control.StateSpace``).
    compensator
        The compensator (split by input).
    weights
        Per-joint ``W1``, ``W2``, ``We``, ``Wu`` and ``M`` (SISO transfer functions).
    margins
        :class:`~scara_robust.synthesis.margins.FamilyMargins` of the same compensator.
    omega
        Frequencies [rad/s] (default 300 points, 1e-3 … 1e3 rad/s).
    """
    missing = {"W1", "W2", "We", "Wu", "M"} - set(weights)
    if missing or len(plants) != 2:
        raise RenderError(
            f"robustness_data needs (nominal, worst) plants and the weights W1, W2, We, Wu, M; "
            f"missing {sorted(missing)}, got {len(plants)} plants."
        )
    w = np.geomspace(1e-3, 1e3, 300) if omega is None else np.asarray(omega, dtype=float)
    c, n = compensator, compensator.n
    # both inputs in one solve (one factorization of jωI - A per frequency): K = [Kr Kq]
    K = _resp((c.A, np.hstack([c.B_r, c.B_q]), c.C, np.hstack([c.D_r, c.D_q])), w)
    Kr, Kq = K[:, :, : c.B_r.shape[1]], K[:, :, c.B_r.shape[1] :]
    Mw = np.zeros((w.size, n, n), complex)
    for k, m in enumerate(weights["M"]):
        Mw[:, k, k] = np.asarray(control.tf(m)(1j * w)).reshape(-1)
    eye = np.eye(n)
    rows: dict[str, list[FloatArray]] = {"S": [], "T": [], "KS": [], "E": []}
    for G in plants:
        Gw = _resp(G, w)
        S = np.linalg.inv(eye - Gw @ Kq)
        rows["S"].append(_sig(S))
        rows["T"].append(_sig(eye - S))
        rows["KS"].append(_sig(np.linalg.inv(eye - Kq @ Gw) @ Kr))
        rows["E"].append(_sig(Mw - S @ Gw @ Kr))
    W12 = _siso_mag(weights["W1"], w) * _siso_mag(weights["W2"], w)
    return RobustnessData(
        omega=w,
        S=np.array(rows["S"]),
        T=np.array(rows["T"]),
        KS=np.array(rows["KS"]),
        E=np.array(rows["E"]),
        inv_We=1.0 / _siso_mag(weights["We"], w),
        inv_W=1.0 / W12,
        inv_Wu=1.0 / _siso_mag(weights["Wu"], w),
        margins=margins,
        structure=c.structure,
    )


def _log_x(ax: Axes, w: FloatArray, log_y: bool = True) -> None:
    ax.set_xscale("log")
    axes = (ax.xaxis, ax.yaxis) if log_y else (ax.xaxis,)
    if log_y:
        ax.set_yscale("log")
    for axis in axes:
        axis.set_major_locator(LogLocator(base=10.0, numticks=8))
        axis.set_major_formatter(FuncFormatter(_decade_label))
        axis.set_minor_locator(NullLocator())
    ax.set_xlim(float(w[0]), float(w[-1]))
    ax.set_xlabel("ω [rad/s]")


def _freeze_ticks(ax: Axes) -> None:
    """The ticks the axes' locators place inside its final limits, and the major grid as one
    collection (:func:`~.figures.fix_ticks`; ``ax.grid``'s look)."""
    x, y = ax.xaxis.get_major_locator(), ax.yaxis.get_major_locator()
    fix_ticks(ax, x, y, grid=_GRID)


def _weight_panel(
    ax: Axes,
    w: FloatArray,
    curves: Sequence[tuple[str, FloatArray, str]],
    inv: FloatArray,
    what: str,
) -> None:
    _log_x(ax, w)
    for label, y, colour in curves:
        ax.plot(w, np.maximum(y[0], 1e-12), color=colour, lw=1.8, label=f"{label} (nominal)")
        ax.plot(w, np.maximum(y[1], 1e-12), color=colour, lw=0.8, ls="--", label=f"{label} (worst)")
    for k in range(inv.shape[1]):
        ax.plot(w, inv[:, k], color="k", lw=0.7, ls=":", label=what if k == 0 else None)
    finite = [np.max(y) for _, y, _ in curves if np.max(y) > 0]
    hi = max([*finite, 1.0]) * 3
    lo = max(1e-4, min([np.min(y[y > 0]) for _, y, _ in curves if np.any(y > 0)] + [1.0]) / 3)
    ax.set_ylim(lo, hi)
    _freeze_ticks(ax)
    ax.legend(fontsize=6.5, loc="best")


def _margin_lines(ax: Axes, lm: LoopMargins, style: str, tag: str) -> None:
    for dm, colour in ((lm.torque, "tab:red"), (lm.measurement, "tab:cyan")):
        alpha = 1.0 / np.maximum(dm.mu_upper, 1e-12)
        ax.plot(dm.omega, alpha, color=colour, ls=style, lw=1.6, label=f"{dm.point}, {tag}")
    lat = lm.torque.loop_at_a_time_curves
    for k in range(lat.shape[1]):
        ax.plot(
            lm.torque.omega,
            1.0 / np.maximum(lat[:, k], 1e-12),
            color=_JOINT_COLOURS[k % len(_JOINT_COLOURS)],
            ls=style,
            lw=0.6,
            label=f"joint {k + 1} alone (torque)" if tag == "worst" else None,
        )


def _margin_panel(ax: Axes, data: RobustnessData) -> None:
    m = data.margins
    _log_x(ax, m.nominal.torque.omega, log_y=False)
    _margin_lines(ax, m.nominal, "-", "nominal")
    _margin_lines(ax, m.worst, "--", "worst")
    ax.axhline(
        m.worst.torque.multiloop_lower,
        color="tab:red",
        lw=0.6,
        ls=":",
        label=f"worst multiloop α = {m.worst.torque.multiloop_lower:.3g}",
    )
    ax.set_ylim(0, 2.05)
    _freeze_ticks(ax)
    ax.set_ylabel("disk margin α(ω)")
    ax.set_title("disk margin α(ω): multiloop and per joint", y=1.0)
    ax.legend(fontsize=6, loc="lower left", ncol=2)


def _mu_panel(ax: Axes, curves: Sequence[MuCurve]) -> None:
    lo_w, hi_w = np.inf, 0.0
    for k, (label, omega, upper, lower) in enumerate(curves):
        w = np.asarray(omega, dtype=float)
        up = np.asarray(upper, dtype=float)
        if w.ndim != 1 or up.shape != w.shape or w.size < 2:
            raise RenderError(f"μ curve '{label}': omega and upper must be 1-D of one length.")
        colour = _JOINT_COLOURS[k % len(_JOINT_COLOURS)]
        ax.plot(w, up, color=colour, lw=1.6, label=f"{label}: upper")
        if lower is not None:
            low = np.asarray(lower, dtype=float)
            if low.shape != w.shape:
                raise RenderError(f"μ curve '{label}': lower must have the shape of omega.")
            ax.fill_between(w, low, up, color=colour, alpha=0.25, lw=0, label=f"{label}: bracket")
        lo_w, hi_w = min(lo_w, float(w.min())), max(hi_w, float(w.max()))
    ax.set_xscale("log")
    ax.xaxis.set_major_locator(LogLocator(base=10.0, numticks=8))
    ax.xaxis.set_major_formatter(FuncFormatter(_decade_label))
    ax.xaxis.set_minor_locator(NullLocator())
    ax.set_xlim(max(lo_w, 1e-12), hi_w)
    ax.axhline(1.0, color="k", lw=0.8, ls=":")
    ax.set_xlabel("ω [rad/s]")
    ax.set_title("μ bounds over frequency (< 1: robustly stable over the box)", y=1.0)
    _freeze_ticks(ax)  # the y limits: autoscaled to the curves
    ax.legend(fontsize=6.5, loc="best")


def robustness_figure(
    data: RobustnessData,
    *,
    mu_curves: Sequence[MuCurve] | None = None,
    axes: Sequence[Axes] | None = None,
    settings: RobustnessFigureSettings = RobustnessFigureSettings(),
) -> Figure:
    """Draw :class:`RobustnessData` (and the μ curves, if given).

    Parameters
    ----------
    data
        What to draw (:func:`robustness_data`).
    mu_curves
        Optional ``(label, omega, upper, lower)`` μ bounds over frequency; a fifth panel.
    axes
        4 axes (5 with ``mu_curves``) of one figure to draw into; default a new figure.
    settings
        Resolution and panel size.

    Raises
    ------
    RenderError
        Wrong number of axes, or malformed μ curves.
    """
    n_panels = 4 + (1 if mu_curves else 0)
    if axes is None:
        cols = settings.n_cols
        rows = math.ceil(n_panels / cols)
        pw, ph = settings.panel_size_in
        height = ph * rows + 0.6
        fig = new_figure((pw * cols, height), settings.dpi)
        panels = panel_grid(
            fig, n_panels, cols, margins=(0.08, 0.98, 0.5 / height, 1 - 0.6 / height)
        )
    else:
        fig, panels = axes_figure(axes, n_panels, "robustness_figure"), list(axes)
    w = data.omega
    _weight_panel(
        panels[0],
        w,
        [("σ̄(S)", data.S, "tab:blue"), ("σ̄(M − T)", data.E, "tab:orange")],
        data.inv_We,
        "1/|We_k|",
    )
    panels[0].set_title("sensitivity and tracking error vs 1/|We|", y=1.0)
    _weight_panel(panels[1], w, [("σ̄(T)", data.T, "tab:green")], data.inv_W, "1/|W1_k W2_k|")
    panels[1].set_title("complementary sensitivity vs the cover 1/|W1 W2|", y=1.0)
    _weight_panel(panels[2], w, [("σ̄(K S)", data.KS, "tab:purple")], data.inv_Wu, "1/|Wu_k|")
    panels[2].set_title("r → y_r (control) vs 1/|Wu|", y=1.0)
    _margin_panel(panels[3], data)
    if mu_curves:
        _mu_panel(panels[4], mu_curves)
    if axes is None:
        fig.suptitle(
            f"Robustness of the {data.structure} compensator (nominal solid, worst dashed)"
        )
    return fig


def plot_robustness(
    data: RobustnessData,
    path: str | Path,
    *,
    mu_curves: Sequence[MuCurve] | None = None,
    dpi: int = 120,
) -> Path:
    """Draw :func:`robustness_figure` and save it to ``path`` (atomically)."""
    settings = RobustnessFigureSettings(dpi=float(dpi))
    return write_figure(
        lambda: robustness_figure(data, mu_curves=mu_curves, settings=settings), path
    )
