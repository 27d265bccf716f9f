"""Open-loop replay of a planned ``sdar-plan/1`` step in the MuJoCo scene.

Servo set-points follow the trajectory (positions and velocities interpolated at
the physics rate) and gripper commands fire at their event times. The bridge
node's trajectory controller does the same from ROS messages; this is the
ROS-free path used by tests and for debugging plans.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from .scene import SimScene

# A close command drives the fingers this far [m] inside the object's width, so they press.
CLOSE_SQUEEZE = 0.01


def play_step(sim: SimScene, step: Mapping[str, Any], *, settle: float = 0.5) -> float:
    """Replay one step; returns the largest tracking error seen [rad]."""
    traj = step["trajectory"]
    t = np.asarray(traj["t"], dtype=float)
    q = np.asarray(traj["q"], dtype=float)
    qd = np.asarray(traj["qd"], dtype=float)
    events = sorted(step.get("gripper_events", []), key=lambda e: e["t"])
    dt = sim.model.opt.timestep
    start = sim.time
    worst = 0.0
    k = 0
    steps = math.ceil((t[-1] + settle) / dt)
    for i in range(steps):
        now = i * dt
        while k < len(events) and events[k]["t"] <= now:
            e = events[k]
            squeeze = CLOSE_SQUEEZE if e["action"] == "close" else 0.0
            sim.set_gripper(e["arm"], float(e["opening"]) - squeeze)
            k += 1
        target = np.array([np.interp(now, t, q[:, j]) for j in range(12)])
        velocity = np.array([np.interp(now, t, qd[:, j]) for j in range(12)])
        sim.set_arm_targets(target, velocity)
        sim.step()
        worst = max(worst, float(np.max(np.abs(sim.arm_positions() - target))))
    assert sim.time - start > 0
    return worst
