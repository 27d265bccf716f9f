"""A table's grasp-room references for ``sdar bench``: the fewest actions of one and two arms.

The single-arm optimum with grasp room (:func:`grasp_room_search`) is the action
reference of a plan on a packed table (the footprint-only ``n + |MFVS|`` understates it
there); the two-arm one bounds a plan's steps (a step moves at most two objects). Where
A* does not finish, what it proved at least (:func:`grasp_room_search`) still bounds the
optimum from below. A suite computes them once per table (:func:`cached_references`).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any, NamedTuple

# A* nodes for the single-arm reference up to 20 objects (R16-dense needs ~90 000, about
# 15 s; larger tables stay at 5 000: no budget here proves them).
REFERENCE_BUDGET = 100_000


def grasp_room_search(
    instance: Any, cell: Any, *, swaps: bool = False, budget: int | None = None
) -> tuple[int | None, int | None]:
    """A table's fewest actions with grasp room, and the fewest its A* proved necessary.

    One arm alone (``swaps``: two, 2-cycles swapped); ``budget``: A* nodes (default
    :data:`REFERENCE_BUDGET` up to 20 objects, 5 000 above). The first is None when not
    proven within the budget. See :func:`sdar_task_planner.order_search.single_arm_search`.
    """
    if budget is None:
        budget = REFERENCE_BUDGET if len(instance.objects) <= 20 else 5000
    from sdar_task_planner.grasp_constraints import GraspRoom
    from sdar_task_planner.order_search import single_arm_search
    from sdar_task_planner.sdar_t import TaskPlannerOptions, dependency_graph

    opts = TaskPlannerOptions(margin=cell.tabletop.clearance)
    graph = dependency_graph(instance.objects, instance.start, instance.goal, opts)
    return single_arm_search(
        GraspRoom(cell),
        instance.objects,
        instance.start,
        instance.goal,
        done=graph.done,
        footprint=graph.successors,
        budget=budget,
        swaps=swaps,
    )


class References(NamedTuple):
    """A table's grasp-room references (:func:`grasp_room_search`, one and two arms).

    Attributes:
        single_arm, dual_arm: the optima, None where A* did not prove one.
        single_arm_bound, dual_arm_bound: what A* proved at least (= the optimum where
            found; None when no order exists in the model).
    """

    single_arm: int | None
    dual_arm: int | None
    single_arm_bound: int | None
    dual_arm_bound: int | None


def cached_references(
    instance: Any, cell_file: str | Path, cell: Any, cache: Path | None
) -> References:
    """The single-arm and the dual-arm grasp-room references, computed once per table.

    A suite runs every method of a case on the same table, each in its own process; the
    references (up to a minute of A* on a 20-object table) are kept in ``cache`` under a
    digest of the instance and the cell file, so the case's later methods read them.
    Without ``cache``, or when the file is missing or unreadable, they are computed.
    """
    from sdar_task_planner.atomic_io import write_text_atomic
    from sdar_task_planner.instance_io import instance_to_dict

    path = None
    if cache is not None:
        digest = hashlib.sha256(
            json.dumps(instance_to_dict(instance), sort_keys=True).encode()
            + Path(cell_file).read_bytes()
        ).hexdigest()[:24]
        path = cache / f"{digest}.json"
        try:
            known = json.loads(path.read_text())
            return References(*(known[k] for k in References._fields))
        except (OSError, ValueError, KeyError, TypeError):
            pass
    single = grasp_room_search(instance, cell)
    dual = grasp_room_search(instance, cell, swaps=True)
    found = References(single[0], dual[0], single[1], dual[1])
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(path, json.dumps(found._asdict()))
    return found


def step_lower_bound_grasp_room(step_lower_bound: int, dual_arm_actions: int | None) -> int:
    """T_LB, or half the fewest dual-arm actions with grasp room where that is more.

    T_LB counts footprints only; on a packed table the fingers' room forces buffers it
    does not see, and no plan takes fewer steps than half its actions.
    """
    if dual_arm_actions is None:
        return step_lower_bound
    return max(step_lower_bound, -(-dual_arm_actions // 2))
