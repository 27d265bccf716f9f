"""Rearrange with ``asynchronous``: the plan as per-arm timelines (``sdar-timelines/1``).

The session first plans every step against the planner's own world model (as
PLAN_ONLY does). ``/sdar/schedule_async`` (the motion planner node) turns those steps
into blocks: one or several steps as one motion in which each arm follows its own
timeline, or one step unchanged where that does not hold. In EXECUTE each block runs through
``/sdar/execute_motion`` (the shim runs each arm on its own driver) and the table is
observed after it; a block that leaves an object off its planned pose (beyond the
execution tolerance) ends the asynchronous part: the rest is planned and executed step
by step from the observed table, as without ``asynchronous``.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from sdar_interfaces.action import Rearrange
from sdar_interfaces.srv import ScheduleAsync

from .arm_activity import arm_idle_fractions
from .arrangement import Pose2
from .conversions import arrangement_to_msg
from .feasibility import InfeasibleError
from .plan_format import ASYNC_MODE, Move, PlanStep
from .rearrange_records import motion_from_step
from .rearrange_worlds import (
    STATUS_CODES,
    ExecutedWorld,
    observe_table,
    observed_error_mm,
    run_motion,
)
from .session import RearrangeSession

if TYPE_CHECKING:
    from .rearrange_action import RearrangeAction


@dataclass
class AsyncOutcome:
    """What the asynchronous part did.

    Attributes:
        status, message: a Rearrange status (SUCCEEDED when every block ran as planned
            or was not to be executed).
        steps: the blocks as plan steps (executed ones with their ``execution``).
        timelines: the plan's ``timelines`` header.
        makespan_s, synchronous_makespan_s: of the blocks, and of the steps they were
            scheduled from.
        current: the table after the last block run (observed in EXECUTE).
        deviated: in EXECUTE, why the rest goes step by step (empty: it does not).
        execution_time_s: wall time of the executions.
    """

    status: int
    message: str
    steps: list[PlanStep] = field(default_factory=list)
    timelines: dict[str, Any] = field(default_factory=dict)
    makespan_s: float = 0.0
    synchronous_makespan_s: float = 0.0
    current: dict[int, Pose2] = field(default_factory=dict)
    deviated: str = ""
    execution_time_s: float = 0.0


def _plan_step(data: dict[str, Any]) -> PlanStep:
    known = {"index", "mode", "kind", "plan_time_s", "moves"}
    return PlanStep(
        index=int(data["index"]),
        mode=str(data["mode"]),
        moves=[Move.from_dict(m) for m in data["moves"]],
        plan_time_s=float(data.get("plan_time_s", 0.0)),
        kind=str(data.get("kind", "")),
        extra={k: v for k, v in data.items() if k not in known},
    )


async def schedule(
    action: RearrangeAction, objects, start: dict[int, Pose2], steps: list[PlanStep]
) -> tuple[ScheduleAsync.Response | None, str]:
    """``/sdar/schedule_async`` on the session's steps; (response, why not) ."""
    client = action.schedule_client
    deadline = time.monotonic() + action.service_timeout
    while not client.service_is_ready():
        if time.monotonic() > deadline:
            return None, (
                f"/sdar/schedule_async did not answer within {action.service_timeout:.0f} s "
                "(is motion_planner_node running?)"
            )
        await action._sleep(0.1)
    request = ScheduleAsync.Request(
        steps=[motion_from_step(s.to_dict(), action.joint_names) for s in steps],
        start=arrangement_to_msg(objects, start),
    )
    response = await client.call_async(request)
    if response is None or response.status != ScheduleAsync.Response.SUCCESS:
        return None, f"/sdar/schedule_async: {response.message if response else 'no answer'}"
    return response, ""


async def run_blocks(
    action: RearrangeAction,
    goal_handle,
    objects,
    start: dict[int, Pose2],
    target: dict[int, Pose2],
    steps: list[PlanStep],
    *,
    execute: bool,
    feedback: Callable[[int, int, str], None],
) -> AsyncOutcome:
    """Schedule the planned ``steps`` asynchronously and, with ``execute``, run the blocks."""
    response, why = await schedule(action, objects, start, steps)
    if response is None:
        return AsyncOutcome(Rearrange.Result.SERVICE_UNAVAILABLE, why, current=dict(start))
    blocks = []
    for k, (data, ids) in enumerate(
        zip(json.loads(response.blocks_json), response.block_steps, strict=True)
    ):
        sources = [steps[i] for i in ids.ids]
        if data["mode"] != ASYNC_MODE:  # the step unchanged: its kind, grasps, planning time
            block = PlanStep(
                k, sources[0].mode, list(sources[0].moves), sources[0].plan_time_s,
                sources[0].kind, {**sources[0].extra, "steps": list(ids.ids)},
            )  # fmt: skip
        else:
            block = _plan_step(data)
            block.index = k
            block.plan_time_s = sum(s.plan_time_s for s in sources)
        blocks.append(block)
    out = AsyncOutcome(
        Rearrange.Result.SUCCEEDED,
        "",
        steps=blocks,
        timelines=json.loads(response.timelines_json),
        makespan_s=response.makespan_s,
        synchronous_makespan_s=response.synchronous_makespan_s,
        current=dict(start),
    )
    if not execute:
        for b in blocks:
            out.current.update({m.object_id: m.to_pose for m in b.moves})
        return out
    for k, (block, motion) in enumerate(zip(blocks, response.blocks, strict=True)):
        planned = {**out.current, **{m.object_id: m.to_pose for m in block.moves}}
        feedback(k, Rearrange.Feedback.EXECUTING, f"executing {block.mode} block {k}")
        t0 = time.perf_counter()
        status, message = await run_motion(action, goal_handle, motion, k)
        elapsed = time.perf_counter() - t0
        out.execution_time_s += elapsed
        block.extra["execution"] = {"wall_time_s": round(elapsed, 3)}
        if status != Rearrange.Result.SUCCEEDED:
            out.status, out.message, out.steps = status, message, blocks[: k + 1]
            return out
        feedback(k, Rearrange.Feedback.OBSERVING, "observing the table")
        try:
            found, _ = await observe_table(action, objects, planned, target)
        except (ValueError, InfeasibleError) as err:
            out.status = Rearrange.Result.OBSERVATION_FAILED
            out.message, out.steps = f"after block {k}: {err}", blocks[: k + 1]
            return out
        block.extra["execution"]["observed_error_mm"] = observed_error_mm(found)
        out.current = found.poses
        if found.moved:
            out.deviated = f"after block {k}: " + "; ".join(found.moved.values())
            out.steps = blocks[: k + 1]
            return out
    return out


async def rearrange_asynchronous(
    action: RearrangeAction, goal_handle, objects, current, target, run, executing, motion,
    max_steps,
):  # fmt: skip
    """SDAR async on a planned session (the module doc).

    Returns (status, message, metrics, steps, final arrangement, timelines header).
    """

    def feedback(index: int, phase: int, message: str) -> None:
        goal_handle.publish_feedback(
            Rearrange.Feedback(step_index=index, phase=phase, message=message)
        )

    out = await run_blocks(
        action, goal_handle, objects, current, target, run.steps, execute=executing,
        feedback=feedback,
    )  # fmt: skip
    steps = list(out.steps)
    metrics = {
        **run.metrics,
        "makespan_s": round(out.makespan_s, 4),
        "synchronous_makespan_s": round(out.synchronous_makespan_s, 4),
        "arm_idle_fraction": arm_idle_fractions([s.to_dict() for s in steps]),
        "execution_time_s": round(out.execution_time_s, 3),
    }
    status, message, final = out.status, out.message, out.current
    if out.deviated and status == Rearrange.Result.SUCCEEDED:
        # The rest step by step from the observed table, as without ``asynchronous``.
        action.node.get_logger().warning(f"{out.deviated}: the rest step by step")
        measured = await action._measured_q()
        world = ExecutedWorld(action, goal_handle, objects, target, motion)
        rest = await RearrangeSession(
            objects,
            out.current,
            target,
            action.options,
            motion,
            q_start=measured or list(action.home),
            world=world,
            max_steps=max_steps or action.max_steps,
        ).run()
        for step in rest.steps:
            step.index = len(steps)
            steps.append(step)
        status = STATUS_CODES.get(rest.status, Rearrange.Result.PLANNING_FAILED)
        message = f"{out.deviated}: the rest step by step; {rest.message}".rstrip("; ")
        final = world.last_observed or rest.final
        metrics["makespan_s"] = round(metrics["makespan_s"] + rest.metrics["makespan_s"], 4)
        metrics["execution_time_s"] += rest.metrics["execution_time_s"]
        metrics["replanned"] = [out.deviated, *rest.metrics.get("replanned", [])]
        done = out.steps  # the blocks run before the deviation, then the rest's steps
        metrics["actions"] = sum(len(b.moves) for b in done) + rest.metrics["actions"]
        metrics["steps"] = sum(len(b.extra.get("steps", [0])) for b in done) + rest.metrics["steps"]
    return status, message, metrics, steps, final, out.timelines
