"""Where a session's actions beyond SDAR-T's searched order come from (plan metrics).

With the order search on, every task plan says how many actions the searched order
still needs from the table it starts at (``K``). A step of ``m`` moves that leaves a
table needing ``K'`` costs ``m + K' - K`` actions beyond the order: 0 when it
follows it. The :class:`ActionLedger` charges that difference to the reason the step
left the order, so the reasons add up exactly to ``actions - searched_actions`` (the
order searched from the start) once the session has succeeded:

- the step is one the order proposed (a candidate that keeps its count) and still
  cost actions: ``buffer_pose`` when it put an object in a buffer (the motion layer's
  buffer pose blocks grasps the model thought free), else ``order_search`` (the next
  search found a longer order: its node budget, its weighting). A later search that
  finds a shorter order than the earlier one promised is charged to ``order_search``
  too, as a negative number;
- the motion layer passed over the order's candidates: the reason it gives for the
  first of them (:data:`PASS_REASONS`: no grasp with finger room at the start or at the
  goal, no buffer, reach, no synchronous pair; ``progress`` when the progress rules
  refused the planned step);
- otherwise the reason the session gave the step: ``make_room`` (a neighbour moved to
  free a grasp), ``progress_excused`` (a buffer → buffer move let through once),
  ``single_arm_fallback``; ``unattributed`` when nobody said why.

Without an order (footprint-only planning, or a search that found none) a step the
motion layer added counts its moves under the session's reason.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

from .sdar_t import SubTask, TaskPlan

ADDED_MAKE_ROOM = "make_room"  # the neighbour whose removal frees a grasp
ADDED_SINGLE_ARM = "single_arm_fallback"  # no pair could be planned: one object alone
ADDED_EXCUSED = "progress_excused"  # a buffer → buffer move let through once
ADDED_BUFFER_POSE = "buffer_pose"  # the order's step, its buffer costs actions later
ADDED_ORDER_SEARCH = "order_search"  # the searches' own differences
ADDED_PROGRESS = "progress"  # the order's step refused by the progress rules
ADDED_UNATTRIBUTED = "unattributed"  # left the order, the motion layer said not why
# The motion layer's reasons for passing over a candidate (SDAR-M's PassReason values).
PASS_REASONS = (
    "no_grasp_at_start",
    "no_grasp_at_goal",
    "no_buffer",
    "reach",
    "no_synchronous_pair",
    ADDED_BUFFER_POSE,  # the order's step passed over first: none of its buffers keeps it
    ADDED_PROGRESS,
)

Key = tuple[tuple[int, bool], ...]


def candidate_key(sub: SubTask) -> Key:
    """The objects a candidate moves and whether each goes to a buffer."""
    return tuple(
        sorted((t.object_id, t.to_buffer) for t in (sub.left, sub.right) if t.object_id is not None)
    )


def moves_key(moves: Iterable[tuple[int, bool]]) -> Key:
    """:func:`candidate_key` of a planned step's ``(object id, to buffer)`` moves."""
    return tuple(sorted(moves))


@dataclass
class ActionLedger:
    """Charges each step's actions beyond the searched order to a reason."""

    added: dict[str, int] = field(default_factory=dict)
    searched: int | None = None  # the order's actions from the start table
    _pending: tuple[int, str, int] | None = None  # moves, reason, K of the last step

    def _charge(self, reason: str, n: int) -> None:
        if n:
            self.added[reason] = self.added.get(reason, 0) + n

    def plan(self, task_plan: TaskPlan, first: bool) -> None:
        """A new task plan: settle the step before it against the order's new count."""
        count = 0 if task_plan.done else task_plan.searched_actions
        if first:
            self.searched = count
        if self._pending is not None:
            moves, reason, before = self._pending
            self._pending = None
            if count is None:
                return  # no order to compare with: the step's cost stays unknown
            delta = moves + count - before
            self._charge(reason if delta > 0 else ADDED_ORDER_SEARCH, delta)

    def step(
        self,
        task_plan: TaskPlan,
        moves: list[tuple[int, bool]],
        added: str | None,
        passed: Mapping[Key, str],
    ) -> None:
        """The step taken from ``task_plan`` (its moves, the session's reason, if any).

        ``passed``: the motion layer's reason per candidate it passed over.
        """
        before = task_plan.searched_actions
        if before is None:
            if added is not None:
                self._charge(added, len(moves))
            return
        keeping = [candidate_key(c) for c in task_plan.candidates[: task_plan.keeping]]
        if added is None and moves_key(moves) in keeping:
            reason = ADDED_BUFFER_POSE if any(b for _, b in moves) else ADDED_ORDER_SEARCH
        elif added == ADDED_EXCUSED:
            reason = added
        else:
            why = [passed[k] for k in keeping if k in passed]
            reason = why[0] if why else (added or ADDED_UNATTRIBUTED)
        self._pending = (len(moves), reason, before)
