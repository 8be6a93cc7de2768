"""ROS package resolution as ROS does it, and mesh paths that escape their package."""

from __future__ import annotations

import shutil

import pytest

from scara_robust.errors import UnsafePathError
from scara_robust.model.packages import PackageResolver
from scara_robust.model.robot import load_robot

from .conftest import DATA

STL = DATA / "mesh_arm" / "meshes" / "link1.stl"


def manifest(folder, name):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "package.xml").write_text(f"<package format='3'><name>{name}</name></package>")


def arm(folder, filename):
    """The rotated RRRP test arm with one mesh on its base link."""
    folder.mkdir(parents=True, exist_ok=True)
    text = (
        (DATA / "scara_rrrp_rotated.urdf")
        .read_text()
        .replace(
            '<link name="base"/>',
            f'<link name="base"><visual><geometry><mesh filename="{filename}"/></geometry></visual></link>',
        )
    )
    path = folder / "arm.urdf"
    path.write_text(text)
    return path


def test_order_of_lookup(tmp_path):
    env = {
        "ROS_PACKAGE_PATH": str(tmp_path / "rpp"),
        "AMENT_PREFIX_PATH": str(tmp_path / "install"),
    }
    manifest(tmp_path / "repo", "desc")  # ancestor named by its manifest
    manifest(tmp_path / "rpp" / "src" / "deep" / "meshes_pkg", "meshes_pkg")
    manifest(tmp_path / "install" / "share" / "ros2_pkg", "ros2_pkg")
    manifest(tmp_path / "repo" / "sibling", "sibling")
    r = PackageResolver(tmp_path / "repo" / "urdf", {"mapped": tmp_path}, environ=env)
    assert r.find("mapped").how == "package map"
    assert r.find("desc").root == (tmp_path / "repo").resolve()
    assert r.find("desc").how == "package.xml above the URDF"
    assert r.find("sibling").how == "package beside the URDF"
    assert r.find("meshes_pkg").how == "ROS_PACKAGE_PATH"
    assert r.find("ros2_pkg").how == "AMENT_PREFIX_PATH"
    missing = r.find("nowhere")
    assert missing.root is None
    assert (
        "ROS_PACKAGE_PATH" in missing.where_looked()
        and "AMENT_PREFIX_PATH" in missing.where_looked()
    )


def test_a_manifest_counts_only_when_its_name_matches(tmp_path):
    manifest(tmp_path / "arm_meshes", "other_name")
    shutil.copy(STL, tmp_path / "arm_meshes" / "link.stl")
    urdf = arm(tmp_path / "arm_description", "package://arm_meshes/link.stl")
    # the folder is called arm_meshes but is not that package: not read, with the reason
    with pytest.raises(UnsafePathError, match=r"no package.xml naming 'arm_meshes'"):
        load_robot(urdf)
    # without visuals the meshes are not needed: a warning, no error
    robot = load_robot(urdf, load_visuals=False)
    assert any("arm_meshes" in w for w in robot.warnings)


def test_package_folder_name_does_not_matter(tmp_path):
    manifest(tmp_path / "checkout-2024", "arm_description")
    shutil.copy(STL, tmp_path / "checkout-2024" / "link.stl")
    urdf = arm(tmp_path / "checkout-2024" / "urdf", "package://arm_description/link.stl")
    robot = load_robot(urdf)
    assert robot.warnings == ()
    assert robot.package_roots["arm_description"] == (tmp_path / "checkout-2024").resolve()


@pytest.mark.parametrize(
    "filename",
    [
        "package://arm_description/../../secret.stl",
        "ABSOLUTE",
        "package://arm_description/link_up.stl",
    ],
)
def test_escapes_after_resolution_are_refused(tmp_path, filename):
    secret = tmp_path / "secret.stl"
    shutil.copy(STL, secret)
    pkg = tmp_path / "ws" / "arm_description"
    manifest(pkg, "arm_description")
    (pkg / "link_up.stl").symlink_to(secret)  # a symlink climbing out of the package
    urdf = arm(pkg / "urdf", str(secret) if filename == "ABSOLUTE" else filename)
    with pytest.raises(UnsafePathError, match="outside"):
        load_robot(urdf)
    assert load_robot(urdf, allow_outside_paths=True).warnings == ()
    # not read without visuals: a warning only
    assert any("not read" in w for w in load_robot(urdf, load_visuals=False).warnings)


def test_missing_package_and_mesh_warn_once(tmp_path):
    text = (DATA / "scara_rrrp_rotated.urdf").read_text()
    for link in ("l1", "l2", "l3"):
        text = text.replace(
            f'<link name="{link}">',
            f'<link name="{link}"><visual><geometry><mesh filename="package://gone/{link}.stl"/>'
            "</geometry></visual>",
        )
    path = tmp_path / "arm.urdf"
    path.write_text(text)
    robot = load_robot(path, environ={})
    (warning,) = robot.warnings
    assert "package 'gone'" in warning and "drawn as boxes" in warning
    assert robot.visual_model is not None and robot.visual_model.ngeoms == 3


def test_unreadable_mesh_is_a_warning(tmp_path):
    (tmp_path / "broken.stl").write_bytes(b"solid x\nthis is not an stl\n")
    urdf = arm(tmp_path, "broken.stl")
    robot = load_robot(urdf)
    assert any("cannot be read" in w for w in robot.warnings)
