"""CLI options of the model and case layer: gains lists, --gains auto, limits, --case,
simulate --reference/--x0, and later steps that need no repeated flags."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from scara_robust.app import pipeline
from scara_robust.app.cli import main
from scara_robust.errors import NotScaraError

from .conftest import DATA

ARM = DATA / "scara_rrrp_rotated.urdf"
GRIPPER = DATA / "corpus" / "prrr_gripper" / "prrr_gripper.urdf"
FAST = ["--levels", "2", "--structure", "two-dof", "--validation", "0", "--quiet"]


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "scara_robust", *args], capture_output=True, text=True, timeout=300
    )


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--lambda0", "1e12"], "beyond any control sample rate"),
        (["--lambda0", "4,4"], "--lambda0 has 2 values"),
        (["--lambda0", "a"], "expects numbers"),
        (["--levels", "1000"], "more than the limit of 20000"),
        (["--gains", "auto", "--lambda0", "4"], "--gains auto chooses"),
        (["--case", "sr61"], "unknown case 'sr61'"),
    ],
)
def test_design_option_errors_are_one_line(tmp_path, args, message):
    proc = run_cli("design", str(ARM), "--out", str(tmp_path / "d.json"), *args, "--quiet")
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in proc.stderr
    assert not (tmp_path / "d.json").exists()


def test_non_scara_is_refused_by_the_api_too(erd_dir):
    from scara_robust.model.robot import load_robot

    ur5 = load_robot(erd_dir / "ur_description/urdf/ur5_robot.urdf", load_visuals=False)
    with pytest.raises(NotScaraError, match="force=True"):
        pipeline.run_design(ur5, levels=2)


@pytest.fixture(scope="module")
def design(tmp_path_factory):
    """One small design of the gripper arm, made with --lock and per-joint gains."""
    out = tmp_path_factory.mktemp("gripper") / "design.json"
    code = main(
        [
            "design",
            str(GRIPPER),
            "--lock",
            "finger_left,finger_right",
            "--out",
            str(out),
            "--lambda0",
            "4,4,4,9",
            "--lambda1",
            "3.2",
            *FAST,
        ]
    )
    assert code == 0
    return out


def test_per_joint_gains_and_m_following_them(design):
    doc = json.loads(design.read_text())
    assert doc["ctc"]["lambda0"] == [4.0, 4.0, 4.0, 9.0]
    assert doc["ctc"]["lambda1"] == [3.2, 3.2, 3.2, 3.2]
    # M = G0 of the gains, joint by joint
    assert doc["weights"]["M"][3] == {"num": [9.0], "den": [1.0, 3.2, 9.0]}
    assert doc["robot"]["lock"] == ["finger_left", "finger_right"]
    assert doc["simulation"]["reference"]["kind"] == "offset_sine"


@pytest.fixture(scope="module")
def simulated(design, tmp_path_factory):
    """The design simulated for 2 s with no flag but the horizon (and --full-rate, so that the
    file holds the float64 samples the summary was computed from)."""
    out = tmp_path_factory.mktemp("sim")
    argv = ["simulate", str(design), "--out", str(out), "--horizon", "2", "--full-rate", "--quiet"]
    assert main(argv) == 0
    return out


def test_simulate_and_animate_need_no_repeated_flags(design, simulated):
    out = simulated
    assert main(["animate", str(out / "trajectories.npz"), "--fps", "5"]) == 0
    # overrides that contradict the files are refused, in one line
    proc = run_cli("simulate", str(design), "--out", str(out), "--lock", "finger_left", "--quiet")
    assert proc.returncode == 1 and "locked joints" in proc.stderr
    proc = run_cli("animate", str(out / "trajectories.npz"), "--lock", "finger_left")
    assert proc.returncode == 1 and "locked joints" in proc.stderr


def test_simulate_reference_file_and_x0(design, tmp_path, capsys):
    t = np.linspace(0.0, 2.0, 201)
    q = np.stack(
        [0.5 * t, np.sin(t), np.zeros_like(t), 0.1 * t], axis=1
    )  # joint 1 leaves [-0.1, 0.3]
    csv = tmp_path / "ref.csv"
    csv.write_text(
        "t,lift,shoulder,elbow,wrist\n"
        + "\n".join(",".join(map(str, [ti, *qi])) for ti, qi in zip(t, q, strict=True))
    )
    out = tmp_path / "sim"
    x0 = ",".join(["0"] * 8)
    assert (
        main(
            [
                "simulate",
                str(design),
                "--out",
                str(out),
                "--reference",
                str(csv),
                "--x0",
                x0,
                "--quiet",
            ]
        )
        == 0
    )
    err = capsys.readouterr().err
    assert "reference of joint 'lift'" in err and "beyond its URDF limits" in err
    with np.load(out / "trajectories.npz", allow_pickle=False) as npz:
        np.testing.assert_allclose(npz["r"][:, 0], np.interp(npz["t"], t, q[:, 0]), atol=1e-12)
        assert npz["t"][-1] == pytest.approx(2.0)
    np.savez(tmp_path / "ref.npz", t=t, q_ref=q[:, :3])
    proc = run_cli(
        "simulate", str(design), "--out", str(out), "--reference", str(tmp_path / "ref.npz")
    )
    assert proc.returncode == 1 and "one column per joint" in proc.stderr


def test_info_reports_the_case_payload_and_box(capsys):
    assert main(["info", str(DATA.parent.parent / "urdf" / "bosch_sr60.urdf"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["case"] == "sr60-ismcr2018" and doc["payload"]["mass_nominal"] == 3.0
    assert [b["name"] for b in doc["box"]] == ["m4", "Fv1", "Fv2", "Fv3", "Fv4"]
    # the paper's case does not fit another arm: said in one line
    assert main(["info", str(ARM), "--case", "sr60-ismcr2018"]) == 1
    assert "payload parent joint 'joint4'" in capsys.readouterr().err


def test_uncertainty_only_figures(simulated):
    """``worst_rms_to_nominal``: the distance of every vertex from the exact nominal run.

    Independent bound: for any two vertices, ``rms(q_i - q_j) <= rms(q_i - q_nom) + rms(q_j -
    q_nom)``, so the figure is at least half the largest pairwise RMS distance in the file.
    """
    out = simulated
    doc = json.loads((out / "simulation.json").read_text())["simulation"]
    with np.load(out / "trajectories.npz", allow_pickle=False) as npz:
        for family, key in (("without", "q_without"), ("two-dof", "q_with_two_dof")):
            q = npz[key].astype(float)
            pair = np.sqrt(np.mean((q[:, None] - q[None, :]) ** 2, axis=2)).max(axis=(0, 1))
            got = np.array([j["worst_rms_to_nominal"] for j in doc[family]["per_joint"]])
            assert np.all(np.isfinite(got))
            assert np.all(got >= 0.5 * pair * (1 - 1e-6)), (family, got, pair)
    # the compensator shrinks what the uncertainty does
    assert (
        doc["two-dof"]["per_joint"][1]["worst_rms_to_nominal"]
        < doc["without"]["per_joint"][1]["worst_rms_to_nominal"]
    )
    red = doc["reduction"]["two-dof"]["worst_rms_to_nominal"]
    assert len(red) == 4 and red[1] > 1
