"""The one Rearrange session: the same loop, rules and metrics for every caller."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from sdar_description.cell import load_cell
from sdar_task_planner.arrangement import Instance, ObjectSpec, Pose2, Shape
from sdar_task_planner.generators import generate
from sdar_task_planner.grasp_constraints import GraspRoom, goal_order
from sdar_task_planner.sdar_t import TaskPlannerOptions
from sdar_task_planner.session import (
    PlanOnlyWorld,
    RearrangeSession,
    run_sync,
)
from sdar_task_planner.task_only import SymbolicMotion, plan_task_only

REPO = Path(__file__).resolve().parents[2]

METRICS = {
    "actions",
    "action_lower_bound",
    "single_arm_actions",
    "single_arm_actions_exact",
    "buffer_actions",
    "searched_actions",
    "added_actions",
    "steps",
    "step_lower_bound",
    "makespan_s",
    "arm_idle_fraction",
    "plan_time_s",
    "wall_time_s",
    "ik_time_s",
    "motion_time_s",
    "execution_time_s",
    "step_plan_times_s",
    "modes",
    "progress_refusals",
    "progress_excused",
    "replanned",
    "grasp_dependencies",
}


@pytest.fixture(scope="module")
def cell():
    return load_cell(REPO / "config" / "cell.yaml")


@pytest.fixture(scope="module")
def options(cell):
    return TaskPlannerOptions(margin=cell.tabletop.clearance, grasp_room=GraspRoom(cell))


def _box(i: int, h: float = 0.06) -> ObjectSpec:
    return ObjectSpec(i, Shape.BOX, (0.04, 0.04, h))


def _session(instance, cell, options, **kw) -> RearrangeSession:
    motion = SymbolicMotion(
        cell.tabletop, np.random.default_rng(0), options.grasp_room, instance.objects
    )
    return RearrangeSession(
        instance.objects,
        instance.start,
        instance.goal,
        options,
        motion,
        q_start=[0.0] * 12,
        **kw,
    )


def test_a_session_reaches_the_goal_and_reports_every_metric(cell, options):
    instance = generate("R", 12, 0, cell.tabletop)
    result = run_sync(_session(instance, cell, options).run())
    assert result.success, result.message
    for oid, pose in result.final.items():
        assert pose.close_to(instance.goal[oid], position_tol=1e-9, angle_tol=1e-9)
    assert set(result.metrics) == METRICS
    m = result.metrics
    assert m["actions"] == sum(len(s.moves) for s in result.steps)
    assert m["steps"] == len(result.steps) == len(m["step_plan_times_s"])
    assert m["buffer_actions"] == sum(mv.to_buffer for s in result.steps for mv in s.moves)
    assert 0.0 <= m["plan_time_s"] <= m["wall_time_s"]
    assert [s.index for s in result.steps] == list(range(len(result.steps)))
    # Every action beyond the order searched at the start is charged to a reason.
    assert m["searched_actions"] is not None
    assert sum(m["added_actions"].values()) == m["actions"] - m["searched_actions"]


def test_task_only_planning_is_the_session(cell, options):
    instance = generate("D", 8, 2, cell.tabletop)
    direct = run_sync(_session(instance, cell, options).run())
    via = plan_task_only(instance, cell.tabletop, options=options, rng=np.random.default_rng(0))
    assert via.status == direct.status == "SUCCEEDED"
    assert [[(m.object_id, m.to_buffer) for m in s.moves] for s in via.steps] == [
        [(m.object_id, m.to_buffer) for m in s.moves] for s in direct.steps
    ]


def test_boxed_in_goals_are_infeasible_before_any_step(cell, options):
    objects = {i: _box(i) for i in range(4)}
    goal = {i: Pose2(0.046 * (i % 2), 0.046 * (i // 2), 0.0) for i in range(4)}
    start = {i: Pose2(-0.25 + 0.12 * i, -0.15, 0.0) for i in range(4)}
    result = run_sync(_session(Instance("block", "M", objects, start, goal), cell, options).run())
    assert result.status == "INFEASIBLE"
    assert "objects [0, 1, 2, 3] are boxed in at their goal" in result.message
    assert result.steps == [] and result.metrics["actions"] == 0


def test_a_cancelled_session_stops_before_its_next_step(cell, options):
    instance = generate("R", 6, 0, cell.tabletop)
    world = PlanOnlyWorld(cancel=lambda: True)
    result = run_sync(_session(instance, cell, options, world=world).run())
    assert result.status == "CANCELED" and "before step 0" in result.message
    assert result.steps == []


def test_a_step_limit_is_reported_with_the_steps_made(cell, options):
    instance = generate("R", 12, 0, cell.tabletop)
    result = run_sync(_session(instance, cell, options, max_steps=2).run())
    assert result.status == "STEP_LIMIT" and "within 2 steps" in result.message
    assert len(result.steps) == 2


def test_the_goal_order_leaves_each_object_a_grasp_when_it_is_placed(cell, options):
    # Objects whose goals box each other in pairwise: placed in the order the peel gives,
    # each keeps, when it is placed, a grasp free of the objects already at their goals.
    room = options.grasp_room
    for seed in range(4):
        instance = generate("R", 12, seed, cell.tabletop)
        after = goal_order(room, instance.objects, instance.goal)
        order = sorted(after, key=lambda i: -len(_ancestors(after, i)))
        placed: dict[int, Pose2] = {}
        for i in order:
            assert not (after[i] & set(placed)), f"seed {seed}: {i} placed after {after[i]}"
            blockers = room.blockers(instance.objects, i, instance.goal[i], placed)
            assert any(not b for b in blockers), f"seed {seed}: {i} has no grasp left"
            placed[i] = instance.goal[i]
        for i, later in after.items():
            for j in later:
                assert i not in after.get(j, frozenset()), "the goal order has a 2-cycle"


def _ancestors(after: dict[int, frozenset[int]], i: int) -> set[int]:
    """Objects that must come after i, transitively."""
    out: set[int] = set()
    todo = list(after.get(i, ()))
    while todo:
        j = todo.pop()
        if j not in out:
            out.add(j)
            todo += list(after.get(j, ()))
    return out


class _NeedsOneOutOfTheWay(SymbolicMotion):
    """A motion layer that finds no motion for object 0 while 1 stands where it started.

    (SDAR-M's case: every grasp of an object reachable by IK hits a neighbour that the
    task model does not count as a blocker, e.g. through a link it leaves out.)
    """

    def __init__(self, *args, start, **kw):
        super().__init__(*args, **kw)
        self.start = start

    async def plan(self, task_plan, current, goal, q, **kw):
        from sdar_task_planner.session import StepOutcome

        blocked = current[1] == self.start[1]
        keep = tuple(c for c in task_plan.candidates if not (blocked and 0 in c.object_ids))
        if not keep:
            return StepOutcome("NO_FEASIBLE_GRASP", "object 0 unreachable with any grasp")
        return await super().plan(replace(task_plan, candidates=keep), current, goal, q, **kw)


def test_a_stuck_step_moves_a_neighbour_out_of_the_way_first(cell, options):
    objects = {0: _box(0), 1: _box(1)}
    start = {0: Pose2(0.0, 0.0, 0.0), 1: Pose2(0.075, 0.0, 0.0)}
    goal = {0: Pose2(-0.15, 0.15, 0.0), 1: Pose2(0.15, -0.15, 0.0)}
    motion = _NeedsOneOutOfTheWay(
        cell.tabletop, np.random.default_rng(0), options.grasp_room, objects, start=start
    )
    session = RearrangeSession(objects, start, goal, options, motion, q_start=[0.0] * 12)
    result = run_sync(session.run())
    assert result.success, result.message
    moved = [[m.object_id for m in s.moves] for s in result.steps]
    assert moved[0] == [1]  # the neighbour first, as a make-room move
    # It went straight to its goal: no action beyond the order (2 actions, none added).
    m = result.metrics
    assert m["actions"] == m["searched_actions"] == 2 and m["added_actions"] == {}
    for oid, pose in result.final.items():
        assert pose.close_to(goal[oid], position_tol=1e-9, angle_tol=1e-9)


def test_what_a_make_room_step_moved_stays_out_until_the_stuck_object_is_placed():
    from sdar_task_planner.sdar_t import ArmTask, GripperAction, SubTask, SubTaskKind, TaskPlan
    from sdar_task_planner.session import _room_kept

    goal = {1: Pose2(0.0, 0.0, 0.0), 6: Pose2(0.06, 0.0, 0.0), 7: Pose2(-0.1, 0.1, 0.0)}
    current = {1: Pose2(0.1, 0.2, 0.0), 6: Pose2(0.2, 0.2, 0.0), 7: Pose2(-0.2, 0.1, 0.0)}
    idle = ArmTask.retract()

    def single(oid: int) -> SubTask:
        return SubTask(SubTaskKind.SINGLE, ArmTask.move(oid), idle)

    plan = TaskPlan(
        (single(6), single(7)), GripperAction.CLOSE, GripperAction.NONE, False, keeping=2
    )
    opts = TaskPlannerOptions()
    held = {1: {6}}  # a make-room step moved 6 out of 1's way
    kept = _room_kept(plan, held, current, goal, opts)
    assert kept.candidates == (single(7),) and kept.keeping == 1  # 6 is not put back
    only_six = replace(plan, candidates=(single(6),), keeping=1)
    offered = _room_kept(only_six, held, current, goal, opts).candidates
    assert {t.object_id for c in offered for t in (c.left, c.right) if t.object_id} == {1}
    # Once 1 is at its goal, 6 may go back.
    assert _room_kept(plan, held, {**current, 1: goal[1]}, goal, opts) is plan and not held


class _TurnsAPlacedObjectOnce(PlanOnlyWorld):
    """EXECUTE-like: once every object is at its goal, one is seen turned 0.2 rad."""

    def __init__(self, goal):
        super().__init__()
        self.goal, self.turned = goal, None

    async def observe(self, outcome, planned, index):
        at_goal = all(
            p.close_to(self.goal[i], position_tol=1e-9, angle_tol=1e-9) for i, p in planned.items()
        )
        if self.turned is None and at_goal:
            self.turned = oid = outcome.step.moves[-1].object_id
            p = planned[oid]
            return {**planned, oid: Pose2(p.x, p.y, p.theta + 0.2)}
        return planned


def test_an_object_seen_off_its_goal_is_placed_again_not_refused_as_a_repeat(cell, options):
    # The table never had the planned arrangement, so putting the object back where the
    # plan meant it to go is progress (seen in EXECUTE on a 2-cycle: refused as a repeat).
    instance = generate("R", 6, 0, cell.tabletop)
    world = _TurnsAPlacedObjectOnce(instance.goal)
    result = run_sync(_session(instance, cell, options, world=world).run())
    assert world.turned is not None
    assert result.success, result.message
    assert result.metrics["progress_refusals"] == 0
    assert [m.object_id for m in result.steps[-1].moves] == [world.turned]
    for oid, pose in result.final.items():
        assert pose.close_to(instance.goal[oid], position_tol=1e-9, angle_tol=1e-9)


def test_a_refused_candidate_is_dropped_and_the_rest_planned_again():
    """`first_accepted` (sdar plan and Rearrange over DDS alike): the step the session
    accepts is taken; when every planned one is refused, the first refused comes back."""
    from sdar_task_planner.accounting import ADDED_PROGRESS, candidate_key
    from sdar_task_planner.plan_format import Move, PlanStep
    from sdar_task_planner.sdar_t import ArmTask, GripperAction, SubTask, SubTaskKind, TaskPlan
    from sdar_task_planner.session import SUCCESS, StepOutcome, first_accepted, run_sync

    def single(oid: int) -> SubTask:
        return SubTask(SubTaskKind.SINGLE, ArmTask.move(oid), ArmTask.retract())

    asked = []

    async def plan_once(plan):  # plans the first candidate it is given
        oid = plan.candidates[0].left.object_id
        asked.append(oid)
        move = Move("left", oid, Pose2(0, 0, 0), Pose2(0.1, 0, 0), False)
        return StepOutcome(SUCCESS, step=PlanStep(0, "synchronous", [move]), candidate=0)

    plan = TaskPlan(
        tuple(single(i) for i in (3, 4, 5)), GripperAction.CLOSE, GripperAction.NONE, False
    )
    refuse = {3, 4}
    out = run_sync(
        first_accepted(
            plan_once, plan, lambda o: "repeat" if o.step.moves[0].object_id in refuse else None
        )
    )
    assert asked == [3, 4, 5] and out.step.moves[0].object_id == 5
    assert out.passed == {
        candidate_key(single(3)): ADDED_PROGRESS,
        candidate_key(single(4)): ADDED_PROGRESS,
    }
    asked.clear()
    out = run_sync(first_accepted(plan_once, plan, lambda o: "repeat"))
    assert asked == [3, 4, 5] and out.step.moves[0].object_id == 3


class _CountsTaken(_NeedsOneOutOfTheWay):
    """Records the outcomes the session takes (a rescue is planned after a failure)."""

    def __init__(self, *args, **kw):
        super().__init__(*args, **kw)
        self.planned, self.taken_steps = [], []

    async def plan(self, task_plan, current, goal, q, **kw):
        outcome = await super().plan(task_plan, current, goal, q, **kw)
        outcome.grippers = len(self.planned)
        self.planned.append(outcome)
        return outcome

    def taken(self, outcome):
        self.taken_steps.append(outcome.step)


def test_only_the_steps_the_session_takes_carry_over(cell, options):
    """The motion layer hears of every step the session takes, and of no other: a failed
    or refused plan's end (its grippers) never starts the next step."""
    objects = {0: _box(0), 1: _box(1)}
    start = {0: Pose2(0.0, 0.0, 0.0), 1: Pose2(0.075, 0.0, 0.0)}
    goal = {0: Pose2(-0.15, 0.15, 0.0), 1: Pose2(0.15, -0.15, 0.0)}
    motion = _CountsTaken(
        cell.tabletop, np.random.default_rng(0), options.grasp_room, objects, start=start
    )
    result = run_sync(
        RearrangeSession(objects, start, goal, options, motion, q_start=[0.0] * 12).run()
    )
    assert result.success, result.message
    assert motion.taken_steps == result.steps
    assert len(motion.planned) > len(result.steps)  # the failed first try was not taken
