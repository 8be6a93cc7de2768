"""trajectories.npz: the one writer (whole or chunk by chunk) and the one checked reader."""

from __future__ import annotations

import io
import zipfile

import numpy as np
import pytest

from scara_robust.errors import DesignFileError, SimulationError
from scara_robust.io.trajectories import (
    TrajectoryFormat,
    TrajectoryWriter,
    load_trajectories,
    open_trajectories,
)

V, T, n, P = 5, 21, 4, 3
FAMILIES = ("without", "prefilter", "two-dof")


def _header():
    t = np.linspace(0.0, 2.0, T)
    return {
        "t": t,
        "params": np.arange(V * P, dtype=float).reshape(V, P),
        "param_names": np.array(["a", "b", "c"]),
        "r": np.outer(np.sin(t), np.ones(n)),
        "y_model": np.outer(np.cos(t), np.ones(n)),
        "payload_mass": np.full(V, 3.0),
        "urdf": np.array("arm.urdf"),
        "joint_names": np.array([f"j{k}" for k in range(n)]),
        "joint_types": np.array(["revolute"] * n),
    }


def _q(seed: int) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(V, T, n))


def _write(path, fmt, chunks=(slice(0, 2), slice(2, 5))):
    qs = {f: _q(i) for i, f in enumerate(FAMILIES)}
    div = {f: np.full(V, np.nan) for f in FAMILIES}
    div["two-dof"][3] = 1.5
    with TrajectoryWriter(path, _header(), FAMILIES, fmt) as w:
        for s in chunks:
            w.write(s.start, {f: q[s] for f, q in qs.items()}, {f: d[s] for f, d in div.items()})
    return qs, div


def test_chunked_full_rate_file_holds_exactly_the_arrays(tmp_path):
    path = tmp_path / "trajectories.npz"
    qs, div = _write(path, TrajectoryFormat.full_rate())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trajectories.npz"]  # nothing left
    d = load_trajectories(path)
    for f, key in zip(FAMILIES, ("q_without", "q_with_prefilter", "q_with_two_dof"), strict=True):
        assert d[key].dtype == np.float64 and np.array_equal(d[key], qs[f])
    assert np.array_equal(d["q_with"], qs["two-dof"]) and str(d["q_with_structure"]) == "two-dof"
    assert d["diverged_two_dof"].tolist() == [False, False, False, True, False]
    assert np.array_equal(d["diverged_at_two_dof"], div["two-dof"], equal_nan=True)
    # the plain numpy reader agrees: the file is an ordinary npz
    with np.load(path, allow_pickle=False) as raw:
        assert np.array_equal(raw["q_without"], qs["without"])


def test_compact_format_states_its_rounding_and_rate(tmp_path):
    path = tmp_path / "t.npz"
    qs, _ = _write(path, TrajectoryFormat())
    d = load_trajectories(path)
    q = d["q_with_prefilter"]
    assert q.dtype == np.float32 and q.shape == (V, (T + 1) // 2, n)
    np.testing.assert_array_equal(d["t"], _header()["t"][::2])
    ref = qs["prefilter"][:, ::2]
    assert np.max(np.abs(q - ref) / np.abs(ref)) <= 2.0**-24  # float32 rounding, as documented
    assert "float32" in str(d["storage"])


def test_unwritten_vertices_or_an_error_leave_nothing(tmp_path):
    path = tmp_path / "t.npz"
    with pytest.raises(SimulationError, match="never written"):
        _write(path, TrajectoryFormat(), chunks=(slice(0, 2),))
    with pytest.raises(RuntimeError), TrajectoryWriter(path, _header(), FAMILIES) as w:
        w.write(0, {f: _q(0)[:1] for f in FAMILIES}, {f: np.full(1, np.nan) for f in FAMILIES})
        raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []


def _good_bytes(tmp_path) -> bytes:
    path = tmp_path / "good.npz"
    _write(path, TrajectoryFormat.full_rate())
    return path.read_bytes()


@pytest.mark.parametrize(
    ("mutate", "match"),
    [
        (lambda b: b"", "is empty"),
        (lambda b: b[: len(b) // 2], "truncated or damaged"),
        (lambda b: np.random.default_rng(0).bytes(4096), "not a .npz file"),
        (lambda b: b"\x93NUMPY" + b[6:200], "single .npy"),
    ],
)
def test_damaged_files_are_refused_with_their_reason(tmp_path, mutate, match):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(mutate(_good_bytes(tmp_path)))
    with pytest.raises(DesignFileError, match=match):
        load_trajectories(bad)


def _npz(arrays) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def test_wrong_shapes_missing_arrays_and_objects_are_refused(tmp_path):
    base = {**_header(), "q_without": _q(0)}
    cases = [
        ({**base, "q_without": _q(0)[:, :-1]}, "'q_without' has shape"),
        ({**base, "r": np.zeros((T, n + 1))}, "'y_model' has shape"),
        ({k: v for k, v in base.items() if k != "y_model"}, "lacks \\['y_model'\\]"),
        ({**base, "payload_mass": np.zeros(V + 1)}, "'payload_mass' has shape"),
    ]
    for arrays, match in cases:
        bad = tmp_path / "bad.npz"
        bad.write_bytes(_npz(arrays))
        with pytest.raises(DesignFileError, match=match):
            load_trajectories(bad)
    bad = tmp_path / "obj.npz"
    bad.write_bytes(_npz({**base, "urdf": np.array([{"x": 1}], dtype=object)}))
    with pytest.raises(DesignFileError, match="Python objects"):
        load_trajectories(bad)
    with pytest.raises(DesignFileError, match="not found"):
        load_trajectories(tmp_path / "none.npz")
    with pytest.raises(DesignFileError, match="folder"):
        load_trajectories(tmp_path)


def test_damaged_member_is_reported_when_read(tmp_path):
    path = tmp_path / "t.npz"
    _write(path, TrajectoryFormat.full_rate())
    raw = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as zf:
        info = zf.getinfo("q_without.npy")
    raw[info.header_offset + 400] ^= 0xFF  # flip bits inside the array data: CRC mismatch
    path.write_bytes(bytes(raw))
    # small members are checked when opened, large ones when read: either way, named
    with pytest.raises(DesignFileError, match="'q_without'"):
        with open_trajectories(path) as f:
            f["q_without"]
