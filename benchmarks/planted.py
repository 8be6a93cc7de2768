"""The ten planted bugs of issue 16, each applied to a scratch copy and run against its tests.

Usage (from the repository root)::

    python benchmarks/planted.py            # all ten
    python benchmarks/planted.py --bug zoh  # one (by name)

For every bug the script copies the repository (tracked and untracked, not ignored, files) to a
temporary folder once, checks that the chosen tests pass on the unmodified copy, then for each
bug replaces one exact snippet of the package (the bug), runs the tests, and restores the file.
A bug is *killed* when at least one test fails. The working tree is never modified. A snippet
that no longer occurs in the package (the code moved) is reported as ``NOT APPLIED``: update the
snippet, do not drop the bug. The last line is ``planted bugs killed: K of 10``.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from mutation import scratch_copy  # the same scratch copy as the mutation runs

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Bug:
    name: str
    description: str
    file: str
    old: str
    new: str
    tests: tuple[str, ...]
    count: int = 1  # occurrences of ``old`` to replace (all must exist)


BUGS = (
    Bug(
        "friction-sign",
        "computed torque: nominal friction compensation with the wrong sign",
        "scara_robust/model/ctc.py",
        "        tau += self.friction * qd\n",
        "        tau -= self.friction * qd\n",
        ("tests/test_ctc.py",),
    ),
    Bug(
        "w1-w2-swapped",
        "cover check: W1 and W2 swapped (row and column scaling exchanged)",
        "scara_robust/cover/check.py",
        "        m1 = tf_magnitudes(W1, omega)  # (F, m)\n        m2 = tf_magnitudes(W2, omega)  # (F, p)\n",
        "        m1 = tf_magnitudes(W2, omega)  # (F, m)\n        m2 = tf_magnitudes(W1, omega)  # (F, p)\n",
        ("tests/test_cover_reference.py",),
    ),
    Bug(
        "hinf-stability",
        "H-infinity verification: closed-loop stability no longer required",
        "scara_robust/synthesis/hinf.py",
        "        if pole >= -self.stability_tol:\n",
        "        if False:\n",
        ("tests/test_mutants_hinf.py",),
    ),
    Bug(
        "cover-tolerance",
        "cover check: tolerance loosened from 1.0 to 1.05",
        "scara_robust/cover/check.py",
        "    return ratio <= 1.0 + cover_tol\n",
        "    return ratio <= 1.05 + cover_tol\n",
        ("tests/test_cover_reference.py",),
    ),
    Bug(
        "step-check-one-diverged",
        "step check: 0 instead of inf when only one of the two runs diverged",
        "scara_robust/sim/runner.py",
        "        if one.any():\n            return math.inf\n",
        "        if one.any():\n            return 0.0\n",
        ("tests/test_simulate.py::test_step_difference_counts_a_divergence_in_one_run_only",),
    ),
    Bug(
        "verdict-skips-prismatic",
        "SCARA verdict: the prismatic axis is not compared (a horizontal quill counts as SCARA)",
        "scara_robust/model/verdict.py",
        "    for a, b in combinations(joints, 2):\n",
        '    for a, b in combinations([j for j in joints if j.type != "prismatic"], 2):\n',
        ("tests/test_verdict.py",),
    ),
    Bug(
        "verdict-accepts-rrrr",
        "SCARA verdict: four revolute joints accepted",
        "scara_robust/model/verdict.py",
        '    if letters.count("P") != 1:\n',
        '    if letters.count("P") > 1:\n',
        ("tests/test_verdict.py",),
    ),
    Bug(
        "zoh-is-tustin",
        'controller: method="zoh" silently discretizes with Tustin',
        "scara_robust/realtime/sampled.py",
        'method="bilinear" if method == "tustin" else "zoh"',
        'method="bilinear"',
        ("tests/test_references_controller.py",),
    ),
    Bug(
        "state-before-output",
        "controller: compensator state advanced before the output is computed",
        "scara_robust/realtime/controller.py",
        "        y_r = self._output(q, r)\n        try:\n",
        "        self._step()\n        y_r = self._output(q, r)\n        try:\n",
        ("tests/test_references_controller.py",),
    ),
    Bug(
        "operating-points-ignored",
        "linearization: every member linearized at q = 0 whatever its operating point",
        "scara_robust/lti/linearize.py",
        "            args = (shared, nominal.model, nominal.friction, gains, q0)\n",
        "            args = (shared, nominal.model, nominal.friction, gains, np.zeros(robot.n))\n",
        (
            "tests/test_linearize.py::test_operating_point_members_equal_single_point_linearizations",
        ),
    ),
)


def run_tests(copy: Path, tests: tuple[str, ...]) -> tuple[int, list[str]]:
    """pytest on ``tests`` in ``copy`` (the copy's package first on the path)."""
    env = dict(os.environ)
    env.pop("PYTEST_ADDOPTS", None)
    env["PYTHONPATH"] = str(copy) + os.pathsep + env.get("PYTHONPATH", "")
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-m", "not slow"]
    cmd += ["-rf", "-x", *tests]
    res = subprocess.run(cmd, cwd=copy, env=env, capture_output=True, text=True)
    failed = re.findall(r"^FAILED (.+?)(?: - .*)?$", res.stdout, re.M)
    if res.returncode not in (0, 1):  # 1: tests failed; anything else: could not run
        failed.append(f"(pytest exit {res.returncode}: {res.stdout[-500:]}{res.stderr[-500:]})")
    return res.returncode, failed


def package_location(copy: Path) -> str:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(copy)
    res = subprocess.run(
        [sys.executable, "-c", "import scara_robust; print(scara_robust.__file__)"],
        cwd=copy,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return res.stdout.strip()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bug", action="append", help="run only this bug (repeatable)")
    args = ap.parse_args(argv)
    bugs = [b for b in BUGS if not args.bug or b.name in args.bug]
    work = Path(tempfile.mkdtemp(prefix="scara-planted-"))
    killed = 0
    try:
        copy = work / "repo"
        scratch_copy(ROOT, copy)
        where = package_location(copy)
        if not where.startswith(str(copy)):
            print(f"the scratch copy's package is not the one imported ({where})")
            return 2
        for bug in bugs:
            path = copy / bug.file
            original = path.read_text(encoding="utf-8")
            rc, failed = run_tests(copy, bug.tests)
            if rc != 0:
                print(f"{bug.name}: the tests fail without the bug: {failed}")
                continue
            if original.count(bug.old) != bug.count:
                print(f"{bug.name}: NOT APPLIED (snippet found {original.count(bug.old)} times)")
                continue
            path.write_text(original.replace(bug.old, bug.new), encoding="utf-8")
            try:
                rc, failed = run_tests(copy, bug.tests)
            finally:
                path.write_text(original, encoding="utf-8")
            if rc != 0 and failed:
                killed += 1
                print(f"{bug.name}: killed by {failed[0]}  ({bug.description})", flush=True)
            else:
                print(f"{bug.name}: SURVIVED  ({bug.description})", flush=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print(f"planted bugs killed: {killed} of {len(bugs)}")
    return 0 if killed == len(bugs) else 1


if __name__ == "__main__":
    raise SystemExit(main())
