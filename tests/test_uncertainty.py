"""Uncertainty box: validation, grids, samples (with property tests)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from scara_robust.cases import sr60 as paper
from scara_robust.errors import ParameterError
from scara_robust.model.uncertainty import (
    MAX_GRID_VERTICES,
    Parameter,
    UncertaintyBox,
    load_box_file,
)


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
    if n % 2 == 1 and lo < nom < hi:
        assert lv[n // 2] == nom
    elif n % 2 == 1:  # the nominal is an end: equally spaced levels, no repeats
        assert nom in (lv[0], lv[-1])
        assert len(np.unique(lv)) == n or lo == hi
    if n >= 2:
        assert lv[0] == lo and lv[-1] == pytest.approx(hi)


# ------------------------------------------------------------------------------------------
# Hostile box files and sizes (issue 15)
# ------------------------------------------------------------------------------------------


JOINTS = ("joint1", "joint2", "joint3", "joint4")


def _box_file(tmp_path, text: str | bytes, name: str = "box.json"):
    p = tmp_path / name
    (p.write_bytes if isinstance(text, bytes) else p.write_text)(text)
    return p


@pytest.mark.parametrize(
    ("content", "name", "message"),
    [
        (
            '{"parameters": [{"name": "m", "nominal": 1e308, "low": 1, "high": 1e308, "kind": "mass"}]}',
            "box.json",
            "valid range",
        ),
        (
            '{"parameters": [{"name": "m", "nominal": true, "low": 1, "high": 2, "kind": "mass"}]}',
            "box.json",
            "must be a number",
        ),
        (
            '{"parameters": [{"name": "f", "nominal": 1, "low": 0, "high": 2, "kind": "friction", "joint": true}]}',
            "box.json",
            "joint must be an index",
        ),
        ("[" * 100_000 + "]" * 100_000, "box.json", "nested too deeply"),
        (b"[[parameters]]\nname = '\xff\xfe'\n", "box.toml", "not UTF-8"),
        ("not json", "box.json", "cannot be parsed"),
        ('{"parameters": []}', "box.json", "non-empty list"),
        (
            '{"parameters": [{"name": "f", "nominal": 1, "low": 0, "high": 2, "kind": "friction", "joint": "elbow"}]}',
            "box.json",
            "names joint 'elbow'",
        ),
    ],
)
def test_hostile_box_files_get_one_clear_error(tmp_path, content, name, message):
    with pytest.raises(ParameterError, match=message):
        load_box_file(_box_file(tmp_path, content, name), JOINTS)


def test_box_path_that_is_a_folder(tmp_path):
    with pytest.raises(ParameterError, match="is a folder"):
        load_box_file(tmp_path, JOINTS)


def test_toml_box_reads_with_the_standard_parser(tmp_path):
    p = _box_file(
        tmp_path,
        '[[parameters]]\nname = "m"\nnominal = 3.0\nlow = 2.0\nhigh = 4.0\nkind = "mass"\n'
        '[[parameters]]\nname = "F"\nnominal = 0.5\nlow = 0.2\nhigh = 0.8\nkind = "friction"\n'
        'joint = "joint2"\n',
        "box.toml",
    )
    box = load_box_file(p, JOINTS)
    assert box.names == ("m", "F") and box.parameters[1].joint == 1


def test_grid_size_is_refused_before_allocation(box):
    # --levels 1000 on the paper's box: 1e15 vertices, refused with the number and the option
    with pytest.raises(ParameterError, match=r"1e\+15 vertices .* --max-vertices"):
        box.grid(1000)
    assert box.grid_size(1000) == 1000**5
    # 20 parameters x 3 levels through the API: 3.5e9 vertices
    wide = UncertaintyBox.from_rows([(f"F{k}", 0.5, 0.2, 0.8, "friction", k) for k in range(20)])
    with pytest.raises(ParameterError, match=r"3.487e\+09 vertices"):
        wide.grid(3)
    # the limit is an option
    assert box.grid(3, max_vertices=243).shape == (243, 5)
    with pytest.raises(ParameterError, match="limit of 242"):
        box.grid(3, max_vertices=242)
    assert MAX_GRID_VERTICES >= 243


def test_nominal_at_an_end_gives_distinct_levels():
    p = Parameter("F", 0.0, 0.0, 1.0, "friction", 0)
    np.testing.assert_allclose(p.levels(3), [0.0, 0.5, 1.0])
    np.testing.assert_allclose(
        Parameter("F", 0.5, 0.2, 0.8, "friction", 0).levels(3), [0.2, 0.5, 0.8]
    )


_json_values = st.recursive(
    st.none() | st.booleans() | st.floats() | st.integers() | st.text(max_size=5),
    lambda children: (
        st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=6), children, max_size=4)
    ),
    max_leaves=12,
)


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.dictionaries(
            st.sampled_from(["name", "nominal", "low", "high", "kind", "joint"]),
            _json_values,
        ),
        max_size=4,
    )
)
def test_random_box_documents_never_raise_a_foreign_exception(tmp_path_factory, rows):
    import json

    path = tmp_path_factory.mktemp("box") / "box.json"
    path.write_text(json.dumps({"parameters": rows}))
    try:
        box = load_box_file(path, JOINTS)
    except ParameterError:
        return
    for p in box.parameters:
        assert all(math.isfinite(v) for v in (p.nominal, p.low, p.high))
        assert not isinstance(p.nominal, bool)
