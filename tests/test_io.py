"""design.json: exact round trip, schema checks, atomic writes."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from scara_robust.cases import sr60 as paper
from scara_robust.errors import DesignFileError
from scara_robust.io.design import ControllerSpec, Design, RobotSpec, load_design, save_design
from scara_robust.io.files import atomic_write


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
    assert (
        doc["payload"] if "payload" in doc else doc["robot"]["payload"]["parent_joint"] == "joint4"
    )


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(allow_nan=False, allow_infinity=False, width=64), min_size=1, max_size=9))
def test_float_precision_survives(tmp_path_factory, values):
    from scara_robust.io.files import to_plain as _plain

    text = json.dumps(_plain({"x": np.array(values)}))
    assert np.array(json.loads(text)["x"]).tobytes() == np.array(values).tobytes()


def test_bad_design_files(tmp_path):
    with pytest.raises(DesignFileError, match="not found"):
        load_design(tmp_path / "nope.json")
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

    import os
    import stat

    ok = atomic_write(tmp_path / "new.txt", lambda t: t.write_text("x"))
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(ok.stat().st_mode) == 0o666 & ~mask
    with pytest.raises(DesignFileError, match="does not exist"):
        atomic_write(tmp_path / "missing" / "x.json", lambda t: t.write_text("x"))
