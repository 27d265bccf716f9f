"""SDAR-M's plain data: modes, stages, options, per-arm options and step results."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from sdar_task_planner.arrangement import Pose2
from sdar_task_planner.sdar_t import SubTask

from .grasps import Grasp
from .path_planning import PathOptions
from .timing import TimedTrajectory


class Mode(enum.Enum):
    """How a step was executed (plan-file ``mode``)."""

    SYNCHRONOUS = "synchronous"
    UNTANGLED = "untangled"
    SEQUENTIAL = "sequential"


class StepStatus(enum.Enum):
    """Outcome of planning one step."""

    SUCCESS = 0
    INVALID_REQUEST = 1
    START_IN_COLLISION = 2
    NO_FEASIBLE_GRASP = 3
    PLANNING_FAILED = 4


class PassReason(enum.Enum):
    """Why SDAR-M passed over a candidate (the plan metrics' ``added_actions`` reasons)."""

    NO_GRASP_AT_START = "no_grasp_at_start"  # every grasp's fingers blocked at the start
    NO_GRASP_AT_GOAL = "no_grasp_at_goal"  # every grasp free at the start is blocked at the goal
    NO_BUFFER = "no_buffer"  # no buffer with finger room for a grasp free at the start
    REACH = "reach"  # grasps with finger room exist, IK reaches none of them
    NO_SYNCHRONOUS_PAIR = "no_synchronous_pair"  # each arm has options, no pair plans
    BUFFER_POSE = "buffer_pose"  # the order's step, but no buffer pose keeps its count


class Stage(enum.IntEnum):
    """An arm option's key configurations, in the order the arm reaches them.

    The values index :attr:`ArmOption.q`.
    """

    ABOVE_PICK = 0
    PICK = 1
    ABOVE_PLACE = 2
    PLACE = 3


class Idle(enum.Enum):
    """Where an arm without an object waits during a step."""

    STAY = "stay"  # at its configuration from the step's start
    RETRACT = "retract"  # at the cell's retract configuration


@dataclass(frozen=True, slots=True)
class MotionOptions:
    """SDAR-M options.

    Attributes:
        approach_angles: grasp tilt schedule [rad], top-down first (Fig. 3).
        cylinder_yaws: closing directions sampled around a cylinder.
        buffer_candidates: k buffer poses sampled per buffered object.
        options_per_arm: best single-arm options kept for pairing.
        gripper_settle: time [s] the arms stay at rest after the fingers' travel at the
            2F-85's speed (:meth:`~sdar_description.cell.Gripper.travel_time`), for the
            grip to build and the driver to confirm it (the shim waits for the fingers
            to be still over its ``gripper_settle_window``, 0.2 s, at least
            ``gripper_confirm_time``, 0.3 s, after the command).
        collision_margin: clearance [m] every planned state keeps (the checker's is 0).
        dt: trajectory sample period [s].
        allow_fallbacks: use ARMUNTANGLE and sequential mode.
        together_tries: candidates a step selects for synchronous motion before the
            fallbacks, once one has given pairs to plan (the first always is). A count,
            not a time: a plan does not depend on the machine's speed or load (the 1.5 s
            it replaced chose differently on a loaded machine: 53, 55 or 57 actions on
            the same 40-object table).
        straight_tolerance: how far [m] a direct leg's TCP may stray from the straight
            line between its ends (vertical descents beside objects).
        blend: let the arms flow through the waypoints between two gripper actions
            instead of stopping at each (``False``: rest to rest at every waypoint).
        path: path-planning options.
    """

    approach_angles: tuple[float, ...] = (0.0, 0.3, 0.6)
    cylinder_yaws: int = 8
    buffer_candidates: int = 6
    options_per_arm: int = 8
    gripper_settle: float = 0.3
    collision_margin: float = 0.003
    dt: float = 0.01
    allow_fallbacks: bool = True
    together_tries: int = 6
    straight_tolerance: float = 0.0005
    blend: bool = True
    path: PathOptions = field(default_factory=lambda: PathOptions(resolution=0.01))


@dataclass(frozen=True)
class ArmOption:
    """One arm's instantiated task: object, grasp, target and the four key configurations."""

    arm: str
    object_id: int
    grasp: Grasp
    from_pose: Pose2
    to_pose: Pose2
    to_buffer: bool
    q: npt.NDArray[np.float64]  # (4, 6) [rad], one row per Stage
    cost: float


@dataclass(frozen=True)
class GripperEvent:
    """A gripper command at ``t`` [s] from the step's start."""

    t: float
    arm: str
    action: str  # "close" | "open"
    object_id: int
    opening: float  # finger opening after the command [m]


@dataclass
class StepResult:
    """SDAR-M's answer for one step."""

    status: StepStatus
    message: str = ""
    sub_task: SubTask | None = None
    candidate_index: int = -1
    mode: Mode | None = None
    options: dict[str, ArmOption] = field(default_factory=dict)
    trajectory: TimedTrajectory | None = None
    gripper_events: list[GripperEvent] = field(default_factory=list)
    ik_time_s: float = 0.0
    motion_time_s: float = 0.0
    plan_time_s: float = 0.0
    # Why each candidate before the chosen one was passed over (index → reason).
    passed: dict[int, PassReason] = field(default_factory=dict)

    @property
    def final_q(self) -> npt.NDArray[np.float64]:
        """Configuration (12,) at the end of the step [rad]."""
        assert self.trajectory is not None
        return self.trajectory.q[-1]
