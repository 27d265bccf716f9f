"""How much of a plan's makespan each arm works: moving, or waiting on its own gripper.

An arm is idle while it stands still and its gripper is not acting: waiting for the
other arm (a sequential step, the end of a synchronous step the other arm finishes
later) or standing by while the other gripper acts.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from .sdar_t import ARMS

# Joint speed [rad/s] under which an arm counts as standing still.
STILL_SPEED = 1e-6


def arm_idle_fractions(steps: Iterable[Mapping[str, Any]]) -> dict[str, float]:
    """Each arm's idle time over the makespan, from ``sdar-plan/1`` steps.

    Each step needs ``trajectory`` (``t``, ``qd``: 12 joints, left then right) and
    ``gripper_events``. A sample interval counts as work for an arm when the arm moves
    at either end; an arm's gripper works from its event until the arm moves again.
    Returns 0 for both arms on an empty plan.
    """
    idle = dict.fromkeys(ARMS, 0.0)
    total = 0.0
    for step in steps:
        t = np.asarray(step["trajectory"]["t"], dtype=float)
        qd = np.asarray(step["trajectory"]["qd"], dtype=float)
        if len(t) < 2:
            continue
        dt = np.diff(t)
        total += float(t[-1] - t[0])
        for k, arm in enumerate(ARMS):
            moving = np.abs(qd[:, 6 * k : 6 * k + 6]).max(axis=1) > STILL_SPEED
            busy = moving[:-1] | moving[1:]
            for event in step.get("gripper_events", []):
                if event["arm"] != arm:
                    continue
                start = int(np.searchsorted(t, float(event["t"]) - 1e-9))
                moves_on = np.flatnonzero(moving[start:])
                stop = start + int(moves_on[0]) if len(moves_on) else len(t) - 1
                busy[start:stop] = True
            idle[arm] += float(dt[~busy].sum())
    return {arm: round(idle[arm] / total, 4) if total > 0 else 0.0 for arm in ARMS}
