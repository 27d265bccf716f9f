"""Progress of the Rearrange loop: a stated measure, and the steps it refuses.

The measure of an arrangement (:class:`Measure`, compared lexicographically):

1. ``at_goal``: objects at their goals;
2. ``ready``: unfinished objects that could be placed at their goals now — goal
   footprint clear of the others and (with a grasp-room model) a goal grasp free
   that boxes in nobody.

:class:`ProgressMonitor` refuses a step that

- returns the table to an arrangement it has already had,
- moves an object from a buffer to another buffer while the measure is no higher
  than when the object was last put into a buffer, or
- moves an object from its goal to a buffer again while the measure is no higher
  than when it last left its goal (new buffer poses each time make no arrangement
  repeat: seen as three objects taking turns at their goals for 30 steps).

Before such a repeat the loop makes room instead (:func:`make_room_candidates`):
it moves the neighbour whose removal frees a grasp of the object, chosen from the
grasp-room analysis. ROS-free: the offline planner, the symbolic planner and the
Rearrange action all drive it the same way.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field

from .arrangement import ObjectSpec, Pose2
from .dependency_graph import build_dependency_graph
from .grasp_constraints import GraspRoom, analyse, least_blocked
from .sdar_t import ArmTask, SubTask, TaskPlannerOptions, single_candidates

_QUANTUM = 1e-4  # [m], [rad]: arrangements closer than this count as the same


@dataclass(frozen=True, slots=True, order=True)
class Measure:
    """How close the table is to the goal; larger is closer (see the module docstring)."""

    at_goal: int
    ready: int


@dataclass(frozen=True, slots=True)
class MoveRecord:
    """One pick-and-place of a step: object, where it goes, whether into a buffer."""

    object_id: int
    to_pose: Pose2
    to_buffer: bool
    from_pose: Pose2 | None = None


def measure(
    objects: Mapping[int, ObjectSpec],
    current: Mapping[int, Pose2],
    goal: Mapping[int, Pose2],
    options: TaskPlannerOptions,
) -> Measure:
    """The progress measure of ``current`` (every object on the table)."""
    graph = build_dependency_graph(
        objects,
        current,
        goal,
        margin=options.margin,
        position_tol=options.position_tol,
        angle_tol=options.angle_tol,
    )
    ready = [v for v in graph.nodes if not graph.successors[v]]
    if options.grasp_room is not None and ready:
        a = analyse(options.grasp_room, objects, current, goal, done=graph.done)
        ready = [v for v in ready if v not in a.make_room and a.can_place(v)]
    return Measure(len(graph.done), len(ready))


def _arrangement_key(poses: Mapping[int, Pose2]) -> tuple[tuple[int, int, int, int], ...]:
    return tuple(
        (i, round(p.x / _QUANTUM), round(p.y / _QUANTUM), round(p.theta / _QUANTUM))
        for i, p in sorted(poses.items())
    )


@dataclass
class ProgressMonitor:
    """Remembers arrangements and buffer placements of one Rearrange run.

    Args:
        start: the arrangement the run starts from.
        goal: the goal arrangement (without it, leaving a goal is not watched).
        position_tol, angle_tol: when an object counts as at its goal [m], [rad].
    """

    start: Mapping[int, Pose2]
    goal: Mapping[int, Pose2] | None = None
    position_tol: float = 1e-3
    angle_tol: float = 1e-2
    _seen: set[tuple[tuple[int, int, int, int], ...]] = field(default_factory=set)
    _buffered: dict[int, Measure] = field(default_factory=dict)
    _left_goal: dict[int, Measure] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._seen.add(_arrangement_key(self.start))

    def refusal(
        self,
        moves: Iterable[MoveRecord],
        after: Mapping[int, Pose2],
        measure_of: Callable[[Mapping[int, Pose2]], Measure],
    ) -> str | None:
        """Why the step ending in ``after`` is no progress, or None when it is.

        ``measure_of`` is called only for a buffer → buffer move.
        """
        if _arrangement_key(after) in self._seen:
            return "it returns the table to an arrangement it already had"
        for m in moves:
            if not m.to_buffer:
                continue
            left_goal = self._left_goal.get(m.object_id) if self._from_goal(m) else None
            for before, what, when in (
                (self._buffered.get(m.object_id), "from a buffer to a buffer", "was buffered"),
                (left_goal, "from its goal to a buffer again", "last left its goal"),
            ):
                if before is None:
                    continue
                now = measure_of(after)
                if not now > before:
                    return (
                        f"it moves object {m.object_id} {what} while the measure stays at "
                        f"{now} (it was {before} when the object {when})"
                    )
        return None

    def _from_goal(self, m: MoveRecord) -> bool:
        if self.goal is None or m.from_pose is None or m.object_id not in self.goal:
            return False
        return m.from_pose.close_to(
            self.goal[m.object_id], position_tol=self.position_tol, angle_tol=self.angle_tol
        )

    def record(
        self,
        moves: Iterable[MoveRecord],
        after: Mapping[int, Pose2],
        measure_of: Callable[[Mapping[int, Pose2]], Measure],
    ) -> None:
        """Remember an executed step, ``after`` it as the table was seen.

        An object found off its planned pose (EXECUTE) means the table never had the
        planned arrangement: putting the object where it was meant to go is no repeat.
        """
        self._seen.add(_arrangement_key(after))
        now = None
        for m in moves:
            if m.to_buffer:
                now = now or measure_of(after)
                self._buffered[m.object_id] = now
                if self._from_goal(m):
                    self._left_goal[m.object_id] = now
            else:
                self._buffered.pop(m.object_id, None)


def make_room_candidates(
    room: GraspRoom,
    objects: Mapping[int, ObjectSpec],
    current: Mapping[int, Pose2],
    goal: Mapping[int, Pose2],
    stuck: Iterable[int],
    options: TaskPlannerOptions,
    *,
    max_fallback: int = 3,
) -> list[SubTask]:
    """Single-arm moves of the neighbours whose removal frees a grasp of ``stuck`` objects.

    For each stuck object: the table blockers of its least-blocked goal grasp, then
    those of its least-blocked grasp where it lies; each neighbour goes to its goal when
    it may be placed there now, else to a buffer. When the model finds no blocker, the
    ``max_fallback`` objects nearest each stuck object's goal, and those nearest where
    it lies, are moved instead.
    """
    graph = build_dependency_graph(
        objects,
        current,
        goal,
        margin=options.margin,
        position_tol=options.position_tol,
        angle_tol=options.angle_tol,
    )
    a = analyse(room, objects, current, goal, done=graph.done)
    neighbours: list[int] = []
    stuck = list(stuck)
    for i in stuck:
        here = {j: p for j, p in current.items() if j != i}
        for pose in (goal[i], current[i]):
            best = least_blocked(room.blockers(objects, i, pose, here))
            for j in sorted(best or ()):
                if j not in neighbours:
                    neighbours.append(j)
    if not neighbours:
        # The model sees room, the motion planner found none (a link the model leaves
        # out, reach): the objects nearest the stuck ones' goals and where they lie,
        # within grasp reach.
        for i in stuck:
            for pose in (goal[i], current[i]):
                close = sorted(
                    ((current[j].x - pose.x) ** 2 + (current[j].y - pose.y) ** 2, j)
                    for j in current
                    if j != i
                    and (current[j].x - pose.x) ** 2 + (current[j].y - pose.y) ** 2
                    <= (room.reach(objects[i]) + objects[j].radius_xy) ** 2
                )
                neighbours += [j for _, j in close[:max_fallback] if j not in neighbours]
    out: list[SubTask] = []
    for j in neighbours:
        if not a.can_pick(j):
            continue
        to_goal = (
            j in graph.nodes and not graph.successors[j] and j not in a.make_room and a.can_place(j)
        )
        out += single_candidates(ArmTask.move(j, to_buffer=not to_goal), current, goal)
    return out
