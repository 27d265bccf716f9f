"""Asynchronous plans (sdar-timelines/1): per-arm timelines that hold at their real times."""

import copy
import dataclasses
import json

import numpy as np
import pytest
from sdar_motion_planner.async_schedule import AsyncScheduler, make_asynchronous
from sdar_motion_planner.tamp import plan_instance
from sdar_motion_planner.validate import PlanViolation, arm_moving, validate_plan
from sdar_sim_bridge.replay import replay_plan
from sdar_task_planner.generators import generate
from sdar_task_planner.grasp_constraints import GraspRoom
from sdar_task_planner.plan_format import ASYNC_MODE, TIMELINES_FORMAT, read_plan, write_plan

from sdar_motion_planner import async_schedule


@pytest.fixture(scope="module")
def instance(cell):
    # D7-s0 of the paper suite: its five steps run as one block, grippers acting while
    # the other arm moves (S4-s0, used before, has no block with the draws seeded by the
    # step's question).
    return generate("D", 7, 0, cell.tabletop, room=GraspRoom(cell))


@pytest.fixture(scope="module")
def plans(cell, instance):
    result = plan_instance(instance, cell, seed=0)
    assert result.success, result.message
    sync = json.loads(json.dumps(result.document(instance, cell)))
    return sync, make_asynchronous(sync, instance, cell)


def _moves(doc):
    return sorted((m["arm"], m["object"], tuple(m["to"])) for s in doc["steps"] for m in s["moves"])


def _blocks(doc):
    return [s for s in doc["steps"] if s["mode"] == ASYNC_MODE]


def test_asynchronous_plan_is_valid_shorter_and_really_asynchronous(cell, instance, plans):
    sync, doc = plans
    validate_plan(instance, doc, cell)
    assert doc["timelines"]["format"] == TIMELINES_FORMAT
    assert doc["metrics"]["synchronous_makespan_s"] == sync["metrics"]["makespan_s"]
    assert doc["metrics"]["makespan_s"] <= sync["metrics"]["makespan_s"]
    # Every move of the synchronous plan is carried out, by the same arm, once.
    assert _moves(doc) == _moves(sync)
    blocks = _blocks(doc)
    assert blocks, "no step was merged into an asynchronous block"
    # Somewhere a gripper acts while the other arm moves: the timelines are not in step.
    overlapping = 0
    for b in blocks:
        t = np.asarray(b["trajectory"]["t"])
        qd = np.asarray(b["trajectory"]["qd"])
        for e in b["gripper_events"]:
            k = int(np.searchsorted(t, e["t"] - 1e-9))
            other = "right" if e["arm"] == "left" else "left"
            assert not arm_moving(qd, e["arm"])[k], "a gripper acts while its own arm moves"
            overlapping += bool(arm_moving(qd, other)[k])
    assert overlapping > 0


def test_the_scheduled_motions_keep_the_planners_clearance(cell, monkeypatch):
    """Every state of the asynchronous plan keeps SDAR-M's collision margin (3 mm), as every
    state SDAR-M plans does — not only the checker's 0 mm: at 0 a carried object grazed
    another between two checked states in the mesh replay (R30-s0 of scale), and M6-s0 of
    quick, scheduled at 0, brings the arms within 3 mm of each other."""
    from sdar_motion_planner.collision import CollisionScene
    from sdar_motion_planner.motion_types import MotionOptions

    from sdar_motion_planner import validate

    instance = generate("M", 6, 0, cell.tabletop, room=GraspRoom(cell))
    result = plan_instance(instance, cell, seed=0)
    assert result.success, result.message
    sync = json.loads(json.dumps(result.document(instance, cell)))
    doc = make_asynchronous(sync, instance, cell)
    margin = MotionOptions().collision_margin
    assert margin > 0
    monkeypatch.setattr(
        validate, "CollisionScene", lambda c, objects: CollisionScene(c, objects, margin=margin)
    )
    validate_plan(instance, sync, cell)  # SDAR-M's own steps do
    validate_plan(instance, doc, cell)


def test_no_block_takes_longer_than_its_steps_as_planned(plans):
    """Each block of the asynchronous plan (one step or several) ends no later than its
    synchronous steps one after the other, and the steps are carried out in order."""
    sync, doc = plans
    planned = {s["index"]: float(s["trajectory"]["t"][-1]) for s in sync["steps"]}
    for block in doc["steps"]:
        took = float(block["trajectory"]["t"][-1])
        assert took <= sum(planned[i] for i in block["steps"]) + 1e-6, block["steps"]
    order = [i for block in doc["steps"] for i in block["steps"]]
    assert order == sorted(planned)


def test_a_schedule_longer_than_synchronous_gives_the_synchronous_steps(
    cell, instance, plans, monkeypatch
):
    """Whatever the scheduler's placements, the plan is never longer than the synchronous
    one: here every arm's part waits 20 s before it sets off and steps may join a block
    however late they end there; blocks of several steps are built, and the plan comes
    out as the synchronous steps."""
    sync, _ = plans
    wait = 2000  # samples of 10 ms

    def late(chunk):
        def pad(x, value):
            return np.vstack([np.repeat(value, wait, axis=0), x])

        events = [{**e, "t": round(e["t"] + wait * 0.01, 6)} for e in chunk.events]
        return dataclasses.replace(
            chunk, q=pad(chunk.q, chunk.q[:1]), qd=pad(chunk.qd, 0 * chunk.qd[:1]),
            qdd=pad(chunk.qdd, 0 * chunk.qdd[:1]), events=events, timing="own",
        )  # fmt: skip

    merged = []
    block_step = AsyncScheduler._block_step

    def spy(self, block, index):
        merged.append(len(block.steps))
        return block_step(self, block, index)

    monkeypatch.setattr(
        AsyncScheduler, "_own_mixes", lambda self, step, chunks: [[late(c) for c in chunks]]
    )
    for name in ("_detour", "_place"):  # only the late chunks are placed
        monkeypatch.setattr(AsyncScheduler, name, lambda self, *args: None)
    monkeypatch.setattr(async_schedule, "_samples", lambda step: 10**9)  # no per-step rule
    monkeypatch.setattr(AsyncScheduler, "_block_step", spy)
    doc = make_asynchronous(sync, instance, cell)
    assert max(merged) > 1, "no block of several steps was built"
    validate_plan(instance, doc, cell)
    assert doc["metrics"]["makespan_s"] == pytest.approx(sync["metrics"]["makespan_s"], abs=1e-3)
    assert [s["steps"] for s in doc["steps"]] == [[s["index"]] for s in sync["steps"]]
    assert set(doc["timelines"]["chunks"]) == {"planned"}
    assert [s["trajectory"] for s in doc["steps"]] == [s["trajectory"] for s in sync["steps"]]


def test_asynchronous_plan_file_round_trip_and_mesh_replay(cell, instance, plans, tmp_path):
    _, doc = plans
    path = tmp_path / "async.json"
    write_plan(doc, path, compact=True)
    back = read_plan(path)
    assert back["timelines"] == doc["timelines"]
    validate_plan(instance, back, cell)
    replay = replay_plan(back, instance, cell)
    assert replay.holds, replay.to_dict()
    assert replay.contact_count == 0
    assert replay.worst_position_error <= 0.005


@pytest.mark.parametrize("tamper", ["moving_gripper", "collision", "object_twice"])
def test_validator_rejects_broken_asynchronous_blocks(cell, instance, plans, tamper):
    _, doc = plans
    bad = copy.deepcopy(doc)
    block = _blocks(bad)[0]
    traj = block["trajectory"]
    qd = np.asarray(traj["qd"])
    t = np.asarray(traj["t"])
    if tamper == "moving_gripper":
        # Move a grasp to an instant where its arm is moving.
        e = next(e for e in block["gripper_events"] if e["action"] == "close")
        moving = np.flatnonzero(arm_moving(qd, e["arm"]) & (t < e["t"]))
        e["t"] = float(t[moving[len(moving) // 2]])
        expected = "acts while its arm moves"
    elif tamper == "collision":
        # The left arm's shoulder lift driven towards the table for the whole block.
        for q in traj["q"]:
            q[1] = 0.0
            q[2] = 0.0
        for key in ("qd", "qdd"):
            traj[key] = [[0.0] * 6 + row[6:] for row in traj[key]]
        expected = "collision|not start where|not on object"
    else:
        # One move listed twice: the second is never carried out.
        block["moves"].append(dict(block["moves"][0]))
        expected = "never carried out"
    with pytest.raises(PlanViolation, match=expected):
        validate_plan(instance, bad, cell)
