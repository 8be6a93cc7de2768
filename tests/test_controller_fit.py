"""The controller-fit step in the design: summary sections, design.json records, design --dt."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from scara_robust.app import summary
from scara_robust.app.pipeline import DesignSettings
from scara_robust.errors import ParameterError
from scara_robust.io import schema
from scara_robust.io.design import load_design
from scara_robust.realtime.controller import stored_controller

SR60 = Path(__file__).resolve().parents[1] / "scara_robust" / "data" / "bosch_sr60.urdf"


def test_summary_sections_are_valid_and_consistent(small_design):
    design, _ = small_design
    doc = summary.summary_document(design, None, None, dict(design.timings))
    schema.validate(doc, schema.SUMMARY_SCHEMA)
    for s in ("prefilter", "two-dof"):
        fit = design.controller_fit[s]
        order = doc["controller_order"][s]
        assert order["before"] == design.synthesis[s].order
        assert order["after"] == fit.reduction.compensator.order <= order["minimal"]
        dm = doc["disk_margins"][s]
        lo, hi = dm["worst_vertex"]["torque"]["multiloop"]["alpha"]
        assert 0 < lo <= hi
        assert lo <= dm["nominal"]["torque"]["multiloop"]["alpha"][0] + 1e-12
        assert len(dm["nominal"]["measurement"]["loop_at_a_time"]["alpha"]) == 4
        assert set(dm["worst_vertex"]["params"]) == set(design.box.names)
        assert doc["largest_stable_dt"][s]["dt"] > 1e-3
    assert "disk margin" in summary.format_summary(doc)
    names = {v.name for v in design.verifications}
    assert {"reduced_two-dof", "margins_two-dof"} <= names
    assert "sampled_two-dof" not in names  # no design period asked for


def test_design_json_keeps_the_reduced_compensator(small_design, tmp_path):
    design, path = small_design
    d = load_design(path)
    spec = stored_controller(d, "two-dof")
    red = design.controller_fit["two-dof"].reduction.compensator
    np.testing.assert_array_equal(spec.A, red.A)
    np.testing.assert_array_equal(spec.B[:, 4:], red.B_q)
    assert d.controller("two-dof").A.shape == (52, 52)  # the synthesized one is unchanged
    rec = json.loads(path.read_text())["controllers"]["two-dof"]["sampled"]
    assert rec["dt"] is None and rec["largest_stable_dt"] > 0.01 and rec["delay"] is True


def test_a_design_period_adds_a_verification(small_design):
    from scara_robust.app.controller_fit import fit_checks, fit_controllers

    design, _ = small_design
    fits = fit_controllers(
        design.robot,
        design.box,
        design.gains,
        design.family,
        {"two-dof": design.synthesis["two-dof"]},
        design.weights.M,
        dt=0.5,
    )
    checks = {name: passed for name, passed, _ in fit_checks(fits)}
    assert checks["sampled_two-dof"] is False  # 0.5 s is far beyond the largest stable period
    assert fits["two-dof"].at_dt is not None and not fits["two-dof"].at_dt.stable


@pytest.mark.parametrize("bad", [0.0, -1e-3, float("nan"), True])
def test_bad_design_period_is_refused(bad):
    with pytest.raises(ParameterError, match="positive number of seconds"):
        DesignSettings(dt=bad)


def test_cli_design_dt_is_checked_before_any_work(tmp_path, capsys):
    from scara_robust.app.cli import main

    status = main(
        ["design", str(SR60), "--out", str(tmp_path / "d.json"),
         "--dt", "-1", "--quiet"]
    )  # fmt: skip
    assert status == 1
    assert "positive number of seconds" in capsys.readouterr().err
    assert not (tmp_path / "d.json").exists()
