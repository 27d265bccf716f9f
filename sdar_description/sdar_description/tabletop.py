"""The part of the cell SDAR-T needs: workspace, graspable sizes, clearance.

Read from the same ``config/cell.yaml`` that describes the whole cell, so the
task planner and the motion planner never disagree about the table.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml


@dataclass(frozen=True, slots=True)
class TabletopLimits:
    """Limits an arrangement must respect.

    Attributes:
        x_range: workspace x interval [m], `table` frame.
        y_range: workspace y interval [m], `table` frame.
        max_grasp_width: widest object side a two-finger grasp can close on [m]
            (gripper opening minus the finger clearance on both sides).
        min_grasp_width: narrowest object side the fingers can still hold [m].
        min_height: lowest object the fingers can reach around [m].
        max_height: tallest object the suite accepts [m].
        clearance: minimum gap between two objects' footprints [m].
    """

    x_range: tuple[float, float]
    y_range: tuple[float, float]
    max_grasp_width: float
    min_grasp_width: float
    min_height: float
    max_height: float
    clearance: float

    @property
    def area(self) -> float:
        """Workspace area [m²]."""
        return (self.x_range[1] - self.x_range[0]) * (self.y_range[1] - self.y_range[0])


def get_key(tree: Mapping[str, Any], dotted: str) -> Any:
    """The value at a dotted key of a parsed cell description; errors name the key."""
    node: Any = tree
    for part in dotted.split("."):
        if not isinstance(node, Mapping) or part not in node:
            raise ValueError(f"cell description: missing key '{dotted}'")
        node = node[part]
    return node


def _number(tree: Mapping[str, Any], dotted: str, *, positive: bool = True) -> float:
    value = get_key(tree, dotted)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"cell description: '{dotted}' must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise ValueError(f"cell description: '{dotted}' must be positive, got {value}")
    return float(value)


def _interval(tree: Mapping[str, Any], dotted: str) -> tuple[float, float]:
    value = get_key(tree, dotted)
    if (
        not isinstance(value, list | tuple)
        or len(value) != 2
        or not all(isinstance(v, int | float) and math.isfinite(v) for v in value)
        or value[0] >= value[1]
    ):
        raise ValueError(
            f"cell description: '{dotted}' must be [min, max] with min < max, got {value!r}"
        )
    return float(value[0]), float(value[1])


def limits_from_cell(cell: Mapping[str, Any]) -> TabletopLimits:
    """Extract the tabletop limits from a parsed cell description."""
    opening = _number(cell, "gripper.max_opening")
    finger_clearance = _number(cell, "gripper.finger_clearance", positive=False)
    limits = TabletopLimits(
        x_range=_interval(cell, "workspace.x"),
        y_range=_interval(cell, "workspace.y"),
        max_grasp_width=opening - 2.0 * finger_clearance,
        min_grasp_width=_number(cell, "objects.min_grasp_width"),
        min_height=_number(cell, "objects.min_height"),
        max_height=_number(cell, "objects.max_height"),
        clearance=_number(cell, "objects.clearance", positive=False),
    )
    if limits.max_grasp_width <= limits.min_grasp_width:
        raise ValueError(
            "cell description: gripper.max_opening leaves no graspable width "
            "after gripper.finger_clearance"
        )
    return limits


def load_cell_yaml(path: str | Path) -> dict[str, Any]:
    """Parse a cell description file."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"cell description {path} does not exist") from None
    except yaml.YAMLError as err:
        raise ValueError(f"cell description {path} is not valid YAML: {err}") from None
    if not isinstance(data, dict):
        raise ValueError(f"cell description {path}: expected a mapping at the top level")
    return data


def load_limits(path: str | Path) -> TabletopLimits:
    """Load the tabletop limits from a cell description file."""
    return limits_from_cell(load_cell_yaml(path))


def cell_summary(cell: Mapping[str, Any]) -> dict[str, Any]:
    """The ``cell`` block of a ``sdar-plan/1`` file from a parsed cell description."""
    bases = get_key(cell, "arms.bases")
    return {
        "bases": {
            arm: {"xyz": list(bases[arm]["xyz"]), "rpy": list(bases[arm]["rpy"])}
            for arm in get_key(cell, "arms.names")
        },
        "tcp_offset": list(get_key(cell, "gripper.tcp_offset")),
        "workspace": {
            "x": list(get_key(cell, "workspace.x")),
            "y": list(get_key(cell, "workspace.y")),
        },
    }


def joint_names(cell: Mapping[str, Any]) -> list[str]:
    """The 12 arm joint names, left then right, from a parsed cell description."""
    return [
        f"{arm}_{suffix}"
        for arm in get_key(cell, "arms.names")
        for suffix in get_key(cell, "arms.joint_suffixes")
    ]


def gripper_joint_names(cell: Mapping[str, Any]) -> list[str]:
    """The finger joint of each arm's gripper, left then right (pad travel [m], 0 = open)."""
    suffix = get_key(cell, "gripper.joint_suffix")
    return [f"{arm}_{suffix}" for arm in get_key(cell, "arms.names")]
