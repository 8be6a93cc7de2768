"""Figures as matplotlib ``Figure`` objects, and one atomic way to save them.

Plot functions of this package return a :class:`matplotlib.figure.Figure` (and accept the axes
to draw into); the caller decides where it goes: shown in a notebook, embedded in a larger
figure, or written with :func:`save_figure`. Figures are built with matplotlib's object API on
an Agg canvas (no ``pyplot`` state, no window), so they can be drawn from any thread.
"""

from __future__ import annotations

import functools
import gc
import math
import struct
import threading
import zlib
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, cast

import matplotlib
import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.axis import Axis, XAxis
from matplotlib.backends.backend_agg import FigureCanvasAgg, RendererAgg, get_hinting_flag
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.font_manager import fontManager, get_font
from matplotlib.lines import Line2D
from matplotlib.markers import TICKDOWN, TICKLEFT
from matplotlib.text import Text
from matplotlib.ticker import FixedLocator, Locator, NullLocator
from matplotlib.transforms import Bbox
from numpy.typing import NDArray

from ..errors import RenderError
from ..io.files import atomic_write

__all__ = [
    "axes_figure",
    "clear_text_cache",
    "fix_ticks",
    "label_outer_x",
    "new_figure",
    "panel_grid",
    "png_bytes",
    "save_figure",
    "write_figure",
]

#: File formats :func:`save_figure` writes (by suffix).
FORMATS = ("png", "pdf", "svg")

#: Which grid positions get a tick (:func:`fix_ticks`): position in data units -> keep it.
TickFilter = Callable[[float], bool]

#: zlib level of the PNG files: 1 encodes about twice as fast as the default 6, for files a few
#: per cent larger (the figures are mostly flat colour either way).
PNG_COMPRESS_LEVEL = 1

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_INCH_M = 0.0254  # [m]


#: Most strings whose bitmap and extent :class:`_Renderer` keeps (one process, every figure).
TEXT_CACHE_SIZE = 4096

#: The ``rcParams`` that change how matplotlib's fonts lay out and render a string (those of
#: them the installed matplotlib has).
_FONT_RC = ("text.hinting_factor", "text.kerning_factor", "font.enable_last_resort")

#: What a string's bitmap depends on: the string, the font files (with their fallbacks) that
#: ``FontProperties`` resolve to, the size [pt], the resolution [1/in], FreeType's hinting
#: flags, antialiasing and the :data:`_FONT_RC` settings.
_TextKey = tuple[str, tuple[Any, ...], float, float, Any, bool, tuple[Any, ...]]


def _text_key(s: str, prop: Any, dpi: float, antialiased: bool) -> _TextKey:
    """The :data:`_TextKey` of ``s`` drawn in ``prop`` at ``dpi``."""
    fonts = tuple(fontManager._find_fonts_by_props(prop))  # paths (with face index)
    rc = cast(Mapping[str, Any], matplotlib.rcParams)  # some of the names: not every version
    settings = tuple(rc.get(name) for name in _FONT_RC)
    size = float(prop.get_size_in_points())
    return (s, fonts, size, float(dpi), get_hinting_flag(), antialiased, settings)


def _prepared_font(key: _TextKey) -> Any:
    """The FreeType font of ``key`` (matplotlib's, one per thread), cleared and sized."""
    _, fonts, size, dpi = key[:4]
    font = get_font(list(fonts))
    font.clear()
    font.set_size(size, dpi)
    return font


#: A string's rendering: its 8-bit coverage bitmap, the bitmap's offset, then the string's
#: width, height and descent [px] (``RendererAgg``'s extent, unrotated).
_TextRender = tuple[NDArray[np.uint8], float, float, float, float, float]


@functools.lru_cache(maxsize=TEXT_CACHE_SIZE)
def _text_render(key: _TextKey) -> _TextRender:
    """The :data:`_TextRender` of a string: one ``FT2Font.set_text`` (the shaping, about
    0.5 ms a string) gives both the extent a layout asks for and the bitmap drawn."""
    font = _prepared_font(key)
    font.set_text(key[0], 0.0, flags=key[4])
    w, h = font.get_width_height()
    font.draw_glyphs_to_bitmap(antialiased=key[5])
    xo, yo = (v / 64.0 for v in font.get_bitmap_offset())
    image = np.array(font.get_image(), dtype=np.uint8)  # a copy: the font's buffer is reused
    return image, xo, yo, w / 64.0, h / 64.0, font.get_descent() / 64.0


@functools.lru_cache(maxsize=64)
def _height_metrics(fonts: tuple[Any, ...], size: float, dpi: float) -> tuple[float, ...]:
    """Ascent, descent and line gap [px] of the first of ``fonts`` at ``size`` [pt] and
    ``dpi``: what ``Text._get_layout`` reads from the font's tables for every layout."""
    font: Any = get_font(list(fonts))  # (the tables' types are per table name)
    head = font.get_sfnt_table("head")
    if head is None:
        return (math.nan, math.nan, math.nan)
    scale = size * dpi / 72.0 / head["unitsPerEm"]
    for name, gap, ascent, descent in (
        ("OS/2", "sTypoLineGap", "sTypoAscender", "sTypoDescender"),
        ("hhea", "lineGap", "ascent", "descent"),
    ):
        table = font.get_sfnt_table(name)
        if table is not None:
            return table[ascent] * scale, -table[descent] * scale, table[gap] * scale
    return (math.nan, math.nan, math.nan)


def clear_text_cache() -> None:
    """Forget the strings :class:`_Renderer` has drawn or measured (a new process's state)."""
    _text_render.cache_clear()
    _height_metrics.cache_clear()


class _Renderer(RendererAgg):
    """Matplotlib's Agg renderer, drawing each plain-text string as one FreeType bitmap, kept.

    Matplotlib 3.11 renders a string glyph by glyph (a few Python calls and a transform per
    glyph: about 0.05 ms each, a millisecond for a legend entry); up to 3.10 ``draw_text``
    rasterized the string in one ``FT2Font.draw_glyphs_to_bitmap`` call and composited that
    bitmap, which is what this does (the same glyphs and kerning, placed to the whole pixel).
    The bitmaps and extents of the strings are kept for every figure of the process
    (:data:`TEXT_CACHE_SIZE`; tick labels, axis labels and legends repeat from panel to panel
    and figure to figure), keyed by what they depend on (:data:`_TextKey`). Mathtext and TeX go
    through matplotlib's own paths.
    """

    def draw_text(  # type: ignore[override]
        self,
        gc: Any,
        x: float,
        y: float,
        s: str,
        prop: Any,
        angle: float,
        ismath: bool | str = False,
        mtext: Any = None,
    ) -> None:
        """Draw the string ``s`` at ``(x, y)`` [px] (see ``RendererAgg.draw_text``)."""
        if ismath:
            super().draw_text(gc, x, y, s, prop, angle, ismath, mtext)
            return
        key = _text_key(s, prop, self.dpi, bool(gc.get_antialiased()))
        image, xo, yo, _, _, descent = _text_render(key)  # rotated below, in raster space
        xd, yd = descent * math.sin(math.radians(angle)), descent * math.cos(math.radians(angle))
        self._renderer.draw_text_image(  # type: ignore[attr-defined]
            image, round(x + xo + xd), round(y + yo + yd) + 1, angle, gc
        )

    def get_text_width_height_descent(
        self, s: str, prop: Any, ismath: bool | str
    ) -> tuple[float, float, float]:
        """Width, height and descent [px] of ``s`` (see ``RendererAgg``)."""
        if ismath:
            return super().get_text_width_height_descent(s, prop, ismath)  # type: ignore[arg-type]
        return _text_render(_text_key(s, prop, self.dpi, True))[3:]

    def _get_font_height_metrics(self, prop: Any) -> tuple[float | None, ...]:
        """Ascent, descent and line gap [px] of the font of ``prop`` (``Text._get_layout``
        asks a renderer for them, else reads the font's tables itself at every layout); None
        where the font has neither an OS/2 nor an hhea table (matplotlib then measures)."""
        fonts = tuple(fontManager._find_fonts_by_props(prop))
        metrics = _height_metrics(fonts, float(prop.get_size_in_points()), float(self.dpi))
        return (None, None, None) if math.isnan(metrics[0]) else metrics


class _Canvas(FigureCanvasAgg):
    """An Agg canvas whose renderer is :class:`_Renderer`."""

    def get_renderer(self) -> RendererAgg:
        """The renderer for the figure's current size and resolution (kept while they hold)."""
        w, h = self.get_width_height(physical=True)
        key = (w, h, self.figure.dpi)
        if self._lastKey != key:  # type: ignore[has-type]
            self.renderer = _Renderer(w, h, self.figure.dpi)
            self._lastKey = key
        return self.renderer


def new_figure(size_in: tuple[float, float], dpi: float) -> Figure:
    """A figure on its own Agg canvas, ``size_in`` (width, height) [in] at ``dpi`` [1/in]."""
    fig = Figure(figsize=size_in, dpi=dpi)
    _Canvas(fig)
    return fig


def panel_grid(
    fig: Figure,
    n_panels: int,
    n_cols: int,
    *,
    margins: tuple[float, float, float, float],
    hspace: float = 0.45,
) -> list[Axes]:
    """``n_panels`` axes on a grid of ``n_cols`` columns with fixed margins, row by row.

    Fixed margins (left, right, bottom, top as figure fractions) instead of a layout engine: the
    axes' size is known before anything is drawn (the family images are made to measure) and
    saving draws the figure once. Only the cells that hold a panel get axes (an axes costs its
    ticks even when hidden). ``hspace`` is the gap between rows, a fraction of a panel's height.
    """
    rows = max(1, math.ceil(n_panels / n_cols))
    left, right, bottom, top = margins
    grid = fig.add_gridspec(
        rows,
        n_cols,
        left=left,
        right=right,
        bottom=bottom,
        top=top,
        wspace=0.22,
        hspace=hspace,
    )
    return [fig.add_subplot(grid[i // n_cols, i % n_cols]) for i in range(n_panels)]


def label_outer_x(panels: Sequence[Axes], n_cols: int, label: str) -> None:
    """The x ticks, their labels and the x label ``label`` only under the lowest panel of each
    column.

    For panels of :func:`panel_grid` that share one abscissa range (the same time or frequency
    axis); call it once they are drawn (after :func:`fix_ticks`). The other panels keep their
    grid lines and lose the x ticks (a handful of artists each) and their labels (a text layout
    each).
    """
    for i, ax in enumerate(panels):
        if i + n_cols < len(panels):
            _unfreeze(ax.xaxis)
            ax.xaxis.set_major_locator(NullLocator())
            ax.xaxis.set_minor_locator(NullLocator())
        else:
            ax.set_xlabel(label)


#: The tick parameters of a fresh axis (rcParams defaults): the only ones :class:`_FrozenTicks`
#: draws as matplotlib would.
_PLAIN_TICKS = {
    "gridOn": False,
    "tick1On": True,
    "tick2On": False,
    "label1On": True,
    "label2On": False,
}


class _FrozenTicks(Artist):
    """The major ticks of one axis at fixed positions, drawn as matplotlib's ``Tick`` objects
    would draw them: the marks as one ``Line2D`` of tick markers, the labels as ``Text``.

    A matplotlib tick is five artists (two marks, a grid line, two labels) made for each
    position when the figure is drawn, about a millisecond each; here the axis keeps no tick
    (``NullLocator``) and this artist draws the marks and labels (the axis's current major
    formatter, called as the axis calls it). The axis still places its label and offset text:
    its ``_get_ticklabel_bboxes`` reports the boxes of these labels.
    """

    def __init__(self, axis: Axis, positions: Sequence[float]) -> None:
        super().__init__()
        ax, x = axis.axes, isinstance(axis, XAxis)
        name = "xtick" if x else "ytick"
        rc = cast(Mapping[str, Any], matplotlib.rcParams)
        size, width, color = (
            rc[f"{name}.major.size"],
            rc[f"{name}.major.width"],
            rc[f"{name}.color"],
        )
        labelcolor = rc[f"{name}.labelcolor"]
        pad = rc[f"{name}.major.pad"] + size  # [pt]: the mark points out
        self._axis, self._positions = axis, list(positions)
        zeros = [0.0] * len(self._positions)
        self._marks = Line2D(
            self._positions if x else zeros,
            zeros if x else self._positions,
            color=color,
            linestyle="none",
            marker=cast(Any, TICKDOWN if x else TICKLEFT),  # (ints: not in the stubs' list)
            markeredgecolor=color,
            markersize=size,
            markeredgewidth=width,
            transform=ax.get_xaxis_transform("tick1") if x else ax.get_yaxis_transform("tick1"),
        )
        trans, va, ha = (
            ax.get_xaxis_text1_transform(pad) if x else ax.get_yaxis_text1_transform(pad)
        )
        self._labels = [
            Text(
                v if x else 0.0,
                0.0 if x else v,
                fontsize=rc[f"{name}.labelsize"],
                color=color if labelcolor == "inherit" else labelcolor,
                verticalalignment=va,
                horizontalalignment=ha,
                transform=trans,
            )
            for v in self._positions
        ]
        for artist in (self._marks, *self._labels):
            artist.set_figure(cast(Figure, ax.get_figure(root=False)))
        self.set_zorder(self._marks.get_zorder() + 0.01)  # matplotlib's major ticks
        cast(Any, axis)._get_ticklabel_bboxes = self._label_boxes  # the axis's own, replaced

    def _formatted(self) -> list[Text]:
        """The labels with the text of the axis's major formatter for the positions."""
        for label, text in zip(
            self._labels,
            self._axis.get_major_formatter().format_ticks(self._positions),
            strict=True,
        ):
            label.set_text(text)
        return self._labels

    def _label_boxes(self, ticks: object, renderer: Any = None) -> tuple[list[Bbox], list[Bbox]]:
        """Display boxes of the labels, as ``Axis._get_ticklabel_bboxes`` reports its ticks'."""
        boxes = [t.get_window_extent(renderer) for t in self._formatted() if t.get_text()]
        return boxes, []

    def get_window_extent(self, renderer: Any = None) -> Bbox:
        """The box of the marks and labels [px]."""
        boxes = [self._marks.get_window_extent(renderer), *self._label_boxes(None, renderer)[0]]
        return Bbox.union(boxes)

    def draw(self, renderer: Any) -> None:
        """Draw the marks, then the labels."""
        if not self.get_visible():
            return
        self._marks.draw(renderer)
        for label in self._formatted():
            label.draw(renderer)
        self.stale = False

    def detach(self) -> None:
        """Remove this artist and give the axis back its own tick label boxes."""
        del cast(Any, self._axis)._get_ticklabel_bboxes
        self.remove()

    def belongs_to(self, axis: Axis) -> bool:
        """Whether these are the ticks of ``axis``."""
        return self._axis is axis


def _freeze(axis: Axis, positions: list[float]) -> None:
    """Ticks at ``positions`` on ``axis``: a :class:`_FrozenTicks` where the axis has the plain
    ticks of a fresh axis (pointing out) on a figure of :func:`new_figure`, else matplotlib's
    own at a ``FixedLocator`` (the caller's axes keep answering ``set_xticks``, ``tick_params``
    and ``get_xticks`` as matplotlib's do)."""
    _unfreeze(axis)
    name = "xtick" if isinstance(axis, XAxis) else "ytick"
    rc = cast(Mapping[str, Any], matplotlib.rcParams)
    ours = isinstance(getattr(axis.axes.get_figure(), "canvas", None), _Canvas)
    plain = (
        ours and cast(Any, axis)._major_tick_kw == _PLAIN_TICKS and rc[f"{name}.direction"] == "out"
    )
    if not plain or not positions:
        axis.set_major_locator(FixedLocator(positions))
        return
    axis.set_major_locator(NullLocator())
    axis.axes.add_artist(_FrozenTicks(axis, positions))


def _unfreeze(axis: Axis) -> None:
    """Drop the :class:`_FrozenTicks` of ``axis``, if any."""
    for artist in axis.axes.get_children():
        if isinstance(artist, _FrozenTicks) and artist.belongs_to(axis):
            artist.detach()


def fix_ticks(
    ax: Axes,
    x: Locator,
    y: Locator,
    *,
    grid: Mapping[str, Any] | None = None,
    keep: tuple[TickFilter | None, TickFilter | None] = (None, None),
) -> None:
    """Freeze the major ticks of ``ax`` at what ``x`` and ``y`` place inside its current limits.

    A locator also returns ticks just outside the view, and the axis builds a tick (five
    artists, about a millisecond) for each of them before dropping them; fixed in-view
    positions skip that. On the package's own figures (:func:`new_figure`) an axis with the
    default tick parameters has its ticks drawn by one :class:`_FrozenTicks` artist (the same
    pixels, no tick objects; its major formatter still makes the labels when the figure is
    drawn; the axis itself has a ``NullLocator``). Axes the caller gave get matplotlib's own
    ticks at a ``FixedLocator``. For axes whose limits are final (the family images are made
    for them).

    Parameters
    ----------
    ax
        The axes, scales and limits set.
    x, y
        Where the grid lines of each axis go (and its ticks, see ``keep``).
    grid
        Draw grid lines at those positions, as one ``LineCollection`` with these properties
        (``linewidths``, ``colors``, ``alpha``, ...) instead of a line artist per tick.
    keep
        Per axis, which of the positions also get a tick and its label (default: all); e.g.
        every other decade labelled while every decade has its grid line.
    """
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    segments: list[list[tuple[float, float]]] = []
    for axis, locator, (lo, hi), chosen in zip(
        (ax.xaxis, ax.yaxis), (x, y), ((x0, x1), (y0, y1)), keep, strict=True
    ):
        lo, hi = sorted((float(lo), float(hi)))
        slack = 1e-9 * (hi - lo)
        values = np.asarray(locator.tick_values(lo, hi), dtype=float)
        inside = values[(values >= lo - slack) & (values <= hi + slack)].tolist()
        _freeze(axis, [v for v in inside if chosen is None or chosen(v)])
        if axis is ax.xaxis:
            segments += [[(v, y0), (v, y1)] for v in inside]
        else:
            segments += [[(x0, v), (x1, v)] for v in inside]
    if grid is not None:
        lines = LineCollection(segments, zorder=1.5, **grid)  # where ax.grid would draw
        ax.add_collection(lines, autolim=False)


def axes_figure(axes: Sequence[Axes], n_panels: int, what: str) -> Figure:
    """The figure that holds the caller's ``axes`` (checked: ``n_panels`` axes, one figure)."""
    if len(axes) != n_panels:
        raise RenderError(f"{what} needs {n_panels} axes (one per panel), got {len(axes)}.")
    figs = {id(ax.get_figure()): ax.get_figure() for ax in axes}
    fig = next(iter(figs.values()))
    if len(figs) != 1 or not isinstance(fig, Figure):
        raise RenderError(f"the axes given to {what} must belong to one figure.")
    return fig


def _canvas_is_the_file(fig: Figure) -> bool:
    """Whether the figure's Agg canvas is what ``savefig`` would write: an Agg canvas and the
    default ``savefig.*`` settings (figure colours, not transparent, the whole figure)."""
    rc = matplotlib.rcParams
    return (
        isinstance(fig.canvas, FigureCanvasAgg)
        and rc["savefig.facecolor"] == "auto"
        and rc["savefig.edgecolor"] == "auto"
        and not rc["savefig.transparent"]
        and rc["savefig.bbox"] in (None, "standard")
    )


def _png_chunk(kind: bytes, data: bytes) -> bytes:
    """One PNG chunk: length, type, data, CRC-32 of type and data."""
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def png_bytes(pixels: NDArray[np.uint8], dpi: float) -> bytes:
    """The PNG file of ``(H, W, 3 or 4)`` 8-bit RGB(A) ``pixels`` at ``dpi`` [1/in].

    Every row has the PNG "up" filter (the difference to the row above, which is zero across
    the flat areas of a figure) and the stream is deflated by :mod:`zlib` at level
    :data:`PNG_COMPRESS_LEVEL`. Pillow always chooses the filter of each row by trying all five,
    which costs more than the compression itself for a figure; the file is a standard PNG either
    way (any reader decodes the same pixels).
    """
    rgb = np.asarray(pixels, dtype=np.uint8)  # may be a view (RGB of an RGBA buffer)
    if rgb.ndim != 3 or rgb.shape[2] not in (3, 4) or 0 in rgb.shape:
        raise RenderError(f"PNG pixels must be (H, W, 3 or 4) 8-bit, got {rgb.shape}.")
    height, width, channels = rgb.shape
    if not rgb.flags.c_contiguous:  # e.g. the RGB of an RGBA buffer: copied channel by channel
        dense = np.empty(rgb.shape, dtype=np.uint8)  # (numpy's copy of the whole view loops
        for c in range(channels):  # over 3 bytes at a time, some five times slower)
            dense[..., c] = rgb[..., c]
        rgb = dense
    rows = rgb.reshape(height, width * channels)
    filtered = np.empty((height, width * channels + 1), dtype=np.uint8)
    filtered[:, 0] = 2  # filter type "up"
    filtered[0, 1:] = rows[0]  # the row above the first is zero
    np.subtract(rows[1:], rows[:-1], out=filtered[1:, 1:])  # modulo 256, as PNG wants
    colour_type = 2 if channels == 3 else 6
    per_metre = round(dpi / _INCH_M)
    return b"".join(
        (
            _PNG_SIGNATURE,
            _png_chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, colour_type, 0, 0, 0)),
            _png_chunk(b"pHYs", struct.pack(">IIB", per_metre, per_metre, 1)),
            _png_chunk(b"IDAT", zlib.compress(filtered.data, PNG_COMPRESS_LEVEL)),
            _png_chunk(b"IEND", b""),
        )
    )


def _write_png(canvas: FigureCanvasAgg, path: Path) -> None:
    """Draw ``canvas`` once and write it as a PNG (what ``savefig`` writes, faster).

    An opaque picture is written as RGB (a quarter less to filter and compress than RGBA), with
    the figure's resolution recorded (:func:`png_bytes`).
    """
    canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba())  # (H, W, 4) uint8: RGBA
    pixels = rgba[..., :3] if int(rgba[..., 3].min()) == 255 else rgba
    path.write_bytes(png_bytes(pixels, float(canvas.figure.get_dpi())))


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
    resolution = float(dpi or fig.get_dpi())
    extra: dict[str, Any] = {}
    if fmt == "png":
        extra["pil_kwargs"] = {"compress_level": PNG_COMPRESS_LEVEL}

    def write(tmp: Path) -> None:
        if fmt == "png" and resolution == fig.get_dpi() and _canvas_is_the_file(fig):
            _write_png(fig.canvas, tmp)  # type: ignore[arg-type]
        else:
            fig.savefig(tmp, format=fmt, dpi=resolution, **extra)

    try:
        return atomic_write(target, write)
    except OSError as exc:
        raise RenderError(f"cannot write '{target}': {exc.strerror or exc}.") from exc


class _CollectorPause:
    """Python's cyclic garbage collector off while figures are built and saved, on again (and
    the youngest generation collected) when the last of them is done.

    A figure is some 10,000 small objects in reference cycles (artists, transforms, their
    dictionaries), alive while it is drawn: the collector's young-generation passes would move
    them to the oldest generation, and every few figures that triggers a full collection of
    everything the process holds (0.1 to 0.3 s in ``reproduce``). With the collector paused they
    stay young and, once the figure is dropped, one young-generation pass frees them. Counted,
    so that figures drawn at once in several threads resume it once; a collector the caller had
    turned off stays off.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._active = 0
        self._resume = False

    def __enter__(self) -> None:
        with self._lock:
            if self._active == 0:
                self._resume = gc.isenabled()
                gc.disable()
            self._active += 1

    def __exit__(self, *exc: object) -> None:
        with self._lock:
            self._active -= 1
            if self._active == 0 and self._resume:
                gc.enable()
                gc.collect(0)


_COLLECTOR_PAUSE = _CollectorPause()


def write_figure(build: Callable[[], Figure], path: str | Path) -> Path:
    """Build a figure with ``build()`` and :func:`save_figure` it to ``path``, with the garbage
    collector paused meanwhile (see :class:`_CollectorPause`); the figure is not kept.

    Parameters
    ----------
    build
        Makes the figure (at the resolution it is saved at).
    path
        Output file, as for :func:`save_figure`.

    Returns
    -------
    pathlib.Path
        The file written.
    """
    with _COLLECTOR_PAUSE:
        return save_figure(build(), path)  # the figure is garbage once this returns
