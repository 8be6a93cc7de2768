"""Size and speed of the HTML animation (printed, never asserted).

Targets: a 20 s animation at 30 fps of the reproduce default (worst pair plus nominal, three
arms) stays near 1.3 MB and 0.2 s; any view is under 10 MB and 2 s. Run
``python benchmarks/bench_animate.py`` (add ``--keep DIR`` to keep the files). The input is a
synthetic ``trajectories.npz`` of the bundled SR 60 with the simulation's sampling (1 ms, 20 s,
3^5 = 243 vertices), so that loading the file is part of the figure; the last case builds the
same animation from the arrays in memory (what ``reproduce`` can do instead of writing the file
and reading it back).
"""

from __future__ import annotations

import argparse
import itertools
import tempfile
import time
from pathlib import Path

import numpy as np

MESH_ARM = Path(__file__).resolve().parents[1] / "tests" / "data" / "mesh_arm" / "mesh_arm.urdf"


def write_trajectories(
    path: Path, horizon_s: float = 20.0, dt: float = 1e-3, urdf: Path | None = None
) -> None:
    from scara_robust.cases import sr60 as paper

    t = np.arange(0.0, horizon_s + dt / 2, dt)
    r = np.column_stack([np.sin(t), np.sin(t), 0.1 * (1 - np.cos(t)), np.sin(t)])
    y_model = r.copy()
    levels = [(row[2], row[1], row[3]) for row in paper.TABLE1]
    params = np.array(list(itertools.product(*levels)))
    rng = np.random.default_rng(0)
    gain = rng.uniform(0.0, 0.05, size=(len(params), 1, 4))
    q_without = y_model[None] + gain * np.sin(2.0 * t)[None, :, None]
    q_with = y_model[None] + 0.1 * (q_without - y_model[None])
    np.savez(
        path,
        t=t,
        params=params,
        param_names=np.array([row[0] for row in paper.TABLE1]),
        q_without=q_without,
        q_with=q_with,
        r=r,
        y_model=y_model,
        urdf=np.array(str(urdf or paper.sr60_urdf_path())),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--keep", type=Path, default=None, help="write the files into this folder")
    args = parser.parse_args()
    t_import = time.perf_counter()
    from scara_robust.cases import sr60 as paper
    from scara_robust.model.robot import load_robot
    from scara_robust.render.animate import animate_arrays, animate_trajectories

    t_import = time.perf_counter() - t_import
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        npz = folder / "trajectories.npz"
        write_trajectories(npz)
        print(f"import scara_robust.animate: {t_import:.2f} s")
        print(f"input: {npz.stat().st_size / 1e6:.1f} MB npz, 243 vertices, 20 s at 1 kHz")
        mesh_npz = folder / "trajectories_mesh_arm.npz"
        write_trajectories(mesh_npz, dt=1e-2, urdf=MESH_ARM)
        cases = [
            ("worst (2 arms), first call", "worst", npz),
            ("worst (2 arms)", "worst", npz),
            ("worst + nominal (3 arms, reproduce default)", ("worst", "nominal"), npz),
            ("all (2 arms + 2 x 24 ghosts)", "all", npz),
            ("mesh arm (STL + OBJ), worst (2 arms), 100 Hz", "worst", mesh_npz),
        ]
        for i, (label, view, source) in enumerate(cases):
            out = folder / f"animation_{i}.html"
            t0 = time.perf_counter()
            res = animate_trajectories(source, out, view=view, fps=30)  # type: ignore[arg-type]
            wall = time.perf_counter() - t0
            stages = ", ".join(f"{k} {v:.2f}" for k, v in res.timings.items())
            verdict = "ok" if res.size_bytes < 10e6 and wall < 2.0 else "OVER TARGET"
            print(
                f"{label:46s} {res.size_bytes / 1e6:6.2f} MB  {wall:5.2f} s  "
                f"{res.n_frames} frames  [{verdict}]  ({stages})"
            )
        arrays = dict(np.load(npz))
        robot = load_robot(paper.sr60_urdf_path())
        t0 = time.perf_counter()
        anim = animate_arrays(robot, arrays)
        wall = time.perf_counter() - t0
        print(
            f"{'worst + nominal from memory (animate_arrays)':46s} {anim.size_bytes / 1e6:6.2f} MB"
            f"  {wall:5.2f} s  {anim.n_frames} frames  (no file written or read)"
        )


if __name__ == "__main__":
    main()
