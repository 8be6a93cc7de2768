"""HTML animations: scene content, view selection, safety, and a headless-Chromium check.

The browser tests (``-m browser``) open the generated file from disk in headless Chromium with
:data:`scara_robust.animate.CHROMIUM_HEADLESS_FLAGS` (software WebGL through SwiftShader) and
look at a screenshot and at the DOM. They skip when no Chromium is installed, except when the
environment variable ``CI`` is set: then a missing browser is a failure.
"""

from __future__ import annotations

import json
import re
import shutil
import socket
import subprocess
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from scara_robust.cases import sr60 as paper
from scara_robust.errors import DesignFileError, RenderError, UnsafePathError
from scara_robust.model.robot import load_robot
from scara_robust.render.animate import (
    DEFAULT_VIEWS,
    AnimationResult,
    Track,
    animate_trajectories,
    build_animation,
    json_for_script,
    nominal_vertex,
    quaternions_xyzw,
    worst_vertex,
)

from .browser import (
    BLUE,
    ORANGE,
    check_drawn,
    chromium_or_skip,
    dom_marks,
    run_chromium,
)
from .render_helpers import (
    MESH_ARM,
    animation_of,
    commands,
    geometry,
    is_triangle_mesh,
    keyframes,
    mesh_file_bytes,
    objects_of,
    page_data,
    sine_track,
    write_npz,
)


@pytest.fixture(scope="module")
def chromium() -> str:
    return chromium_or_skip()


HOSTILE = "</script><script>document.documentElement.setAttribute('data-pwned','1')</script>"


# ----------------------------------------------------------------------------------------------
# scene content
# ----------------------------------------------------------------------------------------------


def test_page_is_self_contained(sr60):
    page = build_animation(sr60, [sine_track("arm")], fps=30)
    # meshcat's viewer is inlined, nothing is loaded from a file or the network
    assert "MeshCat" in page and len(page) > 500_000
    assert not re.search(r"<script[^>]*\bsrc=", page, re.I)
    assert not re.search(r"<link\b|<iframe\b|<img\b", page, re.I)
    assert not re.search(r"\b(?:src|href)=[\"']?(?:https?:|//|file:)", page, re.I)
    assert "default-src 'none'" in page
    assert re.findall(r"<script\b", page, re.I) == ["<script"] * 3


def test_clip_has_every_joint_at_fps(sr60):
    tracks = [sine_track("a", horizon_s=2.0), sine_track("b", horizon_s=1.0, offset=(0, 2, 0))]
    page = build_animation(sr60, tracks, fps=30)
    anims = animation_of(page)
    assert len(anims) == 2 * sr60.n  # one clip per moving joint per arm
    for anim in anims:
        clip = anim["clip"]
        assert clip["fps"] == 30
        assert {tr["name"] for tr in clip["tracks"]} == {".position", ".quaternion"}
        times, quat = keyframes(clip, ".quaternion")
        # 2 s at 30 fps, both ends included; the shorter track holds its last pose
        np.testing.assert_array_equal(times, np.arange(61))
        np.testing.assert_allclose(np.linalg.norm(quat, axis=1), 1.0, atol=1e-6)
        assert keyframes(clip, ".position")[1].shape == (61, 3)
    data = page_data(page)
    assert data["meta"]["n_frames"] == 61
    assert data["meta"]["duration_s"] == pytest.approx(2.0)


def test_keyframes_follow_forward_kinematics(sr60):
    import pinocchio as pin

    track = sine_track("arm", offset=(0.0, 1.5, 0.0))
    page = build_animation(sr60, [track], fps=25)
    model = sr60.arm_model
    data = model.createData()
    jid = model.getJointId("joint4")
    anim = next(a for a in animation_of(page) if a["path"].endswith(f"j{jid:02d}"))
    _, pos = keyframes(anim["clip"], ".position")
    _, quat = keyframes(anim["clip"], ".quaternion")
    # frame 25 is t = 1 s: interpolate the track there and compare with Pinocchio
    q1 = np.array([np.interp(1.0, track.t, track.q[:, j]) for j in range(4)])
    pin.forwardKinematics(model, data, q1)
    np.testing.assert_allclose(pos[25], data.oMi[jid].translation, atol=1e-5)
    expected = pin.Quaternion(data.oMi[jid].rotation).coeffs()  # x, y, z, w as three.js
    assert abs(float(np.dot(quat[25], expected))) == pytest.approx(1.0, abs=1e-6)
    # the arm's root carries the offset
    root = [c for c in commands(page) if c["type"] == "set_transform" and c["path"].count("/") == 3]
    assert np.reshape(root[0]["matrix"], (4, 4)).T[:3, 3].tolist() == [0.0, 1.5, 0.0]


def test_visual_geometry_payload_lines_and_labels(sr60):
    page = build_animation(sr60, [sine_track("worst vertex, without compensator")], fps=10)
    objs = objects_of(page)
    kinds = [o["geometries"][0]["type"] for o in objs.values() if o.get("geometries")]
    n_visuals = len(sr60.visual_model.geometryObjects)
    assert kinds.count("BoxGeometry") + kinds.count("CylinderGeometry") == n_visuals + 1  # payload
    assert any(p.endswith("/payload") for p in objs)
    assert any(p.endswith("/reference_path") for p in objs) is False  # no q_reference given
    assert any(p.endswith("/tool_path") for p in objs)
    texts = [o["textures"][0]["text"] for o in objs.values() if o.get("textures")]
    assert texts == ["worst vertex", "without compensator"]


def test_payload_size_follows_the_mass(sr60):
    def side(mass: float) -> float:
        page = build_animation(sr60, [sine_track("a", payload_mass=mass)], fps=5)
        obj = next(o for p, o in objects_of(page).items() if p.endswith("/payload"))
        return obj["geometries"][0]["width"]

    assert side(4.0) / side(2.0) == pytest.approx(2.0 ** (1 / 3), rel=1e-6)


def test_meshes_are_embedded_as_triangles():
    robot = load_robot(MESH_ARM)
    assert robot.warnings == ()
    page = build_animation(robot, [sine_track("arm")], fps=10)
    meshes = {p.rsplit("/", 1)[1]: o for p, o in objects_of(page).items() if is_triangle_mesh(o)}
    assert sorted(meshes) == ["01_link1_0", "02_link2_0"]
    # Pinocchio's converter embeds the files themselves, for the viewer's STL and OBJ loaders
    assert geometry(meshes["01_link1_0"])["format"] == "stl"
    assert geometry(meshes["02_link2_0"])["format"] == "obj"
    folder = MESH_ARM.parent / "meshes"
    assert mesh_file_bytes(meshes["01_link1_0"]) == (folder / "link1.stl").read_bytes()
    assert mesh_file_bytes(meshes["02_link2_0"]) == (folder / "link2.obj").read_bytes()
    # the file names never reach the page
    assert "link1.stl" not in page and "link2.obj" not in page


def dae_text(vertices: np.ndarray, tris: np.ndarray) -> str:
    """A minimal COLLADA 1.4.1 file with one triangle mesh (metres, z up)."""
    pos = " ".join(f"{x:.6f}" for x in vertices.reshape(-1))
    idx = " ".join(str(i) for i in tris.reshape(-1))
    return f"""<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset><unit name="meter" meter="1"/><up_axis>Z_UP</up_axis></asset>
  <library_geometries><geometry id="g" name="g"><mesh>
    <source id="g-pos"><float_array id="g-pos-array" count="{vertices.size}">{pos}</float_array>
      <technique_common><accessor source="#g-pos-array" count="{len(vertices)}" stride="3">
        <param name="X" type="float"/><param name="Y" type="float"/><param name="Z" type="float"/>
      </accessor></technique_common></source>
    <vertices id="g-vtx"><input semantic="POSITION" source="#g-pos"/></vertices>
    <triangles count="{len(tris)}"><input semantic="VERTEX" source="#g-vtx" offset="0"/>
      <p>{idx}</p></triangles>
  </mesh></geometry></library_geometries>
  <library_visual_scenes><visual_scene id="s"><node id="n"><instance_geometry url="#g"/></node>
  </visual_scene></library_visual_scenes>
  <scene><instance_visual_scene url="#s"/></scene>
</COLLADA>
"""


def test_dae_mesh_is_drawn(tmp_path):
    # a tetrahedron as the flange of the mesh arm (COLLADA, relative path)
    vertices = 0.04 * np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
    tris = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    folder = tmp_path / "arm"
    urdf = mesh_urdf(folder, "meshes/link1.stl")
    (folder / "meshes").mkdir()
    shutil.copy(MESH_ARM.parent / "meshes" / "link1.stl", folder / "meshes" / "link1.stl")
    (folder / "flange.dae").write_text(dae_text(vertices, tris))
    text = urdf.read_text().replace(
        '<geometry><cylinder radius="0.04" length="0.03"/></geometry>',
        '<geometry><mesh filename="flange.dae"/></geometry>',
    )
    urdf.write_text(text)
    robot = load_robot(urdf)
    assert robot.warnings == ()
    page = build_animation(robot, [sine_track("arm")], fps=5)
    flange = [o for p, o in objects_of(page).items() if p.endswith("link4_0")]
    assert len(flange) == 1 and flange[0]["object"]["type"] == "_meshfile_object"
    assert flange[0]["object"]["format"] == "dae"  # drawn by the viewer's COLLADA loader
    assert mesh_file_bytes(flange[0]) == (folder / "flange.dae").read_bytes()


def test_quaternions_match_pinocchio():
    import pinocchio as pin

    rng = np.random.default_rng(3)
    rots = np.array([pin.Quaternion(*rng.normal(size=4)).normalized().matrix() for _ in range(200)])
    rots[:4] = [np.eye(3), np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]), np.diag([-1.0, -1, 1])]
    quats = quaternions_xyzw(rots)
    for r, q in zip(rots, quats, strict=True):
        expected = pin.Quaternion(r).coeffs()
        assert abs(float(np.dot(q, expected))) == pytest.approx(1.0, abs=1e-9)
    # consecutive quaternions keep the same hemisphere (no flips for the interpolation)
    assert np.all(np.sum(quats[1:] * quats[:-1], axis=1) >= 0.0)


def test_ghosts_draw_meshes_as_boxes(tmp_path):
    write_npz(tmp_path / "tr.npz", urdf=MESH_ARM)
    animate_trajectories(tmp_path / "tr.npz", tmp_path / "a.html", view="all", fps=10)
    objs = objects_of((tmp_path / "a.html").read_text())
    meshes = [p for p, o in objs.items() if is_triangle_mesh(o)]
    assert len(meshes) == 2 * 2  # link 1 and link 2 of the two solid arms only
    assert not any("ghost" in p for p in meshes)
    assert any("ghost" in p and p.endswith("link1_0") for p in objs)


def test_oversized_meshes_become_boxes():
    robot = load_robot(MESH_ARM)
    with pytest.warns(UserWarning, match="max_mesh_triangles=10"):
        page = build_animation(robot, [sine_track("arm")], fps=5, max_mesh_triangles=10)
    objs = objects_of(page)
    assert not any(is_triangle_mesh(o) for o in objs.values())
    assert (
        geometry(next(o for p, o in objs.items() if p.endswith("link1_0")))["type"] == "BoxGeometry"
    )


def test_package_map_and_relative_paths_resolve_to_the_same_arm():
    robot = load_robot(MESH_ARM, package_map={"mesh_arm": MESH_ARM.parent})
    assert robot.visual_model is not None
    paths = sorted(Path(g.meshPath).name for g in robot.visual_model.geometryObjects if g.meshPath)
    assert "link1.stl" in paths and "link2.obj" in paths


# ----------------------------------------------------------------------------------------------
# views from trajectories.npz
# ----------------------------------------------------------------------------------------------


def test_worst_and_nominal_vertex():
    y = np.zeros((11, 2))
    q = np.zeros((3, 11, 2))
    q[1] += 0.3
    q[2, :, 0] = np.nan  # diverged: skipped
    assert worst_vertex(q, y) == 1
    with pytest.raises(RenderError, match="diverged"):
        worst_vertex(np.full((2, 11, 2), np.inf), y)
    params = np.array([[2.0, 0.2], [3.0, 0.5], [4.0, 0.8], [3.0, 0.8]])
    assert nominal_vertex(params) == 1
    assert nominal_vertex(params, nominal=[3.0, 0.8]) == 3


def test_default_views_sr60(tmp_path):
    arrays = write_npz(tmp_path / "trajectories.npz", worst=3)
    out = tmp_path / "sub" / "animation.html"
    res = animate_trajectories(tmp_path / "trajectories.npz", out)
    assert isinstance(res, AnimationResult)
    assert res.path == out and out.is_file() and res.size_bytes == out.stat().st_size
    assert res.views == DEFAULT_VIEWS
    assert res.tracks == (
        "nominal vertex, with compensator",
        "worst vertex, without compensator",
        "worst vertex, with compensator",
    )
    assert res.n_frames == 121 and res.fps == 30.0
    assert set(res.timings) >= {"load", "kinematics", "encode", "write", "total"}
    page = out.read_text(encoding="utf-8")
    legend = [e["description"] for e in page_data(page)["tracks"]]
    assert legend[1].startswith("vertex 3: m4=3.5")  # the worst vertex, with its mass
    assert legend[0].startswith("vertex 2: m4=3")  # closest to the centre of the box
    # payload sizes follow m4 of each vertex
    sides = [
        o["geometries"][0]["width"] for p, o in objects_of(page).items() if p.endswith("payload")
    ]
    expected = [(arrays["params"][v, 0] / 2700.0) ** (1 / 3) for v in (2, 3, 3)]
    np.testing.assert_allclose(sides, expected, rtol=1e-6)
    assert sum(p.endswith("reference_path") for p in objects_of(page)) == 3


def test_all_vertices_as_ghosts(tmp_path):
    write_npz(tmp_path / "tr.npz", worst=0)
    res = animate_trajectories(tmp_path / "tr.npz", tmp_path / "a.html", view="all", fps=30)
    ghosts = [n for n in res.tracks if n.startswith("ghost")]
    assert len(ghosts) == 2 * 4  # the 4 other vertices, on both arms
    ghost_clip = next(
        a["clip"] for a in animation_of((tmp_path / "a.html").read_text()) if "ghost" in a["path"]
    )
    # ghosts get 10 keyframes/s (the viewer interpolates), the arms 30
    np.testing.assert_array_equal(keyframes(ghost_clip, ".position")[0], np.arange(0, 121, 3))
    page = (tmp_path / "a.html").read_text()
    opacities = {
        o["materials"][0]["opacity"]
        for p, o in objects_of(page).items()
        if "ghost" in p and o.get("materials") and o["materials"][0]["type"] != "LineBasicMaterial"
    }
    assert opacities and max(opacities) < 0.5
    res = animate_trajectories(
        tmp_path / "tr.npz", tmp_path / "b.html", view="all", fps=10, max_ghosts=2
    )
    assert sum(n.startswith("ghost") for n in res.tracks) == 4
    assert any("max_ghosts" in w for w in res.warnings)


def test_structure_specific_keys_and_nominal_only(tmp_path):
    write_npz(tmp_path / "tr.npz", with_keys=("q_with_two_dof", "q_with_prefilter"))
    res = animate_trajectories(tmp_path / "tr.npz", tmp_path / "a.html", view="worst", fps=10)
    assert res.tracks[1] == "worst vertex, with compensator (two-dof)"
    res = animate_trajectories(
        tmp_path / "tr.npz", tmp_path / "b.html", view="nominal", structure="prefilter", fps=10
    )
    assert res.tracks == ("nominal vertex, with compensator (prefilter)",)
    with pytest.raises(DesignFileError, match="q_with_bogus"):
        animate_trajectories(tmp_path / "tr.npz", tmp_path / "c.html", structure="bogus")


def test_file_written_by_the_simulation_layer(tmp_path):
    # the layout of scara_robust.trajectories.save_trajectories: q_with is the main structure
    from scara_robust.io.trajectories import write_npz_atomic

    arrays = write_npz(tmp_path / "x.npz", with_keys=("q_with_two_dof", "q_with_prefilter"))
    arrays["q_with"] = arrays["q_with_two_dof"]
    arrays["q_with_structure"] = np.array("two-dof")
    arrays["payload_mass"] = arrays["params"][:, 0]
    arrays["urdf"] = np.array(str(paper.sr60_urdf_path()))
    arrays["joint_names"] = np.array(paper.JOINT_NAMES)
    arrays["diverged_without"] = np.zeros(5, dtype=bool)
    write_npz_atomic(tmp_path / "trajectories.npz", arrays)
    res = animate_trajectories(tmp_path / "trajectories.npz", tmp_path / "a.html")
    assert res.tracks[-1] == "worst vertex, with compensator (two-dof)"
    assert res.warnings == ()


def test_diverged_vertices_are_skipped_with_a_warning(tmp_path):
    arrays = write_npz(tmp_path / "tr.npz", worst=1)
    q = arrays["q_without"].copy()
    q[4, 50:, 0] = np.nan
    np.savez(tmp_path / "tr.npz", **{**arrays, "q_without": q})  # type: ignore[arg-type]
    res = animate_trajectories(tmp_path / "tr.npz", tmp_path / "a.html", view="all", fps=10)
    assert any("[4] diverged" in w for w in res.warnings)
    assert not any("vertex 4:" in n and "without" in n for n in res.tracks)


def test_urdf_from_the_file_and_mass_parameter_by_name(tmp_path):
    write_npz(tmp_path / "tr.npz", urdf=MESH_ARM, param_names=("mass", "Fv1", "Fv2", "Fv3", "Fv4"))
    res = animate_trajectories(tmp_path / "tr.npz", tmp_path / "a.html", fps=10)
    page = (tmp_path / "a.html").read_text()
    assert page_data(page)["meta"]["robot"] == "mesh_arm"
    assert not any("mass parameter" in w for w in res.warnings)
    write_npz(tmp_path / "tr2.npz", param_names=("a", "b", "c", "d", "e"))
    res = animate_trajectories(tmp_path / "tr2.npz", tmp_path / "b.html", fps=10)
    assert any("payload-mass parameter" in w for w in res.warnings)


def test_payload_mass_array_and_relative_urdf(tmp_path):
    folder = tmp_path / "results"
    folder.mkdir()
    shutil.copytree(MESH_ARM.parent, folder / "mesh_arm")
    masses = np.array([1.0, 2.0, 4.0, 8.0, 16.0])
    write_npz(
        folder / "tr.npz",
        urdf=Path("mesh_arm") / "mesh_arm.urdf",  # relative to the npz's folder
        worst=4,
        extra={
            "payload_mass": masses,
            "joint_names": np.array(["shoulder", "elbow", "quill", "wrist"]),
        },
    )
    res = animate_trajectories(folder / "tr.npz", tmp_path / "a.html", view="worst", fps=10)
    page = res.path.read_text()
    assert page_data(page)["meta"]["robot"] == "mesh_arm"
    sides = [geometry(o)["width"] for p, o in objects_of(page).items() if p.endswith("payload")]
    np.testing.assert_allclose(sides, [(16.0 / 2700.0) ** (1 / 3)] * 2, rtol=1e-6)


def test_trajectories_of_another_robot_are_refused(tmp_path):
    write_npz(tmp_path / "tr.npz", extra={"joint_names": np.array(["a", "b", "c", "d"])})
    with pytest.raises(DesignFileError, match="joints"):
        animate_trajectories(tmp_path / "tr.npz", tmp_path / "a.html")


def test_bad_inputs(tmp_path, sr60):
    with pytest.raises(DesignFileError, match="not found"):
        animate_trajectories(tmp_path / "missing.npz", tmp_path / "a.html")
    np.savez(
        tmp_path / "obj.npz",
        t=np.zeros(3),
        q_without=np.array([object()], dtype=object),
        y_model=np.zeros((3, 4)),
    )
    with pytest.raises(DesignFileError, match="refused"):
        animate_trajectories(tmp_path / "obj.npz", tmp_path / "a.html")
    np.savez(tmp_path / "short.npz", t=np.zeros(3))
    with pytest.raises(DesignFileError, match="q_without"):
        animate_trajectories(tmp_path / "short.npz", tmp_path / "a.html")
    write_npz(tmp_path / "tr.npz")
    with pytest.raises(RenderError, match="unknown view"):
        animate_trajectories(tmp_path / "tr.npz", tmp_path / "a.html", view="sideways")  # type: ignore[arg-type]
    with pytest.raises(RenderError, match="joint columns"):
        build_animation(sr60, [sine_track("a", n=3)])
    with pytest.raises(RenderError, match="non-finite"):
        Track("a", np.full((3, 4), np.nan), np.arange(3.0))
    with pytest.raises(RenderError, match="increasing"):
        Track("a", np.zeros((3, 4)), np.array([0.0, 1.0, 1.0]))
    with pytest.raises(RenderError, match="fps"):
        build_animation(sr60, [sine_track("a")], fps=0)
    with pytest.raises(RenderError, match="max_frames"):
        build_animation(sr60, [sine_track("a")], fps=1000, max_frames=100)
    with pytest.raises(RenderError, match="at least one"):
        build_animation(sr60, [])


def test_no_network_port_is_bound(tmp_path, monkeypatch):
    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("animate must not open a socket or start a process")

    write_npz(tmp_path / "tr.npz")
    monkeypatch.setattr(socket.socket, "bind", refuse)
    monkeypatch.setattr(socket.socket, "connect", refuse)
    monkeypatch.setattr(socket.socket, "listen", refuse)
    monkeypatch.setattr(subprocess, "Popen", refuse)  # no meshcat server process either
    res = animate_trajectories(tmp_path / "tr.npz", tmp_path / "a.html", fps=10)
    assert res.size_bytes > 0


# ----------------------------------------------------------------------------------------------
# safety: injection and path escapes
# ----------------------------------------------------------------------------------------------


def hostile_sr60(tmp_path: Path, name: str) -> Path:
    from xml.sax.saxutils import quoteattr

    text = paper.sr60_urdf_path().read_text()
    text = text.replace('<robot name="bosch_turboscara_sr60">', f"<robot name={quoteattr(name)}>")
    path = tmp_path / "hostile.urdf"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize(
    "name",
    [
        HOSTILE,
        "</SCRIPT ><!--<script>",
        "a\u2028b\u2029c & <b>bold</b> \"q\" 'q'",
        "]]></style><img src=x onerror=alert(1)>",
    ],
)
def test_robot_name_is_data_not_markup(tmp_path, name):
    urdf = hostile_sr60(tmp_path, name)
    robot = load_robot(urdf)
    assert robot.name == name
    page = build_animation(robot, [sine_track(name + ", label")], fps=5)
    # nothing closes or opens an element: exactly our three scripts and one <title>
    assert len(re.findall(r"<script", page, re.I)) == 3
    assert len(re.findall(r"</script", page, re.I)) == 3
    assert len(re.findall(r"<!--", page)) == 0
    assert len(re.findall(r"<img|<b>|<style", page, re.I)) == 1  # our own <style>
    assert "\u2028" not in page and "\u2029" not in page
    # ...and the strings survive as data
    data = page_data(page)
    assert data["title"] == name
    assert data["tracks"][0]["name"] == name + ", label"
    title = re.search(r"<title>(.*?)</title>", page, re.S)
    assert title is not None and "<" not in title.group(1)


def test_json_for_script_escapes():
    text = json_for_script({"s": "</script>\u2028\u2029&<!--"})
    assert not set("<>&") & set(text)
    assert "\u2028" not in text and "\u2029" not in text
    assert json.loads(text) == {"s": "</script>\u2028\u2029&<!--"}


@settings(max_examples=300, deadline=None)
@given(st.text())
def test_json_for_script_is_inert_for_any_text(text):
    out = json_for_script({"title": text, "tracks": [text]})
    assert not set("<>&\u2028\u2029") & set(out)
    assert out.isascii()
    assert json.loads(out) == {"title": text, "tracks": [text]}


def mesh_urdf(folder: Path, filename: str) -> Path:
    """A copy of the mesh arm whose link1 mesh is ``filename``."""
    folder.mkdir(parents=True, exist_ok=True)
    text = MESH_ARM.read_text().replace('filename="meshes/link1.stl"', f'filename="{filename}"')
    text = text.replace("package://mesh_arm/meshes/link2.obj", "link2.obj")
    shutil.copy(MESH_ARM.parent / "meshes" / "link2.obj", folder / "link2.obj")
    path = folder / "arm.urdf"
    path.write_text(text)
    return path


@pytest.mark.parametrize("kind", ["dotdot", "absolute", "package", "package_ancestor"])
def test_mesh_paths_outside_the_urdf_folder_are_refused(tmp_path, kind):
    secret = tmp_path / "private" / "secret.stl"
    secret.parent.mkdir()
    shutil.copy(MESH_ARM.parent / "meshes" / "link1.stl", secret)
    filename = {
        "dotdot": "../../private/secret.stl",
        "absolute": str(secret),
        "package": "package://arm/../../private/secret.stl",
        # a "package" found by name above the URDF (here: the test's temporary folder)
        "package_ancestor": f"package://{tmp_path.name}/private/secret.stl",
    }[kind]
    urdf = mesh_urdf(tmp_path / "shared" / "arm", filename)
    write_npz(tmp_path / "tr.npz", urdf=urdf)
    out = tmp_path / "a.html"
    with pytest.raises(UnsafePathError, match="outside"):
        animate_trajectories(tmp_path / "tr.npz", out, package_map={"arm": urdf.parent})
    assert not out.exists()
    # explicitly allowed: drawn
    res = animate_trajectories(
        tmp_path / "tr.npz", out, package_map={"arm": urdf.parent}, allow_outside_paths=True
    )
    meshes = [p for p, o in objects_of(out.read_text()).items() if is_triangle_mesh(o)]
    assert res.size_bytes > 0 and any(p.endswith("link1_0") for p in meshes)


@pytest.mark.parametrize("manifest", [True, False])
def test_sibling_ros_package_needs_a_manifest(tmp_path, manifest):
    # a catkin-style workspace: src/arm_description/urdf/arm.urdf uses package://arm_meshes/...
    meshes = tmp_path / "ws" / "src" / "arm_meshes"
    meshes.mkdir(parents=True)
    shutil.copy(MESH_ARM.parent / "meshes" / "link1.stl", meshes / "link1.stl")
    if manifest:
        (meshes / "package.xml").write_text("<package><name>arm_meshes</name></package>")
    urdf = mesh_urdf(
        tmp_path / "ws" / "src" / "arm_description" / "urdf", "package://arm_meshes/link1.stl"
    )
    write_npz(tmp_path / "tr.npz", urdf=urdf)
    if manifest:
        res = animate_trajectories(tmp_path / "tr.npz", tmp_path / "a.html", fps=10)
        assert res.warnings == ()
    else:
        with pytest.raises(UnsafePathError, match=r"package\.xml"):
            animate_trajectories(tmp_path / "tr.npz", tmp_path / "a.html", fps=10)
        # the package map says where the package is: fine
        res = animate_trajectories(
            tmp_path / "tr.npz", tmp_path / "a.html", fps=10, package_map={"arm_meshes": meshes}
        )
        assert res.warnings == ()


def test_missing_mesh_warns_and_draws_a_box(tmp_path):
    urdf = mesh_urdf(tmp_path / "arm", "meshes/not_there.stl")
    write_npz(tmp_path / "tr.npz", urdf=urdf)
    res = animate_trajectories(tmp_path / "tr.npz", tmp_path / "a.html", fps=10)
    assert any("not_there.stl" in w and "box" in w for w in res.warnings)
    objs = objects_of((tmp_path / "a.html").read_text())
    link1 = [o for p, o in objs.items() if p.endswith("link1_0")]
    assert link1 and all(geometry(o)["type"] == "BoxGeometry" for o in link1)


# ----------------------------------------------------------------------------------------------
# headless Chromium
# ----------------------------------------------------------------------------------------------


@pytest.mark.browser
def test_browser_sr60_worst_and_nominal(chromium, tmp_path):
    write_npz(tmp_path / "tr.npz", horizon_s=6.0)
    res = animate_trajectories(tmp_path / "tr.npz", tmp_path / "animation.html")
    assert len(res.tracks) == 3
    marks = check_drawn(chromium, res.path, tmp_path, 3, {**ORANGE, **BLUE})
    assert int(marks["data-scara-clips"]) == 3 * 4
    assert float(marks["data-scara-duration"]) == pytest.approx(6.0, abs=0.05)


@pytest.mark.browser
def test_browser_mesh_arm(chromium, tmp_path):
    write_npz(tmp_path / "tr.npz", urdf=MESH_ARM, horizon_s=3.0)
    res = animate_trajectories(
        tmp_path / "tr.npz",
        tmp_path / "animation.html",
        view="worst",
        package_map={"mesh_arm": MESH_ARM.parent},
    )
    assert res.warnings == ()
    # link 1 (STL) is orange and link 2 (OBJ) blue: both colours prove the meshes are drawn
    marks = check_drawn(chromium, res.path, tmp_path, 2, {**ORANGE, **BLUE})
    assert int(marks["data-scara-clips"]) == 2 * 4


@pytest.mark.browser
def test_browser_hostile_name_runs_no_script(chromium, tmp_path):
    urdf = hostile_sr60(tmp_path, HOSTILE)
    write_npz(tmp_path / "tr.npz", urdf=urdf, horizon_s=2.0)
    res = animate_trajectories(tmp_path / "tr.npz", tmp_path / "a.html", view="nominal")
    marks = dom_marks(chromium, res.path)
    assert marks["data-scara-status"] == "ready"
    assert "data-pwned" not in marks
    dom = run_chromium(chromium, res.path, "--dump-dom")
    title = re.search(r'<h1 id="scara-title">(.*?)</h1>', dom, re.S)
    assert title is not None and "&lt;/script&gt;" in title.group(1)  # shown as text


@pytest.mark.browser
def test_browser_without_webgl_explains_itself(chromium, tmp_path):
    write_npz(tmp_path / "tr.npz", horizon_s=1.0)
    res = animate_trajectories(tmp_path / "tr.npz", tmp_path / "a.html", view="nominal")
    dom = run_chromium(chromium, res.path, "--disable-webgl", "--dump-dom")
    assert 'data-scara-status="error"' in dom
    assert re.search(r'<div id="scara-error">[^<]*needs a browser with WebGL', dom)
