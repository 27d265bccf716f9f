"""``sdar view PLAN.json INSTANCE``: a plan in the browser (viser), at the edge of the suite.

The cell's meshes (every link of the full tree, posed by :mod:`sdar_description.cell_state`),
the table, the objects (held ones ride on their gripper), the goal outlines, the current
step's TCP paths and dependency graph (footprint edges, cycles coloured as in RViz), a time
slider over the whole plan, play/pause and speed, and the step list with modes and planning
times. Nothing here is imported by a planner; the viewer reads the plan file only.
"""

from __future__ import annotations

import argparse
import threading
import time
from pathlib import Path

import numpy as np
from sdar_description.cell import Cell, transform
from sdar_description.kinematic_tree import matrix_to_quat
from sdar_task_planner.arrangement import Instance, Shape

from .plan_playback import PlanPlayback, PlaybackState
from .scene_drawing import ARM_COLOURS, CYCLE_COLOURS, EDGE_COLOUR, dependency_edges, footprint
from .scene_drawing import object_colour as _object_colour

# Grasp-room dependency edges (viser draws no dashes: a colour of their own).
ROOM_EDGE_COLOUR = (0.45, 0.55, 0.75, 1.0)
# How the page is laid out and paced.
TIME_STEP = 0.05  # [s] slider resolution
PLAY_PERIOD = 1.0 / 30.0  # [s, wall] frame period while playing
SPEEDS = ("0.5", "1", "2", "4")
ARM_COLOUR_RGB = (190, 195, 200)
TABLE_COLOUR = (150, 120, 90)
LINE_WIDTH = 0.004  # [m]
CAMERA_POSITION = (0.0, -2.0, 1.5)  # [m] in `table`
CAMERA_TARGET = (0.0, 0.0, 0.0)


def _rgb(rgba) -> tuple[int, int, int]:
    return tuple(round(255 * c) for c in rgba[:3])


def _wxyz(m: np.ndarray) -> tuple[float, float, float, float]:
    return matrix_to_quat(m[:3, :3])


class PlanViewer:
    """A viser scene of one plan, driven by a time slider.

    Args:
        playback: the plan on its timeline.
        host, port: where the page is served (port 0: any free port).
    """

    def __init__(self, playback: PlanPlayback, *, host: str = "127.0.0.1", port: int = 8080):
        import viser  # the viewer's imports stay out of the `sdar` command line's start-up
        from sdar_description.cell_state import CellState

        self.playback = playback
        self.cell: Cell = playback.cell
        self.instance: Instance = playback.instance
        self.state = CellState(self.cell)
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.port = self.server.get_port()
        self._lock = threading.Lock()
        self._shown_step: int | None = None
        self._playing = threading.Event()
        self._stop = threading.Event()
        self.time = 0.0
        self._build_scene()
        self._build_gui()
        self.set_time(0.0)
        self._player = threading.Thread(target=self._play_loop, name="sdar-view-play", daemon=True)
        self._player.start()

    # -- scene -----------------------------------------------------------------------------
    def _build_scene(self) -> None:
        import trimesh

        scene = self.server.scene
        # Looking across the table from the front, both arms in view.
        self.server.initial_camera.position = CAMERA_POSITION
        self.server.initial_camera.look_at = CAMERA_TARGET
        t = self.cell.table_size
        scene.add_box(
            "/table",
            color=TABLE_COLOUR,
            dimensions=tuple(map(float, t)),
            position=(0.0, 0.0, -0.5 * float(t[2])),
        )
        mesh_dir = Path(self.cell.mesh_dir or "")
        self.link_nodes: dict[str, object] = {}
        self.arm_links: dict[str, list[str]] = {arm: [] for arm in self.cell.arms}
        cache: dict = {}
        for mesh in self.state.tree.meshes:
            if mesh.file not in cache:
                cache[mesh.file] = trimesh.load(mesh_dir / mesh.file, force="mesh")
            m = cache[mesh.file].copy()
            m.apply_transform(transform(mesh.xyz, mesh.rpy))  # mesh in its link's frame
            self.link_nodes[mesh.link] = scene.add_mesh_simple(
                f"/cell/{mesh.link}",
                np.asarray(m.vertices, dtype=np.float32),
                np.asarray(m.faces, dtype=np.uint32),
                color=ARM_COLOUR_RGB,
            )
            self.arm_links[mesh.arm].append(mesh.link)
        self.object_nodes = {}
        for oid, spec in sorted(self.instance.objects.items()):
            colour = _rgb(_object_colour(oid))
            if spec.shape is Shape.CYLINDER:
                node = scene.add_cylinder(
                    f"/objects/{oid}",
                    radius=0.5 * spec.size[0],
                    height=spec.height,
                    color=colour,
                )
            else:
                node = scene.add_box(
                    f"/objects/{oid}",
                    color=colour,
                    dimensions=(*spec.size[:2], spec.height),
                )
            self.object_nodes[oid] = node
            scene.add_label(
                f"/objects/{oid}/label", str(oid), position=(0, 0, 0.5 * spec.height + 0.02)
            )
            outline = footprint(spec, self.instance.goal[oid])
            z = np.full((len(outline), 1), 0.002)
            pts = np.hstack([outline, z])
            segments = np.stack([pts[:-1], pts[1:]], axis=1).astype(np.float32)
            scene.add_line_segments(f"/goals/{oid}", segments, colors=colour, thickness=LINE_WIDTH)

    def _show_step(self, index: int, state: PlaybackState) -> None:
        """Current step's TCP paths and dependency graph (from the arrangement at its start)."""
        scene = self.server.scene
        for arm, path in self.playback.step_tcp_paths(index).items():
            if len(path) >= 2:
                seg = np.stack([path[:-1], path[1:]], axis=1).astype(np.float32)
                scene.add_line_segments(
                    f"/paths/{arm}", seg, colors=_rgb(ARM_COLOURS[arm]), thickness=LINE_WIDTH
                )
        start = self.playback.state_at(self.playback.steps[index].start)
        graph, cycles = dependency_edges(
            self.instance.objects,
            start.planar_poses(),
            self.instance.goal,
            margin=self.cell.tabletop.clearance,
            grasp_room=self.playback.grasp_room,
        )
        colour_of = {
            v: CYCLE_COLOURS[k % len(CYCLE_COLOURS)] for k, c in enumerate(cycles) for v in c
        }
        poses = start.planar_poses()
        starts, ends, colours = [], [], []
        room_edges = set(graph.grasp_edges()) - set(graph.edges())
        for i, j in [*graph.edges(), *sorted(room_edges)]:
            a, b = poses[i], poses[j]
            hi = self.instance.objects[i].height + 0.01
            hj = self.instance.objects[j].height + 0.01
            starts.append((a.x, a.y, hi))
            ends.append((b.x, b.y, hj))
            same = i in colour_of and colour_of[i] == colour_of.get(j)
            plain = ROOM_EDGE_COLOUR if (i, j) in room_edges else EDGE_COLOUR
            colours.append(_rgb(colour_of[i] if same else plain))
        if starts:
            seg = np.stack([np.array(starts), np.array(ends)], axis=1).astype(np.float32)
            scene.add_line_segments(
                "/graph",
                seg,
                colors=np.repeat(np.array(colours, np.uint8)[:, None], 2, axis=1),
                thickness=LINE_WIDTH,
            )
        elif "/graph" in self._graph_names:
            scene.add_line_segments("/graph", np.zeros((0, 2, 3), np.float32), colors=(0, 0, 0))
        self._graph_names.add("/graph")
        info = self.playback.steps[index]
        moves = ", ".join(
            f"{m['arm']}: {m['object']}{' → buffer' if m.get('buffer') else ''}" for m in info.moves
        )
        self._step_text.content = (
            f"**step {info.index}** ({info.kind}, {info.mode}) — {moves}; "
            f"planned in {info.plan_time_s:.2f} s; {len(graph.edges())} footprint and "
            f"{len(room_edges)} grasp-room dependency edges (grey-blue), {len(cycles)} cycles"
        )

    # -- GUI -------------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui = self.server.gui
        self._graph_names: set[str] = set()
        n_arms = len([a for a, links in self.arm_links.items() if links])
        self.summary_text = (
            f"{self.instance.name}: {len(self.object_nodes)} objects, {n_arms} arms, "
            f"{len(self.playback.steps)} steps, {self.playback.duration:.1f} s"
        )
        gui.add_markdown(f"**SDAR plan** — {self.summary_text}")
        self.slider = gui.add_slider(
            "time [s]",
            min=0.0,
            max=round(self.playback.duration, 2),
            step=TIME_STEP,
            initial_value=0.0,
        )
        self.slider.on_update(lambda _: self.set_time(self.slider.value))
        self.play_button = gui.add_button("Play / pause")
        self.play_button.on_click(lambda _: self.toggle_play())
        self.speed = gui.add_dropdown("speed", SPEEDS, initial_value="1")
        self._step_text = gui.add_markdown("")
        rows = ["| step | kind | mode | plan [s] | moves |", "|---|---|---|---|---|"]
        for s in self.playback.steps:
            moves = " ".join(
                f"{m['arm'][0].upper()}{m['object']}{'→b' if m.get('buffer') else ''}"
                for m in s.moves
            )
            rows.append(f"| {s.index} | {s.kind} | {s.mode} | {s.plan_time_s:.2f} | {moves} |")
        with gui.add_folder("Steps"):
            gui.add_markdown("\n".join(rows))

    # -- time ------------------------------------------------------------------------------
    def set_time(self, t: float) -> None:
        """Pose the whole scene at plan time ``t`` [s]."""
        with self._lock:
            state = self.playback.state_at(t)
            js = dict(zip(self.cell.joint_names(), map(float, state.q), strict=True))
            for arm, finger in zip(self.cell.arms, self.cell.gripper_joint_names(), strict=True):
                js[finger] = state.finger_travel[arm]
            poses = self.state.link_poses(js)
            with self.server.atomic():
                for link, node in self.link_nodes.items():
                    node.position = tuple(map(float, poses[link][:3, 3]))
                    node.wxyz = _wxyz(poses[link])
                for oid, node in self.object_nodes.items():
                    if oid in state.held:
                        m = state.held[oid]
                    else:
                        p = state.poses[oid]
                        c, s = np.cos(p.theta), np.sin(p.theta)
                        m = np.eye(4)
                        m[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
                        m[:3, 3] = [p.x, p.y, 0.5 * self.instance.objects[oid].height]
                    node.position = tuple(map(float, m[:3, 3]))
                    node.wxyz = _wxyz(m)
                if state.step != self._shown_step:
                    self._shown_step = state.step
                    self._show_step(state.step, state)
            self.time = state.t  # once the scene shows it

    def link_position(self, link: str) -> np.ndarray:
        """(3,) where a link's mesh node is now [m] (for tests and scripts)."""
        return np.array(self.link_nodes[link].position, dtype=float)

    def toggle_play(self) -> None:
        """Start or pause playing from the slider's time."""
        if self._playing.is_set():
            self._playing.clear()
        else:
            if self.slider.value >= self.playback.duration - 1e-9:
                self.slider.value = 0.0
            self._playing.set()

    def _play_loop(self) -> None:
        last = time.monotonic()
        while not self._stop.is_set():
            time.sleep(PLAY_PERIOD)
            now = time.monotonic()
            if self._playing.is_set():
                t = self.slider.value + (now - last) * float(self.speed.value)
                if t >= self.playback.duration:
                    t = self.playback.duration
                    self._playing.clear()
                self.slider.value = round(t / TIME_STEP) * TIME_STEP  # fires set_time
            last = now

    def close(self) -> None:
        """Stop playing and the server."""
        self._stop.set()
        self._player.join(timeout=2.0)
        self.server.stop()


# -- command line --------------------------------------------------------------------------
def add_subcommand(subparsers) -> argparse.ArgumentParser:
    """Register ``sdar view PLAN.json INSTANCE [--port N]`` (handler in ``func``)."""
    p = subparsers.add_parser(
        "view",
        help="show a plan in the browser (viser): meshes, objects, time slider, steps",
        description="Serve a 3D view of PLAN at http://HOST:PORT until interrupted.",
    )
    p.add_argument("plan", type=Path, help="sdar-plan/1 file with trajectories")
    p.add_argument("instance", type=Path, help="the sdar-instance/1 file it was planned for")
    p.add_argument("--host", default="127.0.0.1", help="address to serve on (0.0.0.0: all)")
    p.add_argument("--port", type=int, default=8080, help="port (0: any free port)")
    p.set_defaults(func=view_command)
    return p


def view_command(args: argparse.Namespace) -> int:
    """``sdar view``: serve until Ctrl-C; ValueError (one line) on bad input."""
    from .plan_recording import load_inputs

    plan, instance, cell = load_inputs(args.plan, args.instance, getattr(args, "cell", None))
    viewer = PlanViewer(PlanPlayback(plan, instance, cell), host=args.host, port=args.port)
    print(f"sdar view: {viewer.summary_text} at http://{args.host}:{viewer.port} (Ctrl-C stops)")
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        viewer.close()
    return 0
