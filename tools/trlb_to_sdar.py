#!/usr/bin/env python3
"""Convert TRLB disc arrangements into SDAR instances (tables nobody here generated).

TRLB (Gao, Lau, Huang, Bekris, Yu: "Fast High-Quality Tabletop Rearrangement in
Bounded Workspace", ICRA 2022; github.com/arc-l/TRLB) publishes disc arrangements in
``disk_experiments/arrangements/D=<density>/n=<objects>/<id>_<n>_<density>.json``:
``point_list`` (disc centres), ``Workspace_Width`` / ``Workspace_Height`` and
``Object_Radius`` in workspace units. Its experiments pair two arrangements of the
same density and size as start and goal. This script does the same and writes one
``sdar-instance/1`` file per pair; the data itself is not part of this repository
(fetch it from TRLB).

The arrangement is scaled about the workspace centre so that a disc becomes a
cylinder of ``--diameter`` (default 60 mm, inside the 2F-85's 85 mm with finger room),
centred on the table; each cylinder is then made ``--gap`` narrower (default: the
cell's minimum gap between footprints), so discs that touch in TRLB stand exactly
that gap apart. TRLB's discs are footprints only: at the minimum gap many of its
arrangements leave the 2F-85's fingers no room around some object (``sdar plan``
says INFEASIBLE, naming them); a wider gap keeps the start/goal overlaps and leaves
the fingers more room. A scaled workspace larger than the
cell's is an error naming the file (choose a smaller ``--diameter``).

Usage::

    python tools/trlb_to_sdar.py ARRANGEMENT_DIR OUT_DIR [--pairs 10] [--diameter 0.06]
        [--gap 0.004]

pairs (0, 1), (2, 3), ... of the directory's arrangements (sorted by id).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

import yaml

HEIGHT = 0.06  # [m] every cylinder's height (inside the cell's 30-100 mm)


def _arrangements(directory: Path) -> list[tuple[int, dict]]:
    found = []
    for f in directory.glob("*.json"):
        m = re.match(r"(\d+)_", f.name)
        if m:
            found.append((int(m.group(1)), json.loads(f.read_text())))
    if not found:
        raise SystemExit(f"{directory}: no TRLB arrangement files (<id>_<n>_<density>.json)")
    return sorted(found, key=lambda item: item[0])


def _table(arr: dict, scale: float) -> list[list[float]]:
    cx, cy = arr["Workspace_Width"] / 2.0, arr["Workspace_Height"] / 2.0
    points = arr["point_list"]
    return [[round((x - cx) * scale, 5), round((y - cy) * scale, 5), 0.0] for x, y in points]


def convert(a: dict, b: dict, name: str, diameter: float, gap: float, limits) -> dict:
    """The instance with ``a`` as start and ``b`` as goal."""
    if a["number_of_objects"] != b["number_of_objects"] or a["Object_Radius"] != b["Object_Radius"]:
        raise SystemExit(f"{name}: the two arrangements differ in object count or radius")
    scale = diameter / (2.0 * a["Object_Radius"])  # [m] per workspace unit
    width, height = a["Workspace_Width"] * scale, a["Workspace_Height"] * scale
    if width > limits[0] + 1e-9 or height > limits[1] + 1e-9:
        raise SystemExit(
            f"{name}: scaled workspace {width:.3f} x {height:.3f} m exceeds the cell's "
            f"{limits[0]:.3f} x {limits[1]:.3f} m; choose a smaller --diameter"
        )
    size = round(diameter - gap, 5)
    start, goal = _table(a, scale), _table(b, scale)
    return {
        "format": "sdar-instance/1",
        "name": name,
        "category": "custom",
        "objects": [
            {"id": k, "shape": "cylinder", "size": [size, size, HEIGHT], "start": s, "goal": g}
            for k, (s, g) in enumerate(zip(start, goal, strict=True))
        ],
    }


def main(argv: list[str] | None = None) -> int:
    """Command line: convert pairs of a TRLB folder's arrangements."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("arrangements", type=Path, help="a TRLB D=<density>/n=<objects> folder")
    parser.add_argument("out", type=Path, help="where the instance files go")
    parser.add_argument("--pairs", type=int, default=10, help="instances to write (default 10)")
    parser.add_argument("--diameter", type=float, default=0.06, help="disc diameter [m]")
    parser.add_argument(
        "--gap", type=float, default=None, help="gap of touching discs [m] (default: clearance)"
    )
    parser.add_argument("--cell", type=Path, default=Path("config/cell.yaml"))
    args = parser.parse_args(argv)
    cell = yaml.safe_load(args.cell.read_text())
    ws, clearance = cell["workspace"], cell["objects"]["clearance"]
    gap = clearance if args.gap is None else args.gap
    if not clearance <= gap < args.diameter - cell["objects"]["min_grasp_width"]:
        raise SystemExit(f"--gap {gap} must lie in [{clearance}, diameter - min grasp width)")
    limits = (ws["x"][1] - ws["x"][0], ws["y"][1] - ws["y"][0])
    arrs = _arrangements(args.arrangements)
    args.out.mkdir(parents=True, exist_ok=True)
    for k in range(min(args.pairs, len(arrs) // 2)):
        (ia, a), (ib, b) = arrs[2 * k], arrs[2 * k + 1]
        density = a["Workspace_Density"]
        name = f"trlb-D{density:g}-n{a['number_of_objects']}-{ia}-{ib}"
        if gap != clearance:
            name += f"-gap{round(gap * 1000)}"
        doc = convert(a, b, name, args.diameter, gap, limits)
        (args.out / f"{name}.yaml").write_text(yaml.safe_dump(doc, sort_keys=False))
        print(args.out / f"{name}.yaml")
    return 0


if __name__ == "__main__":
    sys.exit(main())
