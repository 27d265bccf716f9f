"""SDAR-T (paper Alg. 1): the candidate dual-arm sub-tasks for the next step.

Given the current and goal arrangements and the two arm states, SDAR-T returns a
best-first list of candidate sub-tasks — pairs ``(i, j)``, left arm on ``i`` and
right arm on ``j`` — plus the gripper actions and the NeedBuffer flag. The
motion planner (SDAR-M) picks the first candidate it can execute.

Peeling order (§IV-A.2): objects that can be placed now (independent objects and
chain leaves), then the terminal pair of a chain (leaf and the object waiting
for it: both land in the same step, because both are lifted before either is
placed), then cycles: a 2-cycle is a simultaneous swap; a longer cycle gives its
adjacent pairs, the second object going to a buffer. The object sent to a buffer
is taken from a minimum feedback vertex set of its component, so the number of
buffer placements never exceeds what an optimal single-arm plan needs.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

from .arrangement import ObjectSpec, Pose2
from .dependency_graph import (
    DependencyGraph,
    GraphStructure,
    buffer_choices,
    build_dependency_graph,
    classify,
)
from .grasp_constraints import GraspAnalysis, GraspRoom, analyse
from .order_following import OrderState, keeps_count, next_steps, plan_order
from .order_model import OrderModel, OrderMove, legal
from .order_search import ORDER_BUDGET
from .step_schedule import scheduled

ARMS = ("left", "right")


class Stage(enum.Enum):
    """Execution stage of an arm."""

    TO_START = 0
    TO_GOAL = 1


class Gripper(enum.Enum):
    """Gripper state."""

    OPEN = 0
    CLOSED = 1


class GripperAction(enum.Enum):
    """What a gripper does once its arm reaches its target."""

    NONE = 0
    OPEN = 1
    CLOSE = 2


class ArmAction(enum.Enum):
    """What one arm does in a sub-task."""

    PICK_AND_PLACE = 0
    IDLE = 1
    RETRACT = 2


class SubTaskKind(enum.Enum):
    """Where a candidate comes from in the peeling order."""

    SINGLE = 0
    INDEPENDENT = 1
    CHAIN = 2
    SWAP = 3
    CYCLE = 4
    PLACE = 5


@dataclass(frozen=True, slots=True)
class ArmState:
    """What SDAR-T remembers about one arm (paper §IV-A.3).

    Attributes:
        stage: heading to a start pose (to pick) or to a goal/buffer (to place).
        gripper: OPEN or CLOSED.
        object_id: held (TO_GOAL) or assigned object, None when free.
        grasp_angle: approach angle from vertical [rad] of the current grasp.
        grasp_yaw: finger-closing direction about table +z [rad].
        to_buffer: the held object goes to a buffer, not its goal.
    """

    stage: Stage = Stage.TO_START
    gripper: Gripper = Gripper.OPEN
    object_id: int | None = None
    grasp_angle: float = 0.0
    grasp_yaw: float = 0.0
    to_buffer: bool = False


@dataclass(frozen=True, slots=True)
class ArmTask:
    """One arm's part of a sub-task."""

    action: ArmAction
    object_id: int | None = None
    to_buffer: bool = False

    @staticmethod
    def idle() -> ArmTask:
        """An arm that stays put."""
        return ArmTask(ArmAction.IDLE)

    @staticmethod
    def retract() -> ArmTask:
        """An arm that goes to its retract configuration."""
        return ArmTask(ArmAction.RETRACT)

    @staticmethod
    def move(object_id: int, *, to_buffer: bool = False) -> ArmTask:
        """An arm that moves ``object_id`` to its goal or a buffer."""
        return ArmTask(ArmAction.PICK_AND_PLACE, object_id, to_buffer)


@dataclass(frozen=True, slots=True)
class SubTask:
    """A candidate pair: one :class:`ArmTask` per arm."""

    kind: SubTaskKind
    left: ArmTask
    right: ArmTask

    def arm(self, name: str) -> ArmTask:
        """The task of arm ``name`` ("left" or "right")."""
        return self.left if name == "left" else self.right

    @property
    def object_ids(self) -> tuple[int, ...]:
        """Ids moved by this sub-task."""
        return tuple(t.object_id for t in (self.left, self.right) if t.object_id is not None)

    @property
    def buffers(self) -> int:
        """How many objects go to a buffer."""
        return sum(t.to_buffer for t in (self.left, self.right) if t.object_id is not None)


@dataclass(frozen=True, slots=True)
class TaskPlan:
    """SDAR-T output for one step.

    ``grasp_analysis``: the step's grasp-room constraints (with a grasp-room model), for
    the motion planner's fallbacks and buffer choice.
    """

    candidates: tuple[SubTask, ...]
    left_gripper: GripperAction
    right_gripper: GripperAction
    need_buffer: bool
    graph: DependencyGraph | None = None
    structure: GraphStructure | None = None
    grasp_analysis: GraspAnalysis | None = None
    # With the order search: the searched order's actions from this table, how many
    # leading candidates keep that count (the steps that follow it), and the order.
    searched_actions: int | None = None
    keeping: int = 0
    order: OrderState | None = field(default=None, compare=False, repr=False)

    @property
    def done(self) -> bool:
        """True when nothing is left to do."""
        return not self.candidates and (self.graph is None or not self.graph.nodes)

    @property
    def stuck(self) -> bool:
        """True when objects still have to move but the fingers have room for none."""
        return not self.candidates and self.graph is not None and bool(self.graph.nodes)


@dataclass(frozen=True, slots=True)
class TaskPlannerOptions:
    """Options of SDAR-T.

    Attributes:
        max_candidates: candidates returned at most.
        margin: clearance [m] under which footprints conflict (dependency edges).
        position_tol: distance [m] under which an object counts as at its goal.
        angle_tol: angle [rad] under which an object counts as at its goal.
        mfvs_exact_limit: largest component [objects] for exact MFVS.
        grasp_room: the gripper model for grasp-room dependencies; None plans with
            footprints only.
        order_search: with ``grasp_room``, search the fewest-actions order in the
            grasp-room model (:mod:`.order_search`) and offer the steps that follow it
            before the peeling order's candidates.
        order_budget: nodes the order search expands at most per weighting.
    """

    max_candidates: int = 12
    margin: float = 0.005
    position_tol: float = 1e-3
    angle_tol: float = 1e-2
    mfvs_exact_limit: int = 20
    grasp_room: GraspRoom | None = field(default=None, compare=False, repr=False)
    order_search: bool = True
    order_budget: int = ORDER_BUDGET


def _centroid_x(oid: int, current: Mapping[int, Pose2], goal: Mapping[int, Pose2]) -> float:
    return 0.5 * (current[oid].x + goal[oid].x)


def assign_arms(
    kind: SubTaskKind,
    a: ArmTask,
    b: ArmTask,
    current: Mapping[int, Pose2],
    goal: Mapping[int, Pose2],
) -> list[SubTask]:
    """Both arm assignments, the one with the left arm on the left object first."""
    ax = _centroid_x(a.object_id, current, goal)  # type: ignore[arg-type]
    bx = _centroid_x(b.object_id, current, goal)  # type: ignore[arg-type]
    first, second = (a, b) if ax <= bx else (b, a)
    return [SubTask(kind, first, second), SubTask(kind, second, first)]


def _separation(i: int, j: int, current: Mapping[int, Pose2], goal: Mapping[int, Pose2]) -> float:
    """Smallest distance [m] between the two objects' start and goal points (arm interference)."""
    pts_i = (current[i], goal[i])
    pts_j = (current[j], goal[j])
    return min(math.hypot(p.x - q.x, p.y - q.y) for p in pts_i for q in pts_j)


def plan_next_step(
    objects: Mapping[int, ObjectSpec],
    current: Mapping[int, Pose2],
    goal: Mapping[int, Pose2],
    left: ArmState,
    right: ArmState,
    options: TaskPlannerOptions | None = None,
) -> TaskPlan:
    """Alg. 1: the task plan for the next step.

    Args:
        objects: id → object.
        current: id → current pose; an object held by an arm keeps its pick pose.
        goal: id → goal pose (same ids).
        left, right: the arm states.
        options: planner options.

    Raises:
        ValueError: inconsistent arm states or object ids.
    """
    options = options or TaskPlannerOptions()
    if set(current) != set(goal):
        raise ValueError(
            f"current and goal name different objects: "
            f"only in current {sorted(set(current) - set(goal))}, "
            f"only in goal {sorted(set(goal) - set(current))}"
        )
    held = [s.object_id for s in (left, right) if s.stage is Stage.TO_GOAL]
    for name, state in zip(ARMS, (left, right), strict=True):
        if state.object_id is not None and state.object_id not in goal:
            raise ValueError(f"{name} arm is assigned unknown object {state.object_id}")
        if state.stage is Stage.TO_GOAL and state.object_id is None:
            raise ValueError(f"{name} arm is TO_GOAL but holds no object")
    if left.object_id is not None and left.object_id == right.object_id:
        raise ValueError(f"both arms are assigned object {left.object_id}")

    busy = [s for s in (left, right) if s.object_id is not None]
    if busy and all(s.stage is Stage.TO_GOAL for s in busy):
        return _place_plan(left, right)
    if any(s.stage is Stage.TO_GOAL for s in (left, right)):
        raise ValueError(
            "one arm holds an object while the other is assigned one to pick: "
            "SDAR-T plans both arms in the same stage"
        )

    off_table = [h for h in held if h is not None]
    graph = dependency_graph(objects, current, goal, options, off_table=off_table)
    footprint = graph
    analysis = None
    if options.grasp_room is not None:
        analysis = analyse(
            options.grasp_room, objects, current, goal, done=graph.done, held=off_table
        )
        graph = with_grasp_room(graph, analysis)
    planning = dataclasses.replace(graph, successors=graph.all_successors())
    structure = classify(planning)
    candidates = _candidates(planning, structure, current, goal, options)
    order, keeping = None, 0
    if analysis is not None:
        candidates = _grasp_room_candidates(candidates, analysis, planning, current, goal, options)
        if options.order_search and not off_table:
            candidates, order, keeping = _ordered_candidates(
                objects, current, goal, footprint, options, candidates
            )
    need_buffer = any(c.buffers for c in candidates)
    grip = GripperAction.CLOSE if candidates else GripperAction.NONE
    return TaskPlan(
        candidates=tuple(candidates),
        left_gripper=grip,
        right_gripper=grip,
        need_buffer=need_buffer,
        graph=graph,
        structure=structure,
        grasp_analysis=analysis,
        searched_actions=None if order is None else len(order.moves),
        keeping=keeping,
        order=order,
    )


def dependency_graph(
    objects: Mapping[int, ObjectSpec],
    current: Mapping[int, Pose2],
    goal: Mapping[int, Pose2],
    options: TaskPlannerOptions,
    *,
    off_table: Iterable[int] = (),
) -> DependencyGraph:
    """The dependency graph with the planner's margin and at-goal tolerances."""
    return build_dependency_graph(
        objects,
        current,
        goal,
        margin=options.margin,
        position_tol=options.position_tol,
        angle_tol=options.angle_tol,
        off_table=off_table,
    )


def order_from_moves(
    objects: Mapping[int, ObjectSpec],
    current: Mapping[int, Pose2],
    goal: Mapping[int, Pose2],
    moves: list[OrderMove],
    options: TaskPlannerOptions,
) -> OrderState:
    """The searched order's state rebuilt from its moves (a task plan that came over ROS).

    The objects the order does not move are the finished ones, as SDAR-T saw them.

    Raises:
        ValueError: no grasp-room model, a move names an object not on the table, or the
            moves cannot be done one after the other from ``current`` in the model.
    """
    if options.grasp_room is None:
        raise ValueError("the order needs the grasp-room model (options.grasp_room)")
    unknown = sorted({m.object_id for m in moves} - set(goal))
    if unknown:
        raise ValueError(f"the order moves unknown object(s) {unknown}")
    moved = {m.object_id for m in moves}
    done = frozenset(goal) - moved
    graph = dependency_graph(objects, current, goal, options)
    model = OrderModel(
        options.grasp_room, objects, current, goal, done=done, footprint=graph.successors
    )
    if not legal(model, model.start, moves):
        raise ValueError(
            "the order's moves cannot be done one after the other from the current table "
            f"({len(moves)} moves: {[(m.object_id, m.to_buffer) for m in moves]})"
        )
    return OrderState(model, model.start, list(moves))


def with_grasp_room(graph: DependencyGraph, analysis: GraspAnalysis) -> DependencyGraph:
    """The graph with grasp-room edges, objects that must make room back among the nodes."""
    nodes = graph.nodes | analysis.make_room
    succ = {v: graph.successors.get(v, frozenset()) for v in nodes}
    grasp = {
        v: frozenset(w for w in ws if w in nodes and w != v)
        for v, ws in analysis.edges().items()
        if v in nodes
    }
    return DependencyGraph(
        nodes=nodes,
        successors=succ,
        done=graph.done - analysis.make_room,
        grasp_successors={v: ws for v, ws in grasp.items() if ws},
        make_room=analysis.make_room,
    )


def _grasp_room_candidates(
    candidates: list[SubTask],
    analysis: GraspAnalysis,
    graph: DependencyGraph,
    current: Mapping[int, Pose2],
    goal: Mapping[int, Pose2],
    options: TaskPlannerOptions,
) -> list[SubTask]:
    """Keep the candidates the fingers have room for; add make-room moves when none is left.

    Every picked object needs a free grasp now; a goal placement needs a goal grasp free
    of the objects left on the table and must not box in an unfinished object; an object
    making room goes to a buffer.
    """

    def fix(task: ArmTask, partner: ArmTask) -> ArmTask | None:
        if task.object_id is None:
            return task
        oid = task.object_id
        if not analysis.can_pick(oid):
            return None
        if oid in graph.make_room:
            return ArmTask.move(oid, to_buffer=True)
        lifted = () if partner.object_id is None else (partner.object_id,)
        if not task.to_buffer and not analysis.can_place(oid, lifted=lifted):
            return None
        return task

    out: list[SubTask] = []
    seen: set[tuple[tuple[int | None, bool], ...]] = set()

    def keep(sub: SubTask) -> None:
        ident = tuple((t.object_id, t.to_buffer) for t in (sub.left, sub.right))
        if ident not in seen and len(out) < options.max_candidates:
            seen.add(ident)
            out.append(sub)

    for sub in candidates:
        left, right = fix(sub.left, sub.right), fix(sub.right, sub.left)
        if left is not None and right is not None:
            keep(SubTask(sub.kind, left, right))
    if out:
        return out
    # Nothing the fingers fit: free a grasp. Objects making room first, then the
    # blockers of objects that cannot be picked, then those in the way of the one grasp
    # an object needs at both ends of its move, then any pickable object.
    movers: list[int] = sorted(graph.make_room)
    for waits in (analysis.pick_blocked, analysis.relay):
        for i in sorted(waits):
            movers += sorted(waits[i] - set(movers))
    movers += [v for v in sorted(graph.nodes) if v not in movers]
    for oid in movers:
        if oid not in graph.nodes or not analysis.can_pick(oid):
            continue
        to_goal = (
            oid not in graph.make_room and analysis.can_place(oid) and not graph.successors[oid]
        )
        for sub in single_candidates(ArmTask.move(oid, to_buffer=not to_goal), current, goal):
            keep(sub)
    return out


def _ordered_candidates(
    objects: Mapping[int, ObjectSpec],
    current: Mapping[int, Pose2],
    goal: Mapping[int, Pose2],
    footprint: DependencyGraph,
    options: TaskPlannerOptions,
    peeled: list[SubTask],
) -> tuple[list[SubTask], OrderState | None, int]:
    """The candidates with the steps that follow the searched fewest-actions order first.

    Ranking: the first step of the order's fewest-steps schedule (:mod:`.step_schedule`);
    the peeling order's candidates that cost no action beyond the order; the
    order's pairs that keep its count; its next move alone, only when there is no such
    pair (a step more, no action more); the order's pairs that cost actions; the rest
    of ``peeled``. Returns the candidates, the order (None: none found) and how many
    leading candidates keep its action count.
    """
    assert options.grasp_room is not None
    found = plan_order(
        options.grasp_room,
        objects,
        current,
        goal,
        done=footprint.done,
        footprint=footprint.successors,
        budget=options.order_budget,
    )
    if found is None:
        return peeled, None, 0
    model, loc, order, _ = found
    succ = footprint.successors
    keep: list[SubTask] = []
    change: list[SubTask] = []
    alone: list[SubTask] = []
    # A twelfth of the order budget (500 nodes by default) for each re-search, here as below.
    research_budget = options.order_budget // 12
    for a, b, keeps in next_steps(model, loc, order, research_budget=research_budget):
        if b is None:
            alone += _order_step(a, b, succ, current, goal)
        else:
            (keep if keeps else change).extend(_order_step(a, b, succ, current, goal))
    # The first of the fewest dual-arm steps that do the order's moves (they keep its
    # count by construction), before anything else.
    steps = scheduled(model, loc, order)
    first = _order_step(*steps[0], succ, current, goal) if steps else []

    # The peeling order's candidates that cost no action beyond the searched order come
    # first (the peeling order pairs the arms as the paper does: fewest steps); the rest
    # only after the order's own steps — a placement that breaks the order would be undone
    # by a make-room move (seen: two objects placed and sent back to buffers four times on
    # a packed table).
    free: list[SubTask] = []
    costly: list[SubTask] = []
    researched = 0
    for c in peeled:
        step = [(t.object_id, t.to_buffer) for t in (c.left, c.right) if t.object_id is not None]
        budget = research_budget if researched < 3 else 0  # three re-searches at most
        ok = keeps_count(model, loc, order, step)
        if not ok and budget:
            researched += 1
            ok = keeps_count(model, loc, order, step, budget=budget)
        (free if ok else costly).append(c)
    # The order's next move alone comes last among the steps that keep the count: SDAR-M
    # tries the pairs before it, synchronously and then one arm after the other (a
    # sequential pair costs no step; a single object does).
    keeping = _merge([*first, *free, *keep, *alone], [], options.max_candidates)
    out = _merge([*keeping, *change, *costly], [], options.max_candidates)
    return out, OrderState(model, loc, order), len(keeping)


def _order_step(
    a: OrderMove,
    b: OrderMove | None,
    succ: Mapping[int, Iterable[int]],
    current: Mapping[int, Pose2],
    goal: Mapping[int, Pose2],
) -> list[SubTask]:
    """The candidates of one step of the searched order: one move, a pair or a swap."""
    ta = ArmTask.move(a.object_id, to_buffer=a.to_buffer)
    if b is None:
        return single_candidates(ta, current, goal)
    tb = ArmTask.move(b.object_id, to_buffer=b.to_buffer)
    if a.swap_with is not None:
        kind = SubTaskKind.SWAP
    elif a.to_buffer or b.to_buffer:
        kind = SubTaskKind.CYCLE
    elif b.object_id in succ.get(a.object_id, ()) or a.object_id in succ.get(b.object_id, ()):
        kind = SubTaskKind.CHAIN
    else:
        kind = SubTaskKind.INDEPENDENT
    return assign_arms(kind, ta, tb, current, goal)


def _merge(first: list[SubTask], then: list[SubTask], limit: int) -> list[SubTask]:
    """``first`` then ``then``, each pairing of objects and destinations once, ``limit`` at most."""
    out: list[SubTask] = []
    seen: set[tuple[tuple[int | None, bool], ...]] = set()
    for sub in (*first, *then):
        ident = tuple((t.object_id, t.to_buffer) for t in (sub.left, sub.right))
        if ident not in seen and len(out) < limit:
            seen.add(ident)
            out.append(sub)
    return out


def single_candidates(
    task: ArmTask, current: Mapping[int, Pose2], goal: Mapping[int, Pose2]
) -> list[SubTask]:
    """One object alone, the other arm retracted: the arm on its side first."""
    subs = [
        SubTask(SubTaskKind.SINGLE, task, ArmTask.retract()),
        SubTask(SubTaskKind.SINGLE, ArmTask.retract(), task),
    ]
    return subs if _centroid_x(task.object_id, current, goal) <= 0.0 else subs[::-1]


def _place_plan(left: ArmState, right: ArmState) -> TaskPlan:
    """Both arms hold their objects: open both grippers, keep the assignments."""

    def task(state: ArmState) -> ArmTask:
        if state.object_id is None:
            return ArmTask.idle()
        return ArmTask.move(state.object_id, to_buffer=state.to_buffer)

    def grip(state: ArmState) -> GripperAction:
        return GripperAction.OPEN if state.object_id is not None else GripperAction.NONE

    sub = SubTask(SubTaskKind.PLACE, task(left), task(right))
    return TaskPlan((sub,), grip(left), grip(right), need_buffer=sub.buffers > 0)


def _candidates(
    graph: DependencyGraph,
    structure: GraphStructure,
    current: Mapping[int, Pose2],
    goal: Mapping[int, Pose2],
    options: TaskPlannerOptions,
) -> list[SubTask]:
    nodes = graph.nodes
    succ = graph.successors
    if not nodes:
        return []
    if len(nodes) == 1:
        (only,) = nodes
        return single_candidates(ArmTask.move(only, to_buffer=bool(succ[only])), current, goal)

    independent = set(structure.independent)
    leaves = list(structure.leaves)
    # (rank key, candidate); the mirrored arm assignment ranks after the preferred one.
    scored: list[tuple[tuple[float, ...], SubTask]] = []

    def add(kind: SubTaskKind, i: int, j: int) -> None:
        to_goal_i = not (succ[i] - {j})
        to_goal_j = not (succ[j] - {i})
        completions = int(to_goal_i) + int(to_goal_j)
        key = (-completions, 2 - completions, kind.value, -_separation(i, j, current, goal), i, j)
        a = ArmTask.move(i, to_buffer=not to_goal_i)
        b = ArmTask.move(j, to_buffer=not to_goal_j)
        preferred, mirrored = assign_arms(kind, a, b, current, goal)
        scored.append((key, preferred))
        scored.append(((*key[:-2], 1e9, i, j), mirrored))

    # 1-2. Objects that can be placed now: independent objects and chain leaves.
    for k, i in enumerate(leaves):
        for j in leaves[k + 1 :]:
            kind = (
                SubTaskKind.INDEPENDENT
                if i in independent and j in independent
                else SubTaskKind.CHAIN
            )
            add(kind, i, j)
    # Terminal pairs of chains: a leaf and an object that waits only for it.
    pred = graph.predecessors()
    for leaf in leaves:
        for p in sorted(pred[leaf]):
            if succ[p] == {leaf}:
                add(SubTaskKind.CHAIN, leaf, p)
    # 3. Cycles: 2-cycles swap; longer cycles give adjacent pairs, one object to a buffer.
    for cycle in structure.cycles:
        members = frozenset(cycle)
        if len(cycle) == 2 and succ[cycle[0]] <= members and succ[cycle[1]] <= members:
            add(SubTaskKind.SWAP, cycle[0], cycle[1])
            continue
        # a lands on its goal once b is lifted; b goes to a buffer. Only objects of
        # some minimum FVS are buffered, so buffers never exceed |MFVS|.
        choices = buffer_choices(members, succ, exact_limit=options.mfvs_exact_limit)
        for a in cycle:
            for b in sorted(succ[a] & members):
                if b in choices:
                    add(SubTaskKind.CYCLE, a, b)
    scored.sort(key=lambda item: item[0])
    seen: set[tuple[int | None, int | None]] = set()
    out: list[SubTask] = []
    for _, task in scored:
        ident = (task.left.object_id, task.right.object_id)
        if ident in seen:
            continue
        seen.add(ident)
        out.append(task)
        if len(out) >= options.max_candidates:
            break
    return out
