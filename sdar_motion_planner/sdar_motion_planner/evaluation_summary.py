"""A suite's summary: success rates, ratios against SDAR, floors and replay totals."""

from __future__ import annotations

import statistics
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from sdar_task_planner.sdar_t import ARMS

CONTACT_CLASSES = ("arm_arm", "arm_table", "arm_object", "held_object")
CONTACT_LABELS = {
    "arm_arm": "arm–arm",
    "arm_table": "arm–table",
    "arm_object": "arm/gripper–other object",
    "held_object": "held object–not its landing spot",
}


def _median_p95(values: Sequence[float]) -> dict[str, float | None]:
    if not values:
        return {"median": None, "p95": None}
    return {
        "median": round(statistics.median(values), 4),
        "p95": round(float(np.percentile(values, 95)), 4),
    }


def summarise(rows: Sequence[dict[str, Any]], methods: Sequence[str]) -> dict[str, Any]:
    """Success rates, action ratios, execution-time reductions, planning times."""
    by = {(r["case"], r["method"]): r for r in rows}
    cases = sorted({r["case"] for r in rows})
    out: dict[str, Any] = {
        "success_rate": {},
        "step_plan_time_s": {},
        "planning_cpu_share": {},
        "validated": {},
        "makespan_s": {},
        "arm_idle_fraction": {},
    }
    for m in methods:
        mine = [r for r in rows if r["method"] == m]
        solved = [r for r in mine if r["success"]]
        out["success_rate"][m] = round(sum(r["success"] for r in mine) / max(1, len(mine)), 4)
        out["validated"][m] = sum(r["validate"] == "valid" for r in mine)
        out["step_plan_time_s"][m] = _median_p95(
            [t for r in solved for t in r["step_plan_times_s"]]
        )
        out["planning_cpu_share"][m] = cpu_share(solved)
        out["makespan_s"][m] = round(sum(r["makespan_s"] for r in solved), 2)
        # Mean over the solved plans of each arm's idle share of its plan's makespan.
        idle = [r["arm_idle_fraction"] for r in solved if r.get("arm_idle_fraction")]
        out["arm_idle_fraction"][m] = (
            {a: round(statistics.mean(f[a] for f in idle), 4) for a in ARMS} if idle else None
        )
    # Actions, baseline over SDAR, per category (both successful).
    ratios: dict[str, list[float]] = {}
    for c in cases:
        s, b = by.get((c, "sdar")), by.get((c, "baseline_sdar_m"))
        if s and b and s["success"] and b["success"] and s["actions"]:
            ratios.setdefault(s["category"], []).append(b["actions"] / s["actions"])
    out["replay"] = summarise_replays(rows)
    # Asynchronous plans against the synchronous plan each was scheduled from.
    timed = [r for r in rows if r["method"] == "sdar_async" and r["success"]]
    if timed:
        sync = sum(r["synchronous_makespan_s"] for r in timed)
        out["asynchronous"] = {
            "plans": len(timed),
            "makespan_s": round(sum(r["makespan_s"] for r in timed), 2),
            "synchronous_makespan_s": round(sync, 2),
            "reduction": round(1.0 - sum(r["makespan_s"] for r in timed) / sync, 4),
            "blocks": sum(r["blocks"] or 0 for r in timed),
            "steps": sum(r["steps"] for r in timed),
            "schedule_time_s": _median_p95([r["schedule_time_s"] for r in timed]),
        }
    # The bounds are of SDAR's plans: sdar_async rows carry them too (the same plans).
    planned = "sdar" if "sdar" in methods else "sdar_async"
    out["floors"] = summarise_floors([r for r in rows if r["method"] == planned])
    out["actions_ratio_baseline_over_sdar"] = {
        k: {"mean": round(statistics.mean(v), 3), "min": round(min(v), 3), "cases": len(v)}
        for k, v in sorted(ratios.items())
    }
    # Execution time against SDAR: the same motion planner with the baseline task planner.
    reductions, exec_ratios = [], {m: [] for m in methods if m != "sdar"}
    for c in cases:
        s = by.get((c, "sdar"))
        if not (s and s["success"]):
            continue
        for m, ratio_list in exec_ratios.items():
            o = by.get((c, m))
            if o and o["success"] and s["makespan_s"]:
                ratio_list.append(o["makespan_s"] / s["makespan_s"])
        b = by.get((c, "baseline_sdar_m"))
        if b and b["success"] and b["makespan_s"]:
            reductions.append(1.0 - s["makespan_s"] / b["makespan_s"])
    out["execution_time_ratio_over_sdar"] = {
        m: {"mean": round(statistics.mean(v), 3), "cases": len(v)} if v else None
        for m, v in exec_ratios.items()
    }
    out["execution_time_reduction_vs_baseline_sdar_m"] = (
        {
            "mean": round(statistics.mean(reductions), 4),
            "min": round(min(reductions), 4),
            "max": round(max(reductions), 4),
            "cases": len(reductions),
        }
        if reductions
        else None
    )
    return out


def cpu_share(rows: Sequence[dict[str, Any]]) -> float | None:
    """CPU time over wall time of the rows' planning (None without CPU times).

    Planning is one thread: near 1 when it had a CPU to itself, lower when other
    processes (more workers than CPUs, or anything else on the machine) took turns with
    it, and then every wall-clock step time of those rows is longer by about 1 / share.
    """
    timed = [r for r in rows if r.get("plan_cpu_s") is not None and r["plan_time_s"] > 0]
    wall = sum(r["plan_time_s"] for r in timed)
    return round(sum(r["plan_cpu_s"] for r in timed) / wall, 3) if wall else None


def summarise_floors(rows: Sequence[dict[str, Any]]) -> dict[str, Any] | None:
    """SDAR's plans against the single-arm optimum and the step lower bound (counts).

    Two references for actions: ``n + |MFVS|`` of the footprint graph, and the
    single-arm optimum with grasp room (higher on packed tables; see
    :func:`.references.grasp_room_search`; where it was not proven, what its A* proved at
    least, or the footprint one where that is more).
    Unsolved cases count against every floor.
    """
    if not rows:
        return None
    ok = [r for r in rows if r["success"]]

    searched = [r for r in ok if r.get("searched_actions") is not None]

    def grasp_ref(r: dict[str, Any]) -> int:
        # The optimum, else what A* proved at least: a lower bound either way, so a
        # plan within it (+ 10 %) is within the optimum (+ 10 %).
        proven = r.get("single_arm_actions_grasp_room")
        if proven is None:
            proven = r.get("single_arm_actions_grasp_room_bound")
        return max(r["single_arm_actions"], proven or 0)

    return {
        "cases": len(rows),
        "solved": len(ok),
        "actions_within_single_arm_optimum": sum(
            r["actions"] <= r["single_arm_actions"] for r in ok
        ),
        "actions_within_grasp_room_optimum": sum(r["actions"] <= grasp_ref(r) for r in ok),
        "actions_within_grasp_room_optimum_plus_10pct": sum(
            r["actions"] <= 1.1 * grasp_ref(r) for r in ok
        ),
        "steps_within_lower_bound_plus_1": sum(r["steps"] <= r["step_lower_bound"] + 1 for r in ok),
        "steps_within_grasp_room_lower_bound_plus_1": sum(
            r["steps"] <= r.get("step_lower_bound_grasp_room", r["step_lower_bound"]) + 1
            for r in ok
        ),
        # Over the solved plans whose session searched an order from the start table.
        "searched_actions": sum(r["searched_actions"] for r in searched),
        "actions": sum(r["actions"] for r in searched),
        "added_actions": _summed(r["added_actions"] for r in searched),
    }


def _summed(counts: Iterable[Mapping[str, int]]) -> dict[str, int]:
    """Per-key sums of several counts, largest first."""
    out: dict[str, int] = {}
    for c in counts:
        for k, v in c.items():
            out[k] = out.get(k, 0) + v
    return dict(sorted(out.items(), key=lambda kv: (-kv[1], kv[0])))


def summarise_replays(rows: Sequence[dict[str, Any]]) -> dict[str, Any] | None:
    """Totals over the replayed plans: plans that hold, contacts per class, worst errors."""
    replays = [r["replay"] for r in rows if r.get("replay")]
    if not replays:
        return None
    ok = [p for p in replays if "error" not in p]
    return {
        "plans": len(replays),
        "holds": sum(bool(p.get("holds")) for p in replays),
        "errors": len(replays) - len(ok),
        "contacts": {k: sum(p["contacts"][k]["count"] for p in ok) for k in CONTACT_CLASSES},
        "plans_with_contacts": sum(p["contact_count"] > 0 for p in ok),
        "deepest_mm": max(
            (p["contacts"][k]["deepest_mm"] for p in ok for k in CONTACT_CLASSES), default=0.0
        ),
        "worst_position_error_mm": max((p["worst_position_error_mm"] for p in ok), default=0.0),
        "worst_angle_error_rad": max((p["worst_angle_error_rad"] for p in ok), default=0.0),
        "objects_off_goal": sum(
            o["position_mm"] > 5.0 or o["angle_rad"] > 0.05
            for p in ok
            for o in p["objects"].values()
        ),
        "objects": sum(len(p["objects"]) for p in ok),
        "sim_time_s": round(sum(p["sim_time_s"] for p in ok), 1),
        "replay_wall_time_s": round(sum(p["wall_time_s"] for p in ok), 1),
    }
