"""SDAR-M's motion flows through its waypoints and stops only where a gripper acts."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from sdar_motion_planner.arm_ik import arm_ik, top_down_tcp
from sdar_motion_planner.path_planning import densify, polyline_free
from sdar_motion_planner.sdar_m import MotionOptions, MotionPlanner
from sdar_motion_planner.tamp import plan_instance
from sdar_motion_planner.timing import (
    concatenate,
    distinct_waypoints,
    time_segments,
    via_velocities,
)
from sdar_motion_planner.validate import validate_plan
from sdar_task_planner.generators import GeneratorOptions, generate
from sdar_task_planner.grasp_constraints import GraspRoom
from sdar_task_planner.instance_io import load_instance

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def example(cell):
    return load_instance(REPO / "config" / "instances" / "running_example.yaml", cell.tabletop)


@pytest.fixture(scope="module")
def plans(cell, example):
    """The running example planned flowing and, for reference, rest to rest."""
    out = {}
    for blend in (True, False):
        result = plan_instance(example, cell, seed=0, motion_options=MotionOptions(blend=blend))
        assert result.success, result.message
        out[blend] = json.loads(json.dumps(result.document(example, cell)))
    return out


def _at_rest(traj):
    return np.abs(np.asarray(traj["qd"])).max(axis=1) < 1e-9


def test_arms_stop_where_a_gripper_acts_not_at_every_waypoint(cell, example, plans):
    doc = plans[True]
    validate_plan(example, doc, cell)
    for step in doc["steps"]:
        traj = step["trajectory"]
        t, rest = np.asarray(traj["t"]), _at_rest(traj)
        assert rest[0] and rest[-1]
        for e in step["gripper_events"]:  # both arms still while a gripper acts
            k = int(np.argmin(np.abs(t - e["t"])))
            assert rest[k], f"step {step['index']}: arms moving at the {e['action']} at {e['t']}"
    # Elsewhere the arms stop only at corners where stopping is quicker: the rest-to-rest
    # plan stops at every waypoint, more than twice as often.
    stops_rest = sum(
        int(np.sum(_at_rest(s["trajectory"])[1:] & ~_at_rest(s["trajectory"])[:-1]))
        for s in plans[False]["steps"]
    )
    stops_flow = sum(
        int(np.sum(_at_rest(s["trajectory"])[1:] & ~_at_rest(s["trajectory"])[:-1]))
        for s in doc["steps"]
    )
    assert stops_flow * 2 < stops_rest


def test_flowing_plan_is_shorter_and_as_valid(cell, example, plans):
    validate_plan(example, plans[False], cell)
    flowing, at_rest = plans[True]["metrics"], plans[False]["metrics"]
    assert flowing["actions"] == at_rest["actions"]
    assert flowing["makespan_s"] < 0.85 * at_rest["makespan_s"]


def test_gripper_dwell_is_the_2f85_travel_at_full_speed_plus_settling(cell, plans):
    settle = MotionOptions().gripper_settle
    speed = 2.0 * cell.gripper.max_speed  # opening change [m/s]: both pads move
    assert speed == pytest.approx(0.150)  # Robotiq driver's gripper_max_speed
    checked = 0
    for step in plans[True]["steps"]:
        traj = step["trajectory"]
        t, rest = np.asarray(traj["t"]), _at_rest(traj)
        for e in step["gripper_events"]:
            if e["action"] != "close":
                continue
            k = int(np.argmin(np.abs(t - e["t"])))
            end = k + int(np.argmax(~rest[k:]))  # the arms move on
            move = next(m for m in step["moves"] if m["arm"] == e["arm"])
            assert move["object"] == e["object"]
            opening = max(
                o["opening"]
                for o in step["gripper_events"]
                if o["arm"] == e["arm"] and o["action"] == "open" and o["t"] > e["t"]
            )
            dwell = (opening - e["opening"]) / speed + settle
            assert t[end] - t[k] == pytest.approx(dwell, abs=0.02)
            checked += 1
    assert checked >= 5


def test_a_flowing_curve_that_collides_slows_down_to_the_checked_line(cell):
    """Random polylines over a packed table whose straight segments are free: where
    the flowing curve between them touches something, the checked timing passes the
    waypoints slower (at rest at worst) and is collision-free."""
    inst = generate(
        "M",
        12,
        0,
        cell.tabletop,
        GeneratorOptions(density=1.0, packed=True, jitter=0.0),
        room=GraspRoom(cell),
    )
    planner = MotionPlanner(cell, inst.objects)
    planner._scene_state(inst.start, openings=planner.openings)
    scene, limits = planner.scene, planner._limits
    rng = np.random.default_rng(0)
    poses = list(inst.start.values())
    found = 0
    for _ in range(400):
        picks = [poses[i] for i in rng.choice(len(poses), 3)]
        tcp = top_down_tcp(
            [p.x for p in picks],
            [p.y for p in picks],
            rng.uniform(0.08, 0.2, 3),
            rng.uniform(-np.pi, np.pi, 3),
        )
        q, ok = arm_ik(cell, "left", tcp, seed=cell.home)
        if not ok.any(axis=1).all():
            continue
        w, prev = [], cell.home
        for k in range(3):
            b = int(np.argmin(np.where(ok[k], np.abs(q[k] - prev).max(axis=1), np.inf)))
            prev = q[k, b]
            w.append(np.concatenate([prev, cell.home]))
        w = distinct_waypoints(np.array(w))
        if not polyline_free(scene, w, 0.01):
            continue
        unchecked = concatenate(
            time_segments(w, limits, velocities=via_velocities(w, limits), dt=0.01)
        )
        if not scene.in_collision_batch(densify(unchecked.q)).any():
            continue
        found += 1
        checked = planner._timed_checked(w)
        assert checked is not None
        assert not scene.in_collision_batch(densify(checked.q)).any()
        assert checked.duration > unchecked.duration
        if found == 3:
            break
    assert found == 3, "no flowing curve over the packed table touched anything"


def test_rest_to_rest_is_an_option(cell, example):
    middle = 0.5 * (cell.home_q + cell.retract_q)  # on the straight line: flowing passes it
    w = np.stack([cell.home_q, middle, cell.retract_q])
    for blend in (True, False):
        planner = MotionPlanner(cell, example.objects, replace(MotionOptions(), blend=blend))
        timed = planner._timed_checked(w)
        k = int(np.argmin(np.abs(timed.q - middle).max(axis=1)))
        assert bool(np.abs(timed.qd[k]).max() > 0.5) == blend


def test_in_a_sequential_step_the_idle_arm_retracts_while_the_other_sets_off(cell, example, plans):
    """The running example has sequential steps: one arm acts while the other stands at
    retract. The arm that is to wait moves there during the acting arm's transit, and
    the first arm retracts while the second sets off — not one after the other."""
    doc = plans[True]
    validate_plan(example, doc, cell)
    sequential = [s for s in doc["steps"] if s["mode"] == "sequential"]
    assert sequential
    moved = 0  # steps whose waiting arm had to move to where it waits
    for step in sequential:
        t = np.asarray(step["trajectory"]["t"])
        qd = np.abs(np.asarray(step["trajectory"]["qd"]))
        both = (qd[:, :6].max(axis=1) > 1e-6) & (qd[:, 6:].max(axis=1) > 1e-6)
        events = step["gripper_events"]
        closes = sorted(e["t"] for e in events if e["action"] == "close")
        first_place = min(e["t"] for e in events if e["action"] == "open" and e["t"] > closes[0])
        second = next(e["arm"] for e in events if e["action"] == "close" and e["t"] == closes[-1])
        waits = slice(0, 6) if second == "left" else slice(6, 12)
        q = np.asarray(step["trajectory"]["q"])
        k = int(np.searchsorted(t, closes[0]))
        if np.abs(q[k, waits] - q[0, waits]).max() > 1e-6:  # not already where it waits
            moved += 1
            assert both[t < closes[0]].any(), f"step {step['index']}: the other arm retracts first"
        between = (t > first_place) & (t < closes[-1])
        assert both[between].any(), f"step {step['index']}: the second arm waits for the first"
    assert moved, "no sequential step had its waiting arm move"
