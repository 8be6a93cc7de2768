"""The design run, its verdict and its failure paths, checked against independent computations.

A 2-level design of the SR 60 (32 vertices) is made once; each verification is recomputed here
from the returned objects by another route (closed loops assembled from the state-space blocks,
cover ratios from python-control frequency responses and ``numpy.linalg.svd``). Forced failures
(samples outside the box, a stability check that says "unstable") must give ``passed is False``
and a command-line exit 1 naming the failed checks.
"""

from __future__ import annotations

import json
from dataclasses import replace

import control
import numpy as np
import pytest

import scara_robust
from scara_robust import cover as cover_mod
from scara_robust import synthesis as syn
from scara_robust.app import cli, pipeline, reproduce, simulations, summary
from scara_robust.cases import sr60 as paper
from scara_robust.errors import ParameterError, VerificationError
from scara_robust.io import schema
from scara_robust.lti import linearize
from scara_robust.parallel import ParallelSettings

SETTINGS = pipeline.DesignSettings(levels=2, n_validation=12, worst_case_starts=1)


@pytest.fixture(scope="module")
def design(sr60, box) -> pipeline.DesignResult:
    return pipeline.run_design(sr60, box, SETTINGS)


def _closed_loop_max_real(K: control.StateSpace, G: control.StateSpace, structure: str) -> float:
    """Largest pole real part of ``q = G y_r``, ``y_r = K [r; q]`` (or ``K r``), assembled here."""
    A, B, C = (np.asarray(m, float) for m in (G.A, G.B, G.C))
    Ak, Bk, Ck, Dk = (np.asarray(m, float) for m in (K.A, K.B, K.C, K.D))
    n = C.shape[0]
    if structure == "two-dof":
        Bq, Dq = Bk[:, n:], Dk[:, n:]
        Acl = np.block([[A + B @ Dq @ C, B @ Ck], [Bq @ C, Ak]])
    else:  # a feedforward filter in series with the plant
        Acl = np.block([[A, B @ Ck], [np.zeros((Ak.shape[0], A.shape[0])), Ak]])
    return float(np.linalg.eigvals(Acl).real.max())


def _cover_ratio(cov, G0, G, omega: float) -> float:
    """``σ̄(W2⁻¹ E W1⁻¹)`` with ``E = (G − G0) G0⁻¹`` at ``omega`` [rad/s]."""
    s = 1j * omega
    g0, g = np.asarray(G0(s)), np.asarray(G(s))
    E = (g - g0) @ np.linalg.inv(g0)
    w1 = np.array([complex(w(s)) for w in cov.W1])
    w2 = np.array([complex(w(s)) for w in cov.W2])
    return float(np.linalg.svd(E / w2[:, None] / w1[None, :], compute_uv=False)[0])


def test_the_verdict_is_every_verification(design):
    names = [v.name for v in design.verifications]
    per_structure = ["robust_stability_{}", "robust_stability_validation_{}", "worst_case_{}"]
    assert names == [
        "ctc_alone_stable",
        "cover_grid",
        "cover_validation",
        "synthesis_prefilter",
        "synthesis_two-dof",
        *[n.format("prefilter") for n in per_structure],
        *[n.format("two-dof") for n in per_structure],
        "certificate_prefilter",
        "certificate_two-dof",
        *[n.format(s) for s in ("prefilter", "two-dof") for n in ("reduced_{}", "margins_{}")],
    ]
    assert all(v.passed for v in design.verifications), design.failed
    assert design.passed is True and design.failed == ()


def test_computed_torque_alone_is_stable_at_every_vertex(design):
    poles = [np.linalg.eigvals(np.asarray(G.A)).real.max() for G in design.family.systems]
    assert np.allclose(poles, design.family.max_real_pole, atol=1e-9)
    check = design.verifications[0]
    assert check.passed == (max(poles) < 0)
    assert f"{max(poles):.4g}" in check.detail


def test_the_cover_holds_at_frequencies_of_our_own(design):
    cov, fam = design.cover, design.family
    omegas = [0.0, *np.geomspace(1e-3, 1e4, 23)]
    ratios = [_cover_ratio(cov, fam.G0, G, w) for G in fam.systems for w in omegas]
    assert max(ratios) <= 1.0 + 1e-9  # what the cover claims, sampled where it did not look
    assert max(ratios) <= cov.max_ratio * (1 + 1e-6)
    grid, val = design.verifications[1:3]
    assert grid.passed == (cov.covered_fraction >= 1.0) and f"{cov.max_ratio:.4f}" in grid.detail
    sample_ratios = [
        _cover_ratio(cov, fam.G0, G, w) for G in design.validation.systems for w in omegas
    ]
    assert val.passed and max(sample_ratios) <= 1.0 + 1e-9


@pytest.mark.parametrize("structure", pipeline.STRUCTURES)
def test_the_compensator_keeps_every_vertex_stable(design, structure):
    res = design.synthesis[structure]
    ours = [_closed_loop_max_real(res.K, G, structure) for G in design.family.systems]
    rs = design.robust_stability[structure]
    assert np.allclose(ours, rs.max_real_pole, atol=1e-7, rtol=1e-7)
    assert rs.stable_vertices == sum(p < -1e-9 for p in ours) == len(ours)
    val = design.robust_stability_validation[structure]
    ours_val = [_closed_loop_max_real(res.K, G, structure) for G in design.validation.systems]
    assert val.stable_vertices == sum(p < -1e-9 for p in ours_val)


@pytest.mark.parametrize("structure", pipeline.STRUCTURES)
def test_the_synthesis_check_and_the_worst_case(design, sr60, box, structure):
    res = design.synthesis[structure]
    check = next(v for v in design.verifications if v.name == f"synthesis_{structure}")
    assert check.passed == (
        res.verified_norm <= res.gamma * (1 + res.verify_tol) and res.closed_loop_max_real_pole < 0
    )
    assert res.verified_norm <= res.gamma * (1 + res.verify_tol)
    # the worst point found, re-linearized and closed here
    (top,) = design.worst_case[structure]
    assert box.contains(top.p)
    G = linearize.linearize_vertex(sr60, box, top.p, gains=design.gains, q0=design.family.q0[0])
    assert _closed_loop_max_real(res.K, G, structure) == pytest.approx(top.max_real_pole, abs=1e-7)
    assert top.max_real_pole >= design.robust_stability[structure].worst_real_part - 1e-9


def test_the_cover_must_hold_at_98_percent_of_the_samples(design, sr60, box, monkeypatch):
    real = cover_mod.fit_cover

    def fewer_covered(*args, **kwargs):
        res = real(*args, **kwargs)
        return replace(res, validation=replace(res.validation, covered_fraction=0.9799))

    monkeypatch.setattr(cover_mod, "fit_cover", fewer_covered)
    res = pipeline.run_design(
        sr60, box, SETTINGS, structures=("prefilter",), n_validation=4, worst_case_starts=0
    )
    check = next(v for v in res.verifications if v.name == "cover_validation")
    assert check.passed is False and "97.99% covered" in check.detail
    assert res.passed is False and [v.name for v in res.failed] == ["cover_validation"]
    # the boundary itself passes
    cov = replace(design.cover, validation=replace(design.cover.validation, covered_fraction=0.98))
    assert [c.passed for c in pipeline._cover_checks(cov, 12)] == [True, True]


def test_an_uncoverable_family_ends_the_command_in_one_line(tmp_path, monkeypatch, capsys):
    def uncoverable(*args, **kwargs):
        raise VerificationError("the cover still fails after 4 refits and a uniform scaling")

    monkeypatch.setattr(cover_mod, "fit_cover", uncoverable)
    out = tmp_path / "design.json"
    argv = ["design", str(paper.sr60_urdf_path()), "--levels", "2", "--quiet", "--out", str(out)]
    assert cli.main(argv) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "scara-robust: error: the cover still fails after 4 refits and a uniform scaling"
    ]
    assert not out.exists()


def _says_prefilter_unstable(monkeypatch):
    real = syn.robust_stability

    def fake(K, family, structure, **kw):
        out = real(K, family, structure, **kw)
        if structure != "prefilter":
            return out
        stable = np.zeros(len(family), bool)
        return replace(out, stable=stable, stable_vertices=0)

    monkeypatch.setattr(syn, "robust_stability", fake)


def test_a_failed_stability_check_fails_the_design_and_the_command(tmp_path, monkeypatch, capsys):
    _says_prefilter_unstable(monkeypatch)
    out = tmp_path / "design.json"
    argv = [
        "design",
        str(paper.sr60_urdf_path()),
        *("--levels", "2", "--validation", "0", "--structure", "prefilter", "--quiet"),
        *("--out", str(out), "--summary", "summary.json"),
    ]
    assert cli.main(argv) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["scara-robust: error: verifications failed: robust_stability_prefilter."]
    doc = json.loads((tmp_path / "summary.json").read_text())
    assert doc["passed"] is False
    schema.validate(doc, schema.SUMMARY_SCHEMA)
    schema.validate(json.loads(out.read_text()), schema.DESIGN_SCHEMA)


def test_reproduce_fails_and_names_the_checks(design, tmp_path, monkeypatch, capsys):
    # the design of the fixture with one verification failed, and a short simulation
    bad = replace(
        design,
        verifications=(*design.verifications[:-1], replace(design.verifications[-1], passed=False)),
    )

    def run_design(*args, alongside=None, after_late=None, **kwargs):
        if alongside is not None:  # what reproduce simulates meanwhile
            alongside(bad)
        if after_late is not None:  # what reproduce draws where the late stages ran
            after_late(bad)
        return bad

    monkeypatch.setattr(reproduce, "run_design", run_design)
    real = simulations.run_simulations
    monkeypatch.setattr(
        reproduce,
        "run_simulations",
        lambda d, families, **kw: real(
            d, families=families, params=d.family.params[:3], horizon=1.0
        ),
    )
    out = tmp_path / "r"
    argv = ["reproduce", "--levels", "2", "--no-animation", "--quiet", "--out", str(out)]
    assert cli.main(argv) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["scara-robust: error: verifications failed: margins_two-dof (see summary.json)."]
    doc = json.loads((out / "summary.json").read_text())
    schema.validate(doc, schema.SUMMARY_SCHEMA)
    assert doc["passed"] is False
    assert [v["name"] for v in doc["verifications"]][-2:] == [
        "simulation_prefilter",
        "simulation_two-dof",
    ]
    assert sorted(p.name for p in out.iterdir()) == sorted(
        f for f in reproduce.REPRODUCE_FILES if f != "animation.html"
    )
    shown = summary.SummaryDocument(doc)
    assert shown.passed is False
    md = shown._repr_markdown_()
    assert "1 of 19 verifications FAILED" in md and "| worst-vertex RMS error |" in md
    assert "| two-dof |" in md.split("worst-vertex")[1]


def test_the_disturbance_modes(design, sr60, box):
    base = replace(SETTINGS, structures=("two-dof",), n_validation=0, worst_case_starts=0)
    paper_problem = pipeline.run_design(sr60, box, base, disturbance=None)
    assert paper_problem.disturbance is None and paper_problem.disturbance_bound is None
    assert paper_problem.disturbance_scale["two-dof"] == 0.0
    offset = pipeline.run_design(sr60, box, base, disturbance="offset")
    expected = np.maximum(np.abs(offset.family.accel_offset).max(axis=0), 1e-3)
    assert offset.disturbance_bound == tuple(expected)
    residual = design  # the default
    assert residual.disturbance == "residual"
    # what the linearization misses over the envelope contains its constant offset
    assert np.all(np.array(residual.disturbance_bound) >= expected * (1 - 1e-9))
    for res in (paper_problem, offset, residual):
        assert res.passed, res.failed
    # the disturbance channel is what makes the two-dof K reject the gravity offset
    assert residual.synthesis["two-dof"].gamma > paper_problem.synthesis["two-dof"].gamma


def test_the_back_off_halves_the_disturbance_until_every_vertex_is_stable(sr60, box, monkeypatch):
    real = syn.robust_stability
    calls = []

    def unstable_first(K, family, structure, **kw):
        out = real(K, family, structure, **kw)
        calls.append(structure)
        if len(calls) <= 2:  # the first two two-dof syntheses "destabilize" a vertex
            return replace(out, stable_vertices=out.vertices - 1)
        return out

    monkeypatch.setattr(syn, "robust_stability", unstable_first)
    res = pipeline.run_design(
        sr60,
        box,
        SETTINGS,
        structures=("two-dof",),
        n_validation=0,
        worst_case_starts=0,
        disturbance="offset",
    )
    assert res.disturbance_scale["two-dof"] == 0.25  # 1, then 1/2, then 1/4 was kept
    assert res.uncertainty_emphasis["two-dof"] == 1.0


def test_settings_refuse_what_makes_no_sense():
    assert pipeline.DesignSettings(levels=[2, 3, 3, 3, 3]).levels == (2, 3, 3, 3, 3)
    assert pipeline.DesignSettings(structures="two-dof").structures == ("two-dof",)
    for kwargs, fragment in [
        ({"levels": 0}, "levels must be an integer >= 1"),
        ({"levels": True}, "levels must be an integer"),
        ({"levels": 2.0}, "levels must be an integer"),
        ({"levels": (3, "x")}, "levels must be an integer"),
        ({"n_validation": -1}, "n_validation must be an integer >= 0"),
        ({"structures": ("both",)}, "unknown structure 'both'"),
        ({"disturbance": "gravity"}, "unknown disturbance model 'gravity'"),
    ]:
        with pytest.raises(ParameterError, match=fragment):
            pipeline.DesignSettings(**kwargs)


def test_run_design_refuses_unknown_options(sr60, box):
    with pytest.raises(ParameterError, match=r"unknown option.*nonsense"):
        pipeline.run_design(sr60, box, nonsense=1)
    with pytest.raises(ParameterError, match="settings must be a DesignSettings"):
        pipeline.run_design(sr60, box, {"levels": 2})  # type: ignore[arg-type]


def test_the_summary_document(design):
    doc = summary.summary_document(design, None, None, {"total": 1.0})
    schema.validate(doc, schema.SUMMARY_SCHEMA)
    assert doc["grid"]["vertices"] == 32 and "simulation" not in doc
    assert doc["cover"]["validation"]["samples"] == 12
    for s in pipeline.STRUCTURES:
        assert doc["synthesis"][s]["gamma"] == design.synthesis[s].gamma
        assert doc["robust_stability"][s]["stable_vertices"] == 32
    text = summary.format_summary(doc)
    assert "32 vertices" in text and text.endswith("verifications   all passed")
    doc["verifications"][1]["passed"] = False
    assert "1 FAILED: " + doc["verifications"][1]["detail"] in summary.format_summary(doc)


def test_simulation_checks_count_diverged_vertices():
    sim = {
        "diverged": {"without": 0, "prefilter": 2, "two-dof": 0},
        "reduction": {"two-dof": {"worst_rms_error": [7.0, 7.5, 28.0, 5.5]}},
    }
    checks = summary.simulation_checks(["prefilter", "two-dof"], sim)
    assert [(c.name, c.passed) for c in checks] == [
        ("simulation_prefilter", False),
        ("simulation_two-dof", True),
    ]
    assert checks[0].detail == "prefilter: 2 diverged vertices"
    assert checks[1].detail.endswith("7x, 7.5x, 28x, 5.5x")


def test_the_design_result_shows_itself_in_a_notebook(design):
    md = design._repr_markdown_()
    assert md.startswith("**Design") and "| prefilter |" in md and "| two-dof |" in md
    assert "all 17 verifications passed" in md
    failed = replace(design, verifications=(replace(design.verifications[0], passed=False),))
    assert "FAILED" in failed._repr_markdown_()


def test_the_public_api_offers_the_design_run(design, sr60, box):
    assert scara_robust.DesignSettings is pipeline.DesignSettings
    assert scara_robust.run_design is pipeline.run_design


def test_late_stages_in_a_forked_child_give_the_same_design(sr60, box, design):
    # reproduce simulates while the robustness and controller stages run in a forked child;
    # the design must not depend on it (every verification, certificate and controller fit)
    seen = []

    def alongside(draft: pipeline.SynthesizedDesign) -> None:
        seen.append(draft)

    early = []
    forked = pipeline.run_design(
        sr60, box, SETTINGS, alongside=alongside, after_linearization=early.append
    )
    assert len(early) == 1 and type(early[0]) is pipeline.LinearizedDesign
    np.testing.assert_array_equal(early[0].family.params, design.family.params)
    assert len(seen) == 1 and set(seen[0].synthesis) == set(design.synthesis)
    for s, res in design.synthesis.items():
        np.testing.assert_array_equal(seen[0].synthesis[s].K.A, res.K.A)
    assert [(v.name, v.passed, v.detail) for v in forked.verifications] == [
        (v.name, v.passed, v.detail) for v in design.verifications
    ]
    assert {"robustness", "controller"} <= set(forked.timings)
    assert set(forked.certificates.certificates) == set(design.certificates.certificates)
    for fam, b in design.certificates.certificates.items():
        a = forked.certificates.certificates[fam]
        assert (a.k_lower, a.k_upper) == (b.k_lower, b.k_upper)
    for s, fit in design.controller_fit.items():
        other = forked.controller_fit[s]
        assert other.reduction.order_after == fit.reduction.order_after
        assert other.stable_dt.dt == fit.stable_dt.dt


def test_computed_torque_alone_in_a_forked_child_matches_one_batch(design, tmp_path):
    # reproduce simulates computed torque alone in a forked child beside the cover and the
    # synthesis. This process has used Pinocchio's OpenMP with 2 threads first: a child using
    # more than one thread would hang in GNU libgomp (the child must use one).
    whole = simulations.run_simulations(design, parallel=ParallelSettings(num_threads=2))
    with reproduce._Early(tmp_path, progress=False, animation=False) as early:
        early.linearized(design)
        assert early._without is not None
        alone, seconds = early._without.result()
    rest = simulations.run_simulations(design, families=("two-dof", "prefilter"))
    assert list(alone) == ["without"] and list(rest) == ["two-dof", "prefilter"]
    assert seconds > 0 and not np.isnan(whole["without"].q).any()
    for fam, res in [("without", alone["without"]), *rest.items()]:
        # rounding and batch-order effects only: far below the step check's 3e-7 budget
        np.testing.assert_allclose(res.q, whole[fam].q, rtol=0, atol=1e-8)
    with pytest.raises(ParameterError, match="no compensator for 'mu'"):
        simulations.run_simulations(design, families=("without", "mu"))


def test_the_users_robustness_targets_are_checked_against_the_designs_own_figures(design):
    # the targets become verifications that compare the design's measured disk margin at the
    # torque (worst of the nominal plant and the worst vertex) and each structure's certified
    # stability margin; just below each figure passes, just above fails
    m = design.controller_fit["two-dof"].margins
    torque = min(m.worst.torque.multiloop_lower, m.nominal.torque.multiloop_lower)
    certs = design.certificates
    k = {s: c.k_lower for s, c in certs.certificates.items() if s != "without"}
    assert set(k) == set(design.synthesis) and 0 < torque < 2

    def checks(a: float, b: float) -> dict[str, bool]:
        settings = pipeline.DesignSettings(torque_disk_margin=a, stability_margin=b)
        found = pipeline._target_checks(settings, design.controller_fit, certs)
        return {v.name: v.passed for v in found}

    low, high = min(k.values()), max(k.values())
    assert checks(0.99 * torque, 0.99 * low) == {
        "target_torque_disk_margin": True,
        **{f"target_stability_margin_{s}": True for s in k},
    }
    got = checks(1.01 * torque, 0.5 * (low + high) if high > low else 1.01 * high)
    assert got["target_torque_disk_margin"] is False
    assert [got[f"target_stability_margin_{s}"] for s in k] == [
        v >= (0.5 * (low + high) if high > low else 1.01 * high) for v in k.values()
    ]
    assert pipeline._target_checks(pipeline.DesignSettings(), design.controller_fit, certs) == []


def test_after_late_draws_robustness_png_in_the_late_child_as_from_the_result(sr60, box, tmp_path):
    # reproduce draws robustness.png where the late stages ran (a forked child when
    # ``alongside`` is given): the same bytes as drawn afterwards from the returned design
    from scara_robust.app.controller_fit import write_robustness_png

    seen = []
    design = pipeline.run_design(
        sr60,
        box,
        SETTINGS,
        alongside=lambda draft: seen.append(type(draft).__name__),
        after_late=lambda late: write_robustness_png(late, tmp_path / "late.png"),
    )
    assert seen == ["SynthesizedDesign"] and design.timings["after_late"] > 0
    assert write_robustness_png(design, tmp_path / "result.png")
    assert (tmp_path / "late.png").read_bytes() == (tmp_path / "result.png").read_bytes()
