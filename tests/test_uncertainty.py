"""Uncertainty box: validation, grids, samples (with property tests)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from scara_robust.cases import sr60 as paper
from scara_robust.errors import ParameterError
from scara_robust.model.uncertainty import Parameter, UncertaintyBox


def test_table1_grid_sizes(box):
    assert box.names == ("m4", "Fv1", "Fv2", "Fv3", "Fv4")
    assert box.grid(3).shape == (243, 5)
    assert box.grid(2).shape == (32, 5)
    assert box.grid(1).shape == (1, 5)
    np.testing.assert_allclose(box.grid(1)[0], box.nominal)


def test_three_levels_are_min_nominal_max(box):
    g = box.grid(3)
    for k, par in enumerate(box.parameters):
        np.testing.assert_allclose(np.unique(g[:, k]), [par.low, par.nominal, par.high])
    # every vertex appears once
    assert len({tuple(r) for r in g}) == 243


def test_mixed_levels_and_corners(box):
    g = box.grid([2, 3, 1, 1, 2])
    assert g.shape == (12, 5)
    c = box.corners()
    assert c.shape == (32, 5)
    assert set(np.unique(c[:, 0])) == {2.0, 4.0}
    with pytest.raises(ParameterError, match="one per"):
        box.grid([2, 3])


def test_samples_are_seeded_and_inside(box):
    a = box.sample(200, seed=3)
    b = box.sample(200, seed=3)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, box.sample(200, seed=4))
    assert all(box.contains(p) for p in a)


@pytest.mark.parametrize(
    ("row", "match"),
    [
        (("m", 3.0, 4.0, 2.0, "mass", None), "min 4.0 > max 2.0"),
        (("m", 5.0, 2.0, 4.0, "mass", None), "outside"),
        (("m", 0.0, -1.0, 1.0, "mass", None), "mass must be > 0"),
        (("f", 0.1, -0.1, 0.2, "friction", 0), ">= 0"),
        (("f", math.nan, 0.0, 1.0, "friction", 0), "finite"),
        (("f", 0.1, 0.0, math.inf, "friction", 0), "finite"),
        (("f", 0.1, 0.0, 0.2, "friction", None), "joint index"),
        (("f", 0.1, 0.0, 0.2, "stiffness", 0), "unknown kind"),
    ],
)
def test_bad_parameters(row, match):
    with pytest.raises(ParameterError, match=match):
        UncertaintyBox.from_rows([row])


def test_bad_boxes():
    with pytest.raises(ParameterError, match="empty"):
        UncertaintyBox(())
    with pytest.raises(ParameterError, match="unique"):
        UncertaintyBox.from_rows([("a", 1, 1, 1, "mass", None), ("a", 1, 1, 1, "friction", 0)])
    with pytest.raises(ParameterError, match="same joint"):
        UncertaintyBox.from_rows([("a", 1, 1, 1, "friction", 0), ("b", 1, 1, 1, "friction", 0)])
    with pytest.raises(ParameterError, match="needs name"):
        UncertaintyBox.from_rows([{"name": "a", "nominal": 1}])


def test_rows_as_dicts_match_table1():
    rows = [
        dict(zip(("name", "nominal", "low", "high", "kind", "joint"), r, strict=True))
        for r in paper.TABLE1
    ]
    assert UncertaintyBox.from_rows(rows) == paper.table1_box()


finite = st.floats(min_value=0.0, max_value=1e3, allow_nan=False)


@given(a=finite, b=finite, c=finite, n=st.integers(1, 7))
def test_levels_property(a, b, c, n):
    lo, nom, hi = sorted((a, b, c))
    par = Parameter("f", nom, lo, hi, "friction", 0)
    lv = par.levels(n)
    assert lv.shape == (n,)
    assert np.all(np.diff(lv) >= 0)
    assert lv.min() >= lo - 1e-9 * max(1, hi) and lv.max() <= hi + 1e-9 * max(1, hi)
    if n % 2 == 1:
        assert lv[n // 2] == nom
    if n >= 2:
        assert lv[0] == lo and lv[-1] == pytest.approx(hi)
