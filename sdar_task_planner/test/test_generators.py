from pathlib import Path

import pytest
from sdar_description.cell import load_cell
from sdar_task_planner.dependency_graph import (
    build_dependency_graph,
    classify,
    strongly_connected_components,
)
from sdar_task_planner.feasibility import InfeasibleError, check_arrangement
from sdar_task_planner.generators import GeneratorOptions, generate
from sdar_task_planner.grasp_constraints import GraspRoom, check_grasp_room

CELL = Path(__file__).resolve().parents[2] / "config" / "cell.yaml"
# The densest table the generator builds (the `dense` benchmark suite's setting).
DENSE = GeneratorOptions(density=1.0, packed=True, jitter=0.0)


@pytest.fixture(scope="module")
def room():
    return GraspRoom(load_cell(CELL))


def _boxed_in(room, objects, poses):
    """Objects every grasp of which a neighbour blocks (they need a neighbour moved first)."""
    return [i for i in poses if all(room.blockers(objects, i, poses[i], poses))]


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


def test_boxed_in_without_room_is_refused(limits):
    with pytest.raises(ValueError, match="grasp room"):
        generate("R", 6, 0, limits, GeneratorOptions(allow_boxed_in=False))


@pytest.mark.parametrize("category", "RSDM")
@pytest.mark.parametrize("options", [GeneratorOptions(), DENSE], ids=["spread", "dense"])
def test_generated_instances_pass_the_grasp_room_check(limits, room, category, options):
    inst = generate(category, 12, 1, limits, options, room=room)
    assert all(room.grasps(spec) for spec in inst.objects.values())
    check_grasp_room(room, inst.objects, inst.start, inst.goal)


def test_boxed_in_objects_occur_on_dense_tables(limits, room):
    boxed = 0
    for category in "RM":
        inst = generate(category, 12, 0, limits, DENSE, room=room)
        objects = dict(inst.objects)
        boxed += len(_boxed_in(room, objects, inst.start)) + len(
            _boxed_in(room, objects, inst.goal)
        )
    assert boxed > 0


def test_packed_tables_are_denser(limits):
    def spread(inst):
        xs = [p.x for p in inst.start.values()] + [p.x for p in inst.goal.values()]
        ys = [p.y for p in inst.start.values()] + [p.y for p in inst.goal.values()]
        return (max(xs) - min(xs)) * (max(ys) - min(ys))

    assert spread(generate("R", 8, 0, limits, DENSE)) < 0.5 * spread(generate("R", 8, 0, limits))


def test_a_draw_no_order_can_solve_is_redrawn(limits, room):
    # Boxes only, no jitter: seed 2's first draw boxes objects in at their goals.
    options = GeneratorOptions(density=1.0, packed=True, jitter=0.0, cylinder_fraction=0.0)
    symbolic = generate("R", 6, 2, limits, options)
    with pytest.raises(InfeasibleError, match="boxed in"):
        check_grasp_room(room, symbolic.objects, symbolic.start, symbolic.goal)
    inst = generate("R", 6, 2, limits, options, room=room)
    assert inst != symbolic
    check_grasp_room(room, inst.objects, inst.start, inst.goal)


def test_no_boxed_in_redraws_every_boxed_in_table(limits, room):
    options = GeneratorOptions(density=1.0, packed=True, allow_boxed_in=False)
    inst = generate("R", 6, 0, limits, options, room=room)
    objects = dict(inst.objects)
    assert not _boxed_in(room, objects, inst.start) and not _boxed_in(room, objects, inst.goal)


def test_the_dense_suite_lists_its_cases():
    evaluation = pytest.importorskip("sdar_motion_planner.evaluation")
    cli = pytest.importorskip("sdar_motion_planner.cli")
    cases = evaluation.suite_cases("dense")
    assert {c.category for c in cases} == {"R", "M"}
    assert min(c.n for c in cases) == 8 and max(c.n for c in cases) == 20
    assert all(c.dense and c.name.endswith("-dense") for c in cases)
    assert len({c.name for c in cases}) == len(cases)
    assert evaluation.generator_options(cases[0]) == DENSE
    assert cli.build_parser().parse_args(["bench", "--suite", "dense"]).suite == "dense"
