"""Output checks before any work, and staged outputs that appear all together or not at all."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from scara_robust.app.staging import check_outputs, staged_output
from scara_robust.errors import OutputPathError


def test_an_output_that_is_an_input_is_refused_whatever_its_spelling(tmp_path, monkeypatch):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text("<robot/>")
    (tmp_path / "link.urdf").symlink_to(urdf)
    os.link(urdf, tmp_path / "hard.urdf")
    monkeypatch.chdir(tmp_path)
    for spelling in (
        "arm.urdf",
        "./arm.urdf",
        str(urdf),
        "sub/../arm.urdf",
        "link.urdf",
        "hard.urdf",
    ):
        (tmp_path / "sub").mkdir(exist_ok=True)
        with pytest.raises(OutputPathError, match="it is the input file"):
            check_outputs([spelling], [urdf])
    check_outputs(["design.json"], [urdf, None])  # a new file beside the input is fine


def test_outputs_that_cannot_be_written_are_refused(tmp_path):
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    with pytest.raises(OutputPathError, match=r"file\.txt' is a file, not a folder"):
        check_outputs([blocker / "deeper" / "design.json"])
    with pytest.raises(OutputPathError, match="it is a folder"):
        check_outputs([tmp_path])
    with pytest.raises(OutputPathError, match="named as two different outputs"):
        check_outputs([tmp_path / "a.json", tmp_path / "." / "a.json"])
    with pytest.raises(OutputPathError, match="cannot write into the output folder"):
        check_outputs(
            [Path("/proc/scara-robust-nowhere/design.json")]
        )  # not writable, even by root
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt"]  # the probe left nothing


def test_staged_files_appear_only_when_the_block_succeeds(tmp_path):
    out = tmp_path / "new" / "results"
    with staged_output(out) as stage:
        (stage / "a.json").write_text("1")
        (stage / "b.png").write_bytes(b"png")
        assert not (out / "a.json").exists()
    assert sorted(p.name for p in out.iterdir()) == ["a.json", "b.png"]

    (out / "a.json").write_text("old")
    with pytest.raises(RuntimeError), staged_output(out) as stage:
        (stage / "a.json").write_text("new")
        raise RuntimeError("a stage failed")
    assert (out / "a.json").read_text() == "old"
    assert sorted(p.name for p in out.iterdir()) == ["a.json", "b.png"]


def test_a_failed_run_removes_the_folders_it_created(tmp_path):
    with pytest.raises(KeyboardInterrupt), staged_output(tmp_path / "x" / "y" / "z") as stage:
        (stage / "half.npz").write_bytes(b"half")
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []
