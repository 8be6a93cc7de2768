"""Every geometry type drawn as itself: the converted scene objects, the COLLADA safety checks,
and a headless-Chromium screenshot in which each shape is measured (fill of its bounding box,
aspect ratio) against the shape it must be, not the box that used to stand in for it."""

from __future__ import annotations

import colorsys
import dataclasses
import struct
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest

from scara_robust.model.robot import Robot, load_robot
from scara_robust.render.animate import AnimationSettings, Track, make_animation
from scara_robust.render.geometry import GeometrySettings, visual_parts
from scara_robust.render.scene import SceneSettings

from .browser import GUI_PANEL_PX, chromium_or_skip, screenshot


@pytest.fixture(scope="module")
def chromium() -> str:
    return chromium_or_skip()


def cube_stl(path: Path, side: float) -> None:
    """A binary STL cube of edge ``side`` [m] centred on the origin."""
    h = side / 2
    v = np.array([[x, y, z] for x in (-h, h) for y in (-h, h) for z in (-h, h)])
    faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
             (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]  # fmt: skip
    out = bytearray(b"scara-robust test cube".ljust(80, b" ")) + struct.pack("<I", len(faces))
    for f in faces:
        a, b, c = v[list(f)]
        n = np.cross(b - a, c - a)
        n = n / np.linalg.norm(n)
        out += struct.pack("<12fH", *n, *a, *b, *c, 0)
    path.write_bytes(bytes(out))


def cube_dae(side: float, rgb: tuple[float, float, float], texture: str | None = None) -> str:
    """A COLLADA cube whose colour comes from its own material (a Lambert effect)."""
    h = side / 2
    v = [[x, y, z] for x in (-h, h) for y in (-h, h) for z in (-h, h)]
    tris = [0, 1, 3, 0, 3, 2, 4, 6, 7, 4, 7, 5, 0, 4, 5, 0, 5, 1,
            2, 3, 7, 2, 7, 6, 0, 2, 6, 0, 6, 4, 1, 5, 7, 1, 7, 3]  # fmt: skip
    pos = " ".join(f"{c:.5f}" for p in v for c in p)
    images = (
        f'<library_images><image id="img"><init_from>{texture}</init_from></image></library_images>'
        if texture
        else ""
    )
    return f"""<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset><unit name="meter" meter="1"/><up_axis>Z_UP</up_axis></asset>
  {images}
  <library_effects><effect id="fx"><profile_COMMON><technique sid="common"><lambert>
    <diffuse><color>{rgb[0]} {rgb[1]} {rgb[2]} 1</color></diffuse>
  </lambert></technique></profile_COMMON></effect></library_effects>
  <library_materials><material id="mat" name="mat"><instance_effect url="#fx"/></material>
  </library_materials>
  <library_geometries><geometry id="g" name="g"><mesh>
    <source id="g-pos"><float_array id="g-pos-array" count="24">{pos}</float_array>
      <technique_common><accessor source="#g-pos-array" count="8" stride="3">
        <param name="X" type="float"/><param name="Y" type="float"/><param name="Z" type="float"/>
      </accessor></technique_common></source>
    <vertices id="g-vtx"><input semantic="POSITION" source="#g-pos"/></vertices>
    <triangles material="m" count="12"><input semantic="VERTEX" source="#g-vtx" offset="0"/>
      <p>{" ".join(map(str, tris))}</p></triangles>
  </mesh></geometry></library_geometries>
  <library_visual_scenes><visual_scene id="s"><node id="n"><instance_geometry url="#g">
    <bind_material><technique_common><instance_material symbol="m" target="#mat"/>
    </technique_common></bind_material></instance_geometry></node></visual_scene>
  </library_visual_scenes>
  <scene><instance_visual_scene url="#s"/></scene>
</COLLADA>
"""


#: name: (hue [deg], URDF colour or None for the DAE's own material)
SHAPES = {
    "box": (0.0, "0.90 0.08 0.08 1"),
    "cylinder": (120.0, "0.10 0.80 0.10 1"),
    "sphere": (225.0, "0.10 0.25 0.95 1"),
    "capsule": (55.0, "0.90 0.85 0.05 1"),
    "convex": (185.0, "0.05 0.80 0.85 1"),
    "stl_scaled": (28.0, "0.95 0.50 0.02 1"),
    "dae": (300.0, None),
}
Y_POSITIONS = dict(zip(SHAPES, np.linspace(1.2, -1.2, len(SHAPES)), strict=True))


def shapes_arm(folder: Path, texture: str | None = None) -> Robot:
    """A two-joint arm (out of sight) whose base carries one of each geometry type, side by side along y.

    URDF has elements for boxes, cylinders, spheres and meshes; the capsule and the convex
    hull (which URDF cannot express) join the Pinocchio geometry model the way other loaders
    (SRDF, code) add them.
    """
    folder.mkdir(parents=True, exist_ok=True)
    cube_stl(folder / "cube.stl", 0.14)
    (folder / "cube.dae").write_text(cube_dae(0.2, (0.85, 0.1, 0.85), texture))

    def visual(name: str, geometry: str) -> str:
        y = Y_POSITIONS[name]
        color = SHAPES[name][1]
        material = f'<material name="{name}"><color rgba="{color}"/></material>' if color else ""
        return (
            f'<visual name="{name}"><origin xyz="0 {y:.3f} 0"/><geometry>{geometry}</geometry>'
            f"{material}</visual>"
        )

    urdf = f"""<?xml version="1.0"?>
<robot name="shapes">
  <link name="base">
    {visual("box", '<box size="0.2 0.2 0.2"/>')}
    {visual("cylinder", '<cylinder radius="0.08" length="0.25"/>')}
    {visual("sphere", '<sphere radius="0.11"/>')}
    {visual("stl_scaled", '<mesh filename="cube.stl" scale="1 2 1"/>')}
    {visual("dae", '<mesh filename="cube.dae"/>')}
  </link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 -1"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/>
  </joint>
  <link name="l1"><inertial><mass value="1"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.3 0 0"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/>
  </joint>
  <link name="l2"><inertial><mass value="1"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
</robot>
"""
    (folder / "shapes.urdf").write_text(urdf)
    robot = load_robot(folder / "shapes.urdf", payload=None)
    visual_model = robot.visual_model.copy()
    capsule = coal.Capsule(0.1, 0.05)  # radius, length of the cylindrical part
    points = coal.StdVec_Vec3s()
    for p in 0.13 * np.vstack([np.eye(3), -np.eye(3)]):
        points.append(p)
    octahedron = coal.ConvexBase.convexHull(points, True, "Qt")
    for name, shape in (("capsule", capsule), ("convex", octahedron)):
        placement = pin.SE3(np.eye(3), np.array([0.0, Y_POSITIONS[name], 0.0]))
        obj = pin.GeometryObject(name, 0, placement, shape)
        rgba = [float(x) for x in SHAPES[name][1].split()]  # type: ignore[union-attr]
        obj.meshColor = np.array(rgba)
        visual_model.addGeometryObject(obj)
    return dataclasses.replace(robot, visual_model=visual_model)


def test_every_geometry_type_is_converted_to_itself(tmp_path):
    robot = shapes_arm(tmp_path / "arm")
    warnings: list[str] = []
    parts = {p.name.split("_", 1)[1]: p for p in visual_parts(
        robot.arm_model, robot.visual_model, GeometrySettings(), warnings
    )}  # fmt: skip
    assert warnings == []
    kinds = {name: (p.kind, p.obj["geometries"][0]["type"] if p.obj["geometries"] else p.obj["object"]["type"]) for name, p in parts.items()}  # fmt: skip
    assert kinds["base_0"] == ("shape", "BoxGeometry")
    assert kinds["base_1"] == ("shape", "CylinderGeometry")
    assert kinds["base_2"] == ("shape", "SphereGeometry")
    assert kinds["base_3"] == ("mesh file", "_meshfile")
    assert kinds["base_4"] == ("collada", "_meshfile_object")
    assert kinds["capsule"][0] == "shape" and kinds["capsule"][1] == "BufferGeometry"
    assert kinds["convex"] == ("triangles", "BufferGeometry")
    # the STL is drawn from the file itself: its URDF scale goes into the placement
    np.testing.assert_allclose(np.diag(parts["base_3"].placement)[:3], [1.0, 2.0, 1.0])
    # the DAE keeps its own material: no override material in the object
    assert parts["base_4"].obj["materials"] == []
    # the octahedron is 8 triangles, not its bounding box (12)
    index = parts["convex"].obj["geometries"][0]["data"]["index"]
    assert np.frombuffer(index["array"].data, dtype=np.uint32).size == 8 * 3


@pytest.mark.parametrize("problem", ["outside", "absolute", "missing", "uri", "entity"])
def test_collada_files_are_checked_before_conversion(tmp_path, problem):
    (tmp_path / "secret.png").write_bytes(b"\x89PNG secret")
    texture = {
        "outside": "../secret.png",
        "absolute": str(tmp_path / "secret.png"),
        "missing": "nowhere.png",
        "uri": "https://example.invalid/t.png",
        "entity": None,
    }[problem]
    robot = shapes_arm(tmp_path / "arm", texture=texture)
    if problem == "entity":
        dae = tmp_path / "arm" / "cube.dae"
        text = dae.read_text().replace(
            '<?xml version="1.0" encoding="utf-8"?>',
            '<?xml version="1.0"?><!DOCTYPE c [<!ENTITY x "boom">]>',
        )
        dae.write_text(text)
    warnings: list[str] = []
    parts = visual_parts(robot.arm_model, robot.visual_model, GeometrySettings(), warnings)
    dae_part = next(p for p in parts if p.name.endswith("base_4"))
    assert any("COLLADA" in w and "drawn as its triangles" in w for w in warnings), warnings
    assert dae_part.kind == "triangles"  # Pinocchio's triangles, never the file's text
    assert "secret" not in repr(dae_part.obj)
    if problem == "outside":
        allowed: list[str] = []
        settings = GeometrySettings(allow_outside_paths=True)
        parts = visual_parts(robot.arm_model, robot.visual_model, settings, allowed)
        assert next(p for p in parts if p.name.endswith("base_4")).kind == "collada"


def silhouette(shot: np.ndarray, hue_deg: float, tol_deg: float = 14.0) -> np.ndarray:
    """Pixels of a saturated colour of the given hue."""
    rgb = shot.astype(float) / 255.0
    flat = rgb.reshape(-1, 3)
    hsv = np.array([colorsys.rgb_to_hsv(*px) for px in flat]).reshape(rgb.shape)
    diff = np.abs((hsv[..., 0] * 360.0 - hue_deg + 180.0) % 360.0 - 180.0)
    return (diff < tol_deg) & (hsv[..., 1] > 0.45) & (hsv[..., 2] > 0.15)


def measure(mask: np.ndarray) -> tuple[int, float, float]:
    """Pixel count, fill of the bounding box and its aspect (width / height)."""
    rows, cols = np.nonzero(mask)
    if rows.size == 0:
        return 0, 0.0, 0.0
    # drop isolated stray pixels: keep rows and columns holding at least 3 of them
    rows_ok = np.flatnonzero(np.bincount(rows) >= 3)
    cols_ok = np.flatnonzero(np.bincount(cols) >= 3)
    height = rows_ok.max() - rows_ok.min() + 1
    width = cols_ok.max() - cols_ok.min() + 1
    return int(rows.size), rows.size / float(width * height), width / float(height)


def still_shot(chromium: str, robot: Robot, folder: Path, distance_m: float) -> np.ndarray:
    """Screenshot of ``robot`` at rest, seen along -x from ``distance_m`` (controls blanked)."""
    t = np.linspace(0.0, 1.0, 11)
    track = Track("still", np.zeros((t.size, robot.n)), t, show_label=False, show_path=False)
    scene = SceneSettings(fps=10, camera_position=(distance_m, 0.0, 0.0))
    animation = make_animation(robot, [track], AnimationSettings(scene=scene))
    assert animation.warnings == ()
    page = animation.save(folder / "still.html")
    assert "default-src 'none'" in page.read_text()  # the CSP of every page
    shot = screenshot(chromium, page, folder / "still.png").copy()
    shot[: GUI_PANEL_PX[1], -GUI_PANEL_PX[0] :] = 255  # the controls
    return shot.astype(np.uint8)


@pytest.mark.browser
def test_browser_draws_every_shape_as_itself(chromium, tmp_path):
    # look along -x from 2.6 m at the height of the shapes: y to the left, z up
    shot = still_shot(chromium, shapes_arm(tmp_path / "arm"), tmp_path, 2.6)
    found = {}
    for name, (hue, _) in SHAPES.items():
        found[name] = measure(silhouette(shot, hue))
    for name, (count, _, _) in found.items():
        assert count > 300, f"{name} is not drawn ({count} pixels): {found}"
    fill = {k: v[1] for k, v in found.items()}
    aspect = {k: v[2] for k, v in found.items()}
    # a box and a cylinder seen from the side fill their bounding box
    assert fill["box"] > 0.9 and fill["cylinder"] > 0.88, found
    assert 0.55 < aspect["cylinder"] < 0.75, found  # 0.16 m wide, 0.25 m tall
    # a sphere fills pi/4 of its square; a capsule (r 0.1, body 0.05) 0.83 of its 0.2 x 0.25
    assert 0.70 < fill["sphere"] < 0.86 and 0.88 < aspect["sphere"] < 1.12, found
    assert 0.75 < fill["capsule"] < 0.9 and 0.7 < aspect["capsule"] < 0.9, found
    # the octahedron seen along an axis is a diamond: half its square
    assert 0.4 < fill["convex"] < 0.65 and 0.85 < aspect["convex"] < 1.15, found
    # the STL cube with scale 1 2 1 is twice as wide as tall
    assert 1.7 < aspect["stl_scaled"] < 2.3, found
    # the DAE is drawn in the magenta of its own material (the URDF gives it none)
    assert fill["dae"] > 0.85, found


def textured_quad_dae(texture: str) -> str:
    """A COLLADA square (0.3 m, facing +x) whose colour comes from a texture image only."""
    return f"""<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset><unit name="meter" meter="1"/><up_axis>Z_UP</up_axis></asset>
  <library_images><image id="img"><init_from>{texture}</init_from></image></library_images>
  <library_effects><effect id="fx"><profile_COMMON>
    <newparam sid="surf"><surface type="2D"><init_from>img</init_from></surface></newparam>
    <newparam sid="samp"><sampler2D><source>surf</source></sampler2D></newparam>
    <technique sid="common"><lambert><emission><color>0.3 0.3 0.3 1</color></emission>
      <diffuse><texture texture="samp" texcoord="UV"/></diffuse></lambert></technique>
  </profile_COMMON></effect></library_effects>
  <library_materials><material id="mat"><instance_effect url="#fx"/></material></library_materials>
  <library_geometries><geometry id="g"><mesh>
    <source id="pos"><float_array id="pos-a" count="12">0 -0.15 -0.15 0 0.15 -0.15 0 0.15 0.15 0 -0.15 0.15</float_array>
      <technique_common><accessor source="#pos-a" count="4" stride="3">
        <param name="X" type="float"/><param name="Y" type="float"/><param name="Z" type="float"/>
      </accessor></technique_common></source>
    <source id="uv"><float_array id="uv-a" count="8">0 0 1 0 1 1 0 1</float_array>
      <technique_common><accessor source="#uv-a" count="4" stride="2">
        <param name="S" type="float"/><param name="T" type="float"/>
      </accessor></technique_common></source>
    <vertices id="vtx"><input semantic="POSITION" source="#pos"/></vertices>
    <triangles material="m" count="4">
      <input semantic="VERTEX" source="#vtx" offset="0"/>
      <input semantic="TEXCOORD" source="#uv" offset="1" set="0"/>
      <p>0 0 1 1 2 2 0 0 2 2 3 3 0 0 2 2 1 1 0 0 3 3 2 2</p></triangles>
  </mesh></geometry></library_geometries>
  <library_visual_scenes><visual_scene id="s"><node id="n"><instance_geometry url="#g">
    <bind_material><technique_common><instance_material symbol="m" target="#mat">
      <bind_vertex_input semantic="UV" input_semantic="TEXCOORD" input_set="0"/>
    </instance_material></technique_common></bind_material></instance_geometry></node>
  </visual_scene></library_visual_scenes>
  <scene><instance_visual_scene url="#s"/></scene>
</COLLADA>
"""


@pytest.mark.browser
def test_browser_draws_a_collada_texture_under_the_page_csp(chromium, tmp_path):
    from PIL import Image

    folder = tmp_path / "tex"
    (folder / "textures").mkdir(parents=True)
    Image.new("RGB", (4, 4), (20, 200, 40)).save(folder / "textures" / "green.png")
    (folder / "quad.dae").write_text(textured_quad_dae("textures/green.png"))
    urdf = folder / "quad.urdf"
    urdf.write_text(
        """<?xml version="1.0"?><robot name="quad"><link name="base">
  <visual><geometry><mesh filename="quad.dae"/></geometry></visual></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 -1"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <link name="l1"><inertial><mass value="1"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.3 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <link name="l2"><inertial><mass value="1"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
</robot>"""
    )
    shot = still_shot(chromium, load_robot(urdf, payload=None), tmp_path, 1.2)
    green = silhouette(shot, 128.0, tol_deg=20.0)
    count, fill, aspect = measure(green)
    assert count > 2000, f"the texture's green is not drawn ({count} pixels)"
    assert fill > 0.85 and 0.8 < aspect < 1.25  # the square, in the texture's colour
