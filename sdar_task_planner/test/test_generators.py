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


@pytest.mark.parametrize("category", list("RSDM"))
def test_dense_instances_leave_room_for_the_fingers(limits, category):
    from sdar_task_planner.generators import GeneratorOptions, _graspable

    options = GeneratorOptions()
    inst = generate(category, 40, 3, limits)
    for poses in (inst.start, inst.goal):
        for oid in inst.objects:
            assert _graspable(oid, dict(inst.objects), dict(poses), limits, options), oid


def test_a_boxed_in_object_is_not_graspable(limits):
    from sdar_task_planner.arrangement import ObjectSpec, Pose2, Shape
    from sdar_task_planner.generators import GeneratorOptions, _graspable

    box = (0.03, 0.03, 0.05)
    objects = {i: ObjectSpec(i, Shape.BOX, box) for i in range(5)}
    gap = 0.03 + 0.01  # neighbours 10 mm away on all four sides: no room for a pad
    poses = {
        0: Pose2(0.0, 0.0, 0.0),
        1: Pose2(gap, 0.0, 0.0),
        2: Pose2(-gap, 0.0, 0.0),
        3: Pose2(0.0, gap, 0.0),
        4: Pose2(0.0, -gap, 0.0),
    }
    assert not _graspable(0, objects, poses, limits, GeneratorOptions())
    del poses[3], poses[4]  # free along y: close the fingers along y
    assert _graspable(0, {i: objects[i] for i in poses}, poses, limits, GeneratorOptions())
