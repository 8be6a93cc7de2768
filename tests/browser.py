"""Headless Chromium for the browser tests: finding it, running it, looking at screenshots.

The pages open from disk with :data:`scara_robust.render.animate.CHROMIUM_HEADLESS_FLAGS`
(software WebGL through SwiftShader). The ``chromium`` fixture skips when no Chromium is
installed, except when the environment variable ``CI`` is set: then a missing browser fails.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from scara_robust.render.animate import CHROMIUM_HEADLESS_FLAGS


def find_chromium() -> str | None:
    env = os.environ.get("SCARA_ROBUST_CHROMIUM")
    if env:
        return env
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        found = shutil.which(name)
        if found:
            return found
    return None


def chromium_or_skip() -> str:
    """The Chromium executable; skips the test (fails it when ``CI`` is set) if there is none."""
    exe = find_chromium()
    if exe is None:
        if os.environ.get("CI"):
            pytest.fail(
                "CI is set but no Chromium was found (install chromium or set "
                "SCARA_ROBUST_CHROMIUM=/path/to/chromium)"
            )
        pytest.skip("no Chromium found: install chromium or set SCARA_ROBUST_CHROMIUM")
    return exe


def run_chromium(exe: str, page: Path, *args: str, budget_ms: int = 4000) -> str:
    with tempfile.TemporaryDirectory(prefix="scara-chromium-") as profile:
        cmd = [
            exe,
            *CHROMIUM_HEADLESS_FLAGS,
            f"--user-data-dir={profile}",
            f"--virtual-time-budget={budget_ms}",
            *args,
            page.resolve().as_uri(),
        ]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=180, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout


def dom_marks(exe: str, page: Path) -> dict[str, str]:
    dom = run_chromium(exe, page, "--dump-dom")
    tag = re.search(r"<html[^>]*>", dom)
    assert tag is not None
    return dict(re.findall(r'(data-[a-z-]+)="([^"]*)"', tag.group(0)))


def screenshot(exe: str, page: Path, out: Path, size: tuple[int, int] = (1000, 700)) -> np.ndarray:
    from PIL import Image

    run_chromium(exe, page, f"--screenshot={out}", f"--window-size={size[0]},{size[1]}")
    return np.asarray(Image.open(out).convert("RGB"), dtype=np.int16)


def hidden_arms_copy(page: Path, out: Path) -> Path:
    """The same page with the arms hidden (CSP removed so that the test's script may run)."""
    text = page.read_text(encoding="utf-8")
    text = re.sub(r'<meta http-equiv="Content-Security-Policy"[^>]*>', "", text)
    hide = '<script>viewer.scene_tree.find(["meshcat","scara"]).set_property("visible",false);</script>'
    out.write_text(text.replace("</body>", hide + "</body>"), encoding="utf-8")
    return out


#: The viewer's control panel (dat.GUI, open by default) at the top right: width, height [px].
GUI_PANEL_PX = (250, 320)


def column_groups(mask: np.ndarray, gap_px: int = 50) -> int:
    """Number of groups of image columns holding ``True`` pixels, split by gaps >= gap_px."""
    cols = np.flatnonzero(mask.any(axis=0))
    return 0 if cols.size == 0 else 1 + int(np.sum(np.diff(cols) >= gap_px))


def check_drawn(
    exe: str, page: Path, tmp_path: Path, n_arms: int, colors: dict[str, Any]
) -> dict[str, str]:
    """Assert that the viewer started, the clip plays and the arms are drawn; the DOM marks."""
    marks = dom_marks(exe, page)
    assert marks["data-scara-status"] == "ready", marks
    assert int(marks["data-scara-clips"]) > 0
    assert float(marks["data-scara-duration"]) > 1.0
    # playback has started and advances with the (virtual) clock
    assert 0.0 < float(marks.get("data-scara-time", "0")) <= float(marks["data-scara-duration"])
    shot = screenshot(exe, page, tmp_path / "shot.png")
    empty = screenshot(exe, hidden_arms_copy(page, tmp_path / "empty.html"), tmp_path / "e.png")
    changed = np.abs(shot - empty).sum(axis=2) > 40  # pixels that only the arms explain
    changed[: GUI_PANEL_PX[1], -GUI_PANEL_PX[0] :] = False  # the controls (their clock runs)
    assert changed.mean() > 0.005, f"only {changed.mean():.4%} of the pixels show the robot"
    for name, test in colors.items():
        mask = np.zeros_like(changed)
        mask[changed] = test(shot[changed])
        assert mask.sum() > 30 * n_arms, f"too few {name} pixels where the robot is drawn"
        # the colour shows up once per arm, side by side
        assert column_groups(mask) == n_arms, f"{name}: expected {n_arms} arms"
    return marks


ORANGE = {"orange link 1": lambda px: (px[:, 0] > px[:, 1] + 40) & (px[:, 1] > px[:, 2] + 30)}
BLUE = {"blue link 2": lambda px: (px[:, 2] > px[:, 0] + 60) & (px[:, 2] > px[:, 1] + 20)}
