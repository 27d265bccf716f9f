"""Baseline task planner for the evaluation: an optimal single-arm plan split across two arms.

In the spirit of the paper's baseline [20]: the single-arm optimum moves every
object whose goal is free straight to it and breaks every cycle by sending a
minimum feedback vertex set (MFVS) to buffers — 2-cycles included, which SDAR-T
swaps instead. For two arms the plan's actions are dealt out two at a time:
each step takes the next two actions that do not wait on each other (two free
goals, a free goal and an MFVS object to buffer, or two MFVS objects), one arm
each. Stateless: the next step is computed from the table as it is.
"""

from __future__ import annotations

from collections.abc import Mapping

from .arrangement import ObjectSpec, Pose2
from .dependency_graph import classify, minimum_feedback_vertex_set
from .sdar_t import (
    ArmTask,
    GripperAction,
    SubTaskKind,
    TaskPlan,
    TaskPlannerOptions,
    assign_arms,
    dependency_graph,
    single_candidates,
)


def baseline_next_step(
    objects: Mapping[int, ObjectSpec],
    current: Mapping[int, Pose2],
    goal: Mapping[int, Pose2],
    options: TaskPlannerOptions | None = None,
) -> TaskPlan:
    """The baseline's next step: up to two single-arm actions, both arm assignments."""
    options = options or TaskPlannerOptions()
    graph = dependency_graph(objects, current, goal, options)
    structure = classify(graph)
    succ = graph.successors
    ready = sorted(v for v in graph.nodes if not succ[v])
    mfvs, _ = minimum_feedback_vertex_set(graph, exact_limit=options.mfvs_exact_limit)
    actions = [ArmTask.move(v) for v in ready]
    actions += [ArmTask.move(v, to_buffer=True) for v in sorted(mfvs)]
    if not ready and not mfvs and graph.nodes:
        # No free goal and no cycle: cannot happen on a consistent graph; buffer one.
        actions = [ArmTask.move(min(graph.nodes), to_buffer=True)]
    candidates = []
    if len(actions) >= 2:
        kind = SubTaskKind.INDEPENDENT if not actions[1].to_buffer else SubTaskKind.CYCLE
        candidates = assign_arms(kind, actions[0], actions[1], current, goal)
    elif actions:
        candidates = single_candidates(actions[0], current, goal)
    grip = GripperAction.CLOSE if candidates else GripperAction.NONE
    return TaskPlan(
        candidates=tuple(candidates),
        left_gripper=grip,
        right_gripper=grip,
        need_buffer=any(c.buffers for c in candidates),
        graph=graph,
        structure=structure,
    )
