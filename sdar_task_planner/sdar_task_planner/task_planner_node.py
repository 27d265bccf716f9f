"""ROS 2 node around SDAR-T: service ``/sdar/plan_task`` (sdar_interfaces/srv/PlanTask)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from sdar_description.cell import load_cell
from sdar_description.config_paths import default_cell_file
from sdar_description.tabletop import TabletopLimits, limits_from_cell, load_cell_yaml

from sdar_interfaces.srv import PlanTask

from . import node_parameters
from .conversions import (
    arm_states_from_msgs,
    graph_to_msg,
    problem_from_msgs,
    task_plan_to_msg,
)
from .feasibility import InfeasibleError, check_arrangement, check_objects
from .grasp_constraints import GraspRoom, check_grasp_room
from .node_parameters import ConfigurationError
from .parameters import SPECS
from .rearrange_action import ExecutionParams, RearrangeAction
from .sdar_t import TaskPlannerOptions, plan_next_step


class TaskPlannerNode(Node):
    """Serves SDAR-T (/sdar/plan_task) and the Rearrange action (/sdar/rearrange)."""

    def __init__(self) -> None:
        super().__init__("task_planner")
        self.values: dict[str, Any] = node_parameters.declare(self, SPECS)
        cell_file = self.values["cell_file"] or str(default_cell_file())
        try:
            cell = load_cell_yaml(cell_file)
            self.limits: TabletopLimits = limits_from_cell(cell)
            # The grasp-room model: the 2F-85 and wrist 3 of the cell, as SDAR-M uses them.
            self.grasp_room = GraspRoom(load_cell(cell_file))
        except (ValueError, OSError) as err:
            message = " ".join(str(err).split())
            raise ConfigurationError(f"parameter 'cell_file' = {cell_file!r}: {message}") from None
        self._group = ReentrantCallbackGroup()
        self.create_service(
            PlanTask, "/sdar/plan_task", self._plan_task, callback_group=self._group
        )
        self.options = self._options(self.values)
        self.rearrange = RearrangeAction(self, limits=self.limits, options=self.options, cell=cell)
        self.rearrange.configure(**self._rearrange_settings(self.values))
        node_parameters.watch(self, SPECS, self._apply_parameters)
        self.get_logger().info(
            f"SDAR-T ready on /sdar/plan_task and /sdar/rearrange (cell {cell_file})"
        )

    def _options(self, v: Mapping[str, Any]) -> TaskPlannerOptions:
        return TaskPlannerOptions(
            max_candidates=v["max_candidates"],
            margin=self.limits.clearance,
            position_tol=v["position_tolerance"],
            angle_tol=v["angle_tolerance"],
            mfvs_exact_limit=v["mfvs_exact_limit"],
            grasp_room=self.grasp_room,
        )

    @staticmethod
    def _rearrange_settings(v: Mapping[str, Any]) -> dict[str, Any]:
        return {
            "output_dir": Path(v["output_dir"]),
            "service_timeout": v["service_timeout"],
            "observe_timeout": v["observe_timeout"],
            "max_steps": v["max_steps"],
            "execution": ExecutionParams(
                position_tolerance=v["execution_position_tolerance"],
                angle_tolerance=v["execution_angle_tolerance"],
                joint_tolerance=v["execution_joint_tolerance"],
                silence_timeout=v["execution_silence_timeout"],
                observe_settle=v["observe_settle"],
            ),
        }

    def _apply_parameters(self, changes: Mapping[str, Any]) -> str | None:
        """Applied from the next request (a running goal reads them as it goes)."""
        self.values = {**self.values, **changes}
        self.options = self._options(self.values)
        self.rearrange.options = replace(self.options)
        self.rearrange.configure(**self._rearrange_settings(self.values))
        return None

    def _plan_task(
        self, request: PlanTask.Request, response: PlanTask.Response
    ) -> PlanTask.Response:
        try:
            return self._answer(request, response)
        except Exception as err:  # the node keeps serving whatever a request holds
            self.get_logger().error(f"plan_task crashed: {err!r}")
            return self._fail(
                response, PlanTask.Response.INVALID_REQUEST, f"internal error: {err!r}"
            )

    def _answer(self, request: PlanTask.Request, response: PlanTask.Response) -> PlanTask.Response:
        try:
            objects, current, goal = problem_from_msgs(request.current, request.goal)
            left, right = arm_states_from_msgs(request.left_state, request.right_state, objects)
        except ValueError as err:
            return self._fail(response, PlanTask.Response.INVALID_REQUEST, str(err))
        try:
            check_objects(objects.values(), self.limits)
            held = {s.object_id for s in (left, right) if s.object_id is not None}
            on_table = {i: p for i, p in current.items() if i not in held}
            check_arrangement(objects, on_table, self.limits, name="current")
            check_arrangement(objects, goal, self.limits, name="goal")
            check_grasp_room(self.grasp_room, objects, on_table, goal)
        except InfeasibleError as err:
            return self._fail(response, PlanTask.Response.INFEASIBLE, str(err))
        options = self.options
        if request.max_candidates:
            options = replace(options, max_candidates=int(request.max_candidates))
        try:
            plan = plan_next_step(objects, current, goal, left, right, options)
        except ValueError as err:
            return self._fail(response, PlanTask.Response.INVALID_REQUEST, str(err))
        response.plan = task_plan_to_msg(plan)
        response.graph = graph_to_msg(plan.graph, plan.structure)
        if plan.done:
            response.status = PlanTask.Response.ALREADY_DONE
            response.message = "every object is at its goal"
        else:
            response.status = PlanTask.Response.SUCCESS
            response.message = f"{len(plan.candidates)} candidate(s)"
        return response

    def _fail(self, response: PlanTask.Response, status: int, message: str) -> PlanTask.Response:
        self.get_logger().warning(f"plan_task rejected: {message}")
        response.status = status
        response.message = message
        return response


def main(args: list[str] | None = None) -> None:
    """Run the task planner node (exit 2 with one line on a bad parameter or cell file)."""
    node_parameters.run_node(TaskPlannerNode, MultiThreadedExecutor, args)


if __name__ == "__main__":
    main()
