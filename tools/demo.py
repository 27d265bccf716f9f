"""make demo: the most complete real run this build can do, end to end, with artefacts.

This build has SDAR-T (task planner node and core) and the cell model (IK,
collision); SDAR-M motion planning, the MuJoCo bridge and the driver shim are
not in it yet. So the demo: starts the real task_planner_node as its own
process, asks it over DDS for the first step of a built-in 12-object mixed
instance, plans every step with SDAR-T (symbolic: it assumes each step
succeeds), checks every step's grasp poses with the cell's IK for both arms,
and writes out/demo/: the plan JSON, a summary and top-down pictures of start
and goal with the dependency graph drawn.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "out" / "demo"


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


def main() -> int:
    """Run the demo; exit 0 only when every step's grasps are reachable."""
    import rclpy
    from sdar_motion_planner.arm_ik import arm_ik, top_down_tcp
    from sdar_motion_planner.cell import load_cell
    from sdar_motion_planner.cli import task_only_document
    from sdar_task_planner.conversions import arrangement_to_msg
    from sdar_task_planner.dependency_graph import build_dependency_graph
    from sdar_task_planner.generators import generate
    from sdar_task_planner.plan_format import write_plan

    from sdar_interfaces.msg import ArmState
    from sdar_interfaces.srv import PlanTask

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
    exe = REPO / "install" / "sdar_task_planner" / "lib" / "sdar_task_planner" / "task_planner_node"
    log = open(OUT / "task_planner_node.log", "w")
    node_proc = subprocess.Popen(
        [str(exe)], stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True
    )
    try:
        rclpy.init()
        node = rclpy.create_node("sdar_demo")
        client = node.create_client(PlanTask, "/sdar/plan_task")
        if not client.wait_for_service(timeout_sec=30.0):
            print("[demo] error: /sdar/plan_task did not come up", file=sys.stderr)
            return 1
        req = PlanTask.Request()
        req.current = arrangement_to_msg(instance.objects, instance.start)
        req.goal = arrangement_to_msg(instance.objects, instance.goal)
        req.left_state = ArmState(arm="left", object_id=-1)
        req.right_state = ArmState(arm="right", object_id=-1)
        future = client.call_async(req)
        rclpy.spin_until_future_complete(node, future, timeout_sec=30.0)
        resp = future.result()
        if resp is None:
            print("[demo] error: no answer from /sdar/plan_task", file=sys.stderr)
            return 1
        print(
            f"[demo] task_planner_node (separate process, over DDS): "
            f"{len(resp.plan.candidates)} candidates for step 0, cycles "
            f"{[list(c.ids) for c in resp.graph.cycles]}, chains "
            f"{[list(c.ids) for c in resp.graph.chains]}, independent "
            f"{list(resp.graph.independent)}"
        )
        node.destroy_node()
        rclpy.shutdown()
    finally:
        node_proc.terminate()
        node_proc.wait(10)
        log.close()

    doc, ok = task_only_document(instance, cell.tabletop, REPO / "config" / "cell.yaml", 0)
    # Every pick and place pose must be reachable top-down by the arm assigned to it.
    unreachable = []
    for step in doc["steps"]:
        for mv in step["moves"]:
            spec = instance.objects[mv["object"]]
            z = max(spec.height - cell.grasp_depth, 0.5 * spec.height)
            for pose in (mv["from"], mv["to"]):
                _, usable = arm_ik(
                    cell, mv["arm"], top_down_tcp([pose[0]], [pose[1]], [z], [pose[2]])
                )
                if not usable.any():
                    unreachable.append((step["index"], mv["arm"], mv["object"]))
    for step in doc["steps"]:
        moves = ", ".join(
            f"{m['arm']} arm moves {m['object']}{' to a buffer' if m['buffer'] else ''}"
            for m in step["moves"]
        )
        print(f"[demo] step {step['index']} ({step['kind']}): {moves}")
    write_plan(doc, OUT / "plan.json")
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
    m = doc["metrics"]
    summary = {
        "instance": instance.name,
        "success": ok and not unreachable,
        "steps": m["steps"],
        "step_lower_bound": m["step_lower_bound"],
        "actions": m["actions"],
        "single_arm_optimum": m["single_arm_actions"],
        "unreachable_grasps": unreachable,
        "what_ran": "task planner node over DDS + SDAR-T symbolic plan + IK reachability check",
        "not_in_this_build": "SDAR-M motion planning, MuJoCo execution, UR driver shim",
    }
    (OUT / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(
        f"[demo] {m['steps']} steps (lower bound {m['step_lower_bound']}), {m['actions']} "
        f"actions (single-arm optimum {m['single_arm_actions']}); every grasp "
        f"{'reachable' if not unreachable else 'NOT reachable: ' + str(unreachable)}"
    )
    print("[demo] not in this build yet: motion planning (SDAR-M), simulation, execution")
    print(f"[demo] wrote {OUT}/plan.json, summary.json, start.png, goal.png")
    return 0 if summary["success"] else 1


if __name__ == "__main__":
    sys.exit(main())
