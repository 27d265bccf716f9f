"""Dependency-graph pictures of a plan (matplotlib, PNG): the start, then one per step.

Each picture shows the table's workspace with every object's current footprint (filled, in
the object's colour as in RViz and the viewer) and its goal outline (dashed), the dependency
graph of that moment as arrows ``i → j`` (``j`` must leave first): footprint edges solid (the
goal of ``i`` overlaps ``j`` where it is), grasp-room edges dashed (the fingers at ``i``'s
pick or goal need ``j`` gone — found from the cell's gripper as SDAR-T finds them), edges inside
a cycle of either kind in that cycle's colour, objects that must make room ringed — and, in a
step's picture, what moved: a thick arrow from where each moved object was to where it went,
buffer places marked. Works on task-only plans too (moves only).
"""

from __future__ import annotations

import argparse
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from sdar_description.cell import Cell
from sdar_task_planner.arrangement import Instance, Pose2
from sdar_task_planner.grasp_constraints import GraspRoom

from .scene_drawing import (
    EDGE_COLOUR,
    ROOM_EDGE_COLOUR,
    cycle_colours,
    dependency_edges,
    edge_colour,
    footprint,
    object_colour,
    room_only_edges,
)

FIGURE_SIZE = (6.4, 6.4)  # [in]
DPI = 100
MARGIN = 0.06  # [m] around the workspace


def _draw(
    ax,
    instance: Instance,
    poses: Mapping[int, Pose2],
    *,
    room_edges: Iterable[tuple[int, int]] = (),
    grasp_room: GraspRoom | None = None,
    margin: float = 0.005,
    moves: Iterable[Mapping[str, Any]] = (),
    workspace: Mapping[str, Any] | None = None,
    title: str = "",
) -> dict[str, int]:
    """One picture on ``ax``; returns what it drew (edges, cycles, moves) for callers.

    ``room_edges``: grasp-room edges known from elsewhere; with ``grasp_room`` those of this
    arrangement are found too. ``margin`` [m]: the footprint clearance of the graph.
    """
    from matplotlib.patches import FancyArrowPatch, Polygon

    objects, goal = instance.objects, instance.goal
    graph, cycles = dependency_edges(
        objects, poses, goal, margin=margin, grasp_room=grasp_room, room_edges=room_edges
    )
    cycle_of = cycle_colours(cycles)
    for oid, spec in sorted(objects.items()):
        colour = object_colour(oid)
        ax.add_patch(
            Polygon(footprint(spec, goal[oid]), closed=True, fill=False, ec=colour, ls="--", lw=1.2)
        )
        if oid in poses:
            p = poses[oid]
            ax.add_patch(
                Polygon(footprint(spec, p), closed=True, fc=(*colour[:3], 0.55), ec=colour, lw=1.0)
            )
            ax.text(p.x, p.y, str(oid), ha="center", va="center", fontsize=8, weight="bold")
    for i, j in graph.edges():
        a, b = poses[i], poses[j]
        colour = edge_colour(i, j, cycle_of, EDGE_COLOUR)
        ax.add_patch(
            FancyArrowPatch(
                (a.x, a.y),
                (b.x, b.y),
                arrowstyle="-|>",
                mutation_scale=12,
                color=colour,
                lw=1.0 if colour == EDGE_COLOUR else 1.8,
                shrinkA=6,
                shrinkB=6,
                connectionstyle="arc3,rad=0.15",
            )
        )
    n_room = 0
    # Bent the other way from the footprint arrows, so a pair of opposite edges stays apart.
    for i, j in room_only_edges(graph):
        if i in poses and j in poses:
            a, b = poses[i], poses[j]
            colour = edge_colour(i, j, cycle_of, ROOM_EDGE_COLOUR)
            ax.add_patch(
                FancyArrowPatch(
                    (a.x, a.y),
                    (b.x, b.y),
                    arrowstyle="-|>",
                    mutation_scale=10,
                    ls="--",
                    color=colour,
                    lw=1.0 if colour == ROOM_EDGE_COLOUR else 1.6,
                    shrinkA=6,
                    shrinkB=6,
                    connectionstyle="arc3,rad=-0.15",
                )
            )
            n_room += 1
    for oid in sorted(graph.make_room):
        if oid in poses:  # at its goal, but it must leave to free a grasp
            p = poses[oid]
            ax.plot([p.x], [p.y], marker="o", ms=16, mfc="none", mec=ROOM_EDGE_COLOUR, mew=1.5)
    n_moves = 0
    for m in moves:
        f, t = m["from"], m["to"]
        ax.add_patch(
            FancyArrowPatch(
                (f[0], f[1]),
                (t[0], t[1]),
                arrowstyle="simple",
                mutation_scale=18,
                color=object_colour(int(m["object"])),
                alpha=0.9,
                lw=0.5,
                ec="black",
            )
        )
        label = f"{m['arm']}" + (" → buffer" if m.get("buffer") else "")
        ax.annotate(label, (t[0], t[1]), xytext=(4, -10), textcoords="offset points", fontsize=7)
        if m.get("buffer"):
            ax.plot([t[0]], [t[1]], marker="o", ms=14, mfc="none", mec="gold", mew=2)
        n_moves += 1
    ws = workspace or {}
    xs = [*ws.get("x", ()), *(p.x for p in poses.values()), *(g.x for g in goal.values())]
    ys = [*ws.get("y", ()), *(p.y for p in poses.values()), *(g.y for g in goal.values())]
    ax.set_xlim(min(xs) - MARGIN, max(xs) + MARGIN)
    ax.set_ylim(min(ys) - MARGIN, max(ys) + MARGIN)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m] (left arm → right arm)")
    ax.set_ylabel("y [m]")
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.set_title(title, fontsize=9)
    return {
        "edges": len(graph.edges()),
        "cycles": len(cycles),
        "room_edges": n_room,
        "moves": n_moves,
    }


def write_plan_figures(
    plan: Mapping[str, Any],
    instance: Instance,
    out_dir: str | Path,
    *,
    cell: Cell | None = None,
) -> list[Path]:
    """Write ``graph_start.png`` and ``step_NNN.png`` per step into ``out_dir``; their paths.

    ``cell``: its gripper gives the grasp-room edges and its table clearance the footprint
    margin, as the planner had them; default the installed ``config/cell.yaml`` (what
    ``sdar`` plans with when no ``--cell`` is given).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if cell is None:
        from sdar_description.cell import load_cell
        from sdar_description.config_paths import default_cell_file

        cell = load_cell(default_cell_file())
    room = GraspRoom(cell)
    margin = cell.tabletop.clearance
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    workspace = plan.get("cell", {}).get("workspace")
    poses = dict(instance.start)
    written = []

    def save(name: str, **kwargs) -> None:
        fig, ax = plt.subplots(figsize=FIGURE_SIZE, dpi=DPI)
        try:
            _draw(
                ax,
                instance,
                poses,
                grasp_room=room,
                margin=margin,
                workspace=workspace,
                **kwargs,
            )
            fig.tight_layout()
            fig.savefig(out / name)
        finally:
            plt.close(fig)
        written.append(out / name)

    graph, cycles = dependency_edges(
        instance.objects, poses, instance.goal, margin=margin, grasp_room=room
    )
    save(
        "graph_start.png",
        title=f"{instance.name}: start (filled) and goal (dashed outlines)\n"
        f"{len(graph.edges())} footprint and {len(room_only_edges(graph))} grasp-room "
        f"(dashed) dependencies, {len(cycles)} cycles",
    )
    for step in plan.get("steps", []):
        moves = step.get("moves", [])
        mode = step.get("mode", "task")
        save(
            f"step_{int(step['index']):03d}.png",
            moves=moves,
            title=f"step {step['index']}: {step.get('kind', '')}, {mode}, "
            f"planned in {float(step.get('plan_time_s', 0.0)):.2f} s",
        )
        for m in moves:
            poses[int(m["object"])] = Pose2(*map(float, m["to"]))
    return written


def add_plan_option(plan_parser: argparse.ArgumentParser) -> None:
    """``sdar plan ... --figures DIR``."""
    plan_parser.add_argument(
        "--figures",
        type=Path,
        default=None,
        help="write dependency-graph pictures (start, one per step) into DIR",
    )


def add_subcommand(subparsers) -> argparse.ArgumentParser:
    """Register ``sdar figures PLAN.json INSTANCE --out DIR`` (handler in ``func``)."""
    p = subparsers.add_parser(
        "figures", help="dependency-graph pictures of a plan (start, one per step)"
    )
    p.add_argument("plan", type=Path, help="sdar-plan/1 file (task-only plans too)")
    p.add_argument("instance", type=Path, help="the sdar-instance/1 file it was planned for")
    p.add_argument("--out", required=True, type=Path, help="directory for the PNG files")
    p.set_defaults(func=figures_command)
    return p


def figures_command(args: argparse.Namespace) -> int:
    """``sdar figures``: write the pictures, print where."""
    from .plan_recording import load_inputs

    plan, instance, cell = load_inputs(args.plan, args.instance, getattr(args, "cell", None))
    paths = write_plan_figures(plan, instance, args.out, cell=cell)
    print(f"wrote {len(paths)} pictures to {args.out}")
    return 0
