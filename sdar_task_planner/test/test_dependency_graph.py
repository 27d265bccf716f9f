import itertools

import numpy as np
import pytest
from sdar_task_planner.dependency_graph import (
    DependencyGraph,
    build_dependency_graph,
    classify,
    minimum_feedback_vertex_set,
    strongly_connected_components,
)


def test_running_example_structure(running_example, limits):
    inst = running_example
    g = build_dependency_graph(inst.objects, inst.start, inst.goal, margin=limits.clearance)
    assert g.edges() == [(0, 1), (1, 2), (2, 3), (3, 0), (5, 4), (6, 5)]
    s = classify(g)
    assert s.independent == (7, 8)
    assert s.chains == ((4, 5, 6),)
    assert s.cycles == ((0, 1, 2, 3),)
    assert set(s.leaves) == {4, 7, 8}


def test_objects_at_goal_are_done(running_example, limits):
    inst = running_example
    current = dict(inst.start)
    current[7] = inst.goal[7]
    g = build_dependency_graph(inst.objects, current, inst.goal, margin=limits.clearance)
    assert g.done == {7}
    assert 7 not in g.nodes


def test_held_objects_block_nothing(running_example, limits):
    inst = running_example
    g = build_dependency_graph(
        inst.objects, inst.start, inst.goal, margin=limits.clearance, off_table=[4]
    )
    assert (5, 4) not in g.edges()
    assert 4 in g.nodes


def _graph(n, edges):
    succ = {v: frozenset(w for u, w in edges if u == v) for v in range(n)}
    return DependencyGraph(frozenset(range(n)), succ, frozenset())


def _is_acyclic_without(graph, removed):
    nodes = [v for v in graph.nodes if v not in removed]
    succ = {v: graph.successors[v] - set(removed) for v in nodes}
    return all(len(c) == 1 for c in strongly_connected_components(nodes, succ))


@pytest.mark.parametrize("seed", range(40))
def test_mfvs_is_minimum_against_brute_force(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 9))
    edges = [(u, v) for u in range(n) for v in range(n) if u != v and rng.random() < 0.3]
    g = _graph(n, edges)
    fvs, exact = minimum_feedback_vertex_set(g)
    assert exact
    assert _is_acyclic_without(g, fvs)
    for k in range(len(fvs)):
        for subset in itertools.combinations(range(n), k):
            assert not _is_acyclic_without(g, subset), (edges, fvs, subset)


def test_scc_of_two_cycles():
    g = _graph(5, [(0, 1), (1, 0), (2, 3), (3, 4), (4, 2)])
    comps = sorted(strongly_connected_components(g.nodes, g.successors))
    assert comps == [[0, 1], [2, 3, 4]]
