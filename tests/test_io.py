"""design.json: exact round trip, the shipped schemas, refusals naming the field, atomic writes."""

from __future__ import annotations

import copy
import json
import os
import stat

import jsonschema
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from scara_robust.cases import sr60 as paper
from scara_robust.errors import DesignFileError, OutputPathError, ScaraRobustError
from scara_robust.io import schema
from scara_robust.io.design import ControllerSpec, Design, RobotSpec, load_design, save_design
from scara_robust.io.files import (
    MAX_JSON_BYTES,
    announce_temporaries_to,
    atomic_write,
    read_json_object,
    to_plain,
)


def make_design(sr60, box, rng, tmp_path) -> Design:
    nx = 6
    ctrl = ControllerSpec(
        structure="two-dof",
        A=rng.normal(size=(nx, nx)) * 1e3,
        B=rng.normal(size=(nx, 8)) / 7,
        C=rng.normal(size=(4, nx)),
        D=rng.normal(size=(4, 8)) * 1e-17,
        inputs=tuple([f"r{k}" for k in range(1, 5)] + [f"q{k}" for k in range(1, 5)]),
        outputs=tuple(f"yr{k}" for k in range(1, 5)),
        gamma=1.0 / 3.0,
        verified_norm=0.1 + 0.2,
    )
    return Design(
        robot=RobotSpec.from_robot(sr60, tmp_path),
        box=box,
        levels=3,
        n_vertices=243,
        lambda0=(4.0,) * 4,
        lambda1=(3.2,) * 4,
        operating_point_q=(0.0,) * 4,
        operating_point_qd=(0.0,) * 4,
        weights={"M": paper.paper_M(), "Wu": paper.paper_Wu(), "W1": paper.PAPER_W1},
        controllers={"two-dof": ctrl},
        version="test",
    )


@pytest.fixture(scope="module")
def design_doc(sr60, box, tmp_path_factory) -> dict:
    """A valid design.json document (plain JSON data)."""
    d = make_design(sr60, box, np.random.default_rng(1), tmp_path_factory.mktemp("doc"))
    return json.loads(json.dumps(to_plain(d.to_dict())))


def test_round_trip_is_bit_exact(sr60, box, tmp_path):
    rng = np.random.default_rng(1)
    d = make_design(sr60, box, rng, tmp_path)
    path = save_design(d, tmp_path / "design.json")
    back = load_design(path)
    assert back.to_dict() == d.to_dict()
    c0, c1 = d.controller("two-dof"), back.controller("two-dof")
    for name in "ABCD":
        a, b = getattr(c0, name), getattr(c1, name)
        assert a.shape == b.shape and a.tobytes() == b.tobytes()
    assert back.robot.urdf_base == "package"
    assert back.robot.resolve(tmp_path) == paper.sr60_urdf_path()
    doc = json.loads(path.read_text())
    assert doc["schema"] == "scara-robust/design/1"
    assert doc["robot"]["payload"]["parent_joint"] == "joint4"
    schema.validate(doc, schema.DESIGN_SCHEMA)


def test_a_compensator_of_order_zero_round_trips(sr60, box, tmp_path):
    d = make_design(sr60, box, np.random.default_rng(2), tmp_path)
    static = ControllerSpec(
        structure="prefilter",
        A=np.zeros((0, 0)),
        B=np.zeros((0, 4)),
        C=np.zeros((4, 0)),
        D=np.eye(4),
        inputs=("r1", "r2", "r3", "r4"),
        outputs=("yr1", "yr2", "yr3", "yr4"),
        gamma=2.0,
        verified_norm=1.5,
    )
    d = Design(**{**d.__dict__, "controllers": {"prefilter": static}})
    back = load_design(save_design(d, tmp_path / "static.json")).controller("prefilter")
    assert (back.A.shape, back.B.shape, back.C.shape) == ((0, 0), (0, 4), (4, 0))
    assert back.D.tobytes() == np.eye(4).tobytes()


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(allow_nan=False, allow_infinity=False, width=64), min_size=1, max_size=9))
def test_float_precision_survives(values):
    text = json.dumps(to_plain({"x": np.array(values)}))
    assert np.array(json.loads(text)["x"]).tobytes() == np.array(values).tobytes()


def test_bad_design_files(tmp_path):
    with pytest.raises(DesignFileError, match="not found"):
        load_design(tmp_path / "nope.json")
    with pytest.raises(DesignFileError, match="is a folder"):
        load_design(tmp_path)
    p = tmp_path / "bad.json"
    p.write_text("{not json")
    with pytest.raises(DesignFileError, match="not valid JSON"):
        load_design(p)
    p.write_text(json.dumps({"schema": "other/1"}))
    with pytest.raises(DesignFileError, match="unknown design schema"):
        load_design(p)
    p.write_text(json.dumps({"schema": "scara-robust/design/1", "robot": {}}))
    with pytest.raises(DesignFileError, match="malformed"):
        load_design(p)


def _set(path: str, value):
    def change(doc):
        *parents, leaf = path.split(".")
        node = doc
        for key in parents:
            node = node[int(key)] if isinstance(node, list) else node[key]
        if value is _DELETE:
            del node[leaf]
        else:
            node[int(leaf) if isinstance(node, list) else leaf] = (
                value(node) if callable(value) else value
            )

    return change


_DELETE = object()
_K = "controllers.two-dof"


@pytest.mark.parametrize(
    ("change", "fragment"),
    [
        # swapped matrices
        (
            _set(f"{_K}.B", lambda c: c["C"]),
            "controllers.two-dof.B has shape (4, 6), expected (6, 8)",
        ),
        (
            _set(f"{_K}.A", lambda c: c["D"]),
            "controllers.two-dof.A has shape (4, 8); it must be square",
        ),
        # cut matrices
        (
            _set(f"{_K}.C", lambda c: c["C"][:3]),
            "controllers.two-dof.C has shape (3, 6), expected (4, 6)",
        ),
        (_set(f"{_K}.D", []), "controllers.two-dof.D must be a matrix"),
        (
            _set(f"{_K}.A", lambda c: [row[:-1] for row in c["A"]]),
            "controllers.two-dof.A has shape (6, 5); it must be square",
        ),
        (
            _set(f"{_K}.B", lambda c: [c["B"][0][:3], *c["B"][1:]]),
            "controllers.two-dof.B is not a matrix",
        ),
        # wrong types
        (_set(f"{_K}.gamma", "1.0"), "at controllers.two-dof.gamma: '1.0' is not of type 'number'"),
        (_set(f"{_K}.A.0.0", True), "at controllers.two-dof.A.0.0: True is not of type 'number'"),
        (_set(f"{_K}.inputs", "r1 r2"), "at controllers.two-dof.inputs"),
        (_set("grid.levels", 2.5), "at grid.levels"),
        (_set("robot.joints", {}), "at robot.joints"),
        (_set("robot.sha256", "0" * 63), "at robot.sha256"),
        (
            _set("ctc.lambda1", [3.2, 3.2, 3.2, None]),
            "at ctc.lambda1.3: None is not of type 'number'",
        ),
        # missing fields
        (_set("robot.urdf", _DELETE), "at robot: 'urdf' is a required property"),
        (_set("operating_point", _DELETE), "'operating_point' is a required property"),
        (_set(f"{_K}.verified_norm", _DELETE), "'verified_norm' is a required property"),
        (_set("parameters.kinds", _DELETE), "'kinds' is a required property"),
        # sizes that do not fit together
        (_set("ctc.lambda0", [4.0] * 3), "ctc.lambda0 has 3 entries; robot.joints has 4"),
        (_set("weights.M", lambda w: w["M"][:2]), "weights.M has 2 entries; robot.joints has 4"),
        (_set(f"{_K}.inputs", lambda c: c["inputs"][:4]), "inputs has 4 entries; a two-dof"),
        (_set("parameters.low", lambda p: p["low"][:2]), "the parameters lists differ in length"),
        (_set("parameters.low", lambda p: [h + 1 for h in p["high"]]), "parameters: parameter"),
    ],
)
def test_a_broken_design_file_names_the_field(design_doc, tmp_path, change, fragment):
    doc = copy.deepcopy(design_doc)
    change(doc)
    path = tmp_path / "design.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(DesignFileError) as info:
        load_design(path)
    message = str(info.value)
    assert fragment in message
    assert "\n" not in message and len(message) < 400
    assert message.startswith(f"design file '{path}'")


def test_the_schema_message_shortens_a_long_value(design_doc):
    doc = copy.deepcopy(design_doc)
    doc["controllers"]["two-dof"]["A"] = "x" * 10_000
    with pytest.raises(
        DesignFileError, match=r"at controllers\.two-dof\.A: 'xxx+\.\.\. is not"
    ) as e:
        Design.from_dict(doc)
    assert len(str(e.value)) < 300


def test_shipped_schemas_are_valid_draft_2020_12():
    for name, filename in schema.SCHEMA_FILES.items():
        doc = schema.load_schema(name)
        jsonschema.Draft202012Validator.check_schema(doc)
        assert doc["properties"]["schema"]["const"] == name
        assert filename.endswith(".schema.json")


def test_summary_schema_refuses_what_the_contract_excludes():
    ok = {
        "schema": "scara-robust/summary/1",
        "cover": {"covered_fraction": 1.0, "max_ratio": 0.9, "validation": None},
        "synthesis": {
            "two-dof": {"gamma": 2.0, "gamma_plain": 3.0, "verified_norm": 1.9, "order": 4}
        },
        "timing_s": {"total": 1.0},
    }
    schema.validate(ok, schema.SUMMARY_SCHEMA)
    bad = copy.deepcopy(ok)
    bad["cover"]["covered_fraction"] = 1.5
    with pytest.raises(DesignFileError, match=r"cover\.covered_fraction: 1\.5 is greater"):
        schema.validate(bad, schema.SUMMARY_SCHEMA)
    bad = copy.deepcopy(ok)
    del bad["synthesis"]["two-dof"]["order"]
    with pytest.raises(DesignFileError, match="'order' is a required property"):
        schema.validate(bad, schema.SUMMARY_SCHEMA)


# Random corruptions: the reader answers with its own exception or a valid design ---------------

_JSON_VALUES = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(2**70), 2**70)
    | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(max_size=8),
    lambda children: (
        st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=6), children, max_size=4)
    ),
    max_leaves=12,
)


def _paths(doc, prefix=()):
    """Every path into ``doc`` (dict keys and list indices), matrices' rows included."""
    out = [prefix] if prefix else []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc[:3]):
            out += _paths(v, (*prefix, i))
    return out


@st.composite
def corrupted(draw, doc):
    doc = copy.deepcopy(doc)
    for _ in range(draw(st.integers(1, 3))):
        paths = _paths(doc)
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        node = doc
        for key in path[:-1]:
            node = node[key]
        action = draw(st.sampled_from(["delete", "replace", "truncate", "duplicate"]))
        leaf = path[-1]
        if action == "delete":
            del node[leaf]
        elif action == "replace":
            node[leaf] = draw(_JSON_VALUES)
        elif action == "truncate" and isinstance(node[leaf], list):
            node[leaf] = node[leaf][: draw(st.integers(0, max(0, len(node[leaf]) - 1)))]
        elif isinstance(node[leaf], list) and node[leaf]:
            node[leaf] = [*node[leaf], node[leaf][0]]
    return doc


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_random_corruptions_give_a_package_error(design_doc, data):
    doc = data.draw(corrupted(design_doc))
    try:
        design = Design.from_dict(doc)
    except DesignFileError as exc:
        assert "\n" not in str(exc)
        return
    # accepted: then it is a consistent design whose controllers can be built
    for spec in design.controllers.values():
        spec.statespace()


@settings(max_examples=60, deadline=None)
@given(raw=st.binary(max_size=200))
def test_random_bytes_give_a_package_error(tmp_path_factory, raw):
    path = tmp_path_factory.mktemp("raw") / "design.json"
    path.write_bytes(raw)
    with pytest.raises(DesignFileError):
        load_design(path)


# The JSON reader -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("content", "fragment"),
    [
        (b'{"a": NaN}', "NaN is not a JSON number"),
        (b'{"a": -Infinity}', "-Infinity is not a JSON number"),
        (b"[" * 100_000 + b"]" * 100_000, "nested too deeply"),
        (b'{"a": "\xff\xfe"}', "is not UTF-8 text"),
        (b"[1, 2]", "does not hold a JSON object"),
        (b"", "not valid JSON"),
    ],
)
def test_read_json_object_refuses(tmp_path, content, fragment):
    path = tmp_path / "x.json"
    path.write_bytes(content)
    with pytest.raises(DesignFileError, match=fragment):
        read_json_object(path, "design file", DesignFileError)


def test_read_json_object_refuses_a_huge_file(tmp_path):
    path = tmp_path / "x.json"
    with path.open("wb") as f:
        f.truncate(MAX_JSON_BYTES + 1)  # sparse: no disk used
    with pytest.raises(DesignFileError, match="more than the"):
        read_json_object(path, "design file", DesignFileError)


def test_atomic_write_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "out.bin"
    target.write_bytes(b"old")

    def fail(tmp):
        tmp.write_bytes(b"half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        atomic_write(target, fail)
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.bin"]

    ok = atomic_write(tmp_path / "new.txt", lambda t: t.write_text("x"))
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(ok.stat().st_mode) == 0o666 & ~mask
    with pytest.raises(DesignFileError, match="does not exist"):
        atomic_write(tmp_path / "missing" / "x.json", lambda t: t.write_text("x"))


def test_atomic_write_announces_its_temporary_file(tmp_path):
    read_fd, write_fd = os.pipe()
    seen = []
    announce_temporaries_to(write_fd)
    try:
        atomic_write(tmp_path / "a.txt", lambda t: seen.append(t) or t.write_text("x"))
    finally:
        announce_temporaries_to(None)
        os.close(write_fd)
    messages = os.read(read_fd, 4096).split(b"\0")
    os.close(read_fd)
    tmp = os.fsencode(seen[0].absolute())
    assert messages == [b"+" + tmp, b"-" + tmp, b""]
    assert not seen[0].exists() and (tmp_path / "a.txt").read_text() == "x"


def test_package_errors_derive_from_the_builtins():
    assert issubclass(DesignFileError, ValueError) and issubclass(DesignFileError, ScaraRobustError)


def test_atomic_write_reports_an_os_failure_as_a_package_error(tmp_path):
    def full_disk(tmp):
        raise OSError(28, "No space left on device")

    with pytest.raises(OutputPathError, match="No space left on device"):
        atomic_write(tmp_path / "x.bin", full_disk)
    assert list(tmp_path.iterdir()) == []
