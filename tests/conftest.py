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
