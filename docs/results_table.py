"""Print the README's results tables (Markdown) from a summary.json.

python docs/results_table.py results/summary.json
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def _metric_table(sim: dict, metric: str, title: str) -> list[str]:
    """One Markdown table: a row per family, then the reduction per structure."""
    joints = [j["joint"] for j in sim["without"]["per_joint"]]
    rows = [f"| {title} | " + " | ".join(joints) + " |", "|---|" + "---|" * len(joints)]
    for k in [k for k in sim if isinstance(sim[k], dict) and "per_joint" in sim[k]]:
        cells = [f"{j[metric]:.3g} {j['unit']}" for j in sim[k]["per_joint"]]
        rows.append(f"| {k} | " + " | ".join(cells) + " |")
    for k, red in sim.get("reduction", {}).items():
        rows.append(f"| reduction, {k} | " + " | ".join(f"{x:.2f}×" for x in red[metric]) + " |")
    return rows


def tables(doc: dict) -> str:
    out = []
    c = doc["cover"]
    v = c.get("validation") or {}
    out.append("| cover | value |\n|---|---|")
    out.append(f"| grid vertices | {doc['grid']['vertices']} |")
    out.append(
        f"| covered (vertex × frequency, {c['check_points']} points, "
        f"ω = {c['check_omega_range'][0]:g} … {c['check_omega_range'][1]:g} rad/s) "
        f"| {100 * c['covered_fraction']:.2f} % (max ratio {c['max_ratio']:.4f}) |"
    )
    if v:
        out.append(
            f"| covered, {v['samples']} random interior points | {100 * v['covered_fraction']:.2f} % "
            f"(max ratio {v['max_ratio']:.4f}) |"
        )
    out.append(
        f"| conservatism (median gap to the per-frequency optimum) | {c['conservatism_db']:.2f} dB |"
    )
    out.append("")
    out.append(
        "| structure | γ plain | γ after D–K | verified norm | order | vertices stable | interior samples stable | σ̄(N11) peak |"
    )
    out.append("|---|---|---|---|---|---|---|---|")
    for s, r in doc["synthesis"].items():
        rs = doc["robust_stability"][s]
        mu = rs.get("mu") or {}
        out.append(
            f"| {s} | {r['gamma_plain']:.4g} | {r['gamma']:.4g} | {r['verified_norm']:.4g} | {r['order']} "
            f"| {rs['stable_vertices']}/{rs['vertices']} | {rs['validation_stable']}/{rs['validation_samples']} "
            f"| {mu.get('rs_peak', float('nan')):.3g} |"
        )
    sim = doc.get("simulation")
    if sim:
        out.append("")
        out += _metric_table(sim, "worst_rms_error", "worst-vertex RMS error of q − M r")
        out.append("")
        out += _metric_table(sim, "max_spread", "largest spread between vertices")
    t = doc["timing_s"]
    out.append("")
    out.append("Wall time per stage [s]: " + ", ".join(f"{k} {v:.2f}" for k, v in t.items()))
    return "\n".join(out)


if __name__ == "__main__":
    print(
        tables(
            json.loads(
                Path(sys.argv[1] if len(sys.argv) > 1 else "results/summary.json").read_text()
            )
        )
    )
