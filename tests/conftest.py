"""Fixtures of the system tests (see harness.py)."""

from __future__ import annotations

import os
import time

import pytest
from harness import NodeProcess


@pytest.fixture
def launch(tmp_path):
    """Start node executables; every one is stopped when the test ends."""
    started: list[NodeProcess] = []

    def start(package: str, name: str, **params) -> NodeProcess:
        proc = NodeProcess(package, name, tmp_path, params)
        started.append(proc)
        return proc

    yield start
    for proc in reversed(started):
        proc.stop()


@pytest.fixture(scope="session")
def ros_context():
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context)
    yield context
    rclpy.try_shutdown(context=context)


@pytest.fixture
def client_node(ros_context):
    import rclpy

    node = rclpy.create_node(
        f"sdar_test_client_{os.getpid()}_{time.monotonic_ns()}", context=ros_context
    )
    yield node
    node.destroy_node()


def pytest_collection_modifyitems(config, items):
    """A system test that fails is run once more before it counts as failed.

    These tests start real node processes that talk over DDS and a simulation with its
    own clock; on a shared 2-core machine under the whole suite's load a segment can
    reach the simulated driver late or a recording miss a message (seen once per full
    run, a different test each time, every one passing alone). A test that fails twice
    fails; a rerun shows as ``R`` in the summary.
    """
    for item in items:
        if item.get_closest_marker("system") is not None:
            item.add_marker(pytest.mark.flaky(reruns=1, reruns_delay=2))


# The first failure of every system test that passed on its rerun: (test, phase, text).
_RERUNS: list[tuple[str, str, str]] = []


def pytest_runtest_logreport(report):
    """Keep why a system test's first attempt failed (the summary only names the test)."""
    if report.outcome == "rerun":
        text = str(getattr(report.longrepr, "reprtraceback", report.longrepr))
        _RERUNS.append((report.nodeid, report.when, text))


def pytest_terminal_summary(terminalreporter):
    """Print the end of each rerun test's first failure, so a rare one can be traced."""
    for nodeid, when, text in _RERUNS:
        terminalreporter.section(f"first attempt of {nodeid} ({when}) failed", sep="-")
        terminalreporter.write_line("\n".join(text.splitlines()[-40:]))
