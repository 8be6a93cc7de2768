"""The figure code of scara-robust 0.1 (one ``LineCollection`` per panel, constrained layout),
kept unchanged as the baseline of ``bench_figures.py``. Not part of the package."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D


def joint_family_png(result: Any, ym: np.ndarray, path: Path, title: str) -> None:
    V, _, n = result.q.shape
    cols = 2 if n > 1 else 1
    rows = math.ceil(n / cols)
    fig = Figure(figsize=(6.0 * cols, 3.2 * rows), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    masses = np.asarray(result.payload_mass, dtype=float)
    lo, hi = float(masses.min()), float(masses.max())
    colormap = matplotlib.colormaps["viridis"]
    t = result.t
    for j in range(n):
        ax = axes[j]
        segments, colors = [], []
        for i in range(V):
            q = result.q[i, :, j]
            frac = 0.5 if hi == lo else (masses[i] - lo) / (hi - lo)
            segments.append(np.column_stack([t, q]))
            colors.append(colormap(frac))
        ax.add_collection(LineCollection(segments, colors=colors, linewidths=0.4, alpha=0.7))
        ax.autoscale_view()
        ax.plot(t, ym[:, j], color="black", ls="--", lw=1.2)
        ax.set_title(f"joint {j + 1}", fontsize=10)
        ax.set_xlabel("time [s]")
        ax.set_ylabel(f"q{j + 1}")
        ax.grid(True, lw=0.3, alpha=0.5)
        ax.set_xlim(float(t[0]), float(t[-1]))
    handles = [
        Line2D([], [], color=colormap(0.0), lw=1.0, label=f"vertex, payload {lo:.3g} kg"),
        Line2D([], [], color=colormap(1.0), lw=1.0, label=f"vertex, payload {hi:.3g} kg"),
        Line2D([], [], color="black", ls="--", lw=1.2, label="M r (reference model)"),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=8)
    fig.suptitle(f"{title} ({V} vertices)", fontsize=11)
    fig.savefig(path, format="png", dpi=120)


def cover_png(data: Any, path: Path) -> None:
    n = data.bound.shape[1]
    fig = Figure(figsize=(11, 2.6 * (n + 1) / 2 + 1.5), layout="constrained")
    axes: list[Any] = list(fig.subplots((n + 2) // 2, 2, squeeze=False).ravel())
    w = data.omega
    for k in range(n):
        ax = axes[k]
        ax.set_xscale("log")
        ax.set_yscale("log")
        curves = np.stack(
            [np.broadcast_to(w, data.error_diag[:, :, k].shape), data.error_diag[:, :, k]], axis=-1
        )
        curves = np.where(curves > 0, curves, np.nan)
        ax.add_collection(LineCollection(list(curves), colors="0.75", linewidths=0.5, zorder=1))
        ax.loglog([], [], color="0.75", lw=0.8, label=r"$|E_{i,kk}|$ (members)")
        ax.loglog(data.optimum_omega, data.optimum[:, k], ".", ms=3, color="tab:blue", zorder=3)
        ax.loglog(w, data.bound[:, k], color="tab:red", lw=2, label=r"fitted $|W_1 W_2|$")
        if data.paper is not None:
            ax.loglog(w, data.paper[:, k], "--", color="k", lw=1, label=r"paper $|W_1 W_2|$")
        ax.set_title(f"joint {k + 1}")
        ax.set_xlabel("ω [rad/s]")
        ax.grid(True, which="both", alpha=0.3)
        positive = data.error_diag[..., k][data.error_diag[..., k] > 0]
        ax.set_ylim(max(float(positive.min()), 1e-6) / 2, float(data.bound[:, k].max()) * 2)
        if k == 0:
            ax.legend(fontsize=7, loc="lower right")
    ax = axes[n]
    ax.semilogx(w, data.max_ratio, color="tab:green")
    ax.axhline(1.0, color="k", lw=0.8, ls=":")
    ax.set_title(r"$\max_i\ \bar\sigma(W_2^{-1} E_i W_1^{-1})$  (≤ 1: covered)")
    ax.set_xlabel("ω [rad/s]")
    ax.set_ylim(0, max(1.1, float(np.nanmax(data.max_ratio)) * 1.05))
    ax.grid(True, which="both", alpha=0.3)
    for ax in axes[n + 1 :]:
        ax.set_visible(False)
    fig.suptitle("Uncertainty cover")
    fig.savefig(path, dpi=120)
