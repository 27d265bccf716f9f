from pathlib import Path

import pytest
from sdar_description.cell import load_cell

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def cell():
    return load_cell(REPO / "config" / "cell.yaml")


@pytest.fixture(scope="session")
def cell_file():
    return str(REPO / "config" / "cell.yaml")
