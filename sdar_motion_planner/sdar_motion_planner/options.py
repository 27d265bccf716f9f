"""SELECTBESTTASK: each arm's options for a candidate, and the pairs worth planning.

An option is one grasp and one target with its four key configurations (one batched
IK call per arm); pairs are ranked by estimated duration and kept when their key
configurations are collision-free, together or (as a fallback) one arm at a time.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import numpy.typing as npt
from sdar_task_planner.arrangement import Pose2
from sdar_task_planner.geometry import footprints_conflict
from sdar_task_planner.order_search import EXACT_UP_TO
from sdar_task_planner.sdar_t import ARMS, ArmAction, SubTask

from .arm_ik import arm_ik
from .buffer_choice import BufferChoice
from .grasps import blocked_directions
from .motion_types import ArmOption, Idle, PassReason, Stage

# Unfinished objects up to which an order's candidate whose buffers all break the order
# waits for the order's other candidates: where the order search runs A*, its orders are
# at or near the optimum and keeping their count is what the deferral buys (M20-dense
# 26 -> 25 actions); on 30-40 objects the orders are far from any bound and the extra
# candidates tried cost step time (scale per-step median 0.200 -> 0.257 s, back to back,
# for 262 -> 257 actions).
DEFER_UP_TO = EXACT_UP_TO

_WHY = {
    PassReason.NO_GRASP_AT_START: "has no grasp with finger room at its start",
    PassReason.NO_GRASP_AT_GOAL: "has no grasp free at its start that has finger room at its goal",
    PassReason.NO_BUFFER: "has no buffer with finger room for a grasp free at its start",
    PassReason.REACH: "unreachable (IK) with any grasp that has finger room",
}


class OptionSelection(BufferChoice):
    """Option generation and pair selection for one candidate sub-task."""

    _arm_failure: PassReason = PassReason.REACH  # why the last _arm_options found none

    def _arm_options(
        self,
        arm: str,
        oid: int,
        targets: list[Pose2],
        to_buffer: bool,
        current: Mapping[int, Pose2],
        seed: npt.NDArray[np.float64],
        neighbours_at_place: Mapping[int, Pose2],
    ) -> list[ArmOption]:
        """``arm``'s options for moving ``oid`` to one of ``targets``, cheapest first.

        A grasp counts when the fingers fit at the start (beside ``current``) and at the
        target (beside ``neighbours_at_place``) and IK reaches all four stages from
        ``seed`` (6,) [rad] on one branch per descent; the cost is the joint-time
        estimate [s] plus a penalty for tilted approaches. At most ``options_per_arm``.
        """
        spec = self.objects[oid]
        start = current[oid]
        neighbours = {j: p for j, p in current.items() if j != oid}
        bits, wanted = self._grasp_bits[oid], self._grasp_directions[oid]
        at_start = blocked_directions(
            self.cell, spec, start, objects=self.objects, neighbours=neighbours, wanted=wanted
        )
        grasps = [(g, b) for g, b in zip(self._grasps[oid], bits, strict=True) if not at_start & b]
        free = wanted & ~at_start
        at_targets = [
            blocked_directions(
                self.cell,
                spec,
                t,
                objects=self.objects,
                neighbours=neighbours_at_place,
                wanted=free,
            )
            for t in (targets if grasps else ())
        ]
        combos = [
            (g, t)
            for g, b in grasps
            for t, at_t in zip(targets, at_targets, strict=True)
            if not at_t & b
        ]
        if not combos:
            self._arm_failure = (
                PassReason.NO_GRASP_AT_START
                if not grasps
                else (PassReason.NO_BUFFER if to_buffer else PassReason.NO_GRASP_AT_GOAL)
            )
            return []
        lift = np.eye(4)
        lift[2, 3] = self.cell.approach_height
        poses = []
        for g, target in combos:
            pick, place = g.tcp_at(spec, start), g.tcp_at(spec, target)
            poses += [lift @ pick, pick, lift @ place, place]
        q, usable = arm_ik(self.cell, arm, np.array(poses), seed=seed)
        q = q.reshape(len(combos), 4, 8, 6)
        usable = usable.reshape(len(combos), 4, 8)
        out = []
        for k, (g, target) in enumerate(combos):
            chosen, ref, cost = [], seed, 0.0
            for stage in Stage:
                dist = np.where(
                    usable[k, stage],
                    np.max(np.abs(q[k, stage] - ref) / self.cell.limits.velocity, axis=1),
                    np.inf,
                )
                b = int(np.argmin(dist))
                if not np.isfinite(dist[b]) or (
                    stage in (Stage.PICK, Stage.PLACE) and dist[b] > 0.5
                ):
                    break  # a vertical descent must stay on one IK branch
                chosen.append(q[k, stage, b])
                cost += float(dist[b])
                ref = q[k, stage, b]
            if len(chosen) == 4:
                out.append(
                    ArmOption(
                        arm,
                        oid,
                        g,
                        start,
                        target,
                        to_buffer,
                        np.array(chosen),
                        cost + 0.3 * g.approach_angle,
                    )
                )
        out.sort(key=lambda o: o.cost)
        if not out:
            self._arm_failure = PassReason.REACH
        return out[: self.options.options_per_arm]

    def _select(
        self,
        candidate: SubTask,
        current: Mapping[int, Pose2],
        goal: Mapping[int, Pose2],
        q_start: npt.NDArray[np.float64],
        *,
        allow_sequential: bool = True,
    ) -> tuple[list[dict[str, ArmOption]], PassReason | None, str]:
        """Ranked collision-checked option pairs for one candidate, or why there are none.

        With ``allow_sequential`` a candidate without any synchronous pair may return
        pairs that are only feasible one arm at a time. Without it (the first pass, when
        the fallbacks follow) a candidate of the searched order none of whose buffer poses
        keeps the order's count is passed over (``buffer_pose``): the order's other
        candidates first, it comes back with any buffer in the second pass (on tables of
        up to :data:`DEFER_UP_TO` unfinished objects). Returns
        (pairs, None, "") or ([], reason, message).
        """
        lifted = set(candidate.object_ids)
        remaining = {i: p for i, p in current.items() if i not in lifted}
        unfinished = {
            j: goal[j]
            for j in goal
            if j in current and not current[j].close_to(goal[j], position_tol=1e-4, angle_tol=1e-4)
        }
        per_arm: dict[str, list[ArmOption | None]] = {}
        seeds = {"left": q_start[:6], "right": q_start[6:]}
        goal_targets = []
        order = sorted(ARMS, key=lambda a: candidate.arm(a).to_buffer)
        for arm in order:
            task = candidate.arm(arm)
            if task.action is not ArmAction.PICK_AND_PLACE or task.object_id is None:
                per_arm[arm] = [None]
                continue
            oid = task.object_id
            spare: list[Pose2] = []  # buffers drawn but not offered first
            if task.to_buffer:
                extra = tuple((self.objects[o], p) for o, p in goal_targets)
                found = self._buffer_targets(
                    candidate, oid, current, goal, remaining, unfinished, extra
                )
                if found is None:
                    return [], PassReason.NO_BUFFER, f"no free buffer for object {oid}"
                targets, keep = found
                if keep is not None:
                    defer = self.options.allow_fallbacks and not allow_sequential
                    if not keep and defer and len(unfinished) <= DEFER_UP_TO:
                        return (
                            [],
                            PassReason.BUFFER_POSE,
                            f"no buffer for object {oid} keeps the searched order's action count",
                        )
                    targets = keep or targets
                chosen = targets[: self.options.buffer_candidates]
                spare = [t for t in found[0] if not any(t is c for c in chosen)]
                targets = chosen
            else:
                targets = [goal[oid]]
                goal_targets.append((oid, goal[oid]))
            neighbours = dict(remaining)
            for o, p in goal_targets:
                if o != oid:
                    neighbours[o] = p
            opts = self._arm_options(
                arm, oid, targets, task.to_buffer, current, seeds[arm], neighbours
            )
            if (
                not opts
                and spare
                and self.spare_buffers
                and self._arm_failure is PassReason.NO_BUFFER
            ):
                # Every buffer offered takes the fingers' room of each grasp free at the
                # start: the rest of the draw, when nothing else plans (see plan_step).
                opts = self._arm_options(arm, oid, spare, True, current, seeds[arm], neighbours)
            if not opts:
                why = self._arm_failure
                return [], why, f"object {oid} {_WHY[why]} ({arm} arm)"
            per_arm[arm] = opts
        pairs = []
        for lo in per_arm["left"]:
            for ro in per_arm["right"]:
                if (
                    lo is not None
                    and ro is not None
                    and lo.to_buffer
                    and ro.to_buffer
                    and lo.to_pose.close_to(ro.to_pose, position_tol=0.08, angle_tol=10.0)
                ):
                    continue  # two buffers on the same spot
                pairs.append({k: v for k, v in (("left", lo), ("right", ro)) if v is not None})
        pairs.sort(key=lambda p: max((o.cost for o in p.values()), default=0.0))
        checked = []
        for p in pairs:
            idle = Idle.RETRACT if len(p) == 1 else Idle.STAY  # one object: the other arm retracts
            if self._key_configurations_free(p, current, q_start, idle=idle):
                checked.append(p)
                if len(checked) >= 3:
                    break
        if not checked and allow_sequential and self.options.allow_fallbacks and len(per_arm) == 2:
            # No synchronous pair: keep pairs whose arms are each free alone (sequential),
            # the second arm checked in the arrangement the first one leaves.
            for p in pairs:
                if len(p) == 2 and self._sequential_free(p, current, q_start):
                    checked.append(p)
                    if len(checked) >= 3:
                        break
        if not checked:
            return (
                [],
                PassReason.NO_SYNCHRONOUS_PAIR,
                "no collision-free pair of grasps (arm-arm or arm-object at pick/place)",
            )
        return checked, None, ""

    def _key_configurations_free(
        self,
        options: Mapping[str, ArmOption],
        current: Mapping[int, Pose2],
        q_start,
        *,
        idle: Idle = Idle.STAY,
    ) -> bool:
        """True when the key configurations are free at pick, in hand and released."""

        def at(stages: tuple[Stage, ...]):
            return (self._configs(options, s, q_start, idle=idle) for s in stages)

        if not self._all_free(
            at((Stage.ABOVE_PICK, Stage.PICK)), current, openings=self._grasp_openings(options)
        ):
            return False
        lifted = {o.object_id for o in options.values()}
        after_pick = {i: p for i, p in current.items() if i not in lifted}
        if not self._all_free(at(tuple(Stage)), after_pick, held=options):
            return False
        # Released: the fingers open to the grasp opening around the placed objects (the
        # 2F-85's linkage spreads wider than its pads, into taller neighbours).
        placed = dict(after_pick)
        placed.update({o.object_id: o.to_pose for o in options.values()})
        return self._all_free(
            at((Stage.PLACE, Stage.ABOVE_PLACE)), placed, openings=self._grasp_openings(options)
        )

    def _sequential_free(
        self, options: Mapping[str, ArmOption], current: Mapping[int, Pose2], q_start
    ) -> bool:
        """True when a pair without synchronous motion can go one arm after the other."""
        order = self._sequential_order(options, current)
        if order is None:
            return self._swap_order(options, current, q_start) is not None
        first, second = order
        if not self._key_configurations_free(
            {first: options[first]}, current, q_start, idle=Idle.RETRACT
        ):
            return False
        after = dict(current)
        after[options[first].object_id] = options[first].to_pose
        return self._key_configurations_free(
            {second: options[second]}, after, q_start, idle=Idle.RETRACT
        )

    def _sequential_order(
        self, options: Mapping[str, ArmOption], current: Mapping[int, Pose2]
    ) -> tuple[str, str] | None:
        """Arm order for sequential execution, or None when neither order works (a swap).

        An arm whose target overlaps the other arm's object must wait for it.
        """

        def blocks(first: str, second: str) -> bool:
            a, b = options[first], options[second]
            return footprints_conflict(
                self.objects[a.object_id],
                a.to_pose,
                self.objects[b.object_id],
                current[b.object_id],
                margin=self.cell.tabletop.clearance,
            )

        for order in (("left", "right"), ("right", "left")):
            if not blocks(*order):
                return order
        return None

    def _swap_order(
        self, options: Mapping[str, ArmOption], current: Mapping[int, Pose2], q_start
    ) -> tuple[str, str] | None:
        """Placing order of a swap held in both hands whose key configurations are free.

        Both arms pick and lift together; the first places while the second holds its
        object at retract, then the first waits at retract while the second places.
        """
        openings = self._grasp_openings(options)
        lifted = {o.object_id for o in options.values()}
        after_pick = {i: p for i, p in current.items() if i not in lifted}
        together = (self._configs(options, s, q_start) for s in (Stage.ABOVE_PICK, Stage.PICK))
        if not self._all_free(together, current, openings=openings):
            return None
        if not self._all_free(
            [self._configs(options, Stage.ABOVE_PICK, q_start)], after_pick, held=options
        ):
            return None
        for first, second in (("left", "right"), ("right", "left")):
            first_places = (
                self._arm_stages(options, {first: s, second: None})
                for s in (Stage.ABOVE_PLACE, Stage.PLACE)
            )
            if not self._all_free(first_places, after_pick, held=options):
                continue
            placed = dict(after_pick)
            placed[options[first].object_id] = options[first].to_pose
            second_places = (
                self._arm_stages(options, {first: None, second: s})
                for s in (Stage.ABOVE_PLACE, Stage.PLACE)
            )
            held = {second: options[second]}
            if not self._all_free(second_places, placed, held=held, openings=openings):
                continue
            return first, second
        return None
