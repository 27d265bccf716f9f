"""Where SDAR-M puts an object down when it cannot go to its goal yet (buffers)."""

from __future__ import annotations

from collections.abc import Mapping

from sdar_task_planner.accounting import candidate_key
from sdar_task_planner.arrangement import ObjectSpec, Pose2
from sdar_task_planner.buffers import sample_buffers
from sdar_task_planner.geometry import footprints_conflict
from sdar_task_planner.grasp_constraints import buffer_interference
from sdar_task_planner.order_following import buffer_keeps_order
from sdar_task_planner.sdar_t import SubTask

from .grasps import blocked_directions, grasp_room
from .scene_state import PlannerState


class BufferChoice(PlannerState):
    """Buffer placement: near what, and which sampled buffers keep the goal graspable."""

    def _buffer_near(
        self, oid: int, current: Mapping[int, Pose2], goal: Mapping[int, Pose2]
    ) -> tuple[float, float]:
        """Where a buffer is sought: by the goal, or half-way for a hand-over.

        A buffered object whose goal is already free is being handed over (see
        :meth:`_single_arm_candidates`).
        """
        g, c = goal[oid], current[oid]
        free = not any(
            footprints_conflict(
                self.objects[oid], g, self.objects[j], p, margin=self.cell.tabletop.clearance
            )
            for j, p in current.items()
            if j != oid
        )
        return (0.5 * (g.x + c.x), 0.5 * (g.y + c.y)) if free else (g.x, g.y)

    def _regraspable(
        self,
        oid: int,
        targets: list[Pose2],
        remaining: Mapping[int, Pose2],
        extra: tuple[tuple[ObjectSpec, Pose2], ...],
        goal: Mapping[int, Pose2],
    ) -> list[Pose2]:
        """Buffers first from which the object can be picked with a grasp its goal leaves free.

        A grasp keeps its place on the object from pick to place, so an object whose
        free grasps at a buffer are all blocked at its goal (by the objects at their
        goals) could only go from buffer to buffer. Buffers where some grasp that is
        free at the goal is also free are kept; when there is none, all are. Those in
        fewest other objects' grasp room come first, nearest first among equals (the task
        planner's order search counts on a buffer being out of everybody's way); all of
        them, sorted.
        """
        spec = self.objects[oid]
        at_goals = {j: p for j, p in goal.items() if j != oid}
        bits = self._grasp_directions[oid]
        blocked = blocked_directions(
            self.cell, spec, goal[oid], objects=self.objects, neighbours=at_goals, wanted=bits
        )
        for_goal = bits & ~blocked
        objects = dict(self.objects)
        neighbours = dict(remaining)
        for k, (other, pose) in enumerate(extra):
            objects[-2 - k] = other
            neighbours[-2 - k] = pose
        neighbours.pop(oid, None)

        def regraspable(pose: Pose2) -> bool:
            return bool(
                for_goal
                & ~blocked_directions(
                    self.cell, spec, pose, objects=objects, neighbours=neighbours, wanted=for_goal
                )
            )

        good = [t for t in targets if regraspable(t)] if for_goal else []
        good = good or list(targets)
        table = {**remaining, **{other.id: pose for other, pose in extra}}
        table.pop(oid, None)
        done = [
            j for j, p in table.items() if p.close_to(goal[j], position_tol=1e-4, angle_tol=1e-4)
        ]
        room = grasp_room(self.cell)
        good.sort(
            key=lambda p: buffer_interference(
                room, self.objects, oid, p, table=table, goal=goal, done=done
            )
        )
        return good

    def _buffer_targets(
        self,
        candidate: SubTask,
        oid: int,
        current: Mapping[int, Pose2],
        goal: Mapping[int, Pose2],
        remaining: Mapping[int, Pose2],
        unfinished: Mapping[int, Pose2],
        extra: tuple[tuple[ObjectSpec, Pose2], ...],
    ) -> tuple[list[Pose2], list[Pose2] | None] | None:
        """Buffer poses for ``oid`` in ``candidate``, best first, and those that keep the order.

        Sampled (``3 * buffer_candidates``, nearest first), sorted by :meth:`_regraspable`,
        and checked against the searched order (:meth:`_keeping_order`; None when the
        candidate does not follow it). When none of them keeps the order's count, a wider
        draw (:data:`WIDER_DRAW` times ``buffer_candidates``, the nearest of another 400
        positions) is checked for poses that do. Once per step for a candidate's objects:
        the candidate with the arms the other way round, and the second pass over a
        candidate, take the same poses. None when no buffer is free. In a failed step's
        second try (:attr:`spare_buffers`) a wider draw follows the nearest.
        """
        key = (candidate_key(candidate), oid)
        if key in self.buffers:
            return self.buffers[key]
        near = self._buffer_near(oid, current, goal)

        def draw(count: int) -> list[Pose2]:
            return sample_buffers(
                self.objects[oid],
                objects=self.objects,
                occupied=remaining,
                avoid_goals={j: p for j, p in unfinished.items() if j != oid},
                limits=self.cell.tabletop,
                near=near,
                rng=self.rng,
                count=count,
                extra_occupied=extra,
                goal_margin=self._finger_room,
            )

        n = self.options.buffer_candidates
        targets = draw(3 * n)
        found = None
        if targets:
            targets = self._regraspable(oid, targets, remaining, extra, goal)
            if self.spare_buffers:  # a failed step's second try: a wider draw behind
                targets += self._regraspable(oid, draw(WIDER_DRAW * n), remaining, extra, goal)
            keep = self._keeping_order(candidate, oid, targets)
            if keep == []:
                wider = self._regraspable(oid, draw(WIDER_DRAW * n), remaining, extra, goal)
                keep = self._keeping_order(candidate, oid, wider)
            found = (targets, keep)
        self.buffers[key] = found
        return found

    def _keeping_order(
        self, candidate: SubTask, oid: int, targets: list[Pose2]
    ) -> list[Pose2] | None:
        """The ``targets`` with which the step keeps the searched order's action count.

        The order (SDAR-T's, see :attr:`order`) counts on a buffer in free space; a pose
        that takes the last free grasp of an object the order moves later, or boxes the
        buffered object in, costs actions (``buffer_pose`` in the metrics). At most
        ``buffer_candidates``; None when the candidate does not follow the order.
        (Before the progress rules, buffers sampled far out kept the count in the model,
        which knows no reach, and on M30-s0 two objects went goal → buffer → goal for 48
        steps. The wider draw of :meth:`_buffer_targets` takes the nearest of its
        positions; sdar bench on 2026-12-24: scale 261 -> 240 actions, M30-s0 38 -> 37.)
        """
        if self.order is None or candidate_key(candidate) not in self.keeping:
            return None
        step = [
            (t.object_id, t.to_buffer)
            for t in (candidate.left, candidate.right)
            if t.object_id is not None
        ]
        room = grasp_room(self.cell)
        keep: list[Pose2] = []
        for p in targets:  # best first: the first ``buffer_candidates`` that keep it
            if buffer_keeps_order(room, self.objects, self.order, step, oid, p):
                keep.append(p)
                if len(keep) == self.options.buffer_candidates:
                    break
        return keep


# How many more buffer poses (times ``buffer_candidates``) are drawn when none of the
# nearest keeps the searched order's count (:meth:`BufferChoice._buffer_targets`). The
# check is the order's rest with the buffer in the model, about 2 ms a pose.
WIDER_DRAW = 9
