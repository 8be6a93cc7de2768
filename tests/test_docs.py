"""The README's two commands and .ci/run stay in step."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    return re.findall(r"```bash\n(.*?)\n```", text, flags=re.S)


def test_ci_runs_the_readme_test_command():
    commands = _readme_commands()
    assert len(commands) >= 2
    test_cmd = commands[1].strip()
    assert "pytest" in test_cmd and "\n" not in test_cmd
    ci_lines = [ln.strip() for ln in (ROOT / ".ci" / "run").read_text().splitlines()]
    assert test_cmd in ci_lines


def test_first_command_installs_and_runs_the_main_job():
    first = _readme_commands()[0].strip()
    assert "pip install" in first and "scara-robust " in first and "\n" not in first


def test_api_reference_builds_without_warnings(tmp_path):
    import pytest

    sphinx_cmd = pytest.importorskip("sphinx.cmd.build")
    status = sphinx_cmd.build_main(
        ["-W", "--keep-going", "-q", "-b", "html", str(ROOT / "docs"), str(tmp_path / "html")]
    )
    assert status == 0
    assert (tmp_path / "html" / "api.html").read_text().count(
        "scara_robust.model.robot.load_robot"
    ) >= 1
