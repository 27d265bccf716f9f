"""ROS 2 node around SDAR-M: service ``/sdar/plan_motion`` (sdar_interfaces/srv/PlanMotion)."""

from __future__ import annotations

import json
import threading
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from sdar_description.cell import load_cell
from sdar_description.config_paths import default_cell_file
from sdar_task_planner.conversions import (
    arm_states_from_msgs,
    arrangement_from_msg,
    arrangement_to_msg,
    problem_from_msgs,
)
from sdar_task_planner.feasibility import InfeasibleError, check_arrangement, check_objects
from sdar_task_planner.grasp_constraints import GraspRoom
from sdar_task_planner.node_parameters import ConfigurationError, Spec
from sdar_task_planner.plan_format import ASYNC_MODE
from sdar_task_planner.rearrange_records import motion_from_step, step_from_motion
from sdar_task_planner.sdar_t import TaskPlannerOptions, order_from_moves

from sdar_interfaces.msg import IdGroup
from sdar_interfaces.srv import PlanMotion, ScheduleAsync
from sdar_task_planner import node_parameters

from .conversions import (
    arm_state_after,
    arrangement_after,
    check_joint_limits,
    finger_openings,
    joint_positions,
    motion_to_msg,
    task_plan_from_msg,
)
from .path_planning import PathOptions
from .sdar_m import MotionOptions, MotionPlanner, StepStatus

SPECS: tuple[Spec, ...] = (
    Spec(
        "cell_file",
        "",
        "Cell description; empty = the installed config/cell.yaml.",
        read_only=True,
    ),
    Spec(
        "approach_angles",
        [0.0, 0.3, 0.6],
        "Grasp tilt schedule [rad], top-down first.",
        low=0.0,
        high=1.2,
    ),
    Spec("buffer_candidates", 6, "Buffer poses sampled per buffered object.", low=1, high=100),
    Spec(
        "ompl_checks",
        30000,
        "State-validity checks per OMPL query at most (the search's budget: a count, so "
        "that plans do not depend on the machine's speed or load).",
        low=1,
        high=100_000_000,
    ),
    Spec(
        "ompl_timeout",
        10.0,
        "Wall-time guard per OMPL query [s] (reached before ompl_checks only on a much "
        "slower machine).",
        positive=True,
        high=600.0,
    ),
    Spec(
        "collision_margin",
        0.003,
        "Clearance [m] every planned state keeps.",
        low=0.0,
        high=0.1,
    ),
    Spec(
        "together_tries",
        6,
        "Candidates a step selects for synchronous motion before the fallbacks, once one "
        "has given pairs to plan (a count, not a time: plans do not depend on the "
        "machine's load).",
        low=1,
        high=1000,
    ),
    Spec(
        "blend",
        True,
        "Let the arms flow through the waypoints between gripper actions (false: stop at "
        "every waypoint).",
    ),
    Spec(
        "gripper_settle",
        0.3,
        "Time [s] the arms stay still after the 2F-85's finger travel at full speed, for "
        "the grip to build and the driver to confirm it.",
        low=0.0,
        high=10.0,
    ),
)


class MotionPlannerNode(Node):
    """Serves SDAR-M; one planner (collision scene) per object set, built on first use."""

    def __init__(self) -> None:
        super().__init__("motion_planner")
        self.values: dict[str, Any] = node_parameters.declare(self, SPECS)
        if not self.values["approach_angles"]:
            raise node_parameters.ParameterError(
                "approach_angles", [], "expected at least one angle"
            )
        cell_file = self.values["cell_file"] or str(default_cell_file())
        try:
            self.cell = load_cell(cell_file)
        except (ValueError, OSError) as err:
            message = " ".join(str(err).split())
            raise ConfigurationError(f"parameter 'cell_file' = {cell_file!r}: {message}") from None
        # The grasp-room model SDAR-T searched its order in: TaskPlan.order is rebuilt in it.
        self.order_options = TaskPlannerOptions(
            margin=self.cell.tabletop.clearance, grasp_room=GraspRoom(self.cell)
        )
        self.options = self._options(self.values)
        self._planners: dict[frozenset, MotionPlanner] = {}
        self._lock = threading.Lock()  # one planning request at a time
        node_parameters.watch(self, SPECS, self._apply_parameters)
        self.create_service(
            PlanMotion,
            "/sdar/plan_motion",
            self._plan_motion,
            callback_group=MutuallyExclusiveCallbackGroup(),
        )
        self.create_service(
            ScheduleAsync,
            "/sdar/schedule_async",
            self._schedule_async,
            callback_group=MutuallyExclusiveCallbackGroup(),
        )
        self.get_logger().info(
            f"SDAR-M ready on /sdar/plan_motion and /sdar/schedule_async (cell {cell_file})"
        )

    @staticmethod
    def _options(v: Mapping[str, Any]) -> MotionOptions:
        return MotionOptions(
            approach_angles=tuple(float(a) for a in v["approach_angles"]),
            buffer_candidates=v["buffer_candidates"],
            collision_margin=v["collision_margin"],
            together_tries=v["together_tries"],
            blend=v["blend"],
            gripper_settle=v["gripper_settle"],
            path=PathOptions(resolution=0.01, checks=v["ompl_checks"], timeout=v["ompl_timeout"]),
        )

    def _apply_parameters(self, changes: Mapping[str, Any]) -> str | None:
        """Applied from the next request."""
        if "approach_angles" in changes and not changes["approach_angles"]:
            return "parameter 'approach_angles' = []: expected at least one angle"
        # No lock: a running request keeps the options it started with.
        self.values = {**self.values, **changes}
        self.options = self._options(self.values)
        self._planners = {}  # the collision margin is built into the scene
        return None

    def _planner(self, objects, allow_fallbacks: bool) -> MotionPlanner:
        key = frozenset((o.id, o.shape, o.size) for o in objects.values())
        planner = self._planners.get(key)
        if planner is None:
            planner = MotionPlanner(self.cell, objects, self.options)
            self._planners = {key: planner}  # keep the latest scene only
        planner.options = replace(self.options, allow_fallbacks=allow_fallbacks)
        return planner

    def _plan_motion(
        self, request: PlanMotion.Request, response: PlanMotion.Response
    ) -> PlanMotion.Response:
        try:
            return self._answer(request, response)
        except Exception as err:  # the node keeps serving whatever a request holds
            self.get_logger().error(f"plan_motion crashed: {err!r}")
            return self._fail(
                response, PlanMotion.Response.PLANNING_FAILED, f"internal error: {err!r}"
            )

    def _answer(
        self, request: PlanMotion.Request, response: PlanMotion.Response
    ) -> PlanMotion.Response:
        try:
            objects, current, goal = problem_from_msgs(request.current, request.goal)
            q = joint_positions(request.joint_state, self.cell)
            check_joint_limits(q, self.cell)
            if request.left_state.arm or request.right_state.arm:
                # SDAR-M plans from free arms; states that are given must still agree.
                arm_states_from_msgs(request.left_state, request.right_state, objects)
            task_plan, order_moves = task_plan_from_msg(request.task_plan)
            if not task_plan.candidates:
                raise ValueError("task_plan has no candidates")
            for c in task_plan.candidates:
                for oid in c.object_ids:
                    if oid not in objects:
                        raise ValueError(f"task plan names unknown object {oid}")
        except ValueError as err:
            return self._fail(response, PlanMotion.Response.INVALID_REQUEST, str(err))
        try:
            check_objects(objects.values(), self.cell.tabletop)
            check_arrangement(objects, current, self.cell.tabletop, name="current")
            check_arrangement(objects, goal, self.cell.tabletop, name="goal")
        except InfeasibleError as err:
            return self._fail(response, PlanMotion.Response.INVALID_REQUEST, str(err))
        if order_moves:
            try:
                order = order_from_moves(objects, current, goal, order_moves, self.order_options)
            except ValueError as err:
                return self._fail(
                    response, PlanMotion.Response.INVALID_REQUEST, f"task_plan.order: {err}"
                )
            task_plan = replace(task_plan, order=order)
        with self._lock:
            planner = self._planner(objects, bool(request.allow_fallbacks))
            planner.openings.update(finger_openings(request.joint_state, self.cell))
            try:
                result = planner.plan_step(task_plan, current, goal, q)
            except Exception as err:
                self.get_logger().error(f"plan_motion crashed: {err!r}")
                return self._fail(
                    response,
                    PlanMotion.Response.PLANNING_FAILED,
                    f"internal planner error: {err!r}",
                )
        response.passed_over = [
            result.passed[i].value if i in result.passed else ""
            for i in range(len(task_plan.candidates))
        ]
        if result.status is not StepStatus.SUCCESS:
            return self._fail(response, result.status.value, result.message)
        response.status = PlanMotion.Response.SUCCESS
        response.message = f"{result.mode.value}, candidate {result.candidate_index}"
        response.motion = motion_to_msg(result, self.cell, objects)
        response.chosen_candidate = max(0, result.candidate_index)
        response.left_state_after = arm_state_after("left")
        response.right_state_after = arm_state_after("right")
        response.arrangement_after = arrangement_to_msg(objects, arrangement_after(current, result))
        response.plan_time_s = result.plan_time_s
        response.ik_time_s = result.ik_time_s
        response.motion_time_s = result.motion_time_s
        self.get_logger().info(
            f"planned {result.sub_task.object_ids} ({response.message}) in "
            f"{result.plan_time_s:.3f} s, motion {result.trajectory.duration:.2f} s"
        )
        return response

    def _schedule_async(
        self, request: ScheduleAsync.Request, response: ScheduleAsync.Response
    ) -> ScheduleAsync.Response:
        """SDAR async: a plan's synchronous steps as blocks of per-arm timelines."""
        from sdar_task_planner.arrangement import Instance

        from .async_schedule import make_asynchronous

        names = self.cell.joint_names()
        try:
            if not request.steps:
                raise ValueError("no steps")
            objects, current = arrangement_from_msg(request.start, name="start")
            check_objects(objects.values(), self.cell.tabletop)
            check_arrangement(objects, current, self.cell.tabletop, name="start")
            steps = []
            for k, m in enumerate(request.steps):
                if list(m.trajectory.joint_names) != names:
                    raise ValueError(f"step {k}: joint names must be {names}")
                if not m.trajectory.points:
                    raise ValueError(f"step {k}: the trajectory has no points")
                steps.append(json.loads(json.dumps(step_from_motion(k, m, 0.0).to_dict())))
            for k, step in enumerate(steps):
                for m in step["moves"]:
                    if m["object"] not in objects:
                        raise ValueError(f"step {k} moves unknown object {m['object']}")
                if (
                    k
                    and max(
                        abs(a - b)
                        for a, b in zip(
                            step["trajectory"]["q"][0],
                            steps[k - 1]["trajectory"]["q"][-1],
                            strict=True,
                        )
                    )
                    > 1e-4
                ):
                    raise ValueError(f"step {k} does not start where step {k - 1} ends")
        except (ValueError, InfeasibleError) as err:
            response.status, response.message = ScheduleAsync.Response.INVALID_REQUEST, str(err)
            self.get_logger().warning(f"schedule_async refused: {err}")
            return response
        makespan = sum(s["trajectory"]["t"][-1] for s in steps)
        plan = {"success": True, "steps": steps, "metrics": {"makespan_s": makespan}}
        try:
            with self._lock:
                doc = make_asynchronous(
                    plan,
                    Instance("request", "", objects, current, current),
                    self.cell,
                    margin=self.options.collision_margin,
                )
        except Exception as err:  # the node keeps serving whatever a request holds
            self.get_logger().error(f"schedule_async failed: {err!r}")
            response.status, response.message = ScheduleAsync.Response.FAILED, repr(err)
            return response
        for block in doc["steps"]:
            ids = [int(i) for i in block["steps"]]
            asynchronous = block["mode"] == ASYNC_MODE
            response.blocks.append(
                motion_from_step(block, names) if asynchronous else request.steps[ids[0]]
            )
            response.block_steps.append(IdGroup(ids=ids))
        response.blocks_json = json.dumps(doc["steps"])
        response.timelines_json = json.dumps(doc["timelines"])
        response.status = ScheduleAsync.Response.SUCCESS
        tl = doc["timelines"]
        response.message = f"{tl['synchronous_steps']} steps as {tl['blocks']} blocks"
        response.makespan_s = float(doc["metrics"]["makespan_s"])
        response.synchronous_makespan_s = float(makespan)
        response.schedule_time_s = float(tl["schedule_time_s"])
        self.get_logger().info(
            f"scheduled {response.message}: makespan {response.makespan_s:.1f} s "
            f"(synchronous {makespan:.1f} s) in {response.schedule_time_s:.2f} s"
        )
        return response

    def _fail(
        self, response: PlanMotion.Response, status: int, message: str
    ) -> PlanMotion.Response:
        self.get_logger().warning(f"plan_motion failed: {message}")
        response.status = int(status)
        response.message = message
        return response


def main(args: list[str] | None = None) -> None:
    """Run the motion planner node (exit 2 with one line on a bad parameter or cell file)."""
    node_parameters.run_node(MotionPlannerNode, MultiThreadedExecutor, args)


if __name__ == "__main__":
    main()
