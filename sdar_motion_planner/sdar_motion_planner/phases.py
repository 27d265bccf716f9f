"""SDAR-M's motion: a chosen pair of options planned leg by leg, checked and timed.

Synchronous steps are six phases — transit, descend, (close) lift, transfer, descend,
(open) retreat — each a 12-DoF path (straight in the TCP for the vertical legs, else
OMPL) timed with Ruckig and replayed against the collision scene. ARMUNTANGLE passes
both arms through their retract configuration first; sequential steps let one arm act
while the other waits at retract, and a swap is picked together and placed in turn.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import cached_property

import numpy as np
import numpy.typing as npt
from sdar_task_planner.arrangement import Pose2
from sdar_task_planner.sdar_t import ARMS

from .arm_ik import arm_ik
from .motion_types import ArmOption, GripperEvent, Idle, Mode, Stage, StepResult, StepStatus
from .options import OptionSelection
from .path_planning import densify, plan_path, polyline_free
from .timing import (
    JointLimits,
    SegmentTimer,
    TimedTrajectory,
    concatenate,
    distinct_waypoints,
    hold,
    standing,
    via_velocities,
)

# Below this joint speed [rad/s] a waypoint whose flowing curve collides is passed at rest.
MIN_VIA_SPEED = 0.05


class _StepBuilder:
    """A step's trajectory and gripper events, built leg by leg.

    Every leg's path is collision-checked against the planner's scene as it stands when
    the leg is added. Legs between two gripper actions are timed as one motion that
    flows through their waypoints (:meth:`PhasePlanning._timed_checked`): the arms stop
    where a gripper acts, at the step's end, and at waypoints where stopping is quicker
    or the flowing curve would collide.
    """

    def __init__(self, planner: PhasePlanning, q: np.ndarray):
        self.planner, self.q = planner, q
        self.events: list[GripperEvent] = []
        self.parts: list[TimedTrajectory] = []
        self._pending: list[np.ndarray] = [q]  # waypoints of legs not yet timed
        self.fingers = dict(planner.openings)  # each gripper's opening [m] as the step goes

    def leg(self, target: np.ndarray, *, direct: bool) -> bool:
        """Move to ``target`` (straight only when ``direct``, else OMPL); False if blocked."""
        path = self.planner._path(self.q, target, direct_only=direct)
        if path is None:
            return False
        self._pending.extend(path[1:])
        self.q = target
        return True

    def _time_pending(self) -> bool:
        """Time the legs since the last stop in the scene they were planned in."""
        if len(self._pending) > 1:
            timed = self.planner._timed_checked(np.asarray(self._pending))
            if timed is None:
                return False
            self.parts.append(timed)
        self._pending = [self.q]
        return True

    def gripper(self, action: str, options: Mapping[str, ArmOption]) -> bool:
        """Stop, then close on (or open around) each option's object.

        False if the motion up to here cannot be timed collision-free.
        """
        if not self._time_pending():
            return False
        t = sum(p.duration for p in self.parts)
        travel = 0.0
        gripper = self.planner.cell.gripper
        for arm, opt in options.items():
            width = opt.grasp.width if action == "close" else opt.grasp.opening
            self.events.append(GripperEvent(t, arm, action, opt.object_id, width))
            travel = max(travel, gripper.travel_time(self.fingers[arm], width))
            self.fingers[arm] = width
        opts = self.planner.options
        self.parts.append(hold(self.q, travel + opts.gripper_settle, opts.dt))
        return True

    def result(self) -> tuple[TimedTrajectory, list[GripperEvent]] | None:
        """The step's trajectory (ending at rest) and events; None if it cannot be timed."""
        if not self._time_pending():
            return None
        return concatenate(self.parts), self.events


class PhasePlanning(OptionSelection):
    """Motion for a pair of options: synchronous, untangled or sequential."""

    def _plan_motion(
        self,
        options: dict[str, ArmOption],
        current: Mapping[int, Pose2],
        q_start: npt.NDArray[np.float64],
        modes: tuple[Mode, ...],
    ) -> StepResult | None:
        """The first of ``modes`` that plans ``options``, as a step result (None: none)."""
        idle = Idle.RETRACT if len(options) == 1 else Idle.STAY  # one object: other arm retracts
        for mode in modes:
            if mode is Mode.SEQUENTIAL:
                plan = self._sequential(options, current, q_start) if len(options) == 2 else None
            else:
                untangle = mode is Mode.UNTANGLED
                plan = self._phases(options, current, q_start, untangle=untangle, idle=idle)
            if plan is not None:
                traj, events = plan
                return StepResult(
                    StepStatus.SUCCESS,
                    "",
                    mode=mode,
                    options=options,
                    trajectory=traj,
                    gripper_events=events,
                )
        return None

    def _timed_checked(self, path: np.ndarray) -> TimedTrajectory | None:
        """Ruckig timing of a path, None unless every replayed state is collision-free.

        The motion flows through the path's waypoints (:func:`via_velocities`) where the
        timed curve stays collision-free and inside the joint limits. Where a segment's
        curve does not, the speeds at its ends are halved until it does, down to rest:
        at rest at both ends a segment is the straight line the path was checked on.
        """
        path = distinct_waypoints(path)
        if len(path) < 2:  # no motion: stand where it is
            return None if self.scene.in_collision(path[0]) else standing(path[0])
        limits = self._limits
        v = via_velocities(path, limits) if self.options.blend else np.zeros_like(path)
        timer = SegmentTimer(limits, self.options.dt)
        qmin, qmax = self._position_limits
        segments: list[TimedTrajectory] = [None] * (len(path) - 1)  # type: ignore[list-item]
        todo = range(len(path) - 1)
        while True:
            states, owner = [], []
            for k in todo:
                seg = segments[k] = timer.segment(path[k], v[k], path[k + 1], v[k + 1])
                dense = densify(seg.q)
                states.append(dense)
                owner.append(np.full(len(dense), k))
            states_all, owner_all = np.concatenate(states), np.concatenate(owner)
            outside = np.any((states_all < qmin) | (states_all > qmax), axis=1)
            hits = outside | self.scene.in_collision_batch(states_all)
            bad = sorted(set(owner_all[hits].tolist()))
            if not bad:
                return concatenate(segments)
            ends = sorted({e for k in bad for e in (k, k + 1)})
            if not v[ends].any():
                return None  # a segment at rest on the checked line itself collides
            for e in ends:
                v[e] = 0.0 if np.abs(v[e]).max() < MIN_VIA_SPEED else 0.5 * v[e]
            todo = sorted({k for e in ends for k in (e - 1, e) if 0 <= k < len(path) - 1})

    @cached_property
    def _limits(self) -> JointLimits:
        """Both arms' velocity, acceleration and jerk limits (12,) for Ruckig."""
        return JointLimits.of_arms(self.cell.limits, 2)

    @cached_property
    def _position_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Both arms' joint position limits (12,) [rad], lower and upper."""
        lim = self.cell.limits
        return np.tile(lim.position_min, 2), np.tile(lim.position_max, 2)

    def _path(
        self, qa: np.ndarray, qb: np.ndarray, *, direct_only: bool = False
    ) -> np.ndarray | None:
        """Waypoints (K, 12) from qa to qb: straight in the TCP, else OMPL; None: blocked."""
        if direct_only:
            path = self._straight_tcp_path(qa, qb)
            if polyline_free(self.scene, path, self.options.path.resolution):
                return path
            return None
        return plan_path(
            self.scene,
            qa,
            qb,
            lower=self.lower,
            upper=self.upper,
            options=self.options.path,
            seed=int(self.path_rng.integers(1, 2**31 - 1)),
        )

    def _straight_tcp_path(self, qa: np.ndarray, qb: np.ndarray, depth: int = 0) -> np.ndarray:
        """Joint waypoints (K, 12) from qa to qb whose TCPs follow straight lines.

        A straight joint-space segment bends the TCP's path (by up to 5 mm over an 8 cm
        descent), more than the fingers' room beside an object allows; the segment is
        halved at an IK solution on the straight TCP line until each piece's midpoint
        strays less than ``straight_tolerance`` from it.
        """
        mid_q = 0.5 * (qa + qb)
        out = mid_q.copy()
        bent = False
        for k, arm in enumerate(ARMS):
            sl = slice(6 * k, 6 * k + 6)
            if np.max(np.abs(qb[sl] - qa[sl])) < 1e-9:
                continue
            ta, tb = self.scene.tcp_pose(qa, arm), self.scene.tcp_pose(qb, arm)
            line = 0.5 * (ta[:3, 3] + tb[:3, 3])
            if np.linalg.norm(self.scene.tcp_pose(mid_q, arm)[:3, 3] - line) <= (
                self.options.straight_tolerance
            ):
                continue
            target = tb.copy()
            target[:3, 3] = line
            # The grasps' vertical legs keep the TCP's orientation: interpolate it only when
            # both ends agree (else the plain midpoint stays).
            if np.abs(ta[:3, :3] - tb[:3, :3]).max() > 1e-6:
                continue
            q, usable = arm_ik(self.cell, arm, target[None], seed=mid_q[sl])
            if not usable[0].any():
                continue
            dist = np.where(usable[0], np.max(np.abs(q[0] - mid_q[sl]), axis=1), np.inf)
            b = int(np.argmin(dist))
            if dist[b] > 0.2:  # another IK branch: keep the joint-space midpoint
                continue
            out[sl] = q[0, b]
            bent = True
        if not bent or depth >= 3:
            return np.stack([qa, qb])
        first = self._straight_tcp_path(qa, out, depth + 1)
        second = self._straight_tcp_path(out, qb, depth + 1)
        return np.concatenate([first, second[1:]])

    def _phases(
        self,
        options: Mapping[str, ArmOption],
        current: Mapping[int, Pose2],
        q_start: np.ndarray,
        *,
        untangle: bool,
        idle: Idle = Idle.STAY,
    ) -> tuple[TimedTrajectory, list[GripperEvent]] | None:
        """The six synchronous phases (optionally preceded by ARMUNTANGLE)."""
        steps = _StepBuilder(self, q_start)
        transit = self._grasp_openings(options)
        lifted = {o.object_id for o in options.values()}
        after_pick = {i: p for i, p in current.items() if i not in lifted}
        placed = dict(after_pick)
        placed.update({o.object_id: o.to_pose for o in options.values()})

        def leg(target_stage: Stage, *, direct: bool) -> bool:
            target = self._configs(options, target_stage, q_start, idle=idle)
            return steps.leg(target, direct=direct)

        above_pick = self._configs(options, Stage.ABOVE_PICK, q_start, idle=idle)
        if not self._transit_pre_shaped(steps, options, current, above_pick, untangle=untangle):
            return None
        if not leg(Stage.PICK, direct=True):
            return None
        if not steps.gripper("close", options):
            return None
        self._scene_state(after_pick, held=options, openings=transit)
        if not (
            leg(Stage.ABOVE_PICK, direct=True)
            and leg(Stage.ABOVE_PLACE, direct=False)
            and leg(Stage.PLACE, direct=True)
        ):
            return None
        if not steps.gripper("open", options):
            return None
        self._scene_state(placed, openings=transit)
        if not leg(Stage.ABOVE_PLACE, direct=True):
            return None
        return steps.result()

    def _transit_pre_shaped(
        self,
        steps: _StepBuilder,
        options: Mapping[str, ArmOption],
        on_table: Mapping[int, Pose2],
        target: np.ndarray,
        *,
        untangle: bool = False,
    ) -> bool:
        """Transit to ``target`` (via retract when ``untangle``), the grippers pre-shaped.

        Each acting gripper opens to its grasp opening: as the step starts when that is
        free for every mix of old and new openings (the grippers do not move in step, and
        the plan checker tries each event in turn), else on arrival, both arms at rest.
        """
        old, new = dict(self.openings), self._grasp_openings(options)
        early = self._openings_free(steps.q, on_table, old, new)
        if early:
            steps.events += [
                GripperEvent(0.0, a, "open", o.object_id, o.grasp.opening)
                for a, o in options.items()
            ]
            steps.fingers.update(new)
        self._scene_state(on_table, openings=new if early else old)
        if untangle and not steps.leg(self.cell.retract_q, direct=False):
            return False
        if not steps.leg(target, direct=False):
            return False
        if not early:
            if not self._openings_free(steps.q, on_table, old, new):
                return False
            if not steps.gripper("open", options):
                return False
            self._scene_state(on_table, openings=new)
        return True

    def _sequential(
        self, options: dict[str, ArmOption], current: Mapping[int, Pose2], q_start: np.ndarray
    ) -> tuple[TimedTrajectory, list[GripperEvent]] | None:
        """One arm acts while the other waits at retract, then the other (Alg. 2 l. 17-20).

        A swap (each target under the other arm's object) cannot go one arm after the
        other; it is picked by both arms together and placed one arm at a time instead.
        """
        order = self._sequential_order(options, current)
        if order is None:
            order = self._swap_order(options, current, q_start)
            return None if order is None else self._swap_in_hand(options, current, q_start, order)
        saved_openings = dict(self.openings)
        try:
            return self._sequential_halves(options, current, q_start, order)
        finally:
            self.openings = saved_openings  # plan_step records the openings on success

    def _swap_in_hand(
        self,
        options: Mapping[str, ArmOption],
        current: Mapping[int, Pose2],
        q_start: np.ndarray,
        order: tuple[str, str],
    ) -> tuple[TimedTrajectory, list[GripperEvent]] | None:
        """A swap: pick both, lift, place one arm at a time (see :meth:`_swap_order`)."""
        first, second = order
        openings = self._grasp_openings(options)
        steps = _StepBuilder(self, q_start)
        lifted = {o.object_id for o in options.values()}
        placed = {i: p for i, p in current.items() if i not in lifted}

        def both(stage: Stage) -> np.ndarray:
            return self._configs(options, stage, q_start)

        def at(first_stage: Stage | None, second_stage: Stage | None) -> np.ndarray:
            return self._arm_stages(options, {first: first_stage, second: second_stage})

        if not self._transit_pre_shaped(steps, options, current, both(Stage.ABOVE_PICK)):
            return None
        if not steps.leg(both(Stage.PICK), direct=True):
            return None
        if not steps.gripper("close", options):
            return None
        self._scene_state(placed, held=options)
        if not steps.leg(both(Stage.ABOVE_PICK), direct=True):
            return None
        if not steps.leg(at(Stage.ABOVE_PLACE, None), direct=False) or not steps.leg(
            at(Stage.PLACE, None), direct=True
        ):
            return None
        if not steps.gripper("open", {first: options[first]}):
            return None
        placed[options[first].object_id] = options[first].to_pose
        self._scene_state(placed, held={second: options[second]}, openings=openings)
        if not (
            steps.leg(at(Stage.ABOVE_PLACE, None), direct=True)
            and steps.leg(at(None, Stage.ABOVE_PLACE), direct=False)
            and steps.leg(at(None, Stage.PLACE), direct=True)
        ):
            return None
        if not steps.gripper("open", {second: options[second]}):
            return None
        placed[options[second].object_id] = options[second].to_pose
        self._scene_state(placed, openings=openings)
        if not steps.leg(at(None, Stage.ABOVE_PLACE), direct=True):
            return None
        return steps.result()

    def _sequential_halves(
        self,
        options: Mapping[str, ArmOption],
        current: Mapping[int, Pose2],
        q_start: np.ndarray,
        order: tuple[str, str],
    ) -> tuple[TimedTrajectory, list[GripperEvent]] | None:
        """Each arm of ``order`` in turn does its phases alone, the other at retract.

        The other arm moves to retract during the acting arm's transit (one 12-DoF leg),
        else before it.
        """
        parts, events = [], []
        q = q_start
        state = dict(current)
        for arm in order:
            single = {arm: options[arm]}
            # The other arm retracts on this arm's way to its object; where that motion
            # is blocked, it retracts first, alone.
            plan = self._phases(single, state, q, untangle=False, idle=Idle.RETRACT)
            if plan is None:
                other = 6 if arm == "left" else 0
                q_ready = q.copy()
                q_ready[other : other + 6] = self.cell.retract
                self._scene_state(state)
                path = self._path(q, q_ready)
                timed = None if path is None else self._timed_checked(path)
                if timed is None:
                    return None
                parts.append(timed)
                plan = self._phases(single, state, q_ready, untangle=False, idle=Idle.RETRACT)
                if plan is None:
                    return None
            traj, evs = plan
            offset = sum(p.duration for p in parts)
            events += [
                GripperEvent(e.t + offset, e.arm, e.action, e.object_id, e.opening) for e in evs
            ]
            parts.append(traj)
            q = traj.q[-1]
            state[options[arm].object_id] = options[arm].to_pose
            # The fingers stay at the grasp opening for the rest of the step.
            self.openings[arm] = options[arm].grasp.opening
        return concatenate(parts), events
