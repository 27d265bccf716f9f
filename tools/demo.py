"""make demo: a 12-object mixed instance rearranged in MuJoCo by every node as its own process.

Starts the recorder (MCAP of the whole run), sim_bridge_node (MuJoCo, the UR driver topics),
ur_driver_shim_node, motion_planner_node, task_planner_node, cell_state_publisher
(/robot_description, /tf) and scene_markers (/sdar/markers), sends one Rearrange goal in
EXECUTE mode over DDS, prints progress per step and a summary, and writes out/demo/: the
executed plan (sdar-plan/1), run.mcap (every topic of the run, opens in Foxglove), the
dependency-graph pictures of the executed plan (figures/, as ``sdar plan --figures``), the
frames of the execution and an animated GIF of them, top-down pictures of the start (with the
dependency graph), goal and final arrangements, and summary.json (with the recording's
message counts per topic and time range). Exits 0 only when every object is within tolerance
of its goal in the simulation; stops every process it started.

Frames (640 x 480, UR5e and 2F-85 meshes) come from a headless replay of the executed plan
in the mesh simulation after the run (SDAR_DEMO_LIVE_FRAMES=1: rendered live by the bridge).

Environment: SDAR_DEMO_RTF (real-time factor of the simulation, default 2),
SDAR_DEMO_CATEGORY (instance category, default M), SDAR_DEMO_OBJECTS (number of objects,
default 12), SDAR_DEMO_SEED (instance seed, default 1), SDAR_DEMO_OUT (output directory,
default out/demo; emptied first), SDAR_DEMO_FRAMES (0: no frames and no GIF, default 1),
SDAR_DEMO_ASYNC (1: the Rearrange goal is ``asynchronous`` — the plan runs as blocks of
per-arm timelines, each arm on its own driver; 0: step by step; default 1), ROS_DOMAIN_ID
(default 42).
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
OUT = Path(os.environ.get("SDAR_DEMO_OUT", REPO / "out" / "demo")).resolve()
RECORDING = "run.mcap"
NODE_START_TIMEOUT = 30.0
REARRANGE_TIMEOUT = 1800.0
POSITION_TOL = 0.01  # [m] within the task planner's execution tolerance
ANGLE_TOL = 0.05  # [rad]
FRAME_CAMERA = "oblique"
FRAME_SIZE = (640, 480)  # [px] width, height
FRAME_PERIOD = 0.5  # [s] of simulated time between frames
PHASES = {0: "observing", 1: "task planning", 2: "motion planning", 3: "executing"}
# SDAR async (per-arm timelines, each arm on its own driver); SDAR_DEMO_ASYNC=0: step by step.
ASYNCHRONOUS = os.environ.get("SDAR_DEMO_ASYNC", "1") != "0"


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


def _start(package: str, executable: str, env: dict, **params) -> subprocess.Popen:
    exe = REPO / "install" / package / "lib" / package / executable
    args = [str(exe)]
    if params:
        args.append("--ros-args")
        for key, value in params.items():
            args += ["-p", f"{key}:={value}"]
    log = open(OUT / f"{executable}.log", "w")
    return subprocess.Popen(
        args, stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True
    )


def _stop_all(procs: list[subprocess.Popen]) -> None:
    for proc in procs:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
    for proc in procs:
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)


def _spin_until(node, done, timeout: float) -> bool:
    import rclpy

    deadline = time.monotonic() + timeout
    while not done():
        if time.monotonic() > deadline:
            return False
        rclpy.spin_once(node, timeout_sec=0.05)
    return True


def _replay_frames(plan_file: Path, instance, cell, frames_dir: Path) -> dict | None:
    """Frames of the executed plan replayed headless in the mesh simulation; its report."""
    from PIL import Image
    from sdar_sim_bridge.replay import replay_plan

    if not plan_file.exists():
        return None
    doc = json.loads(plan_file.read_text())
    count = [0]

    def save(sim) -> None:
        image = sim.render(FRAME_CAMERA, *FRAME_SIZE)
        Image.fromarray(image).save(frames_dir / f"frame_{count[0]:06d}.png")
        count[0] += 1

    try:
        result = replay_plan(doc, instance, cell, on_frame=save, frame_period=FRAME_PERIOD)
    except ValueError as err:  # no trajectories to replay (planning failed early)
        print(f"[demo] no replay of the plan: {err}")
        return None
    report = result.to_dict()
    print(
        f"[demo] headless replay of the executed plan on the real shapes: "
        f"{report['contact_count']} contacts, worst final error "
        f"{report['worst_position_error_mm']} mm, {count[0]} frames"
    )
    return report


def _gif(frames_dir: Path, path: Path, *, every: int = 1, width: int = 640) -> int:
    from PIL import Image

    frames = sorted(frames_dir.glob("frame_*.png"))[::every]
    if not frames:
        return 0
    images = []
    for f in frames:
        im = Image.open(f).convert("RGB")
        images.append(im.resize((width, round(im.height * width / im.width))))
    images[0].save(path, save_all=True, append_images=images[1:], duration=100, loop=0)
    return len(images)


def _prepare_out() -> None:
    """An empty OUT; refuses to empty a directory that no demo wrote."""
    import shutil

    if OUT.exists():
        if any(OUT.iterdir()) and not (OUT / "instance.yaml").exists():
            raise SystemExit(
                f"[demo] error: {OUT} is not empty and holds no instance.yaml of an earlier "
                "demo; refusing to delete it (set SDAR_DEMO_OUT to a new directory)"
            )
        shutil.rmtree(OUT)
    (OUT / "frames").mkdir(parents=True)


def _recorder_ready(node) -> bool:
    """True once the recorder subscribes to the feedback and /joint_states (it sees the run)."""
    from sdar_motion_planner.recording import FEEDBACK_TOPIC

    return all(
        any(i.node_name == "recorder" for i in node.get_subscriptions_info_by_topic(topic))
        for topic in (FEEDBACK_TOPIC, "/joint_states")
    )


def _recording_summary(path: Path) -> dict | None:
    """Messages per topic and time range of the run's MCAP file (None without a file)."""
    from mcap.reader import make_reader
    from sdar_motion_planner.recording import summarize

    if not path.exists():
        return None
    with open(path, "rb") as f:
        finished = make_reader(f).get_summary() is not None
    out = summarize(path).as_dict()
    out.update(file=path.name, finished=finished)
    return out


def _errors(goal, arrangement) -> dict[int, tuple[float, float]]:
    seen = {o.id: o.pose for o in arrangement.objects}
    out = {}
    for oid, target in goal.items():
        pose = seen.get(oid)
        if pose is None:
            out[oid] = (math.inf, math.inf)
            continue
        angle = abs((pose.theta - target.theta + math.pi) % (2 * math.pi) - math.pi)
        out[oid] = (math.hypot(pose.x - target.x, pose.y - target.y), angle)
    return out


@dataclass(frozen=True, slots=True)
class DemoOptions:
    """What the environment asks of the demo (see the module docstring)."""

    category: str = "M"
    objects: int = 12
    seed: int = 1
    real_time_factor: float = 2.0
    frames: bool = True
    live_frames: bool = False

    @classmethod
    def from_environment(cls) -> DemoOptions:
        """The options of the SDAR_DEMO_* variables; ValueError with the variable's name."""
        env, default = os.environ, cls()
        try:
            options = cls(
                category=env.get("SDAR_DEMO_CATEGORY", default.category),
                objects=int(env.get("SDAR_DEMO_OBJECTS", default.objects)),
                seed=int(env.get("SDAR_DEMO_SEED", default.seed)),
                real_time_factor=float(env.get("SDAR_DEMO_RTF", default.real_time_factor)),
                frames=env.get("SDAR_DEMO_FRAMES", "1") != "0",
                live_frames=env.get("SDAR_DEMO_LIVE_FRAMES", "0") == "1",
            )
        except ValueError as err:
            raise ValueError(f"SDAR_DEMO_OBJECTS/SEED/RTF must be numbers: {err}") from None
        if options.objects < 1 or not options.real_time_factor > 0:
            raise ValueError(
                f"SDAR_DEMO_OBJECTS must be >= 1 and SDAR_DEMO_RTF > 0, got "
                f"{options.objects} and {options.real_time_factor}"
            )
        return options


@dataclass(slots=True)
class RunOutcome:
    """What the live part of the demo saw."""

    result: object | None = None  # Rearrange result (wrapped), None when none came
    final: object | None = None  # the last /sdar/objects after the run
    goal_sent_ns: int = 0  # [ns since the epoch] wall clock
    result_ns: int = 0
    wall_s: float = 0.0
    error: str = ""


def _start_cell(procs: list, env: dict, options: DemoOptions, instance_file: Path) -> None:
    """Every node after the recorder; appended to ``procs`` as they start."""
    frames = OUT / "frames"
    # UR5e and 2F-85 meshes at 640 x 480 from the camera that shows the whole table. By
    # default the frames come from a headless replay of the executed plan afterwards: a mesh
    # frame costs 0.2-3 s of CPU rendering, and rendered live in the bridge's physics thread
    # it stalled /joint_states past the shim's 5 s watchdog on a loaded machine.
    live_render = (
        {
            "render_dir": str(frames),
            "render_rate": 2.0,
            "render_camera": FRAME_CAMERA,
            "render_size": list(FRAME_SIZE),
        }
        if options.live_frames
        else {}
    )
    procs.append(
        _start(
            "sdar_sim_bridge",
            "sim_bridge_node",
            env,
            instance_file=str(instance_file),
            real_time_factor=options.real_time_factor,
            state_rate=125.0,  # Python nodes faster than real time: the shim needs 50 Hz
            **live_render,
        )
    )
    # Eight processes share the machine with a simulation faster than real time: a 1 s
    # lead of each segment's start stamp (the driver-side default is 0.5 s) absorbs a
    # scheduling hiccup (seen: a segment delivered 0.39 s wall past a 0.5 s lead, the arm
    # started part-way through and the step failed its path tolerance).
    procs.append(
        _start(
            "sdar_ur_driver_shim", "ur_driver_shim_node", env, use_sim_time=True, start_delay=1.0
        )
    )
    procs.append(_start("sdar_motion_planner", "motion_planner_node", env))
    procs.append(
        _start("sdar_task_planner", "task_planner_node", env, use_sim_time=True, output_dir=OUT)
    )
    # What RViz and Foxglove show: stamped in simulated time like /joint_states.
    procs.append(_start("sdar_description", "cell_state_publisher", env, use_sim_time=True))
    procs.append(
        _start(
            "sdar_motion_planner",
            "scene_markers",
            env,
            use_sim_time=True,
            instance_file=str(instance_file),
        )
    )
    print(
        f"[demo] started recorder ({RECORDING}), sim_bridge_node (real-time factor "
        f"{options.real_time_factor}), ur_driver_shim_node, motion_planner_node, "
        f"task_planner_node, cell_state_publisher, scene_markers; logs in {OUT}/*.log"
    )


def _rearrange(instance, plan_file: Path) -> RunOutcome:
    """Send the EXECUTE goal once every node is up; wait for its result and a last look."""
    import rclpy
    from rclpy.action import ActionClient
    from sdar_task_planner.conversions import arrangement_to_msg
    from sensor_msgs.msg import JointState
    from tf2_msgs.msg import TFMessage
    from visualization_msgs.msg import MarkerArray

    from sdar_interfaces.action import Rearrange
    from sdar_interfaces.msg import Arrangement

    outcome = RunOutcome()
    rclpy.init()
    node = rclpy.create_node("sdar_demo")
    try:
        seen: dict = {}
        node.create_subscription(
            Arrangement, "/sdar/objects", lambda m: seen.__setitem__("latest", m), 10
        )
        # The recording must cover the run from before the goal: the goal waits until the
        # recorder subscribes and then until every continuous topic is flowing (a slow
        # simulation start delayed cell_state_publisher's first /tf past the goal). Two
        # of each: the recorder, matched before, has had the first by the second; of the
        # 500 Hz /joint_states 0.2 s of them (under the full test suite's load the
        # recorder's first one came 0.27 s after the goal when two were waited for).
        needed = {"/tf": 2, "/sdar/markers": 2, "/sdar/objects": 2, "/joint_states": 100}
        flowing = dict.fromkeys(needed, 0)

        def count(topic: str) -> None:
            if ready[0]:
                flowing[topic] += 1

        for msg_type, topic in (
            (TFMessage, "/tf"),
            (MarkerArray, "/sdar/markers"),
            (Arrangement, "/sdar/objects"),
            (JointState, "/joint_states"),
        ):
            node.create_subscription(msg_type, topic, lambda _m, t=topic: count(t), 10)
        ready = [False]

        def recorder_ready() -> bool:
            ready[0] = _recorder_ready(node)
            return ready[0]

        client = ActionClient(node, Rearrange, "/sdar/rearrange")
        if not (
            client.wait_for_server(timeout_sec=NODE_START_TIMEOUT)
            and _spin_until(node, lambda: "latest" in seen, NODE_START_TIMEOUT)
            and _spin_until(node, recorder_ready, NODE_START_TIMEOUT)
            and _spin_until(
                node, lambda: all(flowing[k] >= n for k, n in needed.items()), NODE_START_TIMEOUT
            )
        ):
            outcome.error = f"the nodes did not come up (see {OUT}/*.log)"
            return outcome
        goal = Rearrange.Goal(
            goal=arrangement_to_msg(instance.objects, instance.goal),
            mode=Rearrange.Goal.EXECUTE,
            plan_file=str(plan_file),
            allow_fallbacks=True,
            asynchronous=ASYNCHRONOUS,
        )
        last = [None]

        def on_feedback(msg) -> None:
            f = msg.feedback
            key = (f.step_index, f.phase)
            if key != last[0]:
                last[0] = key
                print(
                    f"[demo] step {f.step_index}: {PHASES.get(f.phase, f.phase)}, "
                    f"{f.objects_remaining} object(s) not at their goal ({f.message})",
                    flush=True,
                )

        t0 = time.monotonic()
        outcome.goal_sent_ns = time.time_ns()
        future = client.send_goal_async(goal, feedback_callback=on_feedback)
        _spin_until(node, future.done, NODE_START_TIMEOUT)
        handle = future.result() if future.done() else None
        if handle is None or not handle.accepted:
            outcome.error = "Rearrange goal not accepted"
            return outcome
        result_future = handle.get_result_async()
        _spin_until(node, result_future.done, REARRANGE_TIMEOUT)
        outcome.result_ns = time.time_ns()
        outcome.wall_s = time.monotonic() - t0
        if not result_future.done():
            outcome.error = "no Rearrange result in time"
            return outcome
        outcome.result = result_future.result()
        seen.clear()
        _spin_until(node, lambda: "latest" in seen, 5.0)  # a fresh look at the table
        time.sleep(0.5)
        _spin_until(node, lambda: False, 0.5)
        outcome.final = seen.get("latest")
        client.destroy()
        return outcome
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def main() -> int:
    """Run the demo; exit 0 only when every object ends within tolerance of its goal."""
    try:
        options = DemoOptions.from_environment()
    except ValueError as err:
        print(f"[demo] error: {err}", file=sys.stderr)
        return 2
    _prepare_out()
    env = dict(
        os.environ,
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        ROS_DOMAIN_ID=os.environ.get("ROS_DOMAIN_ID", "42"),
        MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"),
    )
    os.environ.update(env)
    # The recorder first, so that it is up before anything publishes; SIGINT (from
    # _stop_all) makes it finish the file.
    procs = [_start("sdar_motion_planner", "recorder", env, output=str(OUT / RECORDING))]
    try:
        from sdar_description.cell import load_cell
        from sdar_task_planner.generators import generate
        from sdar_task_planner.instance_io import save_instance

        cell = load_cell(REPO / "config" / "cell.yaml")
        instance = generate(options.category, options.objects, options.seed, cell.tabletop)
        instance_file = OUT / "instance.yaml"
        save_instance(instance, instance_file)
        print(
            f"[demo] instance {instance.name}: {options.objects} objects "
            f"(category {options.category}, seed {options.seed})"
        )
        plan_file = OUT / "plan.json"
        _start_cell(procs, env, options, instance_file)
        outcome = _rearrange(instance, plan_file)
    finally:
        _stop_all(procs)
    recording = _recording_summary(OUT / RECORDING)
    if recording is not None:
        print(
            f"[demo] recorded {recording['messages']} messages on {len(recording['topics'])} "
            f"topics over {recording['duration_s']:.1f} s into {OUT / RECORDING}"
            + ("" if recording["finished"] else " (file NOT finished: no summary section)")
        )
    if outcome.result is None:
        print(f"[demo] error: {outcome.error}", file=sys.stderr)
        return 1
    return _report(options, cell, instance, plan_file, outcome, recording)


def _report(options, cell, instance, plan_file: Path, outcome: RunOutcome, recording) -> int:
    """Pictures, frames, validation, summary.json; the exit code."""
    from sdar_motion_planner.figures import write_plan_figures
    from sdar_motion_planner.validate import PlanViolation, validate_plan
    from sdar_task_planner.arrangement import Pose2
    from sdar_task_planner.dependency_graph import build_dependency_graph

    from sdar_interfaces.action import Rearrange

    result, final = outcome.result.result, outcome.final
    frames = OUT / "frames"
    replay = None
    if options.frames and not options.live_frames:
        replay = _replay_frames(plan_file, instance, cell, frames)
    n_frames = _gif(frames, OUT / "execution.gif") if options.frames else 0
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
    errors = _errors(instance.goal, final) if final is not None else {}
    if final is not None:
        poses = {o.id: Pose2(o.pose.x, o.pose.y, o.pose.theta) for o in final.objects}
        _draw(
            instance,
            cell.tabletop,
            poses,
            [],
            "final (observed in the simulation)",
            OUT / "final.png",
        )
    at_goal = bool(errors) and all(d < POSITION_TOL and a < ANGLE_TOL for d, a in errors.values())
    doc = json.loads(plan_file.read_text()) if plan_file.exists() else {"steps": [], "metrics": {}}
    # Dependency graphs of the executed plan (footprint and grasp-room edges), one per step.
    figures = write_plan_figures(doc, instance, OUT / "figures", cell=cell)
    for step in doc["steps"]:
        moves = ", ".join(
            f"{m['arm']} arm moves {m['object']}{' to a buffer' if m['buffer'] else ''}"
            for m in step["moves"]
        )
        executed = step.get("execution", {}).get("wall_time_s")
        print(
            f"[demo] step {step['index']} ({step['kind']}, {step['mode']}): {moves}; "
            f"planned in {step['plan_time_s']:.2f} s, motion "
            f"{step['trajectory']['t'][-1]:.1f} s, executed in {executed} s (wall)"
        )
    replanned = doc.get("metrics", {}).get("replanned", [])
    verdict = "not checked (re-planned from the table)" if replanned else None
    if verdict is None and doc["steps"]:
        try:
            validate_plan(instance, doc, cell)
            verdict = "passes sdar validate"
        except PlanViolation as err:
            verdict = f"FAILS sdar validate: {err}"
    m = result.metrics
    worst = max((d for d, _ in errors.values()), default=math.inf)
    rtf = options.real_time_factor
    summary = {
        "instance": instance.name,
        "status": result.status,
        "message": result.message,
        "success": result.status == Rearrange.Result.SUCCEEDED and at_goal,
        "steps": m.steps,
        "step_lower_bound": m.step_lower_bound,
        "actions": m.actions,
        "single_arm_optimum": m.single_arm_actions,
        "modes": doc.get("metrics", {}).get("modes"),
        "makespan_s": round(m.makespan_s, 2),
        "asynchronous": ASYNCHRONOUS,
        "synchronous_makespan_s": doc.get("metrics", {}).get("synchronous_makespan_s"),
        "blocks": [s.get("steps", [s["index"]]) for s in doc["steps"]] if ASYNCHRONOUS else None,
        "planning_time_s": round(m.plan_time_s, 3),
        "step_plan_times_s": doc.get("metrics", {}).get("step_plan_times_s"),
        "execution_time_s": round(m.execution_time_s, 2),
        "wall_time_s": round(outcome.wall_s, 2),
        "goal_sent_ns": outcome.goal_sent_ns,
        "result_ns": outcome.result_ns,
        "real_time_factor": rtf,
        "final_error_mm": {str(k): round(v[0] * 1000, 1) for k, v in sorted(errors.items())},
        "replanned": replanned,
        "validation": verdict,
        "frames": n_frames,
        "replay": replay,
        "figures": [str(p.relative_to(OUT)) for p in figures],
        "recording": recording,
    }
    (OUT / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if result.status != Rearrange.Result.SUCCEEDED:
        print(f"[demo] Rearrange failed: {result.message}", file=sys.stderr)
    print(
        f"[demo] {m.steps} steps (lower bound {m.step_lower_bound}), {m.actions} actions "
        f"(single-arm optimum {m.single_arm_actions}), modes {summary['modes']}, makespan "
        f"{m.makespan_s:.1f} s"
        + (
            f" asynchronous in {len(summary['blocks'])} blocks {summary['blocks']} "
            f"(synchronous {summary['synchronous_makespan_s']:.1f} s)"
            if ASYNCHRONOUS and summary["synchronous_makespan_s"] is not None
            else ""
        )
        + f", planning {m.plan_time_s:.2f} s, execution "
        f"{m.execution_time_s:.1f} s wall at {rtf}x real time"
    )
    print(
        f"[demo] final poses in the simulation: worst {worst * 1000:.1f} mm from the goal; "
        f"the plan {verdict}"
    )
    print(
        f"[demo] wrote {OUT}: plan.json, summary.json, {RECORDING}, figures/ "
        f"({len(figures)} pictures), start.png, goal.png, final.png, "
        f"execution.gif ({n_frames} frames), frames/"
    )
    if not summary["success"]:
        print("[demo] FAILED: not every object is within tolerance of its goal", file=sys.stderr)
        return 1
    print("[demo] success: every object is within tolerance of its goal")
    return 0


if __name__ == "__main__":
    sys.exit(main())
