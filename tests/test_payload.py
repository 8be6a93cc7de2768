"""The payload description: validation, the payload file reader, the default payload."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from scara_robust.errors import ParameterError, ScaraRobustError
from scara_robust.io.files import read_json_object
from scara_robust.model.payload import Payload, default_payload

GOOD = {
    "parent_joint": "joint4",
    "placement": np.eye(4).tolist(),
    "mass_nominal": 3.0,
    "com": [0.0, 0.0, -0.05],
    "inertia_per_kg": (np.eye(3) * 0.0784).tolist(),
}


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("mass_nominal", 1e308, r"\(0, 10000\] kg"),
        ("mass_nominal", True, "must be a number"),
        ("mass_nominal", "3", "must be a number"),
        ("mass_nominal", float("nan"), "kg"),
        ("com", [0, 0, True], "must hold numbers"),
        ("com", [0, 0], "3 array"),
        ("placement", [[1, 0, 0, 0]] * 4, "homogeneous transform"),
        ("inertia_per_kg", [[1, 0, 0], [0, 1, 0], [0, 0, -1]], "positive semi-definite"),
        ("inertia_per_kg", [[0.01, 0, 0], [0, 0.01, 0], [0, 0, 1]], "triangle inequality"),
        ("inertia_per_kg", [[1, 0.5, 0], [0, 1, 0], [0, 0, 1]], "symmetric"),
        ("parent_joint", 4, "joint name"),
    ],
)
def test_bad_payload_descriptions(key, value, message):
    with pytest.raises(ParameterError, match=message):
        Payload.from_dict({**GOOD, key: value})


def test_missing_keys_are_named():
    with pytest.raises(ParameterError, match=r"lacks \['com'\]"):
        Payload.from_dict({k: v for k, v in GOOD.items() if k != "com"})


def test_default_payload_is_a_tenth_of_the_arm():
    p = default_payload("wrist", 33.0)
    assert p.mass_nominal == 3.3 and p.parent_joint == "wrist"
    assert default_payload("wrist", 0.0).mass_nominal == 1.0


_values = st.recursive(
    st.none() | st.booleans() | st.floats() | st.integers() | st.text(max_size=4),
    lambda c: st.lists(c, max_size=5) | st.dictionaries(st.text(max_size=4), c, max_size=3),
    max_leaves=20,
)


@settings(max_examples=300, deadline=None)
@given(st.dictionaries(st.sampled_from(sorted(GOOD)), _values), st.booleans())
def test_random_payload_documents_raise_only_package_errors(doc, merge):
    try:
        p = Payload.from_dict({**GOOD, **doc} if merge else doc)
    except ParameterError:
        return
    assert 0 < p.mass_nominal <= 1e4 and np.all(np.isfinite(p.inertia_per_kg))


def test_payload_file_reader_refuses_deep_nesting(tmp_path):
    path = tmp_path / "payload.json"
    path.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(ScaraRobustError):
        Payload.from_dict(read_json_object(path, "payload file", ParameterError))
    path.write_text(json.dumps(GOOD))
    assert (
        Payload.from_dict(read_json_object(path, "payload file", ParameterError)).mass_nominal == 3
    )
