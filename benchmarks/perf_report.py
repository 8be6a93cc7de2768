"""Run the benchmarks and write their output into ``docs/performance.md`` (the README's
performance section summarizes that page).

Each benchmark is run as a user runs it (a fresh ``python benchmarks/bench_*.py`` process);
its standard output goes verbatim into the page, under the machine's facts at the time of the
run (CPU count, load average before and after: the benchmarks print ratios against baselines
timed in the same process, so that a loaded machine shows in the baselines too). Nothing is
edited by hand; run it again to regenerate the page::

    python benchmarks/perf_report.py [--only reproduce,figures] [--out docs/performance.md]

A benchmark that fails is recorded with its exit status and the tail of its error output; the
page is written atomically at the end either way.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

#: (name, script, arguments, what it measures)
BENCHMARKS: tuple[tuple[str, str, tuple[str, ...], str], ...] = (
    ("startup", "bench_startup.py", ("--repeat", "5"), "import and --help"),
    ("reproduce", "bench_reproduce.py", ("--repeat", "2"), "reproduce end to end"),
    ("figures", "bench_figures.py", (), "the three PNGs"),
    ("cover", "bench_cover.py", ("--repeat", "2"), "the cover stage"),
    ("synthesis", "bench_synthesis.py", ("--quick",), "H-infinity synthesis"),
    ("robstab", "bench_robstab.py", (), "robust stability with the configuration"),
    ("certificate", "bench_certificate.py", (), "the certificates of a design"),
    ("controller_fit", "bench_controller_fit.py", (), "margins, reduction, sampled loop"),
    ("controller", "bench_controller.py", (), "controller update"),
    ("animate", "bench_animate.py", (), "animation.html"),
    ("simulate", "bench_simulate.py", (), "simulation stage, accuracy, files, growth"),
)


def _run(script: str, args: tuple[str, ...]) -> tuple[int, str, str, float]:
    """Exit status, standard output, the tail of the error output and the wall time."""
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, str(HERE / script), *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
    )
    tail = "\n".join(proc.stderr.strip().splitlines()[-15:])
    return proc.returncode, proc.stdout.rstrip(), tail, time.perf_counter() - t0


def _section(name: str, script: str, args: tuple[str, ...], what: str) -> str:
    load0 = os.getloadavg()[0]
    code, out, err, wall = _run(script, args)
    load1 = os.getloadavg()[0]
    head = (
        f"## {name}: {what}\n\n`python benchmarks/{script} {' '.join(args)}`".rstrip()
        + f" — {wall:.0f} s, load average {load0:.1f} before, {load1:.1f} after"
    )
    body = f"```text\n{out}\n```"
    if code != 0:
        body += f"\n\n**exit status {code}**\n\n```text\n{err}\n```"
    return f"{head}\n\n{body}\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default="", help="comma-separated benchmark names")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "performance.md")
    args = ap.parse_args()
    only = {s for s in args.only.split(",") if s}
    unknown = only - {b[0] for b in BENCHMARKS}
    if unknown:
        ap.error(f"unknown benchmark(s) {sorted(unknown)}; known: {[b[0] for b in BENCHMARKS]}")
    parts = [
        "# Performance (generated)\n",
        f"Written by `benchmarks/perf_report.py` on "
        f"{dt.datetime.now(dt.timezone.utc):%Y-%m-%d %H:%M} UTC: {os.cpu_count()} CPUs, "
        f"Python {platform.python_version()}, {platform.machine()}. Every figure below is the "
        "benchmark's own output; each compares against a baseline timed in the same process. "
        "Do not edit: run the script again.\n",
    ]
    for name, script, bargs, what in BENCHMARKS:
        if only and name not in only:
            continue
        if not (HERE / script).exists():
            continue
        print(f"running {name} ...", file=sys.stderr, flush=True)
        parts.append(_section(name, script, bargs, what))
    text = "\n".join(parts)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile("w", dir=args.out.parent, delete=False, suffix=".tmp") as f:
        f.write(text)
    os.replace(f.name, args.out)
    print(f"wrote {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
