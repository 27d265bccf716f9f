"""The dependency graph of a rearrangement and its structure (paper §III-B, §IV-A.1).

Edge ``i → j``: the goal footprint of ``i`` overlaps the current footprint of
``j``, so ``j`` must leave before ``i`` can be placed. Objects at their goal are
*done* and take no part.

Grasp-room edges (``grasp_successors``, filled by SDAR-T from
:mod:`.grasp_constraints`) are kept apart: ``i → j`` there means the fingers
need ``j`` gone (or ``i`` placed first) — see :class:`.grasp_constraints.GraspAnalysis`.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from .arrangement import ObjectSpec, Pose2
from .geometry import footprints_conflict


@dataclass(frozen=True, slots=True)
class DependencyGraph:
    """Successor sets over the objects that still have to move.

    Attributes:
        nodes: objects that still have to move.
        successors: footprint edges.
        done: objects at their goals.
        grasp_successors: grasp-room edges (empty without a grasp-room model).
        make_room: objects at their goals that must leave to free a grasp (in ``nodes``).
    """

    nodes: frozenset[int]
    successors: Mapping[int, frozenset[int]]
    done: frozenset[int]
    grasp_successors: Mapping[int, frozenset[int]] = field(default_factory=dict)
    make_room: frozenset[int] = frozenset()

    def predecessors(self) -> dict[int, set[int]]:
        """Reverse adjacency."""
        pred: dict[int, set[int]] = {v: set() for v in self.nodes}
        for v, succ in self.successors.items():
            for w in succ:
                pred[w].add(v)
        return pred

    def edges(self) -> list[tuple[int, int]]:
        """Every footprint edge ``(i, j)`` sorted."""
        return sorted((v, w) for v, succ in self.successors.items() for w in succ)

    def grasp_edges(self) -> list[tuple[int, int]]:
        """Every grasp-room edge ``(i, j)`` sorted."""
        return sorted((v, w) for v, succ in self.grasp_successors.items() for w in succ)

    def all_successors(self) -> dict[int, frozenset[int]]:
        """Footprint and grasp-room edges together, over ``nodes``."""
        return {
            v: frozenset(self.successors.get(v, frozenset()))
            | (self.grasp_successors.get(v, frozenset()) & self.nodes)
            for v in self.nodes
        }


def at_goal(pose: Pose2, goal: Pose2, *, position_tol: float, angle_tol: float) -> bool:
    """True when an object's pose counts as being at its goal."""
    return pose.close_to(goal, position_tol=position_tol, angle_tol=angle_tol)


def build_dependency_graph(
    objects: Mapping[int, ObjectSpec],
    current: Mapping[int, Pose2],
    goal: Mapping[int, Pose2],
    *,
    margin: float,
    position_tol: float = 1e-3,
    angle_tol: float = 1e-2,
    off_table: Iterable[int] = (),
) -> DependencyGraph:
    """Build the dependency graph of ``current → goal``.

    Args:
        objects: id → object.
        current: id → current pose (for objects on the table).
        goal: id → goal pose.
        margin: clearance [m] under which two footprints conflict.
        position_tol, angle_tol: tolerance [m], [rad] for "already at its goal".
        off_table: ids held by an arm: they block nothing but still have to be placed.
    """
    held = set(off_table)
    done = frozenset(
        i
        for i in goal
        if i not in held
        and at_goal(current[i], goal[i], position_tol=position_tol, angle_tol=angle_tol)
    )
    nodes = [i for i in sorted(goal) if i not in done]
    blockers = [j for j in sorted(current) if j not in done and j not in held]
    successors: dict[int, set[int]] = {i: set() for i in nodes}
    if nodes and blockers:
        gxy = np.array([[goal[i].x, goal[i].y] for i in nodes])
        cxy = np.array([[current[j].x, current[j].y] for j in blockers])
        gr = np.array([objects[i].radius_xy for i in nodes])
        cr = np.array([objects[j].radius_xy for j in blockers])
        dist = np.linalg.norm(gxy[:, None, :] - cxy[None, :, :], axis=-1)
        near = dist < gr[:, None] + cr[None, :] + margin
        for a, b in zip(*np.nonzero(near), strict=True):
            i, j = nodes[a], blockers[b]
            if i != j and footprints_conflict(
                objects[i], goal[i], objects[j], current[j], margin=margin
            ):
                successors[i].add(j)
    return DependencyGraph(
        nodes=frozenset(nodes),
        successors={v: frozenset(s) for v, s in successors.items()},
        done=done,
    )


def strongly_connected_components(
    nodes: Iterable[int], successors: Mapping[int, Iterable[int]]
) -> list[list[int]]:
    """Tarjan's algorithm, iterative; components in reverse topological order."""
    index: dict[int, int] = {}
    low: dict[int, int] = {}
    on_stack: set[int] = set()
    stack: list[int] = []
    components: list[list[int]] = []
    counter = 0
    for root in sorted(nodes):
        if root in index:
            continue
        work = [(root, iter(sorted(successors.get(root, ()))))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            v, it = work[-1]
            advanced = False
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(successors.get(w, ())))))
                    advanced = True
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            if advanced:
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                component = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    component.append(w)
                    if w == v:
                        break
                components.append(sorted(component))
    return components


@dataclass(frozen=True, slots=True)
class GraphStructure:
    """The classification of paper §IV-A.1.

    Attributes:
        independent: objects with no dependency in either direction.
        leaves: objects with no outgoing edge (can be placed now), independent ones included.
        chains: acyclic dependent objects, one group per weakly connected part,
            each listed in removal order (free end first).
        cycles: strongly connected components of size ≥ 2, in edge order when
            the component is a simple cycle.
    """

    independent: tuple[int, ...]
    leaves: tuple[int, ...]
    chains: tuple[tuple[int, ...], ...]
    cycles: tuple[tuple[int, ...], ...]
    component_of: Mapping[int, int] = field(default_factory=dict)


def _cycle_order(component: list[int], successors: Mapping[int, frozenset[int]]) -> list[int]:
    members = set(component)
    start = component[0]
    order = [start]
    v = start
    while True:
        nxt = sorted(successors[v] & members)
        if len(nxt) != 1 or nxt[0] == start:
            break
        v = nxt[0]
        if v in order:
            break
        order.append(v)
    return order if len(order) == len(component) else component


def classify(graph: DependencyGraph) -> GraphStructure:
    """Split the graph into independent objects, chains and cycles."""
    succ = graph.successors
    pred = graph.predecessors()
    components = strongly_connected_components(graph.nodes, succ)
    component_of = {v: k for k, comp in enumerate(components) for v in comp}
    cyclic = {v for comp in components if len(comp) >= 2 for v in comp}
    cycles = tuple(tuple(_cycle_order(c, succ)) for c in components if len(c) >= 2)
    independent = tuple(sorted(v for v in graph.nodes if not succ[v] and not pred[v]))
    leaves = tuple(sorted(v for v in graph.nodes if not succ[v]))
    # Chains: weakly connected parts of the acyclic, dependent vertices, in removal order.
    acyclic = [v for v in graph.nodes if v not in cyclic and v not in independent]
    remaining = set(acyclic)
    chains = []
    topo = [v for comp in components for v in comp if v in remaining]  # reverse topological
    while remaining:
        seed = min(remaining)
        part, frontier = set(), [seed]
        while frontier:
            v = frontier.pop()
            if v in part or v not in remaining:
                continue
            part.add(v)
            frontier.extend(succ[v] | pred[v])
        remaining -= part
        chains.append(tuple(v for v in topo if v in part))
    chains.sort()
    return GraphStructure(
        independent=independent,
        leaves=leaves,
        chains=tuple(chains),
        cycles=cycles,
        component_of=component_of,
    )


def _find_short_cycle(nodes: set[int], succ: Mapping[int, frozenset[int]]) -> list[int] | None:
    """A shortest directed cycle in the subgraph induced by ``nodes`` (BFS from each vertex)."""
    best: list[int] | None = None
    for s in sorted(nodes):
        parent = {s: s}
        frontier = [s]
        found = None
        while frontier and found is None:
            nxt = []
            for v in frontier:
                for w in succ[v]:
                    if w not in nodes:
                        continue
                    if w == s:
                        found = v
                        break
                    if w not in parent:
                        parent[w] = v
                        nxt.append(w)
                if found is not None:
                    break
            frontier = nxt
            if best is not None and len(best) <= len(parent) and found is None:
                pass
        if found is not None:
            cycle = [found]
            while cycle[-1] != s:
                cycle.append(parent[cycle[-1]])
            if best is None or len(cycle) < len(best):
                best = cycle
                if len(best) == 2:
                    return best
    return best


def _reduce(nodes: set[int], succ: Mapping[int, frozenset[int]]) -> set[int]:
    """Drop vertices that lie on no cycle (in- or out-degree 0 within ``nodes``)."""
    nodes = set(nodes)
    changed = True
    while changed:
        changed = False
        for v in list(nodes):
            has_out = any(w in nodes for w in succ[v])
            has_in = any(v in succ[u] for u in nodes)
            if not has_out or not has_in:
                nodes.discard(v)
                changed = True
    return nodes


def _greedy_fvs(nodes: set[int], succ: Mapping[int, frozenset[int]]) -> set[int]:
    nodes = _reduce(nodes, succ)
    chosen: set[int] = set()
    while nodes:
        v = max(
            sorted(nodes),
            key=lambda u: sum(w in nodes for w in succ[u]) * sum(u in succ[x] for x in nodes),
        )
        chosen.add(v)
        nodes = _reduce(nodes - {v}, succ)
    return chosen


def _component_mfvs(nodes: frozenset[int], succ: Mapping[int, frozenset[int]]) -> set[int]:
    """Exact minimum FVS of the subgraph induced by ``nodes`` (branch and bound)."""
    best = [_greedy_fvs(set(nodes), succ)]

    def search(remaining: set[int], chosen: set[int]) -> None:
        remaining = _reduce(remaining, succ)
        if not remaining:
            if len(chosen) < len(best[0]):
                best[0] = set(chosen)
            return
        if len(chosen) + 1 >= len(best[0]):
            return
        cycle = _find_short_cycle(remaining, succ)
        if cycle is None:  # pragma: no cover - _reduce leaves only cyclic vertices
            best[0] = set(chosen)
            return
        for v in cycle:
            search(remaining - {v}, chosen | {v})

    search(set(nodes), set())
    return best[0]


def minimum_feedback_vertex_set(
    graph: DependencyGraph, *, exact_limit: int = 20
) -> tuple[frozenset[int], bool]:
    """A minimum feedback vertex set, per strongly connected component.

    Exact branch and bound (branch on the vertices of a shortest cycle; prune with
    the best set found so far) for components up to ``exact_limit`` vertices;
    greedy above that. Returns ``(set, exact)``.
    """
    succ = graph.successors
    result: set[int] = set()
    exact = True
    for comp in strongly_connected_components(graph.nodes, succ):
        if len(comp) < 2:
            continue
        if len(comp) > exact_limit:
            exact = False
            result |= _greedy_fvs(set(comp), succ)
        else:
            result |= _component_mfvs(frozenset(comp), succ)
    return frozenset(result), exact


def buffer_choices(
    component: frozenset[int], succ: Mapping[int, frozenset[int]], *, exact_limit: int = 20
) -> set[int]:
    """Vertices of a strongly connected component that belong to some minimum FVS.

    Sending one of these to a buffer keeps the number of buffer placements at
    the optimum. On a simple cycle that is every vertex.
    """
    if all(len(succ[v] & component) == 1 for v in component):
        return set(component)
    if len(component) > exact_limit:
        return _greedy_fvs(set(component), succ)
    size = len(_component_mfvs(component, succ))
    return {
        v
        for v in component
        if len(_component_mfvs(frozenset(_reduce(set(component - {v}), succ)), succ)) == size - 1
    }
