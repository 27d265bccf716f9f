from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

from sdar_description.tabletop import load_limits  # noqa: E402


@pytest.fixture(scope="session")
def limits():
    return load_limits(REPO / "config" / "cell.yaml")


@pytest.fixture(scope="session")
def running_example(limits):
    from sdar_task_planner.instance_io import load_instance

    return load_instance(REPO / "config" / "instances" / "running_example.yaml", limits)


@pytest.fixture(scope="session")
def cell():
    from sdar_description.cell import load_cell

    return load_cell(REPO / "config" / "cell.yaml")


@pytest.fixture(scope="session")
def room(cell):
    from sdar_task_planner.grasp_constraints import GraspRoom

    return GraspRoom(cell)
