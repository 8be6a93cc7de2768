"""Regenerate the meshes of the test arm: ``python tests/data/mesh_arm/make_meshes.py``.

* ``meshes/link1.stl``: binary STL, a hexagonal prism 0.5 m long along x (link 1's beam);
* ``meshes/link2.obj``: Wavefront OBJ, a tapered square beam 0.4 m long along x (link 2).

Both are written with numpy only, so that the test data can be checked and rebuilt without a CAD
tool.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def prism(
    length: float, radius_start: float, radius_end: float, sides: int
) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (N, 3) and outward triangles (M, 3) of a closed prism along +x."""
    ang = np.linspace(0.0, 2.0 * np.pi, sides, endpoint=False) + np.pi / sides
    ring = np.column_stack([np.cos(ang), np.sin(ang)])
    v0 = np.column_stack([np.zeros(sides), radius_start * ring])
    v1 = np.column_stack([np.full(sides, length), radius_end * ring])
    vertices = np.vstack([v0, v1, [[0.0, 0.0, 0.0]], [[length, 0.0, 0.0]]])
    c0, c1 = 2 * sides, 2 * sides + 1
    tris = []
    for i in range(sides):
        j = (i + 1) % sides
        tris += [[i, j, sides + j], [i, sides + j, sides + i]]  # side wall
        tris += [[c0, j, i], [c1, sides + i, sides + j]]  # end caps
    return vertices, np.array(tris, dtype=np.int64)


def write_binary_stl(path: Path, vertices: np.ndarray, tris: np.ndarray) -> None:
    tri_xyz = vertices[tris]
    normals = np.cross(tri_xyz[:, 1] - tri_xyz[:, 0], tri_xyz[:, 2] - tri_xyz[:, 0])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    record = np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    data = np.zeros(len(tris), dtype=record)
    data["n"] = normals
    data["v"] = tri_xyz
    header = b"scara-robust test mesh: link1 hexagonal prism".ljust(80, b" ")
    with path.open("wb") as fh:
        fh.write(header)
        fh.write(np.uint32(len(tris)).tobytes())
        fh.write(data.tobytes())


def write_obj(path: Path, vertices: np.ndarray, tris: np.ndarray) -> None:
    lines = ["# scara-robust test mesh: link2 tapered beam"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in tris]
    path.write_text("\n".join(lines) + "\n", encoding="ascii")


def main() -> None:
    meshes = HERE / "meshes"
    meshes.mkdir(exist_ok=True)
    write_binary_stl(meshes / "link1.stl", *prism(0.5, 0.07, 0.07, 6))
    write_obj(meshes / "link2.obj", *prism(0.4, 0.07, 0.045, 4))


if __name__ == "__main__":
    main()
