"""The messages of a recording as plain dicts (ROS-free), for :meth:`recording.Recording.write`.

Fields by name, missing ones at their defaults; each builder makes the message a live run
publishes on its topic (:data:`recording.TOPICS`): ``/tf`` and ``/tf_static``,
``/sdar/objects``, ``/sdar/markers``, the Rearrange feedback, ``/joint_states`` and the arms'
trajectories.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

from sdar_description.cell import Cell
from sdar_description.kinematic_tree import matrix_to_quat
from sdar_task_planner.arrangement import ObjectSpec, Pose2, Shape

from .markers import MarkerSpec
from .plan_playback import PlaybackState


def _stamp(t_ns: int) -> dict[str, int]:
    return {"sec": t_ns // 1_000_000_000, "nanosec": t_ns % 1_000_000_000}


def _header(t_ns: int, frame: str = "") -> dict[str, Any]:
    return {"stamp": _stamp(t_ns), "frame_id": frame}


def tf_message(transforms, t_ns: int) -> dict[str, Any]:
    """``tf2_msgs/TFMessage`` of :class:`cell_state.FrameTransform` s."""
    out = []
    for t in transforms:
        w, x, y, z = matrix_to_quat(t.matrix[:3, :3])
        p = t.matrix[:3, 3]
        out.append(
            {
                "header": _header(t_ns, t.parent),
                "child_frame_id": t.child,
                "transform": {
                    "translation": {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])},
                    "rotation": {"x": x, "y": y, "z": z, "w": w},
                },
            }
        )
    return {"transforms": out}


def arrangement_message(
    objects: Mapping[int, ObjectSpec], poses: Mapping[int, Pose2], t_ns: int
) -> dict[str, Any]:
    """``sdar_interfaces/Arrangement`` of objects at poses."""
    out = []
    for oid in sorted(poses):
        spec, p = objects[oid], poses[oid]
        out.append(
            {
                "id": oid,
                "shape": 1 if spec.shape is Shape.CYLINDER else 0,
                "size": [float(v) for v in spec.size],
                "pose": {"x": p.x, "y": p.y, "theta": p.theta},
            }
        )
    return {"header": _header(t_ns, "table"), "objects": out}


def marker_array_message(specs: Iterable[MarkerSpec], t_ns: int) -> dict[str, Any]:
    """``visualization_msgs/MarkerArray``: DELETEALL, then every spec (as marker_conversions)."""
    markers = [{"header": _header(t_ns, "table"), "action": 3}]
    for s in specs:
        markers.append(
            {
                "header": _header(t_ns, "table"),
                "ns": s.ns,
                "id": int(s.id),
                "type": int(s.kind),
                "action": 0,
                "pose": {
                    "position": dict(zip("xyz", map(float, s.position), strict=True)),
                    "orientation": {
                        "x": 0.0,
                        "y": 0.0,
                        "z": math.sin(0.5 * s.yaw),
                        "w": math.cos(0.5 * s.yaw),
                    },
                },
                "scale": dict(zip("xyz", map(float, s.scale), strict=True)),
                "color": dict(zip("rgba", map(float, s.colour), strict=True)),
                "points": [{"x": p[0], "y": p[1], "z": p[2]} for p in s.points],
                "text": s.text,
                "frame_locked": True,
            }
        )
    return {"markers": markers}


_SUB_TASK_KINDS = {"single": 0, "independent": 1, "chain": 2, "swap": 3, "cycle": 4, "place": 5}


def feedback_message(step: Mapping[str, Any], objects_remaining: int) -> dict[str, Any]:
    """The Rearrange feedback of a step being executed (phase EXECUTING)."""
    tasks = {"left": {"action": 1, "object_id": -1}, "right": {"action": 1, "object_id": -1}}
    for m in step.get("moves", []):
        tasks[m["arm"]] = {
            "action": 0,
            "object_id": int(m["object"]),
            "to_buffer": bool(m.get("buffer", False)),
        }
    return {
        "goal_id": {"uuid": [0] * 16},
        "feedback": {
            "step_index": int(step["index"]),
            "phase": 3,
            "current_sub_task": {
                "kind": _SUB_TASK_KINDS.get(str(step.get("kind", "")), 1),
                **tasks,
            },
            "objects_remaining": objects_remaining,
            "message": f"step {step['index']}: {step.get('mode', '')}",
        },
    }


def joint_state_message(cell: Cell, state: PlaybackState, t_ns: int) -> dict[str, Any]:
    """``sensor_msgs/JointState`` as the drivers publish it: 12 arm joints + 2 fingers [m]."""
    names = [*cell.joint_names(), *cell.gripper_joint_names()]
    position = [*map(float, state.q), *(state.finger_travel[a] for a in cell.arms)]
    return {"header": _header(t_ns), "name": names, "position": position}


def trajectory_messages(
    cell: Cell, step: Mapping[str, Any], t_ns: int
) -> dict[str, dict[str, Any]]:
    """Arm → the ``JointTrajectory`` the shim would send for a whole step (stamp = start)."""
    traj = step["trajectory"]
    out = {}
    for k, arm in enumerate(cell.arms):
        cols = slice(6 * k, 6 * k + 6)
        points = []
        for i, t in enumerate(traj["t"]):
            ns = round(float(t) * 1e9)
            point = {
                "positions": list(map(float, traj["q"][i][cols])),
                "time_from_start": {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000},
            }
            if "qd" in traj:
                point["velocities"] = list(map(float, traj["qd"][i][cols]))
            if "qdd" in traj:
                point["accelerations"] = list(map(float, traj["qdd"][i][cols]))
            points.append(point)
        out[arm] = {"header": _header(t_ns), "joint_names": cell.joint_names(arm), "points": points}
    return out
