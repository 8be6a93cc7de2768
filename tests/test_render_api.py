"""The animation API: built from results in memory (same scene as through trajectories.npz),
outputs that would replace an input refused before any work, settings and their overrides,
the notebook display, and the live meshcat viewer on 127.0.0.1."""

from __future__ import annotations

import html
import os
import re
import shutil
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from scara_robust.errors import OutputPathError, RenderError
from scara_robust.io.trajectories import save_trajectories
from scara_robust.render import animate as animate_module
from scara_robust.render.animate import (
    Animation,
    AnimationSettings,
    animate_arrays,
    animate_results,
    animate_trajectories,
    make_animation,
)
from scara_robust.render.scene import SceneSettings
from scara_robust.sim.core import SimulationResult

from .render_helpers import MESH_ARM, animation_of, keyframes, sine_track, write_npz


def results(sr60, structure: str, scale: float) -> SimulationResult:
    """Five vertices of synthetic trajectories of the SR 60 (vertex 3 the worst)."""
    t = np.linspace(0.0, 3.0, 151)
    ym = 0.8 * np.sin(t)[:, None] * np.ones(4)
    ym[:, 2] = 0.05 * (1.0 - np.cos(t))
    amp = scale * np.array([0.01, 0.02, 0.03, 0.2, 0.05])
    q = ym[None] + amp[:, None, None] * np.sin(2.0 * t)[None, :, None]
    params = np.array([[2.0 + 0.5 * v, 0.5, 0.5, 0.5, 0.5] for v in range(5)])
    return SimulationResult(
        t=t, q=q, qd=q, y_r=q, r=ym, params=params, param_names=("m4", "Fv1", "Fv2", "Fv3", "Fv4"), payload_mass=params[:, 0],
        diverged=np.zeros(5, dtype=bool), diverged_at=np.full(5, np.nan),
        structure=structure, method="exponential", dt=1e-3, n_steps=t.size,  # type: ignore[arg-type]
        n_evaluations=t.size, joint_names=sr60.joint_names,
        joint_types=("revolute", "revolute", "prismatic", "revolute"), urdf=str(sr60.urdf_path),
    )  # fmt: skip


def test_results_in_memory_give_the_scene_of_the_file(sr60, tmp_path):
    without = results(sr60, "without", 1.0)
    with_ = {"two-dof": results(sr60, "two-dof", 0.1), "prefilter": results(sr60, "prefilter", 0.9)}
    ym = without.r
    memory = animate_results(sr60, without, with_, y_model=ym)
    save_trajectories(tmp_path / "trajectories.npz", without=without, with_=with_, r=ym, y_model=ym)
    written = animate_trajectories(tmp_path / "trajectories.npz", tmp_path / "a.html")
    assert (
        memory.tracks
        == written.tracks
        == (
            "nominal vertex, with compensator (two-dof)",
            "worst vertex, without compensator",
            "worst vertex, with compensator (two-dof)",
        )
    )
    assert memory.warnings == written.warnings == ()
    page = (tmp_path / "a.html").read_text()
    for a, b in zip(animation_of(memory.html), animation_of(page), strict=True):
        assert a["path"] == b["path"]
        for name in (".position", ".quaternion"):
            np.testing.assert_array_equal(
                keyframes(a["clip"], name)[1], keyframes(b["clip"], name)[1]
            )
    # the same from the arrays of the file, and another structure by name
    arrays = dict(np.load(tmp_path / "trajectories.npz"))
    assert animate_arrays(sr60, arrays).tracks == memory.tracks
    pre = animate_results(
        sr60,
        without,
        with_,
        y_model=ym,
        settings=AnimationSettings().with_options(structure="prefilter"),
    )
    assert pre.tracks[-1] == "worst vertex, with compensator (prefilter)"
    with pytest.raises(RenderError, match="no simulation with the 'bogus'"):
        animate_results(
            sr60,
            without,
            with_,
            y_model=ym,
            settings=AnimationSettings().with_options(structure="bogus"),
        )


def test_results_of_another_robot_are_refused(sr60):
    res = results(sr60, "without", 1.0)
    other = type(res)(**{**res.__dict__, "joint_names": ("a", "b", "c", "d")})
    with pytest.raises(Exception, match="joints"):
        animate_results(sr60, other, y_model=res.r)


@pytest.mark.parametrize("how", ["same", "relative", "symlink", "hardlink", "urdf", "mesh"])
def test_an_output_that_is_an_input_is_refused_before_any_work(tmp_path, monkeypatch, how):
    folder = tmp_path / "mesh_arm"  # the package of its package:// URIs
    shutil.copytree(MESH_ARM.parent, folder)
    urdf = folder / "mesh_arm.urdf"
    npz = tmp_path / "trajectories.npz"
    write_npz(npz, urdf=urdf)
    out = {
        "same": npz,
        "relative": Path(os.path.relpath(npz)),
        "symlink": tmp_path / "link.html",
        "hardlink": tmp_path / "hard.html",
        "urdf": urdf,
        "mesh": folder / "meshes" / "link1.stl",
    }[how]
    if how == "symlink":
        out.symlink_to(npz)
    if how == "hardlink":
        os.link(npz, out)
    before = {p: p.read_bytes() for p in (npz, urdf, folder / "meshes" / "link1.stl")}
    if how != "mesh":  # the mesh is known only once the URDF is read
        monkeypatch.setattr(animate_module, "load_robot", lambda *a, **k: pytest.fail("work done"))
    with pytest.raises(OutputPathError, match="is the input file"):
        animate_trajectories(npz, out, urdf=urdf if how == "urdf" else None)
    assert {p: p.read_bytes() for p in before} == before  # every input byte-identical


def test_output_folders_are_checked(tmp_path, sr60):
    write_npz(tmp_path / "tr.npz")
    (tmp_path / "dir.html").mkdir()
    with pytest.raises(OutputPathError, match="is a folder"):
        animate_trajectories(tmp_path / "tr.npz", tmp_path / "dir.html")
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if not os.access(locked, os.W_OK):  # root may write anyway
            with pytest.raises(OutputPathError, match="not writable"):
                animate_trajectories(tmp_path / "tr.npz", locked / "a.html")
    finally:
        locked.chmod(0o700)
    anim = make_animation(sr60, [sine_track("a")])
    with pytest.raises(OutputPathError, match="is the input file"):
        anim.save(tmp_path / "tr.npz", inputs=[tmp_path / "tr.npz"])
    assert anim.save(tmp_path / "sub" / "a.html").read_text() == anim.html


def test_settings_and_overrides(tmp_path):
    write_npz(tmp_path / "tr.npz")
    s = AnimationSettings().with_options(view="nominal", fps=10, max_ghosts=3, title="T")
    assert s.views == ("nominal",) and s.scene.fps == 10 and s.selection.max_ghosts == 3
    res = animate_trajectories(tmp_path / "tr.npz", tmp_path / "a.html", s)
    assert res.views == ("nominal",) and res.n_frames == 41 and res.fps == 10.0
    # the old keywords still work, on top of settings
    res = animate_trajectories(
        tmp_path / "tr.npz", tmp_path / "b.html", s, view="worst", loop=False
    )
    assert res.views == ("worst",) and len(res.tracks) == 2
    with pytest.raises(RenderError, match="unknown animation option"):
        animate_trajectories(tmp_path / "tr.npz", tmp_path / "c.html", colour="red")
    with pytest.raises(RenderError, match="unknown view"):
        AnimationSettings(views=("sideways",))  # type: ignore[arg-type]
    with pytest.raises(RenderError, match="no view"):
        AnimationSettings(views=())


def test_notebook_display_is_a_sandboxed_iframe_of_the_page(tmp_path, sr60):
    anim = make_animation(sr60, [sine_track("</iframe><script>alert(1)</script>")])
    shown = anim._repr_html_()
    assert shown.startswith("<iframe ") and shown.endswith("</iframe>")
    assert 'sandbox="allow-scripts"' in shown  # no same-origin access to the notebook
    srcdoc = re.fullmatch(r'<iframe srcdoc="([^"]*)".*', shown, re.S)
    assert srcdoc is not None and html.unescape(srcdoc.group(1)) == anim.html
    assert shown.count("<iframe") == 1 and "<script" not in shown  # all of it escaped
    write_npz(tmp_path / "tr.npz")
    res = animate_trajectories(tmp_path / "tr.npz", tmp_path / "a.html", fps=5)
    assert html.unescape(res._repr_html_().split('"')[1]) == (tmp_path / "a.html").read_text()
    assert isinstance(res.animation, Animation) and res.animation.size_bytes == res.size_bytes


def listening_addresses(port: int) -> set[str]:
    """Local IPv4 addresses with a listening TCP socket on ``port`` (from /proc/net/tcp)."""
    found = set()
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        local, state = line.split()[1], line.split()[3]
        addr, p = local.split(":")
        if state == "0A" and int(p, 16) == port:
            found.add(".".join(str(int(addr[i : i + 2], 16)) for i in (6, 4, 2, 0)))
    return found


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="needs Linux /proc")
def test_live_viewer_serves_the_scene_on_loopback_only(sr60):
    anim = make_animation(sr60, [sine_track("arm")], AnimationSettings(scene=SceneSettings(fps=5)))
    with anim.serve() as viewer:
        web_port = int(re.search(r":(\d+)/", viewer.url).group(1))  # type: ignore[union-attr]
        zmq_port = int(viewer.zmq_url.rsplit(":", 1)[1])
        assert listening_addresses(web_port) == {"127.0.0.1"}
        assert listening_addresses(zmq_port) == {"127.0.0.1"}
        with urllib.request.urlopen(viewer.url, timeout=10) as reply:
            assert reply.status == 200 and b"MeshCat" in reply.read()
        # the server holds our scene: its own static page replays it
        scene = viewer.scene_html()
        assert "MeshCat" in scene and len(scene) > len(anim.html) // 2
        pid = viewer.process.pid
    assert viewer.process.poll() is not None  # stopped by the context manager
    assert (
        not Path(f"/proc/{pid}/status").exists()
        or "zombie" in Path(f"/proc/{pid}/status").read_text()
    )


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="needs Linux /proc")
def test_cli_animate_serve_until_ctrl_c(tmp_path):
    write_npz(tmp_path / "tr.npz")
    cmd = [sys.executable, "-m", "scara_robust", "animate", str(tmp_path / "tr.npz")]
    cmd += ["--out", str(tmp_path / "a.html"), "--fps", "5", "--serve"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        lines = [proc.stdout.readline() for _ in range(2)]
        assert lines[0].startswith("animation written to")
        url = re.search(r"live viewer at (http://127\.0\.0\.1:\d+/static/)", lines[1])
        assert url is not None, lines
        with urllib.request.urlopen(url.group(1), timeout=10) as reply:
            assert reply.status == 200
        assert (tmp_path / "a.html").is_file()  # the static page is written as always
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 130
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.stderr is not None and "Traceback" not in proc.stderr.read()
    port = int(url.group(1).rsplit(":", 1)[1].split("/")[0])
    deadline = time.monotonic() + 10
    while listening_addresses(port) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert listening_addresses(port) == set()  # the server is gone with the command


@pytest.mark.parametrize("damage", ["empty", "truncated", "random", "member"])
def test_damaged_trajectories_files_are_one_clear_error(tmp_path, damage):
    npz = tmp_path / "tr.npz"
    write_npz(npz)
    data = npz.read_bytes()
    if damage == "empty":
        npz.write_bytes(b"")
    elif damage == "truncated":
        npz.write_bytes(data[: len(data) // 2])
    elif damage == "random":
        npz.write_bytes(np.random.default_rng(0).bytes(4096))
    else:  # a member's bytes damaged after its header: the zip directory is intact
        start = data.index(b"q_without.npy") + 200
        npz.write_bytes(data[:start] + bytes(200) + data[start + 200 :])
    with pytest.raises(Exception) as info:
        animate_trajectories(npz, tmp_path / "a.html", fps=5)
    assert type(info.value).__module__ == "scara_robust.errors", repr(info.value)
    assert "\n" not in str(info.value)
    assert not (tmp_path / "a.html").exists()


def test_view_selection_keeps_the_old_unpacking_and_keywords(tmp_path):
    from scara_robust.render.tracks import ViewSelection, ViewSettings, tracks_for_views

    arrays = write_npz(tmp_path / "tr.npz", worst=0)
    selection = tracks_for_views(arrays, ["all"], max_ghosts=2)
    assert isinstance(selection, ViewSelection)
    tracks, warnings = tracks_for_views(arrays, ["all"], settings=ViewSettings(max_ghosts=2))
    assert [t.name for t in tracks] == [t.name for t in selection.tracks]
    assert sum(t.name.startswith("ghost") for t in tracks) == 2 * 2
    assert any("max_ghosts" in w for w in warnings)
    with pytest.raises(RenderError, match="unknown view option"):
        tracks_for_views(arrays, ["worst"], colour="red")
