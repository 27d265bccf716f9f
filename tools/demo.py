"""make demo: the most complete real run this build can do, end to end, with artefacts.

This build has SDAR-T and SDAR-M (task planner and motion planner nodes); the
MuJoCo bridge and the UR driver shim are not in it yet. So the demo starts
task_planner_node and motion_planner_node as separate processes, sends one
plan-only Rearrange goal over DDS for a built-in 12-object mixed instance,
prints progress per step, checks the returned plan with the independent plan
checker (sdar validate), and writes out/demo/: the plan JSON, a summary and
top-down pictures of start and goal with the dependency graph drawn.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "out" / "demo"
NODE_START_TIMEOUT = 30.0
REARRANGE_TIMEOUT = 600.0


def _draw(instance, limits, poses, graph_edges, title, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Polygon
    from sdar_task_planner.arrangement import Shape
    from sdar_task_planner.geometry import rectangle_corners

    fig, ax = plt.subplots(figsize=(6, 7))
    ws = limits.x_range, limits.y_range
    ax.add_patch(
        Polygon(
            [
                (ws[0][0], ws[1][0]),
                (ws[0][1], ws[1][0]),
                (ws[0][1], ws[1][1]),
                (ws[0][0], ws[1][1]),
            ],
            fill=False,
            ls="--",
            color="grey",
        )
    )
    for oid, spec in instance.objects.items():
        p = poses[oid]
        if spec.shape is Shape.CYLINDER:
            ax.add_patch(Circle((p.x, p.y), spec.size[0] / 2, alpha=0.6))
        else:
            ax.add_patch(Polygon(rectangle_corners(spec, p), alpha=0.6))
        ax.text(p.x, p.y, str(oid), ha="center", va="center", fontsize=9)
    for i, j in graph_edges:
        a, b = poses[i], poses[j]  # i waits for j
        ax.annotate(
            "",
            xy=(b.x, b.y),
            xytext=(a.x, a.y),
            arrowprops={"arrowstyle": "->", "color": "red", "lw": 1.2},
        )
    ax.set_xlim(ws[0][0] - 0.03, ws[0][1] + 0.03)
    ax.set_ylim(ws[1][0] - 0.03, ws[1][1] + 0.03)
    ax.set_aspect("equal")
    ax.set_title(title)
    ax.set_xlabel("x [m] (left arm → right arm)")
    ax.set_ylabel("y [m]")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def _start(package: str, executable: str, env: dict, *args: str) -> subprocess.Popen:
    exe = REPO / "install" / package / "lib" / package / executable
    log = open(OUT / f"{executable}.log", "w")
    return subprocess.Popen(
        [str(exe), *args], stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True
    )


def _wait(node, future, timeout: float):
    import rclpy

    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
    return future.result() if future.done() else None


def main() -> int:
    """Run the demo; exit 0 only when the plan succeeds and passes the checker."""
    import rclpy
    from rclpy.action import ActionClient
    from sdar_motion_planner.cell import load_cell
    from sdar_motion_planner.validate import PlanViolation, validate_plan
    from sdar_task_planner.conversions import arrangement_to_msg
    from sdar_task_planner.dependency_graph import build_dependency_graph
    from sdar_task_planner.generators import generate

    from sdar_interfaces.action import Rearrange

    OUT.mkdir(parents=True, exist_ok=True)
    cell = load_cell(REPO / "config" / "cell.yaml")
    instance = generate("M", 12, 1, cell.tabletop)
    print(f"[demo] instance {instance.name}: 12 objects, mixed chains and cycles")
    env = dict(
        os.environ,
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        ROS_DOMAIN_ID=os.environ.get("ROS_DOMAIN_ID", "42"),
    )
    os.environ.update(env)
    plan_file = OUT / "plan.json"
    procs = [
        _start(
            "sdar_task_planner", "task_planner_node", env, "--ros-args", "-p", f"output_dir:={OUT}"
        ),
        _start("sdar_motion_planner", "motion_planner_node", env),
    ]
    try:
        rclpy.init()
        node = rclpy.create_node("sdar_demo")
        client = ActionClient(node, Rearrange, "/sdar/rearrange")
        if not client.wait_for_server(timeout_sec=NODE_START_TIMEOUT):
            print("[demo] error: /sdar/rearrange did not come up", file=sys.stderr)
            return 1
        goal = Rearrange.Goal(
            goal=arrangement_to_msg(instance.objects, instance.goal),
            start=arrangement_to_msg(instance.objects, instance.start),
            mode=Rearrange.Goal.PLAN_ONLY,
            plan_file=str(plan_file),
            allow_fallbacks=True,
        )

        def on_feedback(msg) -> None:
            f = msg.feedback
            print(
                f"[demo] step {f.step_index}: planning, {f.objects_remaining} object(s) "
                f"left ({f.message})",
                flush=True,
            )

        t0 = time.monotonic()
        handle = _wait(
            node, client.send_goal_async(goal, feedback_callback=on_feedback), NODE_START_TIMEOUT
        )
        if handle is None or not handle.accepted:
            print("[demo] error: Rearrange goal not accepted", file=sys.stderr)
            return 1
        wrapped = _wait(node, handle.get_result_async(), REARRANGE_TIMEOUT)
        wall = time.monotonic() - t0
        client.destroy()
        node.destroy_node()
        rclpy.shutdown()
    finally:
        for proc in procs:
            proc.terminate()
        for proc in procs:
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
    if wrapped is None:
        print("[demo] error: no Rearrange result in time", file=sys.stderr)
        return 1
    result = wrapped.result
    if result.status != Rearrange.Result.SUCCEEDED:
        print(f"[demo] Rearrange failed: {result.message}", file=sys.stderr)
        return 1
    doc = json.loads(plan_file.read_text())
    try:
        validate_plan(instance, doc, cell)
        verdict = "passes sdar validate (collision-free, within limits, every object at its goal)"
        valid = True
    except PlanViolation as err:
        verdict, valid = f"FAILS sdar validate: {err}", False
    for step in doc["steps"]:
        moves = ", ".join(
            f"{m['arm']} arm moves {m['object']}{' to a buffer' if m['buffer'] else ''}"
            for m in step["moves"]
        )
        print(
            f"[demo] step {step['index']} ({step['kind']}, {step['mode']}): {moves}; "
            f"planned in {step['plan_time_s']:.2f} s, motion "
            f"{step['trajectory']['t'][-1]:.1f} s"
        )
    graph = build_dependency_graph(
        instance.objects, instance.start, instance.goal, margin=cell.tabletop.clearance
    )
    _draw(
        instance,
        cell.tabletop,
        instance.start,
        graph.edges(),
        "start: arrow i -> j when the goal of i overlaps j",
        OUT / "start.png",
    )
    _draw(instance, cell.tabletop, instance.goal, [], "goal", OUT / "goal.png")
    m = result.metrics
    times = doc["metrics"]["step_plan_times_s"]
    summary = {
        "instance": instance.name,
        "success": valid,
        "steps": m.steps,
        "step_lower_bound": m.step_lower_bound,
        "actions": m.actions,
        "single_arm_optimum": m.single_arm_actions,
        "makespan_s": round(m.makespan_s, 2),
        "planning_time_s": round(m.plan_time_s, 3),
        "step_plan_times_s": times,
        "modes": doc["metrics"]["modes"],
        "wall_time_s": round(wall, 2),
        "validation": verdict,
        "not_in_this_build": "MuJoCo simulation and execution through the UR driver shim",
    }
    (OUT / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(
        f"[demo] {m.steps} steps (lower bound {m.step_lower_bound}), {m.actions} actions "
        f"(single-arm optimum {m.single_arm_actions}), makespan {m.makespan_s:.1f} s, "
        f"planning {m.plan_time_s:.2f} s; modes {doc['metrics']['modes']}"
    )
    print(f"[demo] the plan {verdict}")
    print("[demo] not in this build yet: MuJoCo simulation, execution through the driver shim")
    print(f"[demo] wrote {OUT}/plan.json, summary.json, start.png, goal.png")
    return 0 if valid else 1


if __name__ == "__main__":
    sys.exit(main())
