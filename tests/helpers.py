"""Message builders shared by the system tests."""

from __future__ import annotations

from pathlib import Path

from sdar_task_planner.arrangement import Instance
from sdar_task_planner.conversions import arrangement_to_msg
from sdar_task_planner.instance_io import load_instance

REPO = Path(__file__).resolve().parents[1]


def running_example() -> Instance:
    return load_instance(REPO / "config" / "instances" / "running_example.yaml")


def arrangements(instance: Instance):
    """(start, goal) Arrangement messages of an instance."""
    return (
        arrangement_to_msg(instance.objects, instance.start),
        arrangement_to_msg(instance.objects, instance.goal),
    )
