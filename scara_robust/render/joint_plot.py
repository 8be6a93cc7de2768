"""Figures of a simulated family: the paper's figures 3 and 4.

One panel per joint, one thin curve per vertex (coloured by payload mass), the reference-model
output ``M r`` dashed. Diverged vertices are drawn in red up to their divergence time only and
counted in the title, so that no NaN is plotted silently. Computing and plotting are separate:
:func:`scara_robust.simulate.simulate_grid` computes, this module only draws.

Matplotlib's object API is used (no ``pyplot`` state), so figures can be drawn from threads.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from ..errors import RenderError
from ..io.files import atomic_write

if TYPE_CHECKING:
    from ..sim.core import SimulationResult

__all__ = ["plot_joint_family"]

_TITLES = {
    "without": "computed torque without compensator",
    "prefilter": "with the prefilter compensator",
    "two-dof": "with the two-dof compensator",
}


def plot_joint_family(
    result: SimulationResult,
    y_model: ArrayLike,
    path: str | Path,
    *,
    title: str | None = None,
    dpi: int = 120,
    linewidth: float = 0.4,
    cmap: str = "viridis",
) -> Path:
    """Draw every vertex's joint trajectories and ``M r`` into a PNG file (written atomically).

    Parameters
    ----------
    result
        A simulated family.
    y_model
        ``(T, n)`` reference-model output at ``result.t``.
    path
        Output PNG file.
    title
        Figure title (default: the family's structure).
    dpi, linewidth, cmap
        Resolution, width of the vertex curves [pt], colour map over the payload mass.

    Returns
    -------
    Path
        The file written.
    """
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.lines import Line2D
    except ImportError as exc:  # pragma: no cover - matplotlib is a dependency
        raise RenderError("matplotlib is needed for figures: pip install matplotlib") from exc
    ym = np.asarray(y_model, dtype=float)
    V, T, n = result.q.shape
    if ym.shape != (T, n):
        raise RenderError(f"y_model has shape {ym.shape}, expected {(T, n)}.")
    cols = 2 if n > 1 else 1
    rows = math.ceil(n / cols)
    fig = Figure(figsize=(6.0 * cols, 3.2 * rows), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    masses = np.asarray(result.payload_mass, dtype=float)
    finite = np.isfinite(masses)
    lo = float(masses[finite].min()) if finite.any() else 0.0
    hi = float(masses[finite].max()) if finite.any() else 1.0
    import matplotlib
    from matplotlib.collections import LineCollection

    colormap = matplotlib.colormaps[cmap]
    t = result.t
    for j in range(n):
        ax = axes[j]
        # one LineCollection per panel: hundreds of separate lines are slow to draw
        segments, colors = [], []
        for i in range(V):
            q = result.q[i, :, j]
            if result.diverged[i]:
                ok = np.isfinite(q)
                ax.plot(t[ok], q[ok], color="tab:red", lw=linewidth, alpha=0.9)
                continue
            frac = 0.5 if hi == lo or not finite[i] else (masses[i] - lo) / (hi - lo)
            segments.append(np.column_stack([t, q]))
            colors.append(colormap(frac))
        if segments:
            ax.add_collection(
                LineCollection(segments, colors=colors, linewidths=linewidth, alpha=0.7)
            )
            ax.autoscale_view()
        ax.plot(t, ym[:, j], color="black", ls="--", lw=1.2)
        unit = "m" if result.joint_types[j] == "prismatic" else "rad"
        name = result.joint_names[j]
        label = f"joint {j + 1}" + ("" if name == f"joint{j + 1}" else f" ({name})")
        ax.set_title(label, fontsize=10)
        ax.set_xlabel("time [s]")
        ax.set_ylabel(f"q{j + 1} [{unit}]")
        ax.grid(True, lw=0.3, alpha=0.5)
        ax.set_xlim(float(t[0]), float(t[-1]))
    for ax in axes[n:]:
        ax.set_visible(False)
    handles = [
        Line2D([], [], color=colormap(0.0), lw=1.0, label=f"vertex, payload {lo:.3g} kg"),
        Line2D([], [], color=colormap(1.0), lw=1.0, label=f"vertex, payload {hi:.3g} kg"),
        Line2D([], [], color="black", ls="--", lw=1.2, label="M r (reference model)"),
    ]
    if result.n_diverged:
        handles.append(Line2D([], [], color="tab:red", lw=1.0, label="diverged (until divergence)"))
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=8)
    head = title or _TITLES.get(result.structure, result.structure)
    sub = f"{V} vertices"
    if result.n_diverged:
        sub += f", {result.n_diverged} diverged"
    fig.suptitle(f"{head} ({sub})", fontsize=11)
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write(target, lambda tmp: fig.savefig(tmp, format="png", dpi=dpi))
