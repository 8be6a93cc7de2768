"""The ``summary.json`` document (schema ``scara-robust/summary/1``) and its plain-text table.

:func:`summary_document` assembles the document from a :class:`~.pipeline.DesignResult` and the
simulations; :func:`simulation_checks` adds the simulation's verifications; :func:`format_summary`
prints it as the table the command line shows.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from .. import sim as simulate
from .._version import __version__
from ..io.design import SUMMARY_SCHEMA
from ..lti.tf import tf_coeffs
from .controller_fit import summary_sections
from .pipeline import DesignResult, Verification

__all__ = [
    "SummaryDocument",
    "format_summary",
    "simulation_checks",
    "summary_document",
    "verification_entries",
]


class SummaryDocument(dict[str, Any]):
    """A ``summary.json`` document: a plain ``dict`` that a notebook shows as tables."""

    @property
    def passed(self) -> bool:
        """Whether every verification passed (``doc["passed"]``)."""
        return bool(self.get("passed", all(v["passed"] for v in self.get("verifications", []))))

    def _repr_markdown_(self) -> str:
        return summary_markdown(self)


def summary_markdown(doc: Mapping[str, Any]) -> str:
    """The document as Markdown: the verdict, the compensators and the worst tracking errors."""
    checks = doc.get("verifications", [])
    failed = [v for v in checks if not v["passed"]]
    verdict = (
        f"all {len(checks)} verifications passed"
        if not failed
        else f"{len(failed)} of {len(checks)} verifications FAILED: "
        + "; ".join(v["detail"] for v in failed)
    )
    lines = [f"**{doc.get('robot', 'summary')}**: {verdict}.", ""]
    if doc.get("synthesis"):
        lines += [
            "| structure | γ | verified norm | order | vertices stable |",
            "|---|---|---|---|---|",
        ]
        for s, r in doc["synthesis"].items():
            rs = doc.get("robust_stability", {}).get(s, {})
            lines.append(
                f"| {s} | {r['gamma']:.4g} | {r['verified_norm']:.4g} | {r['order']} | "
                f"{rs.get('stable_vertices', '–')}/{rs.get('vertices', '–')} |"
            )
        lines.append("")
    sim = doc.get("simulation") or {}
    families = [k for k, v in sim.items() if isinstance(v, Mapping) and "per_joint" in v]
    if families:
        joints = [j.get("joint", str(i + 1)) for i, j in enumerate(sim[families[0]]["per_joint"])]
        lines += [
            "| worst-vertex RMS error | " + " | ".join(joints) + " |",
            "|---" * (len(joints) + 1) + "|",
        ]
        for k in families:
            cells = [f"{j['worst_rms_error']:.3g} {j.get('unit', '')}" for j in sim[k]["per_joint"]]
            lines.append(f"| {k} | " + " | ".join(cells) + " |")
    return "\n".join(lines).rstrip()


def summary_document(
    design: DesignResult,
    sims: Mapping[str, Any] | None,
    metrics: Mapping[str, Any] | None,
    timings: Mapping[str, float],
) -> SummaryDocument:
    """The ``summary.json`` document (schema ``scara-robust/summary/1``).

    Parameters
    ----------
    design
        The design run.
    sims
        ``run_simulations`` output (``None``: no simulation section).
    metrics
        Tracking metrics per family, keyed like ``sims``.
    timings
        Seconds per stage, ``total`` included when known.
    """
    doc = SummaryDocument(
        {
            "schema": SUMMARY_SCHEMA,
            "version": __version__,
            "robot": design.robot.name,
            "grid": {
                "levels": design.levels,
                "vertices": len(design.family),
                "parameters": list(design.box.names),
            },
            "ctc_alone": {"worst_real_pole": float(design.family.max_real_pole.max())},
            "cover": _cover_section(design),
            "synthesis": {s: _synthesis_section(design, s, r) for s, r in design.synthesis.items()},
            "robust_stability": {
                s: _robust_stability_section(design, s) for s in design.robust_stability
            },
            "verifications": verification_entries(design.verifications),
            "timing_s": dict(timings),
        }
    )
    doc.update(_certificate_sections(design))
    if design.controller_fit:
        doc.update(summary_sections(design.controller_fit, design.box.names))
    if metrics is not None:
        doc["simulation"] = simulate.simulation_summary(metrics)
        if sims is not None:
            doc["simulation"]["diverged"] = {
                k: int(np.count_nonzero(v.diverged)) for k, v in sims.items()
            }
    return doc


def verification_entries(checks: Iterable[Verification]) -> list[dict[str, Any]]:
    """The ``verifications`` list of the document."""
    return [{"name": v.name, "passed": v.passed, "detail": v.detail} for v in checks]


def _cover_section(design: DesignResult) -> dict[str, Any]:
    cov = design.cover
    validation = None
    if cov.validation is not None:
        validation = {
            "samples": 0 if design.validation is None else len(design.validation),
            "covered_fraction": cov.validation.covered_fraction,
            "max_ratio": cov.validation.max_ratio,
        }
    return {
        "kind": cov.kind,
        "order": cov.order,
        "covered_fraction": cov.covered_fraction,
        "max_ratio": cov.max_ratio,
        "check_points": cov.check.n_points,
        "check_omega_range": [float(cov.check.omega.min()), float(cov.check.omega.max())],
        "conservatism_db": cov.conservatism_db,
        "refits": cov.refits,
        "validation": validation,
        "W1": [list(map(list, tf_coeffs(w))) for w in cov.W1],
        "W2": [list(map(list, tf_coeffs(w))) for w in cov.W2],
    }


def _synthesis_section(design: DesignResult, structure: str, r: Any) -> dict[str, Any]:
    return {
        "gamma": r.gamma,
        "gamma_plain": r.gamma_plain,
        "verified_norm": r.verified_norm,
        "plain_norm": r.plain_norm,
        "order": r.order,
        "dscaling": list(r.dscaling),
        "dk_gammas": list(r.dk_gammas),
        "uncertainty_margin": r.uncertainty_margin,
        "closed_loop_max_real_pole": r.closed_loop_max_real_pole,
        "controller_fastest_pole": float(np.max(np.abs(r.controller_poles))) if r.order else 0.0,
        "method": r.method,
        "uncertainty_emphasis": design.uncertainty_emphasis.get(structure, 1.0),
        "disturbance_scale": design.disturbance_scale.get(structure, 0.0),
        "time_s": r.timings.total_s,
        **_robust_section(r),
    }


def _robust_section(r: Any) -> dict[str, Any]:
    """The robust design's statement (``docs/robust_design.md``), when it has a torque block."""
    if r.torque_disk_margin is None:
        return {}
    return {
        "robust": {
            "torque_disk_margin": r.torque_disk_margin,
            "torque_channel_margins": list(r.torque_channel_margins),
            "performance_level": r.performance_level,
            "torque_dscaling": list(r.torque_dscaling),
            "torque_peak": r.torque_peak,
        }
    }


def _robust_stability_section(design: DesignResult, structure: str) -> dict[str, Any]:
    r = design.robust_stability[structure]
    val = design.robust_stability_validation.get(structure)
    return {
        "stable_vertices": r.stable_vertices,
        "vertices": r.vertices,
        "worst_real_pole": r.worst_real_part,
        "validation_stable": None if val is None else val.stable_vertices,
        "validation_samples": None if val is None else val.vertices,
        "mu": _mu_section(design.mu.get(structure)),
        "worst_case_search": [
            {"max_real_pole": w.max_real_pole, "params": list(map(float, w.p))}
            for w in design.worst_case.get(structure, [])
        ],
    }


def _certificate_sections(design: DesignResult) -> dict[str, Any]:
    """``certificate`` (per family) and ``worst_case_gain`` (per family), when computed."""
    certs = design.certificates
    if certs is None:
        return {}
    if certs.skipped:
        return {"certificate": {"skipped": certs.skipped}}

    def num(x: float) -> float | None:
        return float(x) if np.isfinite(x) else None

    gains = {
        s: {
            "lower": num(g.lower),
            "upper": num(g.upper),
            "nominal": num(g.nominal),
            "frequency": num(g.omega_upper),
            "worst_parameters": g.worst_parameters,
            "channel": "r -> M r - q",
            "operating_point": dict(certs.certificates[s].operating_point),
        }
        for s, g in certs.worst_case_gain.items()
    }
    section: dict[str, Any] = {s: c.to_dict() for s, c in certs.certificates.items()}
    section.update(certs.failures)
    return {"certificate": section, "worst_case_gain": gains}


def _mu_section(mu: Any) -> dict[str, float] | None:
    if mu is None:
        return None
    keys = ("rs_peak", "rp_peak", "rs_peak_omega", "rp_peak_omega")
    return {key: float(getattr(mu, key)) for key in keys if hasattr(mu, key)}


def simulation_checks(
    structures: Iterable[str], simulation: Mapping[str, Any]
) -> tuple[Verification, ...]:
    """The simulation's verifications: no vertex diverged with each compensator.

    Parameters
    ----------
    structures
        The compensators simulated.
    simulation
        The document's ``simulation`` section (with ``diverged`` and ``reduction``).
    """
    checks = []
    for s in structures:
        red = simulation.get("reduction", {}).get(s)
        diverged = simulation.get("diverged", {}).get(s, 0)
        detail = f"{s}: {diverged} diverged vertices"
        if red is not None and "worst_rms_error" in red:
            detail += ", worst-RMS reduction per joint " + ", ".join(
                f"{x:.3g}x" for x in red["worst_rms_error"]
            )
        checks.append(Verification(f"simulation_{s}", diverged == 0, detail))
    return tuple(checks)


def format_summary(doc: Mapping[str, Any]) -> str:
    """A plain-text table of a ``summary.json`` document."""
    lines = [*_grid_lines(doc), "", *_synthesis_lines(doc), *_controller_lines(doc)]
    sim = doc.get("simulation")
    if sim:
        lines += ["", simulate.format_summary_table(sim)]
    t = doc["timing_s"]
    lines += ["", "timing [s]      " + ", ".join(f"{k} {v:.2f}" for k, v in t.items())]
    failed = [v for v in doc["verifications"] if not v["passed"]]
    verdict = (
        "all passed"
        if not failed
        else f"{len(failed)} FAILED: " + "; ".join(v["detail"] for v in failed)
    )
    lines.append("verifications   " + verdict)
    return "\n".join(lines)


def _grid_lines(doc: Mapping[str, Any]) -> list[str]:
    g = doc["grid"]
    c = doc["cover"]
    lines = [
        f"grid            {g['vertices']} vertices ({g['levels']} levels over "
        f"{', '.join(g['parameters'])})",
        f"cover           {100 * c['covered_fraction']:.2f}% covered on {c['check_points']} "
        f"vertex x frequency points (max ratio {c['max_ratio']:.4f}, conservatism "
        f"{c['conservatism_db']:.2f} dB)",
    ]
    val = c.get("validation")
    if val:
        lines.append(
            f"                {100 * val['covered_fraction']:.2f}% on {val['samples']} interior "
            f"samples (max ratio {val['max_ratio']:.4f})"
        )
    return lines


def _controller_lines(doc: Mapping[str, Any]) -> list[str]:
    """Disk margins at the torque, the reduced order and the largest stable period."""
    if not doc.get("disk_margins"):
        return []
    lines = ["", f"{'structure':<12}{'disk margin nom/worst':>24}{'order':>11}{'largest dt':>13}"]
    for s, dm in doc["disk_margins"].items():
        nom = dm["nominal"]["torque"]["multiloop"]["alpha"][0]
        worst = dm["worst_vertex"]["torque"]["multiloop"]["alpha"][0]
        order = doc.get("controller_order", {}).get(s, {})
        dt = doc.get("largest_stable_dt", {}).get(s, {}).get("dt")
        dt_text = "-" if dt is None else f"{1e3 * dt:.3g} ms"
        margin_text = f"{nom:.3g} / {worst:.3g}"
        order_text = f"{order.get('before', '?')}->{order.get('after', '?')}"
        lines.append(f"{s:<12}{margin_text:>24}{order_text:>11}{dt_text:>13}")
    return lines


def _synthesis_lines(doc: Mapping[str, Any]) -> list[str]:
    lines = [
        f"{'structure':<12}{'gamma plain':>13}{'gamma D-K':>12}{'verified':>11}{'order':>7}"
        f"{'stable':>11}"
    ]
    for s, r in doc["synthesis"].items():
        rs = doc["robust_stability"].get(s, {})
        stable = f"{rs.get('stable_vertices', '?')}/{rs.get('vertices', '?')}"
        lines.append(
            f"{s:<12}{r['gamma_plain']:>13.4g}{r['gamma']:>12.4g}{r['verified_norm']:>11.4g}"
            f"{r['order']:>7d}{stable:>11}"
        )
    return lines
