"""The coordination rule of asynchronous plans, one definition for the checker and the shim.

In an asynchronous block (``sdar-timelines/1``) an arm starts a motion only once the
other arm's *blocking* gripper events up to then are confirmed: its grasps, and its
releases of an object it holds. An ``open`` while holding nothing only pre-shapes the
fingers for the next grasp; the other arm does not wait for it (fingers still closing
in are narrower). ``sdar validate`` checks a plan with a late gripper under this rule,
and the driver shim coordinates the arms by it.
"""

from __future__ import annotations

from collections.abc import Sequence


def blocking_indices(
    arms: Sequence[str], actions: Sequence[str], times: Sequence[float]
) -> set[int]:
    """Indices of the blocking events among gripper events given as parallel sequences.

    Args:
        arms: each event's arm; actions: ``"close"`` or ``"open"``; times: when [s].
    """
    holding: dict[str, bool] = {}
    out = set()
    for k in sorted(range(len(times)), key=lambda i: times[i]):
        if actions[k] == "close" or holding.get(arms[k], False):
            out.add(k)
        holding[arms[k]] = actions[k] == "close"
    return out
