#!/usr/bin/env python3
"""The fewest actions with grasp room for a table, with a larger search than the bench's.

``sdar bench`` reports a plan's actions against the single-arm optimum with grasp room
(``single_arm_actions_grasp_room``), proven by A* within 100 000 nodes up to 20 objects
and 5 000 above: larger tables report none. This runs the same exact search (the
bench's :func:`~sdar_motion_planner.references.grasp_room_search`, an admissible
heuristic, so an answer is the optimum in the grasp-room model) with the budget given,
for instance files or a suite's cases. It prints nothing it did not prove: ``none``
when the budget ran out, with the fewest actions the search proved necessary
(``none, at least 40``: the largest of A*'s frontier minima of ``g + h``).

Usage::

    python tools/grasp_room_optimum.py --suite scale --case M30-s0 --budget 300000
    python tools/grasp_room_optimum.py table.yaml --budget 200000 --swaps
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from sdar_description.cell import load_cell
from sdar_motion_planner.evaluation import case_instance, file_cases, suite_cases
from sdar_motion_planner.references import grasp_room_search

REPO = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    """Print each table's optimum (or ``none``) and the time its search took."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("instances", nargs="*", help="instance files")
    parser.add_argument("--suite", help="a suite of sdar bench (quick, paper, scale, dense)")
    parser.add_argument("--case", action="append", default=[], help="a case of --suite")
    parser.add_argument("--budget", type=int, default=300_000, help="A* nodes at most")
    parser.add_argument("--swaps", action="store_true", help="two arms (2-cycles swapped)")
    parser.add_argument("--cell", default=str(REPO / "config" / "cell.yaml"))
    args = parser.parse_args(argv)
    if args.budget < 1:
        parser.error("--budget must be at least 1")
    cell = load_cell(args.cell)
    try:
        cases = file_cases(args.instances, args.cell) if args.instances else []
        if args.suite:
            suite = suite_cases(args.suite)
            unknown = sorted(set(args.case) - {c.name for c in suite})
            if unknown:
                raise ValueError(f"no case {unknown} in suite {args.suite!r}")
            cases += [c for c in suite if not args.case or c.name in args.case]
    except ValueError as err:
        parser.error(str(err))
    if not cases:
        parser.error("name instance files or --suite")
    for case in cases:
        instance = case_instance(case, cell)
        t0 = time.perf_counter()
        found, least = grasp_room_search(instance, cell, swaps=args.swaps, budget=args.budget)
        took = time.perf_counter() - t0
        if found is not None:
            answer = str(found)
        elif least is None:
            answer = "no order in the model"
        else:
            answer = f"none, at least {least}"
        print(f"{case.name}: {answer} ({took:.1f} s)", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
