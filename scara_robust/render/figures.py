"""Figures as matplotlib ``Figure`` objects, and one atomic way to save them.

Plot functions of this package return a :class:`matplotlib.figure.Figure` (and accept the axes
to draw into); the caller decides where it goes: shown in a notebook, embedded in a larger
figure, or written with :func:`save_figure`. Figures are built with matplotlib's object API on
an Agg canvas (no ``pyplot`` state, no window), so they can be drawn from any thread.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..errors import RenderError
from ..io.files import atomic_write

__all__ = ["axes_figure", "new_figure", "panel_grid", "save_figure"]

#: File formats :func:`save_figure` writes (by suffix).
FORMATS = ("png", "pdf", "svg")


def new_figure(size_in: tuple[float, float], dpi: float) -> Figure:
    """A figure on its own Agg canvas, ``size_in`` (width, height) [in] at ``dpi`` [1/in]."""
    fig = Figure(figsize=size_in, dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def panel_grid(
    fig: Figure, n_panels: int, n_cols: int, *, margins: tuple[float, float, float, float]
) -> list[Axes]:
    """``n_panels`` axes on a grid of ``n_cols`` columns with fixed margins; spare cells hidden.

    Fixed margins (left, right, bottom, top as figure fractions) instead of a layout engine: the
    axes' size is known before anything is drawn (the family images are made to measure) and
    saving draws the figure once.
    """
    rows = max(1, math.ceil(n_panels / n_cols))
    left, right, bottom, top = margins
    axes = fig.subplots(
        rows,
        n_cols,
        squeeze=False,
        gridspec_kw={
            "left": left,
            "right": right,
            "bottom": bottom,
            "top": top,
            "wspace": 0.22,
            "hspace": 0.45,
        },
    ).ravel()
    for ax in axes[n_panels:]:
        ax.set_visible(False)
    return list(axes[:n_panels])


def axes_figure(axes: Sequence[Axes], n_panels: int, what: str) -> Figure:
    """The figure that holds the caller's ``axes`` (checked: ``n_panels`` axes, one figure)."""
    if len(axes) != n_panels:
        raise RenderError(f"{what} needs {n_panels} axes (one per panel), got {len(axes)}.")
    figs = {id(ax.get_figure()): ax.get_figure() for ax in axes}
    fig = next(iter(figs.values()))
    if len(figs) != 1 or not isinstance(fig, Figure):
        raise RenderError(f"the axes given to {what} must belong to one figure.")
    return fig


def save_figure(fig: Figure, path: str | Path, *, dpi: float | None = None) -> Path:
    """Write ``fig`` to ``path`` atomically (a complete file or none), format from the suffix.

    Parameters
    ----------
    fig
        The figure.
    path
        Output file, ``.png``, ``.pdf`` or ``.svg``; its folder must exist.
    dpi
        Resolution [1/in]; default: the figure's own.

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    RenderError
        Unknown suffix, or the file cannot be written.
    """
    target = Path(path)
    fmt = target.suffix.lower().lstrip(".")
    if fmt not in FORMATS:
        raise RenderError(
            f"cannot save a figure as '{target.name}': use a .png, .pdf or .svg file name."
        )
    if target.is_dir():
        raise RenderError(f"cannot save a figure to '{target}': it is a folder.")
    try:
        return atomic_write(
            target, lambda tmp: fig.savefig(tmp, format=fmt, dpi=dpi or fig.get_dpi())
        )
    except OSError as exc:
        raise RenderError(f"cannot write '{target}': {exc.strerror or exc}.") from exc
