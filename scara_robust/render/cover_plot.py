"""``cover.png``: the uncertainty cover per joint (plotting only; the data come from
:func:`scara_robust.cover.cover_response`).

One panel per joint: every member's relative-error magnitude ``|E_i,kk(jω)|`` (thin grey), the
per-frequency optimum ``w1,kk w2,kk`` (dots), the fitted bound ``|W1,kk W2,kk|`` (thick) and the
paper's printed weights (dashed), plus a last panel with ``max_i σ̄(W2⁻¹ E_i W1⁻¹)`` (≤ 1 means
covered). matplotlib is used with the Agg backend and never opens a window.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import control
import numpy as np

from ..cover.core import CoverResponse, CoverResult, cover_response
from ..errors import RenderError
from ..lti.tf import TFCoeffs

__all__ = ["plot_cover", "plot_cover_response"]


def plot_cover(
    cover: CoverResult,
    G0: control.StateSpace,
    family: Sequence[control.StateSpace],
    path: str | Path,
    *,
    reference_w1: Sequence[TFCoeffs] | None = None,
    reference_w2: Sequence[TFCoeffs] | None = None,
    omega: np.ndarray | None = None,
    dpi: int = 120,
) -> Path:
    """Compute the cover's response on ``family`` and write ``cover.png`` to ``path``.

    Parameters
    ----------
    cover : CoverResult
        The fitted cover.
    G0 : control.StateSpace
        Nominal plant.
    family : sequence of control.StateSpace
        The members to draw (usually the grid vertices).
    path : str or pathlib.Path
        Output file (PNG).
    reference_w1, reference_w2 : sequence of (num, den), optional
        Reference weights whose ``|W1,kk W2,kk|`` is drawn too (e.g. the paper's printed ones).
    omega : array_like, optional
        Frequencies [rad/s]; default 300 points over 1e-3 .. 1e3.
    dpi : int, optional
        Resolution of the PNG.

    Returns
    -------
    pathlib.Path
        The file written.
    """
    data = cover_response(
        cover, G0, family, omega, reference_w1=reference_w1, reference_w2=reference_w2
    )
    return plot_cover_response(data, path, dpi=dpi)


def plot_cover_response(data: CoverResponse, path: str | Path, *, dpi: int = 120) -> Path:
    """Draw a :class:`~scara_robust.cover.CoverResponse` into a PNG file."""
    try:
        import matplotlib

        matplotlib.use("Agg", force=False)
        from matplotlib.collections import LineCollection
        from matplotlib.figure import Figure
    except ImportError as exc:  # matplotlib is a dependency; keep the message useful anyway
        raise RenderError(
            "cover.png needs matplotlib; install it with `pip install matplotlib`"
        ) from exc
    out = Path(path)
    n = data.bound.shape[1]
    fig = Figure(figsize=(11, 2.6 * (n + 1) / 2 + 1.5), layout="constrained")
    ncols = 2
    nrows = (n + 1 + ncols - 1) // ncols
    axes: list[Any] = list(fig.subplots(nrows, ncols, squeeze=False).ravel())
    w = data.omega
    for k in range(n):
        ax = axes[k]
        # one LineCollection for all members: hundreds of separate lines are slow to draw
        ax.set_xscale("log")
        ax.set_yscale("log")
        curves = np.stack(
            [np.broadcast_to(w, data.error_diag[:, :, k].shape), data.error_diag[:, :, k]], axis=-1
        )
        curves = np.where(curves > 0, curves, np.nan)
        ax.add_collection(LineCollection(list(curves), colors="0.75", linewidths=0.5, zorder=1))
        ax.loglog([], [], color="0.75", lw=0.8, label=r"$|E_{i,kk}|$ (members)")
        ax.loglog(
            data.optimum_omega,
            data.optimum[:, k],
            ".",
            ms=3,
            color="tab:blue",
            label="per-frequency optimum",
            zorder=3,
        )
        ax.loglog(w, data.bound[:, k], color="tab:red", lw=2, label=r"fitted $|W_1 W_2|$", zorder=4)
        if data.paper is not None:
            ax.loglog(
                w, data.paper[:, k], "--", color="k", lw=1, label=r"paper $|W_1 W_2|$", zorder=2
            )
        ax.set_title(f"joint {k + 1}")
        ax.set_xlabel("ω [rad/s]")
        ax.grid(True, which="both", alpha=0.3)
        positive = data.error_diag[..., k][data.error_diag[..., k] > 0]
        lo = max(float(positive.min()) if positive.size else 1e-6, 1e-6)
        hi = max(float(data.bound[:, k].max()), float(positive.max()) if positive.size else 1.0)
        ax.set_ylim(lo / 2, hi * 2)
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
    fig.suptitle(
        "Uncertainty cover: diagonal relative errors of the family and fitted bound "
        "(the bound also covers the coupling terms)"
    )
    try:
        fig.savefig(out, dpi=dpi)
    except OSError as exc:
        raise RenderError(f"cannot write {out}: {exc}") from exc
    return out
