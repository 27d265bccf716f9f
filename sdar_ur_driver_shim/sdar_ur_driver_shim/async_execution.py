"""Asynchronous motions (DualArmMotion.ASYNCHRONOUS): each arm on its own driver and clock.

An asynchronous motion (a block of an ``sdar-timelines/1`` plan) is one 12-DoF
trajectory on one clock in which a gripper event needs only its own arm at rest. Each
arm's part is split at its own gripper events into *stages*: the events, confirmed from
the finger joint, then the arm's motion up to its next events. Each arm runs its stages
on its own driver, timed by its own speed scaling, while the other arm goes on.

Coordination (what ``sdar validate`` assumes of an asynchronous block):

- an arm starts a stage's motion (its *wait point*, plan time S) only once every
  *blocking* event of the other arm planned at or before S is confirmed — grasps, and
  releases of a held object (a pre-shape open is not: it is sent and not waited for;
  the rule is :mod:`sdar_task_planner.coordination`'s, which the checker applies too);
- and once the other arm has come within the start lead of S: the motion is stamped to
  start when the other arm's clock reaches S, so the two stay on the plan's relative
  timing;
- while both arms move, their plan clocks may drift apart (different speed scalings on
  the two drivers) by at most ``async_timing_tolerance``; beyond it both arms stop.

So when a gripper is late, its arm stands at the event's pose while the other arm goes
on to its next wait point and waits there; then the late arm catches up.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from .execution import DualTrajectory, segments, trim_hold


@dataclass(frozen=True)
class ArmStage:
    """Part of one arm's timeline in an asynchronous motion.

    Attributes:
        events: indices (into the goal's gripper events) actuated before ``motion``.
        blocking: those of them the other arm waits for.
        event_time: plan time [s] of the events (the stage's start when it has none).
        start: plan time [s] of the motion's first knot (its wait point).
        motion: the arm's motion from 0 (its 6 joints), or None after its last events.
    """

    events: tuple[int, ...]
    blocking: tuple[int, ...]
    event_time: float
    start: float
    motion: DualTrajectory | None


def arm_stages(
    traj: DualTrajectory,
    joints: Sequence[str],
    own: Sequence[int],
    times: Sequence[float],
    blocking: set[int],
) -> list[ArmStage]:
    """One arm's stages: its columns of ``traj`` split at its own events ``own``.

    Args:
        traj: the 12-DoF motion.
        joints: the arm's joint names (in ``traj.names``).
        own: indices of the arm's gripper events; ``times``: every event's plan time.
        blocking: indices of the blocking events
            (:func:`sdar_task_planner.coordination.blocking_indices`).

    Raises:
        ValueError: an event of the arm lies outside the motion or while the arm moves.
    """
    idx = [traj.names.index(j) for j in joints]
    sub = DualTrajectory(
        tuple(joints), traj.t, traj.q[:, idx], None if traj.qd is None else traj.qd[:, idx]
    )
    own = list(own)
    out = []
    rule = "in an asynchronous motion a gripper acts only with its own arm at rest"
    for k, seg in enumerate(segments(sub, [times[i] for i in own], rule=rule)):
        events = tuple(own[i] for i in seg.events)
        motion, start = seg.motion, seg.t_offset
        event_time = times[events[0]] if events else seg.t_offset
        if k == 0 and not events and motion is not None:
            # The first motion's wait point is where the arm starts moving.
            trimmed = trim_hold(motion)
            start += motion.duration - (trimmed.duration if trimmed is not None else 0.0)
            motion = trimmed
        out.append(
            ArmStage(events, tuple(i for i in events if i in blocking), event_time, start, motion)
        )
    return out


def may_start(
    start: float,
    other_progress: float,
    other_pending: Sequence[float],
    lead: float,
) -> bool:
    """Whether an arm's motion planned at ``start`` [s] may be sent now.

    Args:
        start: the motion's wait point (plan time).
        other_progress: plan time the other arm has reached (inf when it is done).
        other_pending: plan times of the other arm's blocking events not yet confirmed.
        lead: plan time [s] ahead of the other arm at which a motion is sent.
    """
    if any(t <= start + 1e-9 for t in other_pending):
        return False
    return other_progress >= start - lead - 1e-9


def start_delay(
    start: float, other_progress: float, other_moving_rate: float, least: float
) -> float:
    """Driver seconds from now at which a motion planned at ``start`` is stamped to begin.

    When the other arm moves (``other_moving_rate`` plan seconds per driver second, its
    speed scaling), when its clock reaches ``start``; never sooner than ``least``.
    """
    if other_moving_rate <= 0.0 or not math.isfinite(other_progress):
        return least
    return max(least, (start - other_progress) / other_moving_rate)
