import numpy as np
import pytest
from sdar_task_planner.baseline import baseline_next_step
from sdar_task_planner.bounds import compute_bounds
from sdar_task_planner.dependency_graph import build_dependency_graph
from sdar_task_planner.feasibility import check_arrangement
from sdar_task_planner.generators import generate
from sdar_task_planner.sdar_t import TaskPlannerOptions
from sdar_task_planner.task_only import plan_task_only, realise_candidate


def _run_baseline(inst, limits, options):
    """Apply the baseline's first realisable candidate each step, symbolically."""
    current = dict(inst.start)
    rng = np.random.default_rng(0)
    actions = 0
    for _ in range(3 * len(inst.objects) + 5):
        plan = baseline_next_step(inst.objects, current, inst.goal, options)
        if plan.done:
            return actions, current
        for cand in plan.candidates:
            moves = realise_candidate(
                cand, objects=inst.objects, current=current, goal=inst.goal, limits=limits, rng=rng
            )
            if moves is not None:
                break
        assert moves is not None
        actions += len(moves)
        for m in moves:
            current[m.object_id] = m.to_pose
        check_arrangement(inst.objects, current, limits)
    raise AssertionError("the baseline did not finish")


@pytest.mark.parametrize(
    ("category", "n", "seed"), [(c, n, s) for c in "RSDM" for n in (6, 12) for s in (0, 1)]
)
def test_baseline_reaches_the_goal_with_the_single_arm_optimum(limits, category, n, seed):
    inst = generate(category, n, seed, limits)
    options = TaskPlannerOptions(margin=limits.clearance)
    actions, final = _run_baseline(inst, limits, options)
    assert final == inst.goal
    bounds = compute_bounds(
        build_dependency_graph(inst.objects, inst.start, inst.goal, margin=options.margin)
    )
    # Optimal single-arm plan: every object once, plus one buffer move per MFVS vertex.
    assert actions == bounds.single_arm_actions
    sdar = plan_task_only(inst, limits, options=options, rng=np.random.default_rng(seed))
    assert sdar.actions <= actions
