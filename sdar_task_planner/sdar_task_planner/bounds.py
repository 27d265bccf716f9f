"""Lower bounds and the optimal single-arm reference reported with every plan."""

from __future__ import annotations

import math
from dataclasses import dataclass

from .dependency_graph import (
    DependencyGraph,
    minimum_feedback_vertex_set,
    strongly_connected_components,
)


@dataclass(frozen=True, slots=True)
class PlanBounds:
    """Bounds of one instance.

    Attributes:
        n_moved: objects not at their goal at the start.
        action_lower_bound: every such object needs one pick-and-place: ``n_moved``.
        large_components: s3, strongly connected components of size ≥ 3.
        step_lower_bound: T_LB = ceil((n_moved + s3) / 2).
        mfvs_size: size of a minimum feedback vertex set of the dependency graph.
        mfvs_exact: False when some component exceeded the exact search limit.
        single_arm_actions: optimal single-arm action count ``n_moved + |MFVS|``.
    """

    n_moved: int
    action_lower_bound: int
    large_components: int
    step_lower_bound: int
    mfvs_size: int
    mfvs_exact: bool
    single_arm_actions: int


def compute_bounds(graph: DependencyGraph, *, exact_limit: int = 20) -> PlanBounds:
    """Bounds of a dependency graph.

    Step lower bound. Every object not at its goal costs at least one action and
    a synchronous dual-arm step performs at most two, so ``T ≥ ceil(A / 2)``.
    Each strongly connected component ``C`` with ``|C| ≥ 3`` costs one action
    more: consider the first step lifting any vertex of ``C``. It lifts at most two,
    ``u`` and ``v``; everything else in ``C`` is still on the table. If both went
    straight to their goals, ``u``'s successors in ``C`` would all be in ``{v}``
    and ``v``'s in ``{u}``, so no path could leave ``{u, v}`` inside ``C`` — yet
    ``C`` is strongly connected with a third vertex. So one of them is placed off
    its goal (a buffer, or kept in hand for a later step, which costs a step slot
    the same way), adding one action. Components are disjoint, hence
    ``A ≥ n_moved + s3`` and ``T_LB = ceil((n_moved + s3) / 2)``. A 2-cycle needs no
    extra action: both objects are lifted together and placed crosswise.
    """
    n = len(graph.nodes)
    s3 = sum(
        1 for comp in strongly_connected_components(graph.nodes, graph.successors) if len(comp) >= 3
    )
    fvs, exact = minimum_feedback_vertex_set(graph, exact_limit=exact_limit)
    return PlanBounds(
        n_moved=n,
        action_lower_bound=n,
        large_components=s3,
        step_lower_bound=math.ceil((n + s3) / 2),
        mfvs_size=len(fvs),
        mfvs_exact=exact,
        single_arm_actions=n + len(fvs),
    )
