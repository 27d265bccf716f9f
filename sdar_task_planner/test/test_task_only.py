import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sdar_task_planner.dependency_graph import build_dependency_graph, classify
from sdar_task_planner.feasibility import check_arrangement
from sdar_task_planner.generators import generate
from sdar_task_planner.sdar_t import TaskPlannerOptions
from sdar_task_planner.task_only import plan_task_only


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(category=st.sampled_from("RSDM"), n=st.integers(6, 24), seed=st.integers(0, 10_000))
def test_symbolic_plan_properties(limits, category, n, seed):
    inst = generate(category, n, seed, limits)
    options = TaskPlannerOptions(margin=limits.clearance)
    res = plan_task_only(inst, limits, options=options, rng=np.random.default_rng(seed))
    assert res.success, res.message
    # Every object ends at its goal.
    for oid, pose in res.final.items():
        assert pose == inst.goal[oid]
    # No object is ever placed on an occupied footprint: every intermediate arrangement
    # is feasible.
    current = dict(inst.start)
    for step in res.steps:
        for move in step.moves:
            assert current[move.object_id] == move.from_pose
            current[move.object_id] = move.to_pose
        check_arrangement(inst.objects, current, limits, name=f"after step {step.index}")
    # Buffers only when a cycle forces them, and never more than an optimal single arm needs.
    graph = build_dependency_graph(inst.objects, inst.start, inst.goal, margin=limits.clearance)
    has_long_cycle = any(
        len(c) >= 3 or any(len(graph.successors[v] - set(c)) for v in c)
        for c in classify(graph).cycles
    )
    if not has_long_cycle:
        assert res.buffer_moves == 0
    assert res.actions <= res.bounds.single_arm_actions
    assert len(res.steps) >= res.bounds.step_lower_bound


def test_single_cycle_reaches_the_step_lower_bound(limits):
    for seed in range(5):
        inst = generate("S", 10, seed, limits)
        res = plan_task_only(inst, limits, options=TaskPlannerOptions(margin=limits.clearance))
        assert len(res.steps) == res.bounds.step_lower_bound
        assert res.buffer_moves == 1
