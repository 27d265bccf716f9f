"""SDAR-M's fallbacks: single-object steps when no candidate pair can be planned."""

from __future__ import annotations

from collections.abc import Mapping

from sdar_task_planner.arrangement import Pose2
from sdar_task_planner.geometry import footprints_conflict
from sdar_task_planner.sdar_t import ARMS, ArmTask, SubTask, SubTaskKind

from .options import OptionSelection


class Fallbacks(OptionSelection):
    """Extra candidates that move one object, the other arm retracted."""

    def _goal_reachable(
        self, oid: int, current: Mapping[int, Pose2], goal: Mapping[int, Pose2]
    ) -> bool:
        """True when some arm has a grasp (IK, collision-free key poses) at the goal."""
        placed = dict(current)
        placed[oid] = goal[oid]
        neighbours = {j: p for j, p in current.items() if j != oid}
        for k, arm in enumerate(ARMS):
            seed = self.cell.home_q[6 * k : 6 * k + 6]
            if self._arm_options(arm, oid, [goal[oid]], False, placed, seed, neighbours):
                return True
        return False

    def _single_arm_candidates(
        self, candidates: list[SubTask], current: Mapping[int, Pose2], goal: Mapping[int, Pose2]
    ) -> list[SubTask]:
        """Last resort: one object of the candidates alone, the other arm retracted.

        The object goes to its goal when that is free of every other object, else to a
        buffer. It costs a step but keeps the rearrangement going when no pair works.
        """
        out, seen = [], set()
        for candidate in candidates:
            for oid in candidate.object_ids:
                if oid in seen:
                    continue
                seen.add(oid)
                blocked = any(
                    footprints_conflict(
                        self.objects[oid],
                        goal[oid],
                        self.objects[j],
                        p,
                        margin=self.cell.tabletop.clearance,
                    )
                    for j, p in current.items()
                    if j != oid
                )
                task = ArmTask.move(oid, to_buffer=blocked)
                near_left = current[oid].x + goal[oid].x <= 0.0
                arms = [
                    SubTask(SubTaskKind.SINGLE, task, ArmTask.retract()),
                    SubTask(SubTaskKind.SINGLE, ArmTask.retract(), task),
                ]
                out += arms if near_left else arms[::-1]
                if not blocked and self._goal_reachable(oid, current, goal):
                    # Hand-over: when no arm can carry it all the way, the arm on its
                    # side puts it down half-way (a buffer near the midpoint) and a later
                    # step takes it on from there. Only towards a goal some arm can reach
                    # (else it would be relayed forever).
                    relay = ArmTask.move(oid, to_buffer=True)
                    start_left = current[oid].x <= 0.0
                    out.append(
                        SubTask(SubTaskKind.SINGLE, relay, ArmTask.retract())
                        if start_left
                        else SubTask(SubTaskKind.SINGLE, ArmTask.retract(), relay)
                    )
        return out
