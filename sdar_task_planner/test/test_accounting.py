"""The plan metrics' ``added_actions``: every action beyond the searched order has a reason."""

from sdar_task_planner.accounting import ADDED_MAKE_ROOM, ActionLedger, candidate_key
from sdar_task_planner.sdar_t import ArmTask, GripperAction, SubTask, SubTaskKind, TaskPlan


def _plan(searched, *candidates, keeping=1, done=False):
    subs = tuple(
        SubTask(
            SubTaskKind.INDEPENDENT,
            ArmTask.move(a[0], to_buffer=a[1]),
            ArmTask.move(b[0], to_buffer=b[1]) if b else ArmTask.retract(),
        )
        for a, b in candidates
    )
    if done:
        return TaskPlan((), GripperAction.NONE, GripperAction.NONE, need_buffer=False)
    return TaskPlan(
        subs,
        GripperAction.CLOSE,
        GripperAction.CLOSE,
        need_buffer=False,
        searched_actions=searched,
        keeping=keeping,
    )


def test_a_step_that_follows_the_order_costs_nothing():
    ledger = ActionLedger()
    plan = _plan(4, ((0, False), (1, False)), ((2, True), None))
    ledger.plan(plan, first=True)
    ledger.step(plan, [(0, False), (1, False)], None, {})
    ledger.plan(_plan(2, ((2, False), (3, False))), first=False)
    assert ledger.searched == 4 and ledger.added == {}


def test_the_reason_the_motion_layer_passed_over_the_order_is_charged():
    ledger = ActionLedger()
    plan = _plan(4, ((0, False), (1, False)), ((2, True), None))
    ledger.plan(plan, first=True)
    why = {candidate_key(plan.candidates[0]): "no_grasp_at_goal"}
    # SDAR-M planned the second candidate: 2 to a buffer, and the order needs 4 more.
    ledger.step(plan, [(2, True)], None, why)
    for plan, moves in (
        (_plan(4, ((0, False), (1, False))), [(0, False), (1, False)]),
        (_plan(2, ((2, False), (3, False))), [(2, False), (3, False)]),
    ):
        ledger.plan(plan, first=False)
        ledger.step(plan, moves, None, {})
    ledger.plan(_plan(None, done=True), first=False)
    assert ledger.added == {"no_grasp_at_goal": 1}  # 5 actions, the order's 4 + 1


def test_a_buffer_the_order_asked_for_that_costs_later_is_the_buffer_pose():
    ledger = ActionLedger()
    plan = _plan(3, ((0, True), None))
    ledger.plan(plan, first=True)
    ledger.step(plan, [(0, True)], None, {})
    ledger.plan(_plan(3, ((1, True), None)), first=False)  # the buffer blocks 1: +1
    assert ledger.added == {"buffer_pose": 1}


def test_a_shorter_order_found_later_is_a_negative_order_search():
    ledger = ActionLedger()
    plan = _plan(5, ((0, False), None))
    ledger.plan(plan, first=True)
    ledger.step(plan, [(0, False)], None, {})
    ledger.plan(_plan(3, ((1, False), None)), first=False)
    assert ledger.added == {"order_search": -1}


def test_without_a_passed_reason_the_sessions_reason_stands():
    ledger = ActionLedger()
    plan = _plan(2, ((0, False), (1, False)))
    ledger.plan(plan, first=True)
    ledger.step(plan, [(1, True)], ADDED_MAKE_ROOM, {})
    ledger.plan(_plan(3, ((0, False), (1, False))), first=False)
    assert ledger.added == {"make_room": 2}


def test_without_an_order_a_step_the_motion_layer_added_counts_its_moves():
    ledger = ActionLedger()
    plan = _plan(None, ((0, False), (1, False)))
    ledger.plan(plan, first=True)
    ledger.step(plan, [(1, True)], "single_arm_fallback", {})
    ledger.plan(_plan(None, ((0, False), (1, False))), first=False)
    assert ledger.searched is None and ledger.added == {"single_arm_fallback": 1}
