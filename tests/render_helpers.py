"""Helpers of the animation tests: synthetic trajectories files and decoding of the pages."""

from __future__ import annotations

import base64
import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import umsgpack

from scara_robust.render.tracks import Track

from .conftest import DATA

MESH_ARM = DATA / "mesh_arm" / "mesh_arm.urdf"
SR60_PARAM_NAMES = ("m4", "Fv1", "Fv2", "Fv3", "Fv4")


def write_npz(
    path: Path,
    *,
    urdf: Path | None = None,
    horizon_s: float = 4.0,
    dt: float = 0.02,
    n_joints: int = 4,
    param_names: tuple[str, ...] = SR60_PARAM_NAMES,
    worst: int = 2,
    with_keys: tuple[str, ...] = ("q_with",),
    extra: dict[str, Any] | None = None,
) -> dict[str, np.ndarray]:
    """A synthetic trajectories.npz: 5 vertices, vertex ``worst`` with the largest error."""
    t = np.arange(0.0, horizon_s + dt / 2, dt)
    r = np.column_stack([np.sin(t)] * n_joints)
    r[:, 2] = 0.05 * (1.0 - np.cos(t))
    y_model = 0.9 * r
    n_vertices = 5
    params = np.array([[2.0 + 0.5 * v] + [0.5] * (len(param_names) - 1) for v in range(n_vertices)])
    amplitude = np.array([0.01, 0.02, 0.1, 0.03, 0.05])
    amplitude[[worst, int(np.argmax(amplitude))]] = amplitude[[int(np.argmax(amplitude)), worst]]
    q_without = np.stack([y_model + a * np.sin(3.0 * t)[:, None] for a in amplitude])
    q_without[:, :, 2] = np.clip(q_without[:, :, 2], 0.0, 0.2)
    arrays: dict[str, np.ndarray] = {
        "t": t,
        "params": params,
        "param_names": np.array(param_names),
        "q_without": q_without,
        "r": r,
        "y_model": y_model,
    }
    for key in with_keys:
        arrays[key] = y_model[None] + 0.1 * (q_without - y_model[None])
    if urdf is not None:
        arrays["urdf"] = np.array(str(urdf))
    arrays.update(extra or {})
    np.savez(path, **arrays)  # type: ignore[arg-type]
    return arrays


def page_data(page: str) -> dict[str, Any]:
    """The JSON data block of a generated page."""
    m = re.search(
        r'<script type="application/json" id="scara-robust-data">(.*?)</script>', page, re.S
    )
    assert m is not None
    return json.loads(m.group(1))


def commands(page: str) -> list[dict[str, Any]]:
    """The meshcat scene commands embedded in a page, decoded."""
    return [umsgpack.unpackb(base64.b64decode(c)) for c in page_data(page)["commands"]]


def animation_of(page: str) -> list[dict[str, Any]]:
    anims = [c for c in commands(page) if c["type"] == "set_animation"]
    assert len(anims) == 1
    return anims[0]["animations"]


def keyframes(clip: dict[str, Any], name: str) -> tuple[np.ndarray, np.ndarray]:
    """Times [frames] and values ``(K, 3 or 4)`` of a clip's track (Float32Array-packed)."""
    track = next(tr for tr in clip["tracks"] if tr["name"] == name)
    times = np.frombuffer(track["times"].data, dtype="<f4")
    values = np.frombuffer(track["values"].data, dtype="<f4").reshape(times.size, -1)
    return times, values


def objects_of(page: str) -> dict[str, dict[str, Any]]:
    return {c["path"]: c["object"] for c in commands(page) if c["type"] == "set_object"}


def geometry(obj: dict[str, Any]) -> dict[str, Any]:
    """The (first) geometry of a lowered object, ``{}`` for sprites and such."""
    return obj["geometries"][0] if obj.get("geometries") else {}


def is_triangle_mesh(obj: dict[str, Any]) -> bool:
    """A mesh drawn as itself: triangles, or the mesh file (STL, OBJ, DAE) for the viewer."""
    geo = geometry(obj)
    if geo.get("type") == "_meshfile" or obj.get("object", {}).get("type") == "_meshfile_object":
        return True
    return geo.get("type") == "BufferGeometry" and "index" in geo.get("data", {})


def mesh_file_bytes(obj: dict[str, Any]) -> bytes:
    """The embedded mesh file of a ``_meshfile`` / ``_meshfile_object`` object."""
    data = (
        obj["object"]["data"]
        if obj["object"]["type"] == "_meshfile_object"
        else geometry(obj)["data"]
    )
    return data.data if hasattr(data, "data") else str(data).encode()


def sine_track(name: str, n: int = 4, horizon_s: float = 2.0, **kw: Any) -> Track:
    t = np.linspace(0.0, horizon_s, 51)
    q = np.column_stack([np.sin(t + k) for k in range(n)])
    q[:, 2] = 0.05 + 0.05 * np.sin(t)
    return Track(name=name, q=q, t=t, **kw)
