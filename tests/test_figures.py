"""Figures: the family raster against a brute-force reference, the joint and cover figures as
``Figure`` objects and as PNG files looked at pixel by pixel, and atomic saving."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.image import AxesImage
from matplotlib.ticker import FixedLocator, FuncFormatter, MaxNLocator, NullLocator

from scara_robust.cover import CoverResponse
from scara_robust.errors import DesignFileError, RenderError
from scara_robust.render import raster
from scara_robust.render.cover_plot import cover_figure, plot_cover_response
from scara_robust.render.figures import fix_ticks, label_outer_x, new_figure, png_bytes, save_figure
from scara_robust.render.joint_plot import (
    JointFigureSettings,
    joint_family_figure,
    plot_joint_family,
)
from scara_robust.render.raster import (
    FamilyStyle,
    column_extents,
    extents_image,
    extents_rgba8,
    family_image,
)
from scara_robust.sim.core import SimulationResult

from .pixels import coloured_fraction, non_background_fraction, panel_frames


def brute_extents(u: np.ndarray, y: np.ndarray, n_columns: int) -> tuple[np.ndarray, np.ndarray]:
    """Min/max of the polyline in each column by sampling it 200 times per column."""
    fine = np.linspace(0.0, 1.0, 200 * n_columns + 1)
    inside = (fine >= u[0]) & (fine <= u[-1])
    lo = np.full((y.shape[0], n_columns), np.nan)
    hi = np.full((y.shape[0], n_columns), np.nan)
    for v in range(y.shape[0]):
        vals = np.interp(fine, u, y[v])
        vals[~inside] = np.nan
        col = np.minimum((fine * n_columns).astype(int), n_columns - 1)
        for c in range(n_columns):
            sel = vals[(col == c) | (np.arange(fine.size) == 200 * (c + 1))]
            if np.isfinite(sel).any():
                lo[v, c], hi[v, c] = np.nanmin(sel), np.nanmax(sel)
    return lo, hi


@pytest.mark.parametrize("n_samples", [7, 50, 2000])
def test_column_extents_match_the_polyline(n_samples):
    rng = np.random.default_rng(n_samples)
    u = np.sort(np.r_[0.0, rng.uniform(0.0, 1.0, n_samples - 2), 1.0])
    y = rng.normal(size=(3, n_samples)).cumsum(axis=1)
    lo, hi = column_extents(u, y, 40)
    ref_lo, ref_hi = brute_extents(u, y, 40)
    # the brute force samples the polyline finely; the exact extents can only be wider by the
    # sampling step of the reference
    step = np.abs(np.diff(y, axis=1)).max() / 200 * n_samples
    np.testing.assert_allclose(lo, ref_lo, atol=step + 1e-12)
    np.testing.assert_allclose(hi, ref_hi, atol=step + 1e-12)
    assert np.all(lo <= ref_lo + 1e-12) and np.all(hi >= ref_hi - 1e-12)


def test_column_extents_of_a_partial_and_a_broken_curve():
    u = np.linspace(0.3, 0.7, 101)  # the curve covers the middle of the axis
    y = np.vstack([u, u])
    y[1, 60:] = np.nan  # diverged: nothing after sample 59
    lo, hi = column_extents(u, y, 8)
    assert np.isnan(lo[0, :2]).all() and np.isnan(lo[0, 6:]).all()
    np.testing.assert_allclose(lo[0, 2:6], [0.3, 0.375, 0.5, 0.625])
    np.testing.assert_allclose(hi[0, 2:6], [0.375, 0.5, 0.625, 0.7])
    assert np.isfinite(hi[1, 3]) and np.isnan(hi[1, 5])
    # on a log axis the extents are log10 of the values
    lo_log, _ = column_extents(u, 10.0 ** y[:1], 8, log=True)
    np.testing.assert_allclose(lo_log[0, 2:6], lo[0, 2:6])


@pytest.mark.parametrize("n_outside", [0, 3])
def test_family_image_counts_overlaps(n_outside):
    x = np.linspace(0.0, 1.0, 11)
    # two horizontal lines at y = 0.25 (twice, red and blue) and one at y = 0.75 (green); with
    # curves above the image in other colours, more colours than are counted one by one
    curves = np.array([np.full(11, 0.25), np.full(11, 0.25), np.full(11, 0.75)])
    colors = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, 1.0, 0]])
    curves = np.vstack([curves, np.full((n_outside, 11), 5.0)])
    colors = np.vstack([colors, np.linspace(0.1, 0.9, 3 * n_outside).reshape(-1, 3)])
    img = family_image(
        x, curves, colors, size_px=(20, 8), xlim=(0, 1), ylim=(0, 1), style=FamilyStyle(0.5)
    )
    assert img.shape == (8, 20, 4)
    np.testing.assert_allclose(img[2, :, 3], 0.75)  # 1 - (1 - 0.5)^2: two curves
    np.testing.assert_allclose(img[2, :, :3], [[0.5, 0.0, 0.5]] * 20)  # their mean colour
    np.testing.assert_allclose(img[6, :, 3], 0.5)
    np.testing.assert_allclose(img[6, :, :3], [[0.0, 1.0, 0.0]] * 20)
    untouched = np.delete(np.arange(8), [2, 6])
    assert np.all(img[untouched, :, 3] == 0.0)
    thick = family_image(
        x, curves[2:3], colors[2:3], size_px=(20, 8), xlim=(0, 1), ylim=(0, 1),
        style=FamilyStyle(1.0, line_px=3),
    )  # fmt: skip
    assert np.flatnonzero(thick[:, 0, 3]).tolist() == [5, 6, 7]


def brute_coverage(lo, hi, colors, height, vlim, line_px):
    """Count and mean 8-bit colour per pixel, curve by curve and column by column."""
    v0, v1 = vlim
    pad = 0.5 * (line_px - 1)
    count = np.zeros((height, lo.shape[1]), dtype=int)
    sums = np.zeros((height, lo.shape[1], 3))
    rgb8 = np.rint(np.asarray(colors)[:, :3] * 255)
    for v in range(lo.shape[0]):
        for c in range(lo.shape[1]):
            if not np.isfinite(lo[v, c]):
                continue
            a = (lo[v, c] - v0) / (v1 - v0) * height - pad
            b = (hi[v, c] - v0) / (v1 - v0) * height + pad
            if b < 0 or a > height:  # misses the image
                continue
            rows = slice(
                min(max(int(np.floor(a)), 0), height - 1), min(int(np.floor(b)), height - 1) + 1
            )
            count[rows, c] += 1
            sums[rows, c] += rgb8[v]
    return count, sums / np.maximum(count, 1)[..., None]


@pytest.mark.parametrize("n_colours", [1, 2, 40])
@pytest.mark.parametrize("line_px", [1, 3])
def test_extents_images_match_a_curve_by_curve_reference(monkeypatch, n_colours, line_px):
    rng = np.random.default_rng(n_colours + line_px)
    lo = rng.uniform(-0.3, 1.2, (40, 25))
    hi = lo + rng.exponential(0.1, lo.shape)
    lo[3, 5:9] = hi[3, 5:9] = np.nan  # a broken curve
    colors = rng.uniform(size=(n_colours, 3))[rng.integers(0, n_colours, 40)]
    style = FamilyStyle(alpha=0.3, line_px=line_px)
    count, mean = brute_coverage(lo, hi, colors, 17, (0.0, 1.0), line_px)
    opacity = 1.0 - 0.7**count
    img = extents_image(lo, hi, colors, height_px=17, vlim=(0.0, 1.0), style=style)
    np.testing.assert_allclose(img[..., 3], opacity, atol=1e-12)
    np.testing.assert_allclose(img[..., :3], mean / 255.0, atol=1e-12)
    rgba8 = extents_rgba8(lo, hi, colors, height_px=17, vlim=(0.0, 1.0), style=style)
    np.testing.assert_array_equal(rgba8[..., 3], np.rint(255 * opacity))
    np.testing.assert_array_equal(rgba8[..., :3], np.rint(mean))
    # without the packed colour sums (too many curves for them): the same image
    monkeypatch.setattr(raster, "_PACK_CURVES", 5)
    again = extents_rgba8(lo, hi, colors, height_px=17, vlim=(0.0, 1.0), style=style)
    np.testing.assert_array_equal(again, rgba8)


@pytest.mark.parametrize("channels", [3, 4])
def test_png_bytes_decode_to_the_pixels(channels):
    from io import BytesIO

    from PIL import Image

    rng = np.random.default_rng(channels)
    pixels = rng.integers(0, 256, (37, 53, channels), dtype=np.uint8)
    pixels[10:20] = pixels[9]  # flat rows: the "up" filter's zeros
    image = Image.open(BytesIO(png_bytes(pixels, 120.0)))
    assert image.mode == ("RGB" if channels == 3 else "RGBA")
    np.testing.assert_array_equal(np.asarray(image), pixels)
    assert image.info["dpi"] == pytest.approx((120.0, 120.0), abs=0.05)
    with pytest.raises(RenderError, match="3 or 4"):
        png_bytes(pixels[..., :2], 120.0)


def family(
    n_vertices: int = 12, n_joints: int = 4, diverged: tuple[int, ...] = ()
) -> SimulationResult:
    t = np.linspace(0.0, 5.0, 2001)
    r = np.sin(t)[:, None] * np.ones(n_joints)
    gain = np.linspace(-0.3, 0.3, n_vertices)[:, None, None]
    q = r[None] + gain * np.sin(3.0 * t)[None, :, None]
    div = np.zeros(n_vertices, dtype=bool)
    at = np.full(n_vertices, np.nan)
    for v in diverged:
        q[v, 1200:] = np.nan
        div[v], at[v] = True, t[1200]
    names = tuple(f"joint{j + 1}" for j in range(n_joints))
    return SimulationResult(
        t=t, q=q, qd=q, y_r=q, r=r, params=np.zeros((n_vertices, 1)), param_names=("m",),
        payload_mass=np.linspace(1.0, 3.0, n_vertices), diverged=div, diverged_at=at,
        structure="without", method="exponential", dt=1e-3, n_steps=t.size,
        n_evaluations=t.size, joint_names=names, joint_types=("revolute",) * n_joints, urdf="",
    )  # fmt: skip


@pytest.mark.parametrize("n_joints", [4, 3, 1])
def test_joint_figure_has_one_panel_per_joint(tmp_path, n_joints):
    res = family(n_joints=n_joints)
    fig = joint_family_figure(res, res.r)
    assert isinstance(fig, Figure)
    visible = [ax for ax in fig.axes if ax.get_visible()]
    assert len(visible) == n_joints
    for ax in visible:
        images = [a for a in ax.get_children() if isinstance(a, AxesImage)]
        assert len(images) == 1  # the whole family is one artist
        assert len(ax.lines) == 1  # M r
    png = save_figure(fig, tmp_path / "joints.png")
    frames = panel_frames(png)
    assert len(frames) == n_joints
    for box in frames:
        assert coloured_fraction(png, box) > 0.02  # the viridis family is drawn in every panel


def test_png_of_a_family_with_diverged_vertices(tmp_path):
    res = family(diverged=(3,))
    png = plot_joint_family(res, res.r, tmp_path / "sub" / "div.png", title="diverged case")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(panel_frames(png)) == 4
    from PIL import Image

    rgb = np.asarray(Image.open(png).convert("RGB"), dtype=int)
    red = (rgb[..., 0] > 150) & (rgb[..., 1] < 90) & (rgb[..., 2] < 90)
    assert red.sum() > 200  # the diverged vertex, in red, until its divergence


def test_joint_figure_into_given_axes():
    res = family(n_joints=2)
    fig = new_figure((8.0, 3.0), 100)
    axes = fig.subplots(1, 3)
    out = joint_family_figure(res, res.r, axes=axes[:2])
    assert out is fig
    assert [len(ax.images) for ax in axes] == [1, 1, 0]
    with pytest.raises(RenderError, match="needs 2 axes"):
        joint_family_figure(res, res.r, axes=axes)
    with pytest.raises(RenderError, match="y_model"):
        joint_family_figure(res, res.r[:, :1])


def test_joint_figure_settings_change_the_image(tmp_path):
    res = family()
    small = JointFigureSettings(dpi=60.0)
    a = save_figure(joint_family_figure(res, res.r, settings=small), tmp_path / "a.png")
    b = save_figure(joint_family_figure(res, res.r), tmp_path / "b.png")
    from PIL import Image

    assert Image.open(a).size[0] * 2 == Image.open(b).size[0]


def cover_data(n: int = 4, n_members: int = 30) -> CoverResponse:
    w = np.geomspace(1e-2, 1e2, 120)
    s = 1j * w[None, :, None]
    size = np.linspace(0.05, 0.8, n_members)[:, None, None] * np.ones((1, 1, n))
    err = np.abs(size * s / (s + 1.0))
    bound = err.max(axis=0) * 1.2
    return CoverResponse(
        omega=w, error_diag=err, error_row=err, bound=bound, optimum_omega=w[::8],
        optimum=bound[::8] / 1.1, paper=bound * 2, max_ratio=err.max(axis=(0, 2)) / bound.max(1),
    )  # fmt: skip


@pytest.mark.parametrize("n", [4, 3])
def test_cover_figure_panels_and_pixels(tmp_path, n):
    fig = cover_figure(cover_data(n))
    visible = [ax for ax in fig.axes if ax.get_visible()]
    assert len(visible) == n + 1  # one per joint and the coverage ratio
    assert all(ax.get_yscale() == "log" for ax in visible[:n])
    png = plot_cover_response(cover_data(n), tmp_path / "cover.png")
    frames = panel_frames(png)
    assert len(frames) == n + 1
    from PIL import Image

    rgb = np.asarray(Image.open(png).convert("RGB"), dtype=int)
    red = (rgb[..., 0] > 180) & (rgb[..., 1] < 80) & (rgb[..., 2] < 80)
    green = (rgb[..., 1] > 120) & (rgb[..., 0] < 90) & (rgb[..., 2] < 90)
    with_bound = [b for b in frames if red[b[1] : b[3], b[0] : b[2]].sum() > 300]
    with_ratio = [b for b in frames if green[b[1] : b[3], b[0] : b[2]].sum() > 300]
    assert len(with_bound) == n and len(with_ratio) == 1  # joints: the fitted bound; ratio
    for box in with_bound:  # and the grey family under it
        assert non_background_fraction(png, box) > 0.1


def test_cover_figure_into_given_axes():
    fig = new_figure((6.0, 6.0), 80)
    axes = fig.subplots(5, 1)
    assert cover_figure(cover_data(4), axes=axes) is fig
    with pytest.raises(RenderError, match="needs 5 axes"):
        cover_figure(cover_data(4), axes=axes[:3])


def test_save_figure_is_atomic_and_checks_the_name(tmp_path):
    fig = joint_family_figure(family(n_joints=1), family(n_joints=1).r)
    out = save_figure(fig, tmp_path / "f.svg")
    assert out.read_text().lstrip().startswith("<?xml")
    with pytest.raises(RenderError, match=r"\.png, \.pdf or \.svg"):
        save_figure(fig, tmp_path / "f.jpeg")
    (tmp_path / "dir.png").mkdir()
    with pytest.raises(RenderError, match="folder"):
        save_figure(fig, tmp_path / "dir.png")
    with pytest.raises(DesignFileError, match="does not exist"):
        save_figure(fig, tmp_path / "missing" / "f.png")

    class Boom(Exception):
        pass

    def fail(*args, **kwargs):
        raise Boom

    fig.savefig = fail  # type: ignore[method-assign]
    fig.canvas.draw = fail  # type: ignore[method-assign]  # the PNG path draws the canvas itself
    (tmp_path / "keep.png").write_bytes(b"old")
    with pytest.raises(Boom):
        save_figure(fig, tmp_path / "keep.png")
    assert (tmp_path / "keep.png").read_bytes() == b"old"  # untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir.png", "f.svg", "keep.png"]


def test_png_is_what_savefig_writes(tmp_path):
    from io import BytesIO

    from PIL import Image

    res = family(n_joints=2)
    fig = joint_family_figure(res, res.r)
    png = save_figure(fig, tmp_path / "fast.png")
    reference = BytesIO()
    fig.savefig(reference, format="png", dpi=fig.get_dpi())
    ours, theirs = Image.open(png), Image.open(reference)
    assert ours.mode == "RGB"  # opaque: no alpha channel written
    assert ours.info["dpi"] == pytest.approx((fig.get_dpi(),) * 2, abs=0.05)  # px per metre
    np.testing.assert_array_equal(np.asarray(ours), np.asarray(theirs.convert("RGB")))
    # a transparent figure keeps its alpha; another resolution goes through savefig
    fig.patch.set_alpha(0.0)
    assert Image.open(save_figure(fig, tmp_path / "clear.png")).mode == "RGBA"
    assert Image.open(save_figure(fig, tmp_path / "half.png", dpi=60)).size[0] * 2 == ours.size[0]
    # savefig settings the Agg canvas does not know of send it through savefig too
    import matplotlib

    fig.patch.set_alpha(1.0)
    with matplotlib.rc_context({"savefig.facecolor": "red"}):
        rgb = np.asarray(Image.open(save_figure(fig, tmp_path / "red.png")).convert("RGB"))
    assert (rgb[0, 0] == [255, 0, 0]).all()


def test_family_image_drawn_as_is_matches_the_resampled_one(tmp_path):
    from scara_robust.render.raster import _FamilyImage as FamilyImage

    res = family(diverged=(3,))
    fig = joint_family_figure(res, res.r)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    images = [image for ax in fig.axes for image in ax.images]
    assert len(images) == 8 and all(isinstance(i, FamilyImage) for i in images)
    for image in images:
        fast, x, y, _ = image.make_image(renderer)
        slow, x_slow, y_slow, _ = AxesImage.make_image(image, renderer)  # resampled
        assert (x, y) == (x_slow, y_slow) and fast.shape == slow.shape
        # the same pixels, up to the resampler's rounding of 8-bit colours
        assert np.abs(fast.astype(int) - slow.astype(int)).max() <= 1
    # at another resolution the image is resampled: still one panel per joint, coloured
    half = save_figure(joint_family_figure(res, res.r), tmp_path / "half.png", dpi=60)
    frames = panel_frames(half, min_px=60)
    assert len(frames) == 4 and all(coloured_fraction(half, b) > 0.02 for b in frames)


def test_write_figure_pauses_the_collector_and_frees_the_figure(tmp_path):
    import gc
    import weakref

    from scara_robust.render.figures import write_figure

    res = family(n_joints=1)
    seen: dict[str, object] = {}

    def build():
        seen["enabled while building"] = gc.isenabled()
        fig = joint_family_figure(res, res.r)
        seen["figure"] = weakref.ref(fig)
        return fig

    assert gc.isenabled()
    assert write_figure(build, tmp_path / "a.png").stat().st_size > 0
    assert seen["enabled while building"] is False and gc.isenabled()
    assert seen["figure"]() is None  # freed young, not left for a full collection
    gc.disable()  # a collector the caller turned off stays off
    try:
        write_figure(build, tmp_path / "b.png")
        assert not gc.isenabled()
    finally:
        gc.enable()
    with pytest.raises(RenderError):  # and it is on again after a failure
        write_figure(build, tmp_path / "c.jpeg")
    assert gc.isenabled()


def test_strings_kept_drawn_are_the_strings_drawn_anew(tmp_path):
    from PIL import Image

    from scara_robust.render.figures import clear_text_cache

    res = family(n_joints=2)
    clear_text_cache()
    cold = save_figure(joint_family_figure(res, res.r), tmp_path / "cold.png")
    warm = save_figure(joint_family_figure(res, res.r), tmp_path / "warm.png")
    np.testing.assert_array_equal(np.asarray(Image.open(cold)), np.asarray(Image.open(warm)))
    # and they are matplotlib's glyphs: the title drawn by matplotlib's own Agg renderer
    fig = joint_family_figure(res, res.r)
    ours = np.asarray(Image.open(save_figure(fig, tmp_path / "ours.png")).convert("L"))
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    fig.canvas.draw()
    theirs = np.asarray(Image.fromarray(np.asarray(fig.canvas.buffer_rgba())).convert("L"))
    top = slice(0, int(0.06 * ours.shape[0]))  # the suptitle's band: text only
    assert (ours[top] < 128).sum() == pytest.approx((theirs[top] < 128).sum(), rel=0.1)
    assert ours.shape == theirs.shape


def test_figures_drawn_in_threads_are_the_ones_drawn_in_turn(tmp_path):
    # reproduce draws cover.png in a worker thread while the joint figures are drawn
    from concurrent.futures import ThreadPoolExecutor

    from PIL import Image

    res = family(diverged=(3,))
    jobs = {
        "joints": lambda folder: plot_joint_family(res, res.r, folder / "joints.png"),
        "cover": lambda folder: plot_cover_response(cover_data(4), folder / "cover.png"),
    }
    (tmp_path / "turn").mkdir()
    (tmp_path / "threads").mkdir()
    in_turn = {name: job(tmp_path / "turn") for name, job in jobs.items()}
    with ThreadPoolExecutor(max_workers=4) as pool:
        futures = {name: pool.submit(job, tmp_path / "threads") for name, job in jobs.items()}
        futures["again"] = pool.submit(jobs["joints"], tmp_path)  # two joint figures at once
        threaded = {name: f.result() for name, f in futures.items()}
    for name, path in in_turn.items():
        assert (np.asarray(Image.open(threaded[name])) == np.asarray(Image.open(path))).all()
    assert (
        np.asarray(Image.open(threaded["again"])) == np.asarray(Image.open(in_turn["joints"]))
    ).all()


@pytest.mark.parametrize(
    "ylim, formatter",
    [
        ((-1.0, 2.5), None),
        ((1000.001, 1000.004), None),  # an offset text above the axis
        ((0.0, 3.0), FuncFormatter(lambda v, _: f"<{v:g}>")),  # set after fix_ticks
    ],
)
def test_frozen_ticks_draw_what_matplotlib_ticks_draw(ylim, formatter):
    # fix_ticks draws the ticks of a figure's axes as one artist per axis; the reference is
    # matplotlib's own ticks at the same positions (a FixedLocator), axis labels included
    images, locators = [], []
    for frozen in (True, False):
        fig = new_figure((4.0, 3.0), 100.0)
        top, ax = fig.add_subplot(2, 1, 1), fig.add_subplot(2, 1, 2)
        for a in (top, ax):
            a.set_xlim(0.0, 10.0)
            a.set_ylim(*ylim)
            a.set_ylabel("q [rad]")
        if frozen:
            for a in (top, ax):
                fix_ticks(a, MaxNLocator(5), MaxNLocator(5))
            label_outer_x([top, ax], 1, "time [s]")  # the upper panel loses its x ticks
        else:
            for a in (top, ax):
                for axis, lim in ((a.xaxis, (0.0, 10.0)), (a.yaxis, ylim)):
                    ticks, slack = MaxNLocator(5).tick_values(*lim), 1e-9 * (lim[1] - lim[0])
                    inside = (ticks >= lim[0] - slack) & (
                        ticks <= lim[1] + slack
                    )  # 3.0000000000000004
                    axis.set_major_locator(FixedLocator(ticks[inside]))
            top.xaxis.set_major_locator(NullLocator())
            ax.set_xlabel("time [s]")
        if formatter is not None:
            ax.yaxis.set_major_formatter(formatter)
        fig.canvas.draw()
        images.append(np.asarray(fig.canvas.buffer_rgba()).copy())
        locators.append(type(ax.yaxis.get_major_locator()))
    assert locators == [NullLocator, FixedLocator]  # the frozen ticks were drawn
    assert (images[1][..., :3] < 128).any()
    np.testing.assert_array_equal(images[0], images[1])


def test_the_callers_axes_keep_matplotlibs_own_ticks():
    # axes the caller made (not new_figure's): fix_ticks leaves matplotlib's ticks at a
    # FixedLocator, so set_xticks and get_xticks work on them as on any axes
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(4.0, 3.0), dpi=100.0)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax.set_xlim(0.0, 10.0)
    ax.set_ylim(0.0, 1.0)
    fix_ticks(ax, MaxNLocator(5), MaxNLocator(5))
    assert isinstance(ax.xaxis.get_major_locator(), FixedLocator)
    np.testing.assert_allclose(ax.get_xticks(), [0.0, 2.0, 4.0, 6.0, 8.0, 10.0])
    ax.set_xticks([1.0, 5.0])
    fig.canvas.draw()
    assert [t.get_text() for t in ax.get_xticklabels()] == ["1", "5"]


def test_text_boxes_are_the_ones_matplotlibs_renderer_lays_out():
    # _Renderer hands Text._get_layout the font's height metrics (kept) and the strings'
    # extents (kept): the boxes of one- and multi-line texts are RendererAgg's own
    from matplotlib.backends.backend_agg import RendererAgg

    fig = new_figure((4.0, 3.0), 120.0)
    texts = [
        fig.text(0.1, 0.5, s, fontsize=size)
        for s, size in (("σ̄(S) (nominal)", 6.5), ("two\nlines, gap", 9.0), ("10⁻³", 10.0))
    ]
    ours = fig.canvas.get_renderer()
    theirs = RendererAgg(*fig.canvas.get_width_height(physical=True), fig.dpi)
    assert type(ours) is not RendererAgg
    for t in texts:
        np.testing.assert_allclose(
            t.get_window_extent(ours).bounds, t.get_window_extent(theirs).bounds, atol=1e-9
        )
