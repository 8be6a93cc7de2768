"""Hostile input through the command line and the API: every case class of the hardening issue.

Each case runs in a fresh process under a resource limit (address space and CPU time) and a
timeout, and must end with one line from the package's own exception on standard error (no
traceback), a non-zero exit status, every input file byte-identical afterwards and nothing left
in the case's folder. API cases must raise a subclass of ``ScaraRobustError`` with a one-line
message. The classes: crashes, outputs replacing inputs, unbounded memory, tracebacks, wrong
success, the controller API, misleading messages, Ctrl-C.
"""

from __future__ import annotations

import hashlib
import json
import os
import resource
import signal
import subprocess
import sys
import textwrap
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
ARM = (EXAMPLES / "compact_scara.urdf").read_text()
BOX = (EXAMPLES / "compact_box.toml").read_text()
PAYLOAD = (EXAMPLES / "compact_payload.json").read_text()
SR60 = ROOT / "scara_robust" / "data" / "bosch_sr60.urdf"

#: Address-space limit of every case [bytes]: a design of the 2-level grid needs under 1.5 GiB.
MEMORY_LIMIT = 3 * 2**30
#: CPU-time limit [s] and wall-clock bound [s] of one case.
CPU_LIMIT_S = 120
TIMEOUT_S = 180


def _limits() -> None:  # runs in the child before exec
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))
    resource.setrlimit(resource.RLIMIT_CPU, (CPU_LIMIT_S, CPU_LIMIT_S))


def _run(argv: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        argv,
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=TIMEOUT_S,
        preexec_fn=_limits,
        env={**os.environ, "MPLBACKEND": "Agg"},
    )


def _snapshot(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        if p.is_file()
        else "dir"
        for p in sorted(folder.rglob("*"))
    }


def _arm(old: str = "", new: str = "") -> str:
    assert old in ARM, old
    return ARM.replace(old, new, 1)


_ARM1_INERTIA = '<inertia ixx="0.01" iyy="0.06" izz="0.065" ixy="0" ixz="0" iyz="0"/>'


@dataclass(frozen=True)
class Case:
    """A command line and the files it gets; ``{name}`` in ``args`` is the file's path,
    ``{out}`` a folder that does not exist, ``{here}`` the case's folder."""

    args: tuple[str, ...]
    files: dict[str, str | bytes] = field(default_factory=dict)
    #: A piece of the message (lower case) that shows it names the real problem.
    says: str = ""


def _box_toml(old: str, new: str) -> str:
    assert old in BOX, old
    return BOX.replace(old, new, 1)


_DESIGN = ("design", "{arm.urdf}", "--payload", "{payload.json}", "--quiet", "--validation", "0")
_DESIGN_OUT = (*_DESIGN, "--levels", "2", "--out", "{out}/design.json")

CLI_CASES: dict[str, Case] = {
    # -- crash: a tree with a cycle used to end in SIGSEGV inside Pinocchio
    "urdf-cycle-info": Case(
        ("info", "{arm.urdf}"),
        {
            "arm.urdf": _arm(
                "</robot>",
                '<joint name="loop" type="fixed"><parent link="tool"/><child link="arm1"/>'
                "</joint></robot>",
            )
        },
        says="cycle",
    ),
    "urdf-cycle-design": Case(
        _DESIGN_OUT,
        {
            "arm.urdf": _arm(
                "</robot>",
                '<joint name="loop" type="fixed"><parent link="tool"/><child link="arm1"/>'
                "</joint></robot>",
            ),
            "payload.json": PAYLOAD,
        },
        says="cycle",
    ),
    # -- data loss: outputs naming an input are refused before any work
    "design-out-is-the-urdf": Case(
        (*_DESIGN, "--out", "{arm.urdf}"),
        {"arm.urdf": ARM, "payload.json": PAYLOAD},
        says="input file",
    ),
    "design-out-is-the-box": Case(
        (*_DESIGN, "--box", "{box.toml}", "--out", "{box.toml}"),
        {"arm.urdf": ARM, "payload.json": PAYLOAD, "box.toml": BOX},
        says="input file",
    ),
    "design-out-is-the-payload": Case(
        (*_DESIGN, "--out", "{payload.json}"),
        {"arm.urdf": ARM, "payload.json": PAYLOAD},
        says="input file",
    ),
    "design-summary-is-the-urdf": Case(
        (*_DESIGN, "--out", "{arm.urdf}.json", "--summary", "arm.urdf"),
        {"arm.urdf": ARM, "payload.json": PAYLOAD},
        says="input file",
    ),
    "animate-out-is-its-input": Case(
        ("animate", "{trajectories.npz}", "--out", "{trajectories.npz}"),
        {"trajectories.npz": b"PK\x03\x04 not really"},
        says="input file",
    ),
    "simulate-out-holds-its-input": Case(
        ("simulate", "{simulation.json}", "--out", "{here}", "--quiet"),
        {"simulation.json": "DESIGN"},
        says="input file",
    ),
    # -- the output folder, checked before the computation
    "design-out-under-a-file": Case(
        (*_DESIGN, "--out", "{blocker.txt}/design.json"),
        {"arm.urdf": ARM, "payload.json": PAYLOAD, "blocker.txt": "a file"},
        says="is a file",
    ),
    "design-out-is-a-folder": Case(
        (*_DESIGN, "--out", "{here}"),
        {"arm.urdf": ARM, "payload.json": PAYLOAD},
        says="folder",
    ),
    "reproduce-out-under-a-file": Case(
        ("reproduce", "--out", "{blocker.txt}/results", "--quiet"),
        {"blocker.txt": "a file"},
        says="is a file",
    ),
    # -- unbounded memory: estimated and refused, whatever the route
    "design-levels-1000": Case(
        (*_DESIGN, "--levels", "1000", "--out", "{out}/design.json"),
        {"arm.urdf": ARM, "payload.json": PAYLOAD},
        says="vertices",
    ),
    "design-file-levels-1000": Case(
        ("simulate", "{design.json}", "--out", "{out}", "--quiet"),
        {"design.json": "DESIGN:levels=1000"},
        says="vertices",
    ),
    "design-lambda0-1e12": Case(
        (*_DESIGN, "--levels", "2", "--lambda0", "1e12", "--out", "{out}/design.json"),
        {"arm.urdf": ARM, "payload.json": PAYLOAD},
        says="lambda0",
    ),
    # -- tracebacks
    "urdf-mass-1e308": Case(
        ("info", "{arm.urdf}"),
        {"arm.urdf": _arm('<mass value="6.0"/>', '<mass value="1e308"/>')},
        says="mass",
    ),
    "box-bound-1e308": Case(
        (*_DESIGN_OUT, "--box", "{box.toml}"),
        {
            "arm.urdf": ARM,
            "payload.json": PAYLOAD,
            "box.toml": _box_toml("high = 1.5", "high = 1e308"),
        },
        says="1e+308",
    ),
    "box-deeply-nested-json": Case(
        (*_DESIGN_OUT, "--box", "{box.json}"),
        {"arm.urdf": ARM, "payload.json": PAYLOAD, "box.json": "[" * 100_000 + "]" * 100_000},
    ),
    "box-not-utf8": Case(
        (*_DESIGN_OUT, "--box", "{box.toml}"),
        {"arm.urdf": ARM, "payload.json": PAYLOAD, "box.toml": b"name = '\xff\xfe'\n"},
        says="utf-8",
    ),
    "design-swapped-matrices": Case(
        ("simulate", "{design.json}", "--out", "{out}", "--quiet"),
        {"design.json": "DESIGN:swap"},
        says="controllers.two-dof.b",
    ),
    "design-cut-matrix": Case(
        ("simulate", "{design.json}", "--out", "{out}", "--quiet"),
        {"design.json": "DESIGN:cut"},
        says="controllers.two-dof.c",
    ),
    "design-wrong-type": Case(
        ("simulate", "{design.json}", "--out", "{out}", "--quiet"),
        {"design.json": "DESIGN:type"},
        says="gamma",
    ),
    "design-missing-field": Case(
        ("simulate", "{design.json}", "--out", "{out}", "--quiet"),
        {"design.json": "DESIGN:missing"},
        says="operating_point",
    ),
    "npz-truncated": Case(
        ("animate", "{trajectories.npz}", "--out", "{out}/a.html"),
        {"trajectories.npz": "NPZ:truncated"},
    ),
    "npz-empty": Case(
        ("animate", "{trajectories.npz}", "--out", "{out}/a.html"),
        {"trajectories.npz": b""},
    ),
    # -- wrong success
    "urdf-nan-izz": Case(
        ("info", "{arm.urdf}"), {"arm.urdf": _arm('izz="0.065"', 'izz="nan"')}, says="arm1"
    ),
    "urdf-inertia-not-positive-definite": Case(
        ("info", "{arm.urdf}"),
        {"arm.urdf": _arm(_ARM1_INERTIA, _ARM1_INERTIA.replace('ixx="0.01"', 'ixx="-0.01"'))},
        says="arm1",
    ),
    "urdf-inertia-triangle-inequality": Case(
        ("info", "{arm.urdf}"),
        {"arm.urdf": _arm(_ARM1_INERTIA, _ARM1_INERTIA.replace('iyy="0.06"', 'iyy="0.01"'))},
        says="arm1",
    ),
    "box-bound-true": Case(
        (*_DESIGN_OUT, "--box", "{box.toml}"),
        {
            "arm.urdf": ARM,
            "payload.json": PAYLOAD,
            "box.toml": _box_toml("high = 1.5", "high = true"),
        },
        says="high",
    ),
    "design-validation-negative": Case(
        (*_DESIGN, "--levels", "2", "--validation", "-1", "--out", "{out}/design.json"),
        {"arm.urdf": ARM, "payload.json": PAYLOAD},
        says="validation",
    ),
    "design-levels-zero": Case(
        (*_DESIGN, "--levels", "0", "--out", "{out}/design.json"),
        {"arm.urdf": ARM, "payload.json": PAYLOAD},
        says="levels",
    ),
    # -- misleading messages
    "urdf-link-with-two-parents": Case(
        ("info", "{arm.urdf}"),
        {
            "arm.urdf": _arm(
                "</robot>",
                '<link name="extra"/><joint name="j_a" type="fixed"><parent link="arm2"/>'
                '<child link="extra"/></joint><joint name="j_b" type="fixed"><parent link="tool"/>'
                '<child link="extra"/></joint></robot>',
            )
        },
        says="parent",
    ),
    "npz-random-bytes": Case(
        ("animate", "{trajectories.npz}", "--out", "{out}/a.html"),
        {"trajectories.npz": bytes(np.random.default_rng(0).integers(0, 256, 4096, np.uint8))},
        says="npz",
    ),
    "box-path-is-a-folder": Case(
        (*_DESIGN_OUT, "--box", "{here}"), {"arm.urdf": ARM, "payload.json": PAYLOAD}, says="folder"
    ),
}


def _design_text(small_design_doc: dict, variant: str) -> str:
    doc = json.loads(json.dumps(small_design_doc))
    k = doc["controllers"]["two-dof"]
    if variant == "swap":
        k["B"], k["C"] = k["C"], k["B"]
    elif variant == "cut":
        k["C"] = k["C"][:-1]
    elif variant == "type":
        k["gamma"] = "large"
    elif variant == "missing":
        del doc["operating_point"]
    elif variant.startswith("levels="):
        doc["grid"]["levels"] = int(variant.split("=")[1])
    return json.dumps(doc)


@pytest.fixture(scope="module")
def small_design_doc(small_design) -> dict:
    _, path = small_design
    return json.loads(Path(path).read_text())


def _materialize(case: Case, folder: Path, small_design_doc: dict) -> list[str]:
    for name, content in case.files.items():
        path = folder / name
        if isinstance(content, str) and content.startswith("DESIGN"):
            variant = content.partition(":")[2]
            content = _design_text(small_design_doc, variant)
        if isinstance(content, str) and content == "NPZ:truncated":
            np.savez(path, t=np.arange(100.0), q_without=np.zeros((2, 100, 4)))
            content = path.read_bytes()[:300]
        if isinstance(content, str):
            path.write_text(content)
        else:
            path.write_bytes(content)
    out = folder / "out"
    paths = {f"{{{name}}}": str(folder / name) for name in case.files}
    paths["{out}"] = str(out)
    paths["{here}"] = str(folder)
    args = []
    for a in case.args:
        for key, value in paths.items():
            a = a.replace(key, value)
        args.append(a)
    return args


@pytest.mark.parametrize("name", sorted(CLI_CASES))
def test_hostile_input_on_the_command_line(name, tmp_path, small_design_doc):
    case = CLI_CASES[name]
    args = _materialize(case, tmp_path, small_design_doc)
    before = _snapshot(tmp_path)
    proc = _run([sys.executable, "-m", "scara_robust", *args], cwd=tmp_path)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode not in (0, 2), (proc.returncode, proc.stderr[-2000:])
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    assert len(lines) == 1, proc.stderr[-3000:]
    assert lines[0].startswith("scara-robust: error: "), lines[0]
    assert "died of" not in lines[0], lines[0]  # a crash, reported
    assert case.says.lower() in lines[0].lower(), lines[0]
    assert _snapshot(tmp_path) == before  # inputs byte-identical, nothing left behind


# -- the API --------------------------------------------------------------------------------------

_API_PRELUDE = """
import json, sys
import numpy as np
import scara_robust
from scara_robust.errors import ScaraRobustError

def refused(fn, *args, **kwargs):
    try:
        fn(*args, **kwargs)
    except ScaraRobustError as exc:
        assert "\\n" not in str(exc), str(exc)
        return str(exc)
    raise SystemExit(f"accepted: {fn.__name__}")
"""

API_CASES: dict[str, str] = {
    "run-design-unknown-option": """
        robot = scara_robust.load_robot(ARM, payload=PAYLOAD)
        refused(scara_robust.run_design, robot, levels=2, nonsense=1)
    """,
    "run-design-huge-grid": """
        robot = scara_robust.load_robot(ARM, payload=PAYLOAD)
        refused(scara_robust.run_design, robot, levels=(1000, 1000, 1000, 3, 3))
    """,
    "settings-bool-levels": """
        refused(scara_robust.DesignSettings, levels=True)
    """,
    "load-design-swapped": """
        doc = json.loads(open(DESIGN).read())
        k = doc["controllers"]["two-dof"]
        k["A"], k["D"] = k["D"], k["A"]
        open("bad.json", "w").write(json.dumps(doc))
        refused(scara_robust.load_design, "bad.json")
        refused(scara_robust.load_controller, "bad.json")
    """,
    "controller-non-finite-measurement": """
        ctrl = scara_robust.load_controller(DESIGN, dt=1e-3)
        q = np.zeros(4)
        good = ctrl.update(q, q, q)
        ctrl.reset()
        refused(ctrl.update, np.array([np.nan, 0, 0, 0]), q, q)
        refused(ctrl.update, q, np.array([0, np.inf, 0, 0]), q)
        assert np.array_equal(ctrl.update(q, q, q), good), "the refusal changed the state"
    """,
    "controller-wrong-size": """
        ctrl = scara_robust.load_controller(DESIGN, dt=1e-3)
        q = np.zeros(4)
        good = ctrl.update(q, q, q)
        ctrl.reset()
        refused(ctrl.update, np.zeros(3), q, q)
        refused(ctrl.update, q, q, np.zeros((4, 2)))
        assert np.array_equal(ctrl.update(q, q, q), good), "the refusal changed the state"
    """,
    "controller-unstable-compensator": """
        doc = json.loads(open(DESIGN).read())
        A = np.array(doc["controllers"]["two-dof"]["A"])
        doc["controllers"]["two-dof"]["A"] = (A + 10.0 * np.eye(len(A))).tolist()
        open("unstable.json", "w").write(json.dumps(doc))
        refused(scara_robust.load_controller, "unstable.json", structure="two-dof")
    """,
    "controller-bad-dt": """
        refused(scara_robust.load_controller, DESIGN, dt=-1.0)
        refused(scara_robust.load_controller, DESIGN, dt=float("nan"))
    """,
}


@pytest.mark.parametrize("name", sorted(API_CASES))
def test_hostile_input_through_the_api(name, tmp_path, small_design):
    _, design_path = small_design
    (tmp_path / "arm.urdf").write_text(ARM)
    (tmp_path / "payload.json").write_text(PAYLOAD)
    code = _API_PRELUDE + textwrap.dedent(
        f"""
        from scara_robust.model.robot import Payload
        ARM = "arm.urdf"
        PAYLOAD = Payload.from_dict(json.loads(open("payload.json").read()))
        DESIGN = {str(design_path)!r}
        """
    )
    code += textwrap.dedent(API_CASES[name]) + '\nprint("OK")\n'
    before = Path(design_path).read_bytes()
    proc = _run([sys.executable, "-c", code], cwd=tmp_path)
    assert proc.returncode == 0 and proc.stdout.strip().endswith("OK"), proc.stderr[-3000:]
    assert Path(design_path).read_bytes() == before


# -- Ctrl-C ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "args",
    [
        ("reproduce", "--quiet", "--out", "{out}"),
        ("design", str(SR60), "--quiet", "--out", "{out}/design.json"),
    ],
    ids=["reproduce", "design"],
)
@pytest.mark.parametrize("after_s", [0.5, 2.5])  # while importing, then in the stages
def test_ctrl_c_ends_the_command_and_leaves_nothing(tmp_path, args, after_s):
    out = tmp_path / "results"
    argv = [a.replace("{out}", str(out)) for a in args]
    proc = subprocess.Popen(
        [sys.executable, "-m", "scara_robust", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
        preexec_fn=_limits,
    )
    time.sleep(after_s)
    if proc.poll() is not None:
        pytest.skip("the command finished before the signal")
    t0 = time.perf_counter()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    print(f"{args[0]} interrupted after {after_s} s: exit in {time.perf_counter() - t0:.3f} s")
    assert proc.returncode == 130
    assert err.strip().splitlines() == ["scara-robust: interrupted"]
    assert sorted(p.name for p in tmp_path.iterdir()) == []
