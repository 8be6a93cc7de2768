"""Load a design file and look at the cover, the weights and the compensators.

Prints gamma (plain and D-scaled), the verified norms, the controllers' order and fastest pole,
and |W1,kk W2,kk| at a few frequencies; writes design_bode.png with the cover bounds and the
singular values of each compensator.

    python examples/inspect_design.py results/design.json [--png design_bode.png]
"""

from __future__ import annotations

import argparse
import sys

import matplotlib

matplotlib.use("Agg")
import control
import matplotlib.pyplot as plt
import numpy as np

from scara_robust.io.design import load_design


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("design")
    parser.add_argument("--png", default="design_bode.png")
    args = parser.parse_args(argv)
    d = load_design(args.design)
    print(f"robot joints {d.robot.joints}, {d.n_vertices} vertices, parameters {d.box.names}")
    for s, c in d.controllers.items():
        fastest = np.abs(np.linalg.eigvals(c.A)).max() if c.A.size else 0.0
        print(
            f"{s:<10} gamma {c.gamma:.4g} (plain {c.extra.get('gamma_plain', float('nan')):.4g}), "
            f"verified norm {c.verified_norm:.4g}, order {c.A.shape[0]}, fastest pole {fastest:.3g} rad/s"
        )
    W1, W2 = d.tf("W1"), d.tf("W2")
    omega = np.array([0.1, 1.0, 10.0, 100.0])
    print("|W1,kk W2,kk| at " + ", ".join(f"{w:g}" for w in omega) + " rad/s")
    for k, (a, b) in enumerate(zip(W1, W2, strict=True)):
        mag = np.abs(a(1j * omega) * b(1j * omega))
        print(f"  joint {k + 1}: " + ", ".join(f"{m:.4f}" for m in mag))

    # singular values through python-control (SISO: the magnitude)
    w = np.logspace(-3, 3, 400)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    covers = [a * b for a, b in zip(W1, W2, strict=True)]
    control.singular_values_plot(
        covers, w, ax=axes[0], label=[f"joint {k + 1}" for k in range(len(covers))]
    )
    axes[0].set_title("cover bound |W1,kk W2,kk|")
    Ks = [c.statespace() for c in d.controllers.values()]
    control.singular_values_plot(Ks, w, ax=axes[1], label=list(d.controllers))
    axes[1].set_title("compensators K: singular values")
    fig.tight_layout()
    fig.savefig(args.png, dpi=110)
    print(f"figure written to {args.png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
