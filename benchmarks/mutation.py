"""Mutation testing of the core of the method with mutmut 3, in scratch copies of the repository.

Usage (from the repository root, with the ``mutation`` extra installed)::

    pip install -e ".[test,mutation]"
    python benchmarks/mutation.py                 # every group
    python benchmarks/mutation.py --group model   # one group
    python benchmarks/mutation.py --list          # the groups, their functions and tests

Each group mutates a few modules (restricted to the functions that carry the method, listed
below) and runs a small selection of fast tests: mutmut 3 first runs the selection once to learn
which test calls which function, then runs, for each mutant, only the tests that call the mutated
function. Every group runs in its own scratch copy of the repository (the tracked and untracked,
not ignored, files), so the working tree is never mutated. The last lines printed are::

    mutation score: N killed of M (P %)
    surviving mutants:
      <name>  <file>:<line>  <the mutated line>

Timeouts count as killed (the mutant made a test hang). Lines that begin with a string literal
(the continuation lines of error messages and verdict reasons) are not mutated: the wording of
messages is not the method, and the tests that match messages match a phrase of them. The
surviving mutants judged equivalent, with the reason, are listed in ``docs/mutation.md``.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from fnmatch import fnmatch
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Group:
    """Modules to mutate, the functions of theirs whose mutants count, and the tests to run."""

    name: str
    files: tuple[str, ...]
    functions: tuple[str, ...]
    tests: tuple[str, ...]


# Mutant names are ``<module>.x_<function>__mutmut_<k>`` or ``<module>.xǁ<Class>ǁ<method>__...``.
GROUPS = (
    Group(
        "model",
        (
            "scara_robust/model/verdict.py",
            "scara_robust/model/urdf_check.py",
            "scara_robust/model/ctc.py",
        ),
        (
            "scara_robust.model.verdict.*",
            "scara_robust.model.urdf_check.*",
            "scara_robust.model.ctc.x_outer_loop*",
            "scara_robust.model.ctc.xǁTrackingGainsǁ*",
            "scara_robust.model.ctc.xǁComputedTorqueǁ*",
            "scara_robust.model.ctc.xǁBatchedComputedTorqueǁ*",
        ),
        (
            "tests/test_verdict.py",
            "tests/test_ctc.py",
            "tests/test_urdf_check.py",
            "tests/test_mutants_model.py",
            # subprocesses (the CLI) and random corpora: seconds per mutant, no extra kills
            "--deselect=tests/test_urdf_check.py::test_cycle_does_not_crash_the_cli",
            "--deselect=tests/test_urdf_check.py::test_random_corruptions_end_in_a_package_error",
        ),
    ),
    Group(
        "lti",
        ("scara_robust/lti/linearize.py",),
        (
            "scara_robust.lti.linearize.x_closed_loop_jacobians*",
            "scara_robust.lti.linearize.x_closed_loop_offset*",
            "scara_robust.lti.linearize.x_to_statespace*",
            "scara_robust.lti.linearize.x_g0*",
            "scara_robust.lti.linearize.x_linearize_vertex*",
            "scara_robust.lti.linearize.x__family_inputs*",
            "scara_robust.lti.linearize.x__linearize_members*",
            "scara_robust.lti.linearize.x_unstable_joint*",
            "scara_robust.lti.linearize.x_linearize_family*",
        ),
        (
            "tests/test_linearize.py",
            "tests/test_mutants_lti.py",
            # starts a Dask cluster (10 s per mutant); the distributed path is not mutated
            "--deselect=tests/test_linearize.py::test_distributed_linearization_is_bit_identical",
        ),
    ),
    Group(
        "cover",
        (
            "scara_robust/cover/check.py",
            "scara_robust/cover/sigma.py",
            "scara_robust/cover/magnitudes.py",
            "scara_robust/cover/freqresp.py",
        ),
        (
            "scara_robust.cover.check.*",
            "scara_robust.cover.sigma.*",
            "scara_robust.cover.magnitudes.*",
            "scara_robust.cover.freqresp.x_relative_errors*",
        ),
        (
            "tests/test_cover_reference.py",
            "tests/test_mutants_cover.py",
            # fits two covers per run; the fit is not mutated here
            "--deselect=tests/test_cover_reference.py::test_fit_never_returns_a_ratio_between_1_and_1_05",
        ),
    ),
    Group(
        "hinf",
        ("scara_robust/synthesis/hinf.py",),
        (
            "scara_robust.synthesis.hinf.x_eigenvalues*",
            "scara_robust.synthesis.hinf.x_closed_loop*",
            "scara_robust.synthesis.hinf.x_hinf_norm*",
            "scara_robust.synthesis.hinf.x_sigma_max*",
            "scara_robust.synthesis.hinf.x_freqresp*",
            "scara_robust.synthesis.hinf.x_sweep_norm*",
            "scara_robust.synthesis.hinf.x_check_regularity*",
            "scara_robust.synthesis.hinf.xǁ_Problemǁcheck*",
            "scara_robust.synthesis.hinf.xǁ_Problemǁachieved*",
        ),
        (
            "tests/test_synthesis.py::test_known_optimum_normalized_coprime_factor",
            "tests/test_synthesis.py::test_rank_deficient_d12",
            "tests/test_synthesis.py::test_generic_rank_checks",
            "tests/test_synthesis.py::test_infeasible_problem",
            "tests/test_synthesis.py::test_verification_rejects_bad_solver_output",
            "tests/test_mutants_hinf.py",
        ),
    ),
    Group(
        "sim",
        ("scara_robust/sim/schedule.py", "scara_robust/sim/runner.py"),
        (
            "scara_robust.sim.schedule.*",
            "scara_robust.sim.runner.x_step_difference*",
            # not _checked_schedule: each of its mutants needs whole simulations (seconds);
            # its halving reaction is pinned by test_step_check_halves_when_one_run_diverges
        ),
        (
            "tests/test_simulate.py::test_step_difference_counts_a_divergence_in_one_run_only",
            "tests/test_simulate.py::test_step_check_halves_when_one_run_diverges",
            # (not the evaluation-count and too-coarse-step tests: whole simulations for every
            # schedule mutant, 800 s for the group; test_mutants_sim.py pins the schedule by hand)
            "tests/test_mutants_sim.py",
        ),
    ),
    Group(
        "realtime",
        ("scara_robust/realtime/controller.py", "scara_robust/realtime/sampled.py"),
        (
            "scara_robust.realtime.sampled.x_discretize*",
            "scara_robust.realtime.controller.xǁRobustControllerǁ*",
        ),
        (
            "tests/test_mutants_realtime.py",
            "tests/test_references_controller.py",
        ),
    ),
    Group(
        "certificate",
        ("scara_robust/synthesis/certificate.py",),
        (
            "scara_robust.synthesis.certificate.x_verify_certificate*",
            "scara_robust.synthesis.certificate.x__sample_points*",
            "scara_robust.synthesis.certificate.x__stable*",
        ),
        (
            "tests/test_certificate.py::test_certificate_survives_its_check",
            "tests/test_certificate.py::test_samples_include_every_corner_and_edges",
            "tests/test_certificate.py::test_an_inflated_certificate_is_contradicted",
            "tests/test_certificate.py::test_a_stable_destabilizing_point_is_contradicted",
            "tests/test_certificate.py::test_infinite_margin_cannot_be_sampled",
            "tests/test_certificate.py::test_a_stable_prefilter_keeps_computed_torques_bracket",
            "tests/test_certificate.py::test_sampled_points_fill_exactly_the_scaled_box",
            "tests/test_certificate.py::test_the_check_counts_every_unstable_sample",
            "tests/test_certificate.py::test_stable_feedforward_filter",
        ),
    ),
)

# Statuses of ``mutmut results --all true`` that count as killed.
KILLED = {"killed", "timeout", "caught by type check"}
COUNTED = KILLED | {"survived", "no tests", "suspicious", "segfault"}


def repository_files(root: Path) -> list[str]:
    """The tracked and the untracked, not ignored, files of the repository (relative paths)."""
    out = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard", "-z"],
        cwd=root,
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    return [p for p in out.split("\0") if p and (root / p).is_file()]


def scratch_copy(root: Path, dest: Path) -> None:
    """Copy the repository's files to ``dest`` (never the virtual environment or .git)."""
    for rel in repository_files(root):
        target = dest / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(root / rel, target)


def toml_list(items: tuple[str, ...] | list[str]) -> str:
    return "[" + ", ".join(f'"{s}"' for s in items) + "]"


def configure(copy: Path, group: Group) -> None:
    """Append the group's ``[tool.mutmut]`` table to the copy's pyproject.toml."""
    tests = [t for t in group.tests if t.startswith("-") or (copy / t.split("::")[0]).exists()]
    also = [
        p
        for p in ("urdf", "docs", "examples", "README.md", "CONTRIBUTING.md")
        if (copy / p).exists()
    ]
    table = f"""

[tool.mutmut]
source_paths = ["scara_robust"]
only_mutate = {toml_list(group.files)}
also_copy = {toml_list(also)}
pytest_add_cli_args_test_selection = {toml_list(tests)}
pytest_add_cli_args = ["-p", "no:cacheprovider", "-p", "no:randomly", "-q", "-m", "not slow"]
do_not_mutate_patterns = ['^\\s*f?r?"']
use_git_change_detection = false
"""
    with open(copy / "pyproject.toml", "a", encoding="utf-8") as fh:
        fh.write(table)


def clean_env() -> dict[str, str]:
    env = dict(os.environ)
    env.pop("PYTEST_ADDOPTS", None)  # no coverage inside the mutant runs
    env["OMP_NUM_THREADS"] = "1"
    env["OPENBLAS_NUM_THREADS"] = "1"
    env["MKL_NUM_THREADS"] = "1"
    return env


def mutmut(copy: Path, *args: str, log: Path | None = None) -> str:
    cmd = [sys.executable, "-m", "mutmut", *args]
    if log is None:
        res = subprocess.run(cmd, cwd=copy, env=clean_env(), capture_output=True, text=True)
        if res.returncode != 0:
            raise RuntimeError(
                f"{' '.join(cmd)} failed:\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}"
            )
        return res.stdout
    with open(log, "w", encoding="utf-8") as fh:
        res = subprocess.run(cmd, cwd=copy, env=clean_env(), stdout=fh, stderr=subprocess.STDOUT)
    if res.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed; see {log}:\n{log.read_text()[-3000:]}")
    return ""


def mutated_line(copy: Path, name: str) -> str:
    """``file:line  code`` of the line a mutant changes (from ``mutmut show``'s diff)."""
    try:
        diff = mutmut(copy, "show", name)
    except RuntimeError:
        return ""
    where = ""
    m = re.search(r"^\+\+\+ (\S+)", diff, re.M)
    if m:
        where = m.group(1)
    plus = [
        ln[1:].strip()
        for ln in diff.splitlines()
        if ln.startswith("+") and not ln.startswith("+++")
    ]
    return f"{where}  {plus[0] if plus else ''}"


def run_group(group: Group, workdir: Path, max_children: int) -> tuple[int, int, list[str]]:
    """Run one group; returns (killed, counted, surviving mutant descriptions)."""
    copy = workdir / group.name
    copy.mkdir(parents=True)
    scratch_copy(ROOT, copy)
    configure(copy, group)
    t0 = time.perf_counter()
    mutmut(
        copy,
        "run",
        "--max-children",
        str(max_children),
        *group.functions,
        log=workdir / f"{group.name}.log",
    )
    listing = mutmut(copy, "results", "--all", "true")
    killed = counted = 0
    survivors: list[str] = []
    for line in listing.splitlines():
        name, _, status = line.strip().rpartition(": ")
        if not name or not any(fnmatch(name, pat) for pat in group.functions):
            continue
        if status not in COUNTED:
            continue
        counted += 1
        if status in KILLED:
            killed += 1
        else:
            survivors.append(f"{name}  [{status}]  {mutated_line(copy, name)}")
    dt = time.perf_counter() - t0
    pct = 100.0 * killed / counted if counted else 100.0
    print(f"  {group.name}: {killed} killed of {counted} ({pct:.1f} %) in {dt:.0f} s", flush=True)
    return killed, counted, survivors


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--group", action="append", help="run only this group (repeatable)")
    ap.add_argument("--list", action="store_true", help="list the groups and exit")
    ap.add_argument("--max-children", type=int, default=2, help="parallel mutant runs")
    ap.add_argument("--keep", action="store_true", help="keep the scratch copies")
    args = ap.parse_args(argv)
    groups = [g for g in GROUPS if not args.group or g.name in args.group]
    if args.list:
        for g in groups:
            print(f"{g.name}:\n  mutate: {', '.join(g.functions)}\n  tests:  {', '.join(g.tests)}")
        return 0
    if importlib.util.find_spec("mutmut") is None:
        print("mutation: mutmut is not installed; pip install -e '.[mutation]'", file=sys.stderr)
        return 2
    unknown = sorted(set(args.group or ()) - {g.name for g in GROUPS})
    if unknown:
        print(
            f"mutation: unknown group(s) {', '.join(unknown)}; --list shows them", file=sys.stderr
        )
        return 2
    workdir = Path(tempfile.mkdtemp(prefix="scara-mutation-"))
    t0 = time.perf_counter()
    killed = counted = 0
    survivors: list[str] = []
    try:
        for g in groups:
            k, c, s = run_group(g, workdir, args.max_children)
            killed, counted = killed + k, counted + c
            survivors += s
    finally:
        if args.keep:
            print(f"scratch copies kept in {workdir}")
        else:
            shutil.rmtree(workdir, ignore_errors=True)
    pct = 100.0 * killed / counted if counted else 100.0
    print(f"total time {time.perf_counter() - t0:.0f} s")
    print(f"mutation score: {killed} killed of {counted} ({pct:.1f} %)")
    print("surviving mutants:")
    for s in survivors:
        print(f"  {s}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
