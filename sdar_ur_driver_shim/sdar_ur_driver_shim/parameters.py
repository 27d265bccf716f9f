"""Parameters of ur_driver_shim_node: one Spec each, read into :class:`ShimParams`.

Topic names default to the ur_robot_driver names under each arm's tf_prefix (empty =
that default); with two drivers in one cell (two controller managers) give each topic
explicitly — see ``config/params/ur_driver_shim.two_drivers.yaml``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

from sdar_task_planner.node_parameters import Spec

ARMS = ("left", "right")

# Topic defaults per arm, after the driver's controller names (ur_robot_driver's
# config/ur_controllers.yaml): '{prefix}' is the arm's tf_prefix.
TOPIC_DEFAULTS = {
    "trajectory_topic": "/{prefix}scaled_joint_trajectory_controller/joint_trajectory",
    "speed_scaling_topic": "/{prefix}speed_scaling_state_broadcaster/speed_scaling",
    "gripper_topic": "/{prefix}gripper_position_controller/commands",
    "program_running_topic": "/{prefix}io_and_status_controller/robot_program_running",
}

SPECS: tuple[Spec, ...] = (
    Spec(
        "cell_file",
        "",
        "Cell description (joint limits); empty = the installed config/cell.yaml.",
        read_only=True,
    ),
    Spec("left_prefix", "left_", "tf_prefix of the left driver (joint names).", read_only=True),
    Spec("right_prefix", "right_", "tf_prefix of the right driver.", read_only=True),
    Spec(
        "joint_states_topic",
        "/joint_states",
        "Merged joint states of both drivers (12 arm joints, optionally the finger joints).",
        read_only=True,
    ),
    *(
        Spec(f"{arm}_{key}", "", f"{arm} driver: topic; empty = {default}.", read_only=True)
        for arm in ARMS
        for key, default in TOPIC_DEFAULTS.items()
    ),
    Spec(
        "require_program_running",
        True,
        "Follow each driver's robot_program_running: no "
        "segment starts while it is false (or never received), and a goal fails with "
        "PROGRAM_NOT_RUNNING when it drops mid-motion.",
    ),
    Spec(
        "path_tolerance",
        0.15,
        "Largest |desired - actual| [rad] during the motion.",
        positive=True,
        high=3.2,
    ),
    Spec(
        "goal_tolerance", 0.01, "Largest |goal - actual| [rad] at the end.", positive=True, high=1.0
    ),
    Spec(
        "goal_time_tolerance",
        2.0,
        "Time [s] allowed after the nominal end to reach the goal.",
        low=0.0,
        high=600.0,
    ),
    Spec(
        "start_tolerance",
        0.05,
        "Largest distance [rad] of the current state from the first point.",
        positive=True,
        high=1.0,
    ),
    Spec(
        "start_delay",
        0.5,
        "Lead of a trajectory's start stamp over the latest "
        "/joint_states [s, wall]; negative stamps trajectories in the past (a fault "
        "injection the tests use: the driver rejects them).",
        low=-1000.0,
        high=10.0,
    ),
    Spec("monitor_period", 0.02, "Monitoring period [s, steady clock].", positive=True, high=1.0),
    Spec(
        "limit_tolerance",
        0.05,
        "Fraction above the cell's velocity and acceleration "
        "limits a trajectory may still reach (timing round-off).",
        low=0.0,
        high=1.0,
    ),
    Spec(
        "gripper_max_opening",
        0.085,
        "Gripper opening at finger position 0 [m].",
        positive=True,
        high=1.0,
    ),
    Spec(
        "gripper_joint_range",
        [0.0, 0.0425],
        "Finger joint range [m] (low < high).",
        low=0.0,
        high=1.0,
        length=2,
    ),
    Spec(
        "close_squeeze",
        0.01,
        "How much narrower than the object a close is commanded [m].",
        low=0.0,
        high=0.1,
    ),
    Spec(
        "gripper_confirm_time",
        0.3,
        "Least time [s, driver clock] after a gripper command before it is checked.",
        low=0.0,
        high=60.0,
    ),
    Spec(
        "gripper_settle_window",
        0.2,
        "A finger is settled when it moved less than gripper_settle_motion over this window [s].",
        positive=True,
        high=60.0,
    ),
    Spec(
        "gripper_settle_motion", 0.0005, "See gripper_settle_window [m].", positive=True, high=0.1
    ),
    Spec(
        "gripper_timeout",
        3.0,
        "Longest wait [s, driver clock] for a gripper to settle before it is checked.",
        positive=True,
        high=600.0,
    ),
    Spec("stop_time", 0.3, "Deceleration time of a stop [s].", positive=True, high=10.0),
    Spec(
        "async_timing_tolerance",
        0.1,
        "Asynchronous motions: how far [s, plan time] the two arms' timelines may drift "
        "apart while both move before both are stopped; at most the plans' "
        "drift_tolerance_s (0.1 s), which sdar validate checks them with.",
        positive=True,
        high=10.0,
    ),
    Spec(
        "async_start_lead",
        0.05,
        "Asynchronous motions: least lead [s, wall] of an arm's motion start stamp over the "
        "latest /joint_states (a motion is otherwise stamped for when the other arm's "
        "clock reaches its start).",
        positive=True,
        high=10.0,
    ),
    Spec(
        "async_settle_window",
        0.1,
        "Asynchronous motions: a finger is settled when it moved less than "
        "gripper_settle_motion over this window [s] (shorter than gripper_settle_window: "
        "the other arm is moving meanwhile).",
        positive=True,
        high=60.0,
    ),
    Spec(
        "joint_state_timeout",
        5.0,
        "How long a goal waits for /joint_states (and the "
        "robot_program_running state) before failing [s, steady clock].",
        positive=True,
        high=3600.0,
    ),
)


@dataclass(frozen=True, slots=True)
class ShimParams:
    """Parameters of the shim; field names are the parameter names."""

    cell_file: str
    left_prefix: str
    right_prefix: str
    joint_states_topic: str
    left_trajectory_topic: str
    left_speed_scaling_topic: str
    left_gripper_topic: str
    left_program_running_topic: str
    right_trajectory_topic: str
    right_speed_scaling_topic: str
    right_gripper_topic: str
    right_program_running_topic: str
    require_program_running: bool
    path_tolerance: float
    goal_tolerance: float
    goal_time_tolerance: float
    start_tolerance: float
    start_delay: float
    monitor_period: float
    limit_tolerance: float
    gripper_max_opening: float
    gripper_joint_range: tuple[float, float]
    close_squeeze: float
    gripper_confirm_time: float
    gripper_settle_window: float
    gripper_settle_motion: float
    gripper_timeout: float
    stop_time: float
    async_timing_tolerance: float
    async_start_lead: float
    async_settle_window: float
    joint_state_timeout: float

    @staticmethod
    def from_values(values: Mapping[str, Any]) -> ShimParams:
        """Build from validated values (name → value), filling the derived topic names."""
        values = dict(values)
        values["gripper_joint_range"] = tuple(float(v) for v in values["gripper_joint_range"])
        for arm in ARMS:
            for key, default in TOPIC_DEFAULTS.items():
                name = f"{arm}_{key}"
                if not values[name]:
                    values[name] = default.format(prefix=values[f"{arm}_prefix"])
        return ShimParams(**{f.name: values[f.name] for f in fields(ShimParams)})

    def topic(self, arm: str, key: str) -> str:
        """The topic ``key`` (e.g. ``trajectory_topic``) of ``arm``."""
        return getattr(self, f"{arm}_{key}")

    def prefix(self, arm: str) -> str:
        """The tf_prefix of ``arm``."""
        return getattr(self, f"{arm}_prefix")


def check_combination(params: ShimParams) -> str | None:
    """None when the parameters fit together, else the reason."""
    lo, hi = params.gripper_joint_range
    if not lo < hi:
        return f"parameter 'gripper_joint_range' = {[lo, hi]!r}: expected low < high"
    if params.left_prefix == params.right_prefix:
        return (
            f"parameters 'left_prefix' and 'right_prefix' are both {params.left_prefix!r}: "
            "the two arms need different joint names"
        )
    return None
