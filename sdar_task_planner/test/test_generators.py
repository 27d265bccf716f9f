import pytest
from sdar_task_planner.dependency_graph import (
    build_dependency_graph,
    classify,
    strongly_connected_components,
)
from sdar_task_planner.feasibility import check_arrangement
from sdar_task_planner.generators import generate


@pytest.mark.parametrize("category", "RSDM")
@pytest.mark.parametrize("n", [6, 12, 40])
def test_generated_instances_are_feasible_and_structured(limits, category, n):
    inst = generate(category, n, 7, limits)
    assert len(inst.objects) == n
    check_arrangement(inst.objects, inst.start, limits, name="start")
    check_arrangement(inst.objects, inst.goal, limits, name="goal")
    g = build_dependency_graph(inst.objects, inst.start, inst.goal, margin=limits.clearance)
    comps = [c for c in strongly_connected_components(g.nodes, g.successors) if len(c) > 1]
    if category == "S":
        assert [len(c) for c in comps] == [n]
    elif category == "D":
        assert len(comps) == 2 and sum(map(len, comps)) == n
    elif category == "M":
        s = classify(g)
        assert s.independent and s.chains and s.cycles


def test_generation_is_reproducible(limits):
    assert generate("M", 12, 3, limits) == generate("M", 12, 3, limits)
    assert generate("M", 12, 3, limits) != generate("M", 12, 4, limits)


@pytest.mark.parametrize(
    ("category", "n", "message"),
    [
        ("X", 6, "unknown category"),
        ("D", 3, "at least 4"),
        ("R", 500, "cannot fit"),
    ],
)
def test_bad_generator_input(limits, category, n, message):
    with pytest.raises(ValueError, match=message):
        generate(category, n, 0, limits)
