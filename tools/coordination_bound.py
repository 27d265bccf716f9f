#!/usr/bin/env python3
"""How much shorter any schedule of a plan's motions could be: each arm's own work.

Whatever the coordination (delays, reordering, overlap), an arm still makes every
motion the plan gives it and waits out its own gripper events, so a plan's makespan
cannot fall below its busier arm's work: the time that arm moves (any joint faster
than the checker's rest speed) plus, after each of its gripper events, the time until
it moves again. Summed over the plans of a ``sdar bench`` output directory, against
their makespans.

With ``--own-timing`` each arm's part of each step counts as re-timed by its own limits
(:func:`sdar_motion_planner.async_chunks.own_timing`): the bound of any schedule of those
motions (each part rounded up to the 10 ms grid); with ``--direct`` too, each free leg
straight in joint space (what the asynchronous scheduler tries first; not every such
leg is collision-free, so this bounds it from below, not a schedule it can reach).

Usage (after ``sdar bench --suite paper --methods sdar --out DIR``)::

    python tools/coordination_bound.py DIR/plans/*_sdar.json [--own-timing [--direct]]
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from sdar_description.cell import load_cell
from sdar_motion_planner.async_chunks import DT, own_timing
from sdar_motion_planner.validate import ARMS, REST_SPEED


def own_work(plan: dict, cell=None, *, direct: bool = False) -> dict[str, float]:
    """Each arm's motion time plus its own gripper dwells [s] over a plan's steps.

    With a ``cell``, each arm's part of a step as timed by its own limits (``direct``:
    with its free legs straight).
    """
    busy = dict.fromkeys(ARMS, 0.0)
    for step in plan["steps"]:
        if cell is not None:
            for arm in ARMS:
                timed = own_timing(step, arm, cell, direct=direct)
                busy[arm] += 0.0 if timed is None else (len(timed[0]) - 1) * DT
            continue
        t = np.asarray(step["trajectory"]["t"], dtype=float)
        qd = np.asarray(step["trajectory"]["qd"], dtype=float)
        dt = np.diff(t)
        moving = {
            arm: np.abs(qd[:, 6 * k : 6 * k + 6]).max(axis=1) > REST_SPEED
            for k, arm in enumerate(ARMS)
        }
        for arm, mv in moving.items():
            busy[arm] += float(np.sum(dt[mv[:-1] | mv[1:]]))
        for event in step.get("gripper_events", []):
            i = int(np.searchsorted(t, event["t"]))
            after = moving[event["arm"]][i:]
            j = int(np.argmax(after)) if after.any() else len(after) - 1
            busy[event["arm"]] += float(t[i + j] - t[i])
    return busy


def _pct(value: float, reference: float) -> str:
    return f"{100 * (value / reference - 1):+.1f} %"


def main() -> None:
    """Print each plan's makespan and bound, then the totals."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("plans", nargs="+", help="plan files (sdar-plan/1)")
    parser.add_argument(
        "--own-timing", action="store_true", help="each arm's part timed by its own limits"
    )
    parser.add_argument(
        "--direct",
        action="store_true",
        help="with --own-timing: each free leg straight (what the scheduler tries first)",
    )
    parser.add_argument("--cell", default="config/cell.yaml", help="cell description")
    args = parser.parse_args()
    cell = load_cell(args.cell) if args.own_timing else None
    makespan = bound = 0.0
    for path in args.plans:
        with open(path) as f:
            plan = json.load(f)
        if not plan.get("success"):
            continue
        m = float(plan["metrics"]["makespan_s"])
        b = max(own_work(plan, cell, direct=args.direct).values())
        print(f"{path}: makespan {m:.1f} s, busier arm's work {b:.1f} s ({_pct(b, m)})")
        makespan += m
        bound += b
    print(f"all: makespan {makespan:.1f} s, bound {bound:.1f} s ({_pct(bound, makespan)})")


if __name__ == "__main__":
    main()
