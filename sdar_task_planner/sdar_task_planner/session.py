"""One Rearrange session, ROS-free: SDAR-T → motion layer → world → next step.

The same loop serves the ``/sdar/rearrange`` action (motion through
``/sdar/plan_motion``, the world executed through the UR driver shim and observed on
``/sdar/objects``), ``sdar plan`` and the benchmarks (SDAR-M in-process, the world is
the planner's own model) and ``sdar plan --task-only`` (symbolic motion). What differs
is plugged in:

- a :class:`MotionLayer` turns SDAR-T's candidates into one planned step
  (:class:`StepOutcome`);
- a :class:`World` gives the joint state a step starts from, executes a planned step
  and says where the objects are afterwards (:class:`PlanOnlyWorld`: where the plan
  put them).

The session owns what must be the same everywhere: the grasp-room feasibility check
before planning (``INFEASIBLE`` naming the boxed-in objects), progress (the
:class:`~.progress.ProgressMonitor` refuses a step that revisits an arrangement or
moves an object buffer → buffer, or goal → buffer a second time, without the measure
rising; before any repeat the neighbours that free a grasp are moved instead, and
they stay out of the way until the stuck object is at its goal), and the plan metrics, defined once
in :func:`plan_metrics`.

The loop is a coroutine so that the ROS action can await its service calls in it;
:func:`run_sync` drives it where every layer answers at once.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Awaitable, Callable, Coroutine, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

from .accounting import (
    ADDED_EXCUSED,
    ADDED_MAKE_ROOM,
    ADDED_PROGRESS,
    ActionLedger,
    Key,
    candidate_key,
    moves_key,
)
from .arm_activity import arm_idle_fractions
from .arrangement import Instance, ObjectSpec, Pose2
from .bounds import PlanBounds, compute_bounds
from .feasibility import InfeasibleError
from .grasp_constraints import check_grasp_room
from .plan_format import PlanStep
from .progress import MoveRecord, ProgressMonitor, make_room_candidates, measure
from .sdar_t import (
    ArmState,
    ArmTask,
    GripperAction,
    TaskPlan,
    TaskPlannerOptions,
    dependency_graph,
    plan_next_step,
    single_candidates,
)

_log = logging.getLogger(__name__)

SUCCESS = "SUCCESS"
# Motion-layer failures after which the session tries a make-room move first.
_RESCUED = ("NO_FEASIBLE_GRASP", "PLANNING_FAILED")


@dataclass(slots=True)
class StepOutcome:
    """What a motion layer planned for one step.

    Attributes:
        status: :data:`SUCCESS`, or the motion layer's failure (e.g. ``NO_FEASIBLE_GRASP``,
            ``PLANNING_FAILED``, ``SERVICE_UNAVAILABLE``).
        message: why it failed.
        step: the plan-file record (moves, mode, trajectory) of a planned step.
        final_q: the 12 joint positions [rad] the step ends in.
        ik_time_s / motion_time_s: planning time spent in IK and in motion planning.
        added: why the step moves objects beyond SDAR-T's plan (``ADDED_*``), if it does.
        passed: why the motion layer passed over candidates (their
            :func:`~.accounting.candidate_key` → one of ``PASS_REASONS``).
        payload: the motion layer's own form of the step, for the world to execute.
        rescued_for: a make-room step's stuck objects (whose way it clears).
        candidate: index of the task plan's candidate planned (-1: unknown).
        grippers: the motion layer's gripper state after the step, set in the layer
            only when the session takes the step (:meth:`MotionLayer.taken`).
    """

    status: str
    message: str = ""
    step: PlanStep | None = None
    final_q: list[float] | None = None
    ik_time_s: float = 0.0
    motion_time_s: float = 0.0
    added: str | None = None
    passed: dict[Key, str] = field(default_factory=dict)
    payload: Any = None
    rescued_for: tuple[int, ...] = ()
    candidate: int = -1
    grippers: Any = None

    @property
    def ok(self) -> bool:
        """True when the step was planned."""
        return self.status == SUCCESS and self.step is not None

    def records(self) -> list[MoveRecord]:
        """The step's pick-and-places for the progress monitor."""
        assert self.step is not None
        return [
            MoveRecord(m.object_id, m.to_pose, m.to_buffer, m.from_pose) for m in self.step.moves
        ]

    def after(self, current: Mapping[int, Pose2]) -> dict[int, Pose2]:
        """The arrangement the step leaves (every object on the table)."""
        assert self.step is not None
        return {**current, **{m.object_id: m.to_pose for m in self.step.moves}}


Accept = Callable[[StepOutcome], "str | None"]


class MotionLayer(Protocol):
    """Plans one step from SDAR-T's candidates."""

    async def plan(
        self,
        task_plan: TaskPlan,
        current: Mapping[int, Pose2],
        goal: Mapping[int, Pose2],
        q: list[float],
        *,
        accept: Accept,
        index: int = 0,
    ) -> StepOutcome:
        """One planned step (``index``: the step's number in the session).

        ``accept(outcome)`` says why the session would refuse a step (None: progress); a
        layer with several realisations may use it to choose. Planning leaves the layer's
        state (the grippers) as it was: a step counts once the session takes it.
        """
        ...

    def taken(self, outcome: StepOutcome) -> None:
        """The session takes ``outcome``'s step: the next one starts from its end."""
        ...


PlanOnce = Callable[[TaskPlan], Awaitable[StepOutcome]]


async def first_accepted(plan_once: PlanOnce, task_plan: TaskPlan, accept: Accept) -> StepOutcome:
    """The first planned step of ``task_plan`` the session accepts, else the first refused.

    A planned candidate the session would refuse is dropped and the rest are planned
    again; when every one is refused, the first refused step is returned (the session
    makes room). The outcome's ``passed`` gathers every try's pass-over reasons.
    """
    first: StepOutcome | None = None
    passed: dict[Key, str] = {}
    while True:
        outcome = await plan_once(task_plan)
        for key, why in outcome.passed.items():
            passed.setdefault(key, why)
        outcome.passed = passed
        if outcome.ok and accept(outcome) is None:
            return outcome
        if outcome.ok and first is None:
            first = outcome
        at = outcome.candidate if outcome.ok else -1
        if not 0 <= at < len(task_plan.candidates):  # failed, or a fallback beyond them
            return outcome if first is None else first
        passed.setdefault(candidate_key(task_plan.candidates[at]), ADDED_PROGRESS)
        rest = task_plan.candidates[:at] + task_plan.candidates[at + 1 :]
        if not rest:
            return first
        task_plan = dataclasses.replace(task_plan, candidates=rest)


@dataclass(frozen=True, slots=True)
class Stop:
    """A world's reason to end the session (status name and message)."""

    status: str
    message: str


class World(Protocol):
    """Where the steps happen."""

    replanned: list[str]
    execution_time_s: float

    def cancelled(self) -> bool:
        """True when the session must stop before its next step."""
        ...

    async def joints(self, planned: list[float]) -> list[float] | Stop:
        """The joint positions the next step starts from (``planned``: where the last ended)."""
        ...

    async def execute(self, outcome: StepOutcome, index: int) -> Stop | None:
        """Carry out a planned step (None: done)."""
        ...

    async def observe(
        self, outcome: StepOutcome, planned: dict[int, Pose2], index: int
    ) -> dict[int, Pose2] | Stop:
        """The arrangement after the step (``planned``: where the plan put the objects)."""
        ...


@dataclass
class PlanOnlyWorld:
    """The planner's own world model: every step happens exactly as planned."""

    replanned: list[str] = field(default_factory=list)
    execution_time_s: float = 0.0
    cancel: Callable[[], bool] = lambda: False

    def cancelled(self) -> bool:
        """As the caller's ``cancel`` says."""
        return self.cancel()

    async def joints(self, planned: list[float]) -> list[float]:
        """Where the last step ended."""
        return planned

    async def execute(self, outcome: StepOutcome, index: int) -> None:
        """Nothing to carry out."""
        return None

    async def observe(
        self, outcome: StepOutcome, planned: dict[int, Pose2], index: int
    ) -> dict[int, Pose2]:
        """Where the plan put the objects."""
        return planned


@dataclass
class SessionResult:
    """A whole session: how it ended, its steps and metrics."""

    status: str
    message: str
    steps: list[PlanStep]
    metrics: dict[str, Any]
    bounds: PlanBounds
    final: dict[int, Pose2]
    step_times_s: list[float]

    @property
    def success(self) -> bool:
        """True when every object reached its goal."""
        return self.status == "SUCCEEDED"


NextStep = Callable[
    [Mapping[int, ObjectSpec], Mapping[int, Pose2], Mapping[int, Pose2], TaskPlannerOptions],
    TaskPlan,
]


def sdar_t_next_step(
    objects: Mapping[int, ObjectSpec],
    current: Mapping[int, Pose2],
    goal: Mapping[int, Pose2],
    options: TaskPlannerOptions,
) -> TaskPlan:
    """SDAR-T's next step with both arms free (the session's default task planner)."""
    return plan_next_step(objects, current, goal, ArmState(), ArmState(), options)


@dataclass
class _Tally:
    refusals: int = 0
    excused: set[int] = field(default_factory=set)
    ledger: ActionLedger = field(default_factory=ActionLedger)
    planning_s: float = 0.0
    ik_s: float = 0.0
    motion_s: float = 0.0
    grasp: dict[str, Any] = field(default_factory=lambda: {"edges": [], "make_room": []})


class RearrangeSession:
    """One rearrangement from ``start`` to ``goal`` (see the module docstring).

    Args:
        objects / start / goal: the problem (every object on the table).
        options: SDAR-T's options; with ``options.grasp_room`` the grasp-room model,
            the feasibility check and the progress rules are on.
        motion: the motion layer; world: where steps happen (default: plan only).
        q_start: 12 joint positions [rad] the arms start at (a world may measure them).
        max_steps: steps before ``STEP_LIMIT`` (default 3 n + 10).
        next_step: the task planner (default SDAR-T; the evaluation plugs in its baseline).
        on_step: called with each recorded step as it is planned (progress output).
    """

    def __init__(
        self,
        objects: Mapping[int, ObjectSpec],
        start: Mapping[int, Pose2],
        goal: Mapping[int, Pose2],
        options: TaskPlannerOptions,
        motion: MotionLayer,
        *,
        q_start: list[float],
        world: World | None = None,
        max_steps: int | None = None,
        next_step: NextStep | None = None,
        on_step: Callable[[PlanStep], None] | None = None,
    ) -> None:
        self.objects, self.goal = dict(objects), dict(goal)
        self.start = dict(start)
        self.options, self.motion = options, motion
        self.world: World = world if world is not None else PlanOnlyWorld()
        self.q_start = list(q_start)
        self.max_steps = max_steps if max_steps is not None else 3 * len(objects) + 10
        self.next_step = next_step or sdar_t_next_step
        self.on_step = on_step

    def _measure(self, arrangement: Mapping[int, Pose2]) -> Any:
        return measure(self.objects, arrangement, self.goal, self.options)

    async def run(self) -> SessionResult:
        """Plan (and, in an executing world, carry out) every step."""
        t_all = time.perf_counter()
        objects, goal, options = self.objects, self.goal, self.options
        current = dict(self.start)
        bounds = compute_bounds(
            dependency_graph(objects, current, goal, options),
            exact_limit=options.mfvs_exact_limit,
        )
        steps: list[PlanStep] = []
        times: list[float] = []
        tally = _Tally()

        def finish(status: str, message: str) -> SessionResult:
            metrics = plan_metrics(
                steps,
                bounds,
                tally,
                self.world,
                wall_time_s=time.perf_counter() - t_all,
                step_times_s=times,
            )
            return SessionResult(status, message, steps, metrics, bounds, current, times)

        room = options.grasp_room
        if room is not None:
            try:
                check_grasp_room(room, objects, current, goal)
            except InfeasibleError as exc:
                return finish("INFEASIBLE", str(exc))
        monitor = (
            ProgressMonitor(
                dict(current),
                goal,
                position_tol=options.position_tol,
                angle_tol=options.angle_tol,
            )
            if room is not None
            else None
        )
        # Stuck object -> the neighbours make-room steps moved out of its way: they stay
        # out until it reaches its goal (else the order puts them back at once and the
        # object is stuck again: seen as a 40-step livelock on a packed TRLB table).
        held: dict[int, set[int]] = {}
        q = list(self.q_start)
        for index in range(self.max_steps):
            if self.world.cancelled():
                return finish("CANCELED", f"canceled before step {index}")
            measured = await self.world.joints(q)
            if isinstance(measured, Stop):
                return finish(measured.status, measured.message)
            q = list(measured)
            t_plan = time.perf_counter()
            task_plan = self.next_step(objects, current, goal, options)
            tally.ledger.plan(task_plan, first=index == 0)
            if index == 0 and task_plan.graph is not None:
                tally.grasp = {
                    "edges": [list(e) for e in task_plan.graph.grasp_edges()],
                    "make_room": sorted(task_plan.graph.make_room),
                }
            if task_plan.done:
                tally.planning_s += time.perf_counter() - t_plan
                return finish("SUCCEEDED", "")
            if task_plan.stuck:
                return finish("INFEASIBLE", f"step {index}: {stuck_message(task_plan)}")
            task_plan = _room_kept(task_plan, held, current, goal, options)

            def refusal(outcome: StepOutcome, before: dict[int, Pose2] = current) -> str | None:
                if monitor is None or not outcome.ok:
                    return None
                return monitor.refusal(outcome.records(), outcome.after(before), self._measure)

            outcome = await self._plan(task_plan, current, q, refusal, tally, index)
            if not outcome.ok and outcome.status in _RESCUED and room is not None:
                # No candidate could be planned (no grasp SDAR-M can reach, no motion):
                # move a neighbour of the stuck objects out of the way instead.
                stuck = sorted({i for c in task_plan.candidates for i in c.object_ids})
                rescue = await self._plan_rescue(
                    task_plan, current, q, stuck, refusal, tally, index, outcome.passed
                )
                if rescue is not None:
                    outcome = rescue
            if not outcome.ok:
                tally.planning_s += time.perf_counter() - t_plan
                ids = sorted({i for c in task_plan.candidates for i in c.object_ids})
                return finish(outcome.status, f"step {index} (objects {ids}): {outcome.message}")
            why = refusal(outcome)
            if why is not None:
                outcome, stop = await self._make_room(
                    task_plan, current, q, why, outcome, refusal, tally, index
                )
                if stop is not None:
                    tally.planning_s += time.perf_counter() - t_plan
                    return finish("PLANNING_FAILED", f"step {index}: {stop}")
            assert outcome.step is not None
            planned = outcome.after(current)
            for i in outcome.rescued_for:
                held.setdefault(i, set()).update(m.object_id for m in outcome.step.moves)
            elapsed = time.perf_counter() - t_plan
            tally.planning_s += elapsed
            times.append(outcome.step.plan_time_s)
            step = outcome.step
            tally.ledger.step(
                task_plan,
                [(m.object_id, m.to_buffer) for m in step.moves],
                outcome.added,
                outcome.passed,
            )
            step.index = index
            self.motion.taken(outcome)
            failure = await self.world.execute(outcome, index)
            steps.append(step)
            if self.on_step is not None:
                self.on_step(step)
            if failure is not None:
                current = planned
                return finish(failure.status, failure.message)
            seen = await self.world.observe(outcome, planned, index)
            if isinstance(seen, Stop):
                current = planned
                return finish(seen.status, seen.message)
            current = dict(seen)
            if monitor is not None:  # the table as it is (EXECUTE: not always as planned)
                monitor.record(outcome.records(), current, self._measure)
            q = list(outcome.final_q) if outcome.final_q is not None else q
        return finish("STEP_LIMIT", f"no solution within {self.max_steps} steps")

    async def _plan(
        self,
        task_plan: TaskPlan,
        current: dict[int, Pose2],
        q: list[float],
        accept: Accept,
        tally: _Tally,
        index: int,
    ) -> StepOutcome:
        outcome = await self.motion.plan(
            task_plan, current, self.goal, q, accept=accept, index=index
        )
        tally.ik_s += outcome.ik_time_s
        tally.motion_s += outcome.motion_time_s
        return outcome

    async def _plan_rescue(
        self,
        task_plan: TaskPlan,
        current: dict[int, Pose2],
        q: list[float],
        stuck: list[int],
        accept: Accept,
        tally: _Tally,
        index: int,
        passed: dict[Key, str],
    ) -> StepOutcome | None:
        """A planned, accepted move of a neighbour that frees a grasp of ``stuck``, or None.

        ``passed``: why the motion layer passed over the step's own candidates (the
        make-room move's reason in the metrics).
        """
        room = self.options.grasp_room
        assert room is not None
        rescue = make_room_candidates(
            room, self.objects, current, self.goal, dict.fromkeys(stuck), self.options
        )
        if not rescue:
            return None
        alt = await self._plan(
            TaskPlan(
                tuple(rescue),
                GripperAction.CLOSE,
                GripperAction.CLOSE,
                need_buffer=any(c.buffers for c in rescue),
                graph=task_plan.graph,
            ),
            current,
            q,
            accept,
            tally,
            index,
        )
        if not alt.ok or accept(alt) is not None:
            return None
        alt.added, alt.passed, alt.rescued_for = ADDED_MAKE_ROOM, passed, tuple(stuck)
        return alt

    async def _make_room(
        self,
        task_plan: TaskPlan,
        current: dict[int, Pose2],
        q: list[float],
        why: str,
        outcome: StepOutcome,
        accept: Accept,
        tally: _Tally,
        index: int,
    ) -> tuple[StepOutcome, str | None]:
        """Before a repeat: move the neighbours that free a grasp, or let it through once.

        Returns the step to take, or a reason to stop (no step makes progress).
        """
        tally.refusals += 1
        assert outcome.step is not None
        stuck = [m.object_id for m in outcome.step.moves]
        refused = moves_key((m.object_id, m.to_buffer) for m in outcome.step.moves)
        passed = {**outcome.passed, refused: outcome.passed.get(refused, ADDED_PROGRESS)}
        alt = await self._plan_rescue(task_plan, current, q, stuck, accept, tally, index, passed)
        if alt is not None:
            return alt, None
        if "already had" in why or any(o in tally.excused for o in stuck):
            return outcome, (
                f"no step makes progress: the planned one is refused because {why}, and no "
                f"make-room move of objects {sorted(set(stuck))}'s neighbours could be planned"
            )
        # The task model saw room the motion layer did not find: one more buffer move per
        # object is let through, counted in the metrics.
        tally.excused.update(stuck)
        _log.warning("let through once: %s", why)
        outcome.added = outcome.added or ADDED_EXCUSED
        return outcome, None


def _room_kept(
    task_plan: TaskPlan,
    held: dict[int, set[int]],
    current: Mapping[int, Pose2],
    goal: Mapping[int, Pose2],
    options: TaskPlannerOptions,
) -> TaskPlan:
    """``task_plan`` without the candidates that put back what a make-room step moved.

    ``held`` (updated here): stuck object → neighbours moved out of its way. An object
    at its goal releases its neighbours. A candidate that moves a held neighbour to its
    goal is left out; when none is left, the stuck objects' own goal moves are offered.
    """
    tol = {"position_tol": options.position_tol, "angle_tol": options.angle_tol}
    for i in [i for i in held if current[i].close_to(goal[i], **tol)]:
        del held[i]
    out = set().union(*held.values()) - set(held) if held else set()
    if not out:
        return task_plan
    kept = [
        c
        for c in task_plan.candidates
        if not any(t.object_id in out and not t.to_buffer for t in (c.left, c.right))
    ]
    if len(kept) == len(task_plan.candidates):
        return task_plan
    if not kept:
        kept = [s for i in sorted(held) for s in single_candidates(ArmTask.move(i), current, goal)]
    keeping = sum(1 for c in task_plan.candidates[: task_plan.keeping] if c in kept)
    return dataclasses.replace(task_plan, candidates=tuple(kept), keeping=keeping)


def plan_metrics(
    steps: list[PlanStep],
    bounds: PlanBounds,
    tally: _Tally,
    world: World,
    *,
    wall_time_s: float,
    step_times_s: list[float],
) -> dict[str, Any]:
    """The plan metrics of ``sdar-plan/1``, the same for every caller.

    ``plan_time_s`` is task and motion planning wall time (execution and observation
    excluded); ``wall_time_s`` is the whole session; ``searched_actions`` is the
    actions of SDAR-T's order searched from the start table and ``added_actions`` the
    actions beyond it by reason (:mod:`.accounting`; they add up to ``actions -
    searched_actions`` on success).
    """
    modes: dict[str, int] = {}
    for s in steps:
        modes[s.mode] = modes.get(s.mode, 0) + 1
    return {
        "actions": sum(len(s.moves) for s in steps),
        "action_lower_bound": bounds.action_lower_bound,
        "single_arm_actions": bounds.single_arm_actions,
        "single_arm_actions_exact": bounds.mfvs_exact,
        "buffer_actions": sum(m.to_buffer for s in steps for m in s.moves),
        "searched_actions": tally.ledger.searched,
        "added_actions": dict(sorted(tally.ledger.added.items())),
        "steps": len(steps),
        "step_lower_bound": bounds.step_lower_bound,
        "makespan_s": round(
            sum(s.extra["trajectory"]["t"][-1] for s in steps if "trajectory" in s.extra), 4
        ),
        "arm_idle_fraction": arm_idle_fractions(s.extra for s in steps if "trajectory" in s.extra),
        "plan_time_s": round(tally.planning_s, 4),
        "wall_time_s": round(wall_time_s, 4),
        "ik_time_s": round(tally.ik_s, 4),
        "motion_time_s": round(tally.motion_s, 4),
        "execution_time_s": round(world.execution_time_s, 4),
        "step_plan_times_s": [round(t, 4) for t in step_times_s],
        "modes": modes,
        "progress_refusals": tally.refusals,
        "progress_excused": sorted(tally.excused),
        "replanned": list(world.replanned),
        "grasp_dependencies": tally.grasp,
    }


def stuck_message(plan: TaskPlan) -> str:
    """Why no object can be moved: the objects whose fingers have no room."""
    graph = plan.graph
    assert graph is not None
    waits = ", ".join(
        f"{i} waits for {sorted(js)}" for i, js in sorted(graph.grasp_successors.items())
    )
    return f"objects {sorted(graph.nodes)} still have to move but no grasp of any is free" + (
        f" ({waits})" if waits else ""
    )


def run_sync(coroutine: Coroutine[Any, Any, Any]) -> Any:
    """Drive a coroutine whose awaits all complete at once (no event loop needed)."""
    try:
        coroutine.send(None)
    except StopIteration as done:
        return done.value
    coroutine.close()
    raise RuntimeError("the session awaited something that did not complete at once")


def plan_only(
    instance: Instance,
    options: TaskPlannerOptions,
    motion: MotionLayer,
    *,
    q_start: list[float],
    max_steps: int | None = None,
    next_step: NextStep | None = None,
    on_step: Callable[[PlanStep], None] | None = None,
) -> SessionResult:
    """A whole plan of ``instance`` in the planner's own world model (no ROS, no waiting)."""
    session = RearrangeSession(
        instance.objects,
        instance.start,
        instance.goal,
        options,
        motion,
        q_start=q_start,
        max_steps=max_steps,
        next_step=next_step,
        on_step=on_step,
    )
    return run_sync(session.run())
