"""Parameters of task_planner_node: one Spec each (see node_parameters)."""

from __future__ import annotations

from .node_parameters import Spec

SPECS: tuple[Spec, ...] = (
    Spec(
        "cell_file",
        "",
        "Cell description (config/cell.yaml); empty = the installed default.",
        read_only=True,
    ),
    Spec(
        "max_candidates",
        12,
        "Candidate sub-tasks returned at most (a request may ask for fewer or more).",
        low=1,
        high=1000,
    ),
    Spec(
        "position_tolerance",
        1e-3,
        "Distance [m] under which an object is at its goal.",
        positive=True,
        high=0.1,
    ),
    Spec(
        "angle_tolerance",
        1e-2,
        "Angle [rad] under which an object is at its goal.",
        positive=True,
        high=0.5,
    ),
    Spec(
        "mfvs_exact_limit",
        20,
        "Largest component [objects] solved exactly for the MFVS.",
        low=0,
        high=60,
    ),
    Spec(
        "output_dir",
        "sdar_plans",
        "Where Rearrange writes plan files when the goal names none.",
    ),
    Spec(
        "service_timeout",
        30.0,
        "How long Rearrange waits for /sdar/plan_motion per attempt, and for "
        "/sdar/execute_motion to appear [s, steady clock].",
        positive=True,
        high=3600.0,
    ),
    Spec(
        "observe_timeout",
        10.0,
        "How long Rearrange waits for /sdar/objects and /joint_states [s, steady clock].",
        positive=True,
        high=3600.0,
    ),
    Spec("max_steps", 200, "Step limit of one Rearrange goal.", low=1, high=100000),
    Spec(
        "execution_position_tolerance",
        0.01,
        "EXECUTE: observed drift [m] within which an object is where the plan put it; "
        "beyond, the step is re-planned from the table.",
        positive=True,
        high=0.2,
    ),
    Spec(
        "execution_angle_tolerance",
        0.05,
        "EXECUTE: the same for yaw [rad].",
        positive=True,
        high=1.0,
    ),
    Spec(
        "execution_joint_tolerance",
        0.001,
        "EXECUTE: measured arm joints within this [rad] of where the plan left them count "
        "as there (the next step is planned from the plan's configuration, so EXECUTE plans "
        "what PLAN_ONLY plans); beyond, from the measured one. Below the shim's "
        "start_tolerance.",
        low=0.0,
        high=0.05,
    ),
    Spec(
        "execution_silence_timeout",
        15.0,
        "EXECUTE: longest time [s, steady clock] without feedback from /sdar/execute_motion.",
        positive=True,
        high=3600.0,
    ),
    Spec(
        "observe_settle",
        0.3,
        "EXECUTE: an observation must be stamped this long [s, /joint_states clock] after "
        "the arms stopped.",
        low=0.0,
        high=60.0,
    ),
)
