"""Instance files in the ``sdar-instance/1`` format (YAML or JSON, same structure)."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml
from sdar_description.tabletop import TabletopLimits

from .arrangement import Instance, ObjectSpec, Pose2, Shape
from .atomic_io import write_text_atomic
from .feasibility import InfeasibleError, check_arrangement, check_objects
from .file_schemas import check_document, parse_yaml_or_json, read_text_input

INSTANCE_FORMAT = "sdar-instance/1"


def _vector(value: Any, length: int, where: str) -> tuple[float, ...]:
    if not isinstance(value, list | tuple) or len(value) != length:
        raise ValueError(f"{where}: expected a list of {length} numbers, got {value!r}")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ValueError(f"{where}: expected numbers, got {v!r}")
        if not math.isfinite(v):
            raise ValueError(f"{where}: non-finite number {v!r}")
        out.append(float(v))
    return tuple(out)


def instance_from_dict(data: Mapping[str, Any], *, source: str = "instance") -> Instance:
    """Build an :class:`Instance` from parsed YAML/JSON, naming the offending field on error."""
    if not isinstance(data, Mapping):
        raise ValueError(f"{source}: expected a mapping at the top level")
    fmt = data.get("format")
    if fmt != INSTANCE_FORMAT:
        raise ValueError(f"{source}: field 'format' must be '{INSTANCE_FORMAT}', got {fmt!r}")
    raw_objects = data.get("objects")
    if not isinstance(raw_objects, list) or not raw_objects:
        raise ValueError(f"{source}: field 'objects' must be a non-empty list")
    objects: dict[int, ObjectSpec] = {}
    start: dict[int, Pose2] = {}
    goal: dict[int, Pose2] = {}
    for k, raw in enumerate(raw_objects):
        where = f"{source}: objects[{k}]"
        if not isinstance(raw, Mapping):
            raise ValueError(f"{where}: expected a mapping")
        for key in ("id", "shape", "size", "start", "goal"):
            if key not in raw:
                raise ValueError(f"{where}: missing field '{key}'")
        oid = raw["id"]
        if isinstance(oid, bool) or not isinstance(oid, int) or oid < 0:
            raise ValueError(f"{where}: field 'id' must be a non-negative integer, got {oid!r}")
        where = f"{source}: object {oid}"
        if oid in objects:
            raise ValueError(f"{source}: duplicate object id {oid}")
        try:
            shape = Shape(raw["shape"])
        except ValueError:
            raise ValueError(
                f"{where}: field 'shape' must be 'box' or 'cylinder', got {raw['shape']!r}"
            ) from None
        size = _vector(raw["size"], 3, f"{where} field 'size'")
        objects[oid] = ObjectSpec(oid, shape, size)  # type: ignore[arg-type]
        start[oid] = Pose2(*_vector(raw["start"], 3, f"{where} field 'start'"))
        goal[oid] = Pose2(*_vector(raw["goal"], 3, f"{where} field 'goal'"))
    name = str(data.get("name", Path(source).stem))
    category = str(data.get("category", "custom"))
    return Instance(name=name, category=category, objects=objects, start=start, goal=goal)


def validate_instance(instance: Instance, limits: TabletopLimits) -> None:
    """Raise a ValueError subclass naming the problem when the instance is infeasible."""
    check_objects(instance.objects.values(), limits)
    check_arrangement(instance.objects, instance.start, limits, name="start")
    check_arrangement(instance.objects, instance.goal, limits, name="goal")


def load_instance(path: str | Path, limits: TabletopLimits | None = None) -> Instance:
    """Load (and, given ``limits``, validate) a YAML or JSON instance file.

    Raises:
        ValueError: one line naming the file and what is wrong (missing, a directory,
            empty, binary, not YAML/JSON, not ``sdar-instance/1``, infeasible).
    """
    path = Path(path)
    data = parse_yaml_or_json(read_text_input(path, "instance file"), path)
    if isinstance(data, Mapping) and data.get("format") not in (None, INSTANCE_FORMAT):
        raise ValueError(
            f"{path}: field 'format' must be '{INSTANCE_FORMAT}', got {data.get('format')!r}"
        )
    check_document(data, INSTANCE_FORMAT, source=str(path))
    instance = instance_from_dict(data, source=str(path))
    if limits is not None:
        try:
            validate_instance(instance, limits)
        except InfeasibleError as err:
            raise InfeasibleError(f"{path}: {err}") from None
    return instance


def _round(values: list[float]) -> list[float]:
    return [round(v, 6) for v in values]


def instance_to_dict(instance: Instance) -> dict[str, Any]:
    """The ``sdar-instance/1`` mapping of an instance."""
    return {
        "format": INSTANCE_FORMAT,
        "name": instance.name,
        "category": instance.category,
        "objects": [
            {
                "id": oid,
                "shape": spec.shape.value,
                "size": _round(list(spec.size)),
                "start": _round(instance.start[oid].as_list()),
                "goal": _round(instance.goal[oid].as_list()),
            }
            for oid, spec in sorted(instance.objects.items())
        ],
    }


def save_instance(instance: Instance, path: str | Path) -> None:
    """Write an instance as JSON (``.json``) or YAML (anything else)."""
    path = Path(path)
    data = instance_to_dict(instance)
    if path.suffix == ".json":
        write_text_atomic(path, json.dumps(data, indent=2) + "\n")
    else:
        write_text_atomic(path, yaml.safe_dump(data, sort_keys=False, default_flow_style=None))
