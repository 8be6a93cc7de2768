"""Start-up time of ``import scara_robust`` and ``scara-robust --help`` (printed, never asserted).

Target (issue 13): both <= 0.5 s wall on the 2-core machine. Each command runs in a fresh
interpreter, ``--repeat`` times, interleaved with the baseline ``python -c pass`` measured in the
same run; the medians and the differences to the baseline are printed. For contrast, the cost of
the numerical stack the package defers (Pinocchio, python-control, matplotlib) is printed too.

    python benchmarks/bench_startup.py [--repeat 9]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

COMMANDS = {
    "python -c pass (baseline)": [sys.executable, "-c", "pass"],
    "import scara_robust": [sys.executable, "-c", "import scara_robust"],
    "scara-robust --help": [sys.executable, "-m", "scara_robust", "--help"],
    "scara-robust design --help": [sys.executable, "-m", "scara_robust", "design", "--help"],
    "deferred: pinocchio, control, matplotlib": [
        sys.executable,
        "-c",
        "import pinocchio, control, matplotlib.figure",
    ],
}


def wall_s(cmd: list[str]) -> float:
    """Wall-clock seconds of ``cmd`` in a fresh process, its output discarded."""
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=9, help="runs per command (default 9)")
    args = parser.parse_args(argv)
    times: dict[str, list[float]] = {name: [] for name in COMMANDS}
    for cmd in COMMANDS.values():  # warm the file cache
        wall_s(cmd)
    for _ in range(args.repeat):
        for name, cmd in COMMANDS.items():  # interleaved: load changes hit every command alike
            times[name].append(wall_s(cmd))
    base = statistics.median(times["python -c pass (baseline)"])
    print(f"{'command':<42}{'median [s]':>12}{'- baseline [s]':>16}{'x baseline':>12}")
    for name, ts in times.items():
        med = statistics.median(ts)
        print(f"{name:<42}{med:>12.3f}{med - base:>16.3f}{med / base:>12.1f}")
    print("target: import scara_robust and scara-robust --help <= 0.5 s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
