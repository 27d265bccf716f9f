"""The collision scene as a step's phases see it, and the key configurations of a step.

:class:`PlannerState` holds what every part of SDAR-M shares (cell, objects, options,
collision scene, finger openings) and sets the scene to a moment of a step: which
objects stand where, which ones the grippers hold, how wide the fingers are open.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping

import numpy as np
import numpy.typing as npt
from sdar_description.cell import Cell
from sdar_task_planner.arrangement import ObjectSpec, Pose2
from sdar_task_planner.order_following import OrderState
from sdar_task_planner.sdar_t import ARMS

from .collision import CollisionScene
from .grasps import Grasp
from .motion_types import ArmOption, Idle, MotionOptions, Stage


class PlannerState:
    """SDAR-M's shared state; the planner's concerns are mixins over it.

    Attributes:
        cell: the cell.
        objects: every object's shape, by id.
        options: SDAR-M options.
        rng: the one generator buffers are sampled with; path_rng: OMPL's seeds.
        scene: collision scene, set per check by :meth:`_scene_state`.
        lower, upper: joint bounds (12,) [rad] for path planning.
        openings: finger opening [m] each gripper was last left at.
        order: the task plan's searched order for the step being planned (or None) and
            ``keeping``: the candidates that follow it (their keys).
        buffers: the buffer poses found for the step being planned, per candidate's
            objects and buffered object (:meth:`~.buffer_choice.BufferChoice._buffer_targets`).
        spare_buffers: offer the rest of each buffer draw too (a failed step's second try).
    """

    cell: Cell
    objects: dict[int, ObjectSpec]
    options: MotionOptions
    rng: np.random.Generator
    path_rng: np.random.Generator
    spare_buffers: bool
    scene: CollisionScene
    lower: npt.NDArray[np.float64]
    upper: npt.NDArray[np.float64]
    openings: dict[str, float]
    _finger_room: float
    _grasps: dict[int, list[Grasp]]
    _grasp_bits: dict[int, list[int]]
    _grasp_directions: dict[int, int]
    order: OrderState | None = None
    keeping: frozenset[tuple[tuple[int, bool], ...]] = frozenset()
    buffers: dict[tuple, tuple[list[Pose2], list[Pose2] | None]]

    def _scene_state(
        self,
        on_table: Mapping[int, Pose2],
        held: Mapping[str, ArmOption] | None = None,
        openings: Mapping[str, float] | None = None,
    ) -> None:
        """Objects at ``on_table``, ``held`` ones in hand, other fingers at ``openings``.

        An arm missing from ``openings`` keeps the opening it was last left at.
        """
        for arm in ARMS:
            self.scene.detach(arm)
        self.scene.set_object_poses(on_table)
        for arm, opt in (held or {}).items():
            self.scene.set_fingers(arm, opt.grasp.width)
            self.scene.attach(arm, opt.object_id, np.linalg.inv(opt.grasp.object_T_tcp))
        for arm in ARMS:
            if arm not in (held or {}):
                self.scene.set_fingers(arm, (openings or {}).get(arm, self.openings[arm]))

    def _all_free(
        self,
        qs: Iterable[npt.NDArray[np.float64]],
        on_table: Mapping[int, Pose2],
        *,
        held: Mapping[str, ArmOption] | None = None,
        openings: Mapping[str, float] | None = None,
    ) -> bool:
        """True when every configuration of ``qs`` is free in the given scene state."""
        self._scene_state(on_table, held=held, openings=openings)
        return not any(self.scene.in_collision(q) for q in qs)

    def _grasp_openings(self, options: Mapping[str, ArmOption]) -> dict[str, float]:
        """Each arm's finger opening once the acting ones are pre-shaped for ``options``."""
        return {a: options[a].grasp.opening if a in options else self.openings[a] for a in ARMS}

    def _openings_free(
        self,
        q: np.ndarray,
        on_table: Mapping[int, Pose2],
        old: Mapping[str, float],
        new: Mapping[str, float],
    ) -> bool:
        """True when ``q`` is collision-free for every mix of old and new finger openings."""
        moving = [a for a in ARMS if abs(old[a] - new[a]) > 1e-9]
        for mix in itertools.product((False, True), repeat=len(moving)):
            openings = dict(old)
            openings.update({a: new[a] for a, use_new in zip(moving, mix, strict=True) if use_new})
            if not self._all_free([q], on_table, openings=openings):
                return False
        return True

    def _configs(
        self,
        options: Mapping[str, ArmOption],
        stage: Stage,
        q_start: npt.NDArray[np.float64],
        *,
        idle: Idle = Idle.STAY,
    ) -> np.ndarray:
        """12 joints [rad]: the acting arms at ``stage``, the others as ``idle`` says."""
        q = q_start.copy()
        for k, arm in enumerate(ARMS):
            if arm in options:
                q[6 * k : 6 * k + 6] = options[arm].q[stage]
            elif idle is Idle.RETRACT:
                q[6 * k : 6 * k + 6] = self.cell.retract
        return q

    def _arm_stages(
        self, options: Mapping[str, ArmOption], stages: Mapping[str, Stage | None]
    ) -> np.ndarray:
        """12 joints, each arm at key configuration ``stages[arm]`` (None: retract)."""
        q = np.empty(12)
        for k, arm in enumerate(ARMS):
            stage = stages[arm]
            q[6 * k : 6 * k + 6] = self.cell.retract if stage is None else options[arm].q[stage]
        return q
