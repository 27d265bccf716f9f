"""The driver shim's run of an asynchronous motion: both arms' stages in one loop.

The rules are :mod:`.async_execution`'s; this module drives them with the node's
publishers and measurements, one monitoring period at a time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from sdar_task_planner.coordination import blocking_indices

from sdar_interfaces.action import ExecuteDualArmMotion
from sdar_interfaces.msg import GripperEvent

from .async_execution import ArmStage, arm_stages, may_start, start_delay
from .execution import DualTrajectory, FingerWatch, ScaledClock

if TYPE_CHECKING:
    from .ur_driver_shim_node import UrDriverShimNode

Result = ExecuteDualArmMotion.Result


def _seconds(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


def plan_stages(
    traj: DualTrajectory, events, joints: dict[str, list[str]]
) -> dict[str, list[ArmStage]]:
    """Each arm's stages of an asynchronous motion (raises ValueError on a bad event)."""
    times = [_seconds(e.time_from_start) for e in events]
    actions = ["close" if e.action == GripperEvent.CLOSE else "open" for e in events]
    blocking = blocking_indices([e.arm for e in events], actions, times)
    return {
        arm: arm_stages(
            traj, names, [k for k, e in enumerate(events) if e.arm == arm], times, blocking
        )
        for arm, names in joints.items()
    }


@dataclass
class _Arm:
    """Where one arm is in its stages."""

    stages: list[ArmStage]
    index: int = 0
    phase: str = "events"  # events → wait → move → (next stage) events … → done
    commanded: dict[int, float] = field(default_factory=dict)
    watches: dict[str, FingerWatch] = field(default_factory=dict)
    since: float = 0.0
    clock: ScaledClock | None = None
    stamp: float = 0.0
    end_wait: float | None = None

    @property
    def stage(self) -> ArmStage:
        return self.stages[self.index]

    def progress(self, now: float, scaling: float) -> float:
        """Plan time [s] this arm's clock reads at driver time ``now`` (inf when done).

        Moving, the clock runs at the arm's speed scaling from the motion's start stamp
        (before it, it reads earlier than the start) up to the motion's end, where it
        stops until the arm's next events are done.
        """
        if self.phase == "done":
            return math.inf
        if self.phase == "events":
            return self.stage.event_time
        if self.phase == "wait":
            return self.stage.start
        elapsed = self.clock.elapsed if now >= self.stamp else -(self.stamp - now) * scaling
        return self.stage.start + min(elapsed, self.stage.motion.duration)

    def rate(self, now: float, scaling: float) -> float:
        """Plan seconds per driver second of this arm's clock at ``now``."""
        if self.phase != "move" or self.progress(now, scaling) >= self.stage.start + (
            self.stage.motion.duration
        ):
            return 0.0
        return scaling

    def pending(self, times: list[float]) -> list[float]:
        """Plan times of this arm's blocking events not confirmed yet."""
        if self.phase == "done":
            return []
        first = self.index if self.phase == "events" else self.index + 1
        return [times[k] for s in self.stages[first:] for k in s.blocking]


class AsyncRun:
    """Runs one asynchronous goal on the node's drivers; :meth:`run` returns a failure or None."""

    def __init__(
        self,
        node: UrDriverShimNode,
        goal_handle,
        traj: DualTrajectory,
        events,
        stages: dict[str, list[ArmStage]],
        tolerances: tuple[float, float, float],
    ) -> None:
        self.node, self.goal_handle, self.traj, self.events = node, goal_handle, traj, events
        self.times = [_seconds(e.time_from_start) for e in events]
        self.arms = {arm: _Arm(s) for arm, s in stages.items()}
        self.path_tol, self.goal_tol, self.goal_time_tol = tolerances

    def _other(self, arm: str) -> str:
        return next(a for a in self.arms if a != arm)

    async def run(self) -> tuple[int, str] | None:
        """Run both arms' stages to the end; the first failure (arms told to stop) or None."""
        node, p = self.node, self.node.params
        while True:
            await node._sleep_wall(p.monitor_period)  # a stalled /clock must not stall it
            failure = (
                node._canceled(self.goal_handle)
                or node._silent()
                or node._program_stopped(during=True)
            )
            if failure is not None:
                return failure
            for arm, a in self.arms.items():  # every clock at this measurement first
                if a.phase == "move":
                    a.clock.advance(node.state_stamp, a.stamp, node.scaling[arm])
            for arm in self.arms:
                if (failure := self._tick(arm)) is not None:
                    node._stop()
                    return failure
            now = node.state_stamp
            clocks = {a: s.progress(now, node.scaling[a]) for a, s in self.arms.items()}
            if all(s.rate(now, node.scaling[a]) > 0.0 for a, s in self.arms.items()):
                gap = abs(clocks["left"] - clocks["right"])
                if gap > p.async_timing_tolerance:
                    node._stop()
                    return (
                        Result.PATH_TOLERANCE_VIOLATED,
                        f"the arms' timelines drifted {gap:.2f} s apart (tolerance "
                        f"{p.async_timing_tolerance} s; speed scaling left "
                        f"{100 * node.scaling['left']:.0f} %, right "
                        f"{100 * node.scaling['right']:.0f} %): both arms told to stop",
                    )
            reached = min(clocks.values())
            done = all(s.phase == "done" for s in self.arms.values())
            node._feedback(self.goal_handle, min(reached, self.traj.duration), self.traj)
            if done:
                return None

    def _tick(self, arm: str) -> tuple[int, str] | None:
        """Advance one arm by what its measurements and the other arm allow."""
        node = self.node
        a = self.arms[arm]
        if a.phase == "events":
            if not a.commanded:
                if not a.stage.events:
                    a.phase = "wait"
                    return self._tick(arm)
                a.commanded = {k: node._command_gripper(self.events[k]) for k in a.stage.events}
                a.watches = node._finger_watches(
                    {
                        self.events[k].arm: t
                        for k, t in a.commanded.items()
                        if k in a.stage.blocking
                    },
                    window=node.params.async_settle_window,
                )
                a.since = node.state_stamp
                if not a.watches and not a.stage.blocking:
                    a.phase = "wait"  # a pre-shape is sent, not waited for
                return None
            if not node._grippers_settled(a.watches, node.state_stamp - a.since):
                return None
            for k in a.stage.blocking:
                if (failure := node._gripper_failure(self.events[k], a.commanded[k])) is not None:
                    return failure
            a.phase = "wait"
        if a.phase == "wait":
            if a.stage.motion is None:
                return self._next(arm)
            name = self._other(arm)
            other = self.arms[name]
            now = node.state_stamp
            least = node.params.async_start_lead * node.clock_rate.rate()
            rate = other.rate(now, node.scaling[name])
            clock = other.progress(now, node.scaling[name])
            # Sent ahead while the other arm's clock runs: by the start lead and two
            # monitoring periods, so that the stamp falls where its clock reaches the start.
            lead = (least + 2.0 * node.params.monitor_period * node.clock_rate.rate()) * rate
            if not may_start(a.stage.start, clock, other.pending(self.times), lead):
                return None
            if rate > 0.0 and clock + least * rate - a.stage.start > (
                0.5 * node.params.async_timing_tolerance
            ):
                # Too late to join the other arm's motion: it goes on to its next wait
                # point and waits there; this arm starts once it stands.
                return None
            delay = start_delay(a.stage.start, clock, rate, least)
            a.stamp = now + delay
            if rate > 0.0:
                node.get_logger().debug(
                    f"{arm} arm starts its motion at t={a.stage.start:.2f} s, "
                    f"{clock + delay * rate - a.stage.start:+.3f} s behind the {name} arm"
                )
            m = a.stage.motion
            node._send(arm, node.joints[arm], m.q, m.qd, m.t, a.stamp)
            a.clock, a.end_wait, a.phase = ScaledClock(), None, "move"
            return None
        if a.phase == "move":
            return self._follow(arm)
        return None

    def _follow(self, arm: str) -> tuple[int, str] | None:
        node = self.node
        a = self.arms[arm]
        m = a.stage.motion
        now = node.state_stamp
        elapsed = a.clock.elapsed if now >= a.stamp else 0.0
        k = list(node.arms).index(arm)
        measured = node._q()[6 * k : 6 * k + 6]
        if elapsed <= m.duration:
            error = np.abs(m.at(elapsed) - measured)
            if elapsed > 0 and error.max() > self.path_tol:
                j = int(error.argmax())
                return (
                    Result.PATH_TOLERANCE_VIOLATED,
                    f"{node.joints[arm][j]} is {error[j]:.3f} rad off the path at "
                    f"t={a.stage.start + elapsed:.2f} s (tolerance {self.path_tol})",
                )
            return None
        error = np.abs(m.q[-1] - measured)
        if error.max() <= self.goal_tol:
            return self._next(arm)
        a.end_wait = now if a.end_wait is None else a.end_wait
        if now - a.end_wait > self.goal_time_tol:
            j = int(error.argmax())
            return (
                Result.GOAL_TOLERANCE_VIOLATED,
                f"{node.joints[arm][j]} is {error[j]:.3f} rad from the goal at "
                f"t={a.stage.start + m.duration:.2f} s, {self.goal_time_tol} s after it was "
                f"due (tolerance {self.goal_tol})",
            )
        return None

    def _next(self, arm: str) -> None:
        a = self.arms[arm]
        if a.index + 1 >= len(a.stages):
            a.phase = "done"
            return None
        a.index += 1
        a.phase, a.commanded, a.watches = "events", {}, {}
        return None
