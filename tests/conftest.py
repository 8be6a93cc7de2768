"""Shared fixtures: the bundled SR 60, Table 1, example-robot-data paths."""

from __future__ import annotations

import sys
from importlib import metadata
from pathlib import Path

import pytest

from scara_robust.cases import sr60 as paper

DATA = Path(__file__).parent / "data"


def erd_robots_dir() -> Path:
    """Folder of example-robot-data's robots (the package ships no Python module in v6)."""
    try:
        import example_robot_data  # type: ignore[import-not-found]

        return Path(example_robot_data.getModelPath("ur5_robot.urdf")) / "robots"
    except (ImportError, AttributeError):
        pass
    dist = metadata.distribution("example-robot-data")
    for f in dist.files or ():
        s = str(f)
        if s.endswith("ur_description/urdf/ur5_robot.urdf"):
            return Path(str(dist.locate_file(f))).parents[2]
    for prefix in (Path(sys.prefix), Path("/opt/openrobots")):
        cand = prefix / "share" / "example-robot-data" / "robots"
        if cand.is_dir():
            return cand
    pytest.skip("example-robot-data robots not found")
    raise AssertionError  # unreachable


@pytest.fixture(scope="session")
def sr60():
    return paper.sr60_robot()


@pytest.fixture(scope="session")
def box():
    return paper.table1_box()


@pytest.fixture(scope="session")
def erd_dir() -> Path:
    return erd_robots_dir()


@pytest.fixture(scope="session")
def small_design(tmp_path_factory):
    """A real design (2-level grid, both structures) saved to a design.json."""
    from scara_robust.app import pipeline
    from scara_robust.io.design import save_design

    robot = paper.sr60_robot()
    result = pipeline.run_design(
        robot, paper.table1_box(), levels=2, n_validation=0, worst_case_starts=0
    )
    folder = tmp_path_factory.mktemp("design")
    path = save_design(result.to_design(folder), folder / "design.json")
    return result, path
