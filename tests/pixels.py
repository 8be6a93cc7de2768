"""Looking at PNG files the way a reader does: panels (axes frames) and drawn content."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[start, end)`` of the runs of True in a 1-D mask."""
    d = np.diff(np.r_[0, mask.astype(np.int8), 0])
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))


def _run_from(row: np.ndarray, col: int) -> int:
    """Length of the run of True in ``row`` starting at ``col`` (0 if ``row[col]`` is False)."""
    off = np.flatnonzero(~row[col:])
    return int(off[0]) if off.size else row.size - col


def panel_frames(png: Path, min_px: int = 120, dark: int = 110) -> list[tuple[int, int, int, int]]:
    """Axes frames found in the image: ``(left, top, right, bottom)`` [px].

    A frame is a dark vertical line (the left spine) with two rows on it where dark horizontal
    lines of the same length, at least ``min_px`` pixels, start going right (the top and bottom
    spines) and a dark vertical line joining their right ends (the right spine). Tick marks
    and labels next to the spines do not matter.
    """
    g = np.asarray(Image.open(png).convert("L")) < dark
    frames = []
    for col in range(g.shape[1] - min_px):
        for top, bottom in runs(g[:, col]):
            if bottom - top < min_px // 3:
                continue
            lengths = {r: _run_from(g[r], col) for r in range(top, bottom)}
            spines = [r for r, n in lengths.items() if n >= min_px]
            if len(spines) < 2 or spines[-1] - spines[0] < min_px // 3:
                continue
            upper, lower = spines[0], spines[-1]
            right = col + min(lengths[upper], lengths[lower]) - 1
            if abs(lengths[upper] - lengths[lower]) > 2:
                continue
            if g[upper : lower + 1, right - 1 : right + 1].any(axis=1).mean() > 0.95:
                frames.append((col, upper, right, lower))
    # a 2-px wide spine is seen twice: keep the outer one
    keep = {f for f in frames if (f[0] - 1, f[1], f[2], f[3]) not in frames}
    return sorted(keep)


def coloured_fraction(png: Path, box: tuple[int, int, int, int], min_chroma: int = 40) -> float:
    """Share of the pixels inside ``box`` (left, top, right, bottom) that are clearly coloured."""
    rgb = np.asarray(Image.open(png).convert("RGB"), dtype=np.int16)
    left, top, right, bottom = box
    inner = rgb[top + 2 : bottom - 1, left + 2 : right - 1]
    chroma = inner.max(axis=2) - inner.min(axis=2)
    return float((chroma > min_chroma).mean())


def non_background_fraction(png: Path, box: tuple[int, int, int, int]) -> float:
    """Share of the pixels inside ``box`` that differ from white."""
    rgb = np.asarray(Image.open(png).convert("RGB"), dtype=np.int16)
    left, top, right, bottom = box
    inner = rgb[top + 2 : bottom - 1, left + 2 : right - 1]
    return float((np.abs(inner - 255).sum(axis=2) > 30).mean())
