"""robustness.png: panels, the curves drawn, the optional μ panel, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from scara_robust.app import controller_fit
from scara_robust.app.controller_fit import robustness_figure_data
from scara_robust.errors import RenderError
from scara_robust.render import robustness_plot as rp
from scara_robust.render.figures import new_figure

from .pixels import panel_frames


@pytest.fixture(scope="module")
def data(small_design):
    design, _ = small_design
    out = robustness_figure_data(design)
    assert out is not None
    return out


def test_curves_are_what_they_say(data, small_design):
    """``S + T = I`` by construction; at high frequency the plant rolls off, so ``S → I``; the
    disk-margin curves are the margins' own."""
    design, _ = small_design
    w = data.omega
    assert data.S.shape == (2, w.size) and data.inv_We.shape == (w.size, 4)
    assert data.S[0, -1] == pytest.approx(1.0, rel=1e-3)
    assert data.T[0, -1] < 1e-3
    fm = design.controller_fit["two-dof"].margins
    assert 1 / fm.nominal.torque.mu_upper.max() == pytest.approx(
        fm.nominal.torque.multiloop_lower, rel=1e-3
    )
    # 1/|We| of joint 1 at the lowest frequency: the weight's DC gain
    We = design.weights.We[0]
    assert data.inv_We[0, 0] == pytest.approx(1 / abs(We(1j * w[0])), rel=1e-9)


def test_png_has_four_panels_and_five_with_mu(tmp_path, data):
    png = rp.plot_robustness(data, tmp_path / "robustness.png")
    assert len(panel_frames(png)) == 4
    w = np.geomspace(1e-2, 1e2, 40)
    curves = [("two-dof, box", w, 0.5 + 0.1 * np.sin(np.log(w)), 0.45 + 0 * w)]
    png5 = rp.plot_robustness(data, tmp_path / "r5.png", mu_curves=curves)
    frames = panel_frames(png5)
    assert len(frames) == 5
    rgb = np.asarray(Image.open(png5).convert("RGB"), dtype=int)
    # the μ panel (the last one: lowest on the page) holds the blue band
    left, top, right, bottom = max(frames, key=lambda f: f[1])
    inner = rgb[top + 2 : bottom - 1, left + 2 : right - 1]
    blue = (inner[..., 2] > 150) & (inner[..., 0] < 120)
    assert blue.mean() > 0.01


def test_bad_mu_curves_and_axes(data):
    with pytest.raises(RenderError, match="one length"):
        rp.robustness_figure(data, mu_curves=[("x", [1.0, 2.0, 3.0], [1.0, 2.0], None)])
    fig = new_figure((6.0, 6.0), 60)
    axes = fig.subplots(4, 1)
    assert rp.robustness_figure(data, axes=axes) is fig
    with pytest.raises(RenderError, match="needs 5 axes"):
        rp.robustness_figure(data, axes=axes, mu_curves=[("x", [1.0, 2.0], [1.0, 1.0], None)])


def test_the_certificates_mu_joins_the_figure(tmp_path, small_design):
    """``mu_curves`` are the certificates' own ``1/k(ω)``: their peak is ``1/k_lower`` of the
    group, and the design's figure gains the fifth (μ) panel."""
    design, _ = small_design
    curves = controller_fit.mu_curves(design)
    certs = design.certificates.certificates
    groups = [(s, g) for s, c in certs.items() for g in c.result.groups]
    assert len(curves) == len(groups) >= 2
    for (label, w, up, low), (s, g) in zip(curves, groups, strict=True):
        assert s.replace("without", "computed torque") in label and low is None
        assert np.all(w > 0) and np.all(np.diff(w) >= 0)
        # the peak over the drawn frequencies is at most the group's proven bound
        assert up.max() <= 1 / g.k_lower * (1 + 1e-9)
    assert controller_fit.write_robustness_png(design, tmp_path / "robustness.png")
    assert len(panel_frames(tmp_path / "robustness.png")) == 5
