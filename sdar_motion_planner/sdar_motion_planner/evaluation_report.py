"""A suite's report.md and its plots (matplotlib, PNG), from the results document."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .evaluation import METHODS
from .evaluation_summary import CONTACT_CLASSES, CONTACT_LABELS

# Planning's CPU share below which report.md says the step times were taken under load.
LOADED_SHARE = 0.9


def _contact_cell(c: dict[str, Any]) -> str:
    if not c["count"]:
        return "0"
    text = f"{c['count']} (t {c['first_time_s']} s, {c['deepest_mm']} mm"
    if c.get("planner_clearance_mm") is not None:
        text += f"; planner clearance there {c['planner_clearance_mm']} mm"
    if c.get("deepest_tracking_error_rad") is not None:
        text += f", lag {c['deepest_tracking_error_rad']} rad"
    return text + ")"


def replay_report(doc: dict[str, Any]) -> list[str]:
    """report.md's section on the mesh-simulation replays."""
    rs = doc["summary"].get("replay")
    if not rs:
        return []
    lines = [
        "",
        "## Replay in the mesh simulation",
        "",
        "Every SDAR plan replayed headless in MuJoCo on the real shapes (UR5e meshes, "
        "Menagerie's 2F-85, objects held by friction); contacts counted as episodes over "
        "every physics step (first time, deepest penetration); final errors against the goal. "
        "Floor: 0 contacts, every object within 5 mm / 0.05 rad. For arm–arm and arm–table "
        "contacts, the planner's collision model at the simulated joints of the deepest "
        "instant: a positive clearance there means the planner's primitives miss the "
        "geometry that touched; lag is the joint tracking error at that instant.",
        "",
        f"- Plans replayed: {rs['plans']}; holding the floor: {rs['holds']}"
        + (f"; replay errors: {rs['errors']}" if rs["errors"] else "")
        + ".",
        "- Contacts: "
        + ", ".join(f"{CONTACT_LABELS[k]} {v}" for k, v in rs["contacts"].items())
        + f" (in {rs['plans_with_contacts']} plans, deepest {rs['deepest_mm']} mm).",
        f"- Final errors: worst {rs['worst_position_error_mm']} mm / "
        f"{rs['worst_angle_error_rad']} rad; {rs['objects_off_goal']} of {rs['objects']} "
        "objects outside 5 mm / 0.05 rad.",
        f"- Simulated {rs['sim_time_s']} s in {rs['replay_wall_time_s']} s of wall time.",
        "",
        "| case | holds | "
        + " | ".join(CONTACT_LABELS[k] for k in CONTACT_CLASSES)
        + " | worst error [mm / rad] | max slip [mm] | tracking [rad] |",
        "|---|---|" + "---|" * len(CONTACT_CLASSES) + "---|---|---|",
    ]
    for r in doc["results"]:
        p = r.get("replay")
        if not p:
            continue
        if "error" in p:
            lines.append(f"| {r['case']} | no | replay failed: {p['error']} |")
            continue
        slip = max(p["grasp_slip_mm"], default=0.0)
        lines.append(
            f"| {r['case']} | {'yes' if p['holds'] else 'no'} | "
            + " | ".join(_contact_cell(p["contacts"][k]) for k in CONTACT_CLASSES)
            + f" | {p['worst_position_error_mm']} / {p['worst_angle_error_rad']} | {slip} | "
            f"{p['tracking_error_rad']} |"
        )
    pairs = sorted(
        {
            (r["case"], k, pair)
            for r in doc["results"]
            if r.get("replay") and "contacts" in r["replay"]
            for k in CONTACT_CLASSES
            for pair in r["replay"]["contacts"][k]["pairs"]
        }
    )
    if pairs:
        lines += ["", "Contact pairs (bodies):", ""]
        lines += [f"- {c} {CONTACT_LABELS[k]}: {pair}" for c, k, pair in pairs]
    return lines


def make_plots(rows: Sequence[dict[str, Any]], methods: Sequence[str], out: Path) -> list[str]:
    """The paper's figures as PNGs; returns their file names."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [METHODS[m]["label"] for m in methods]
    cases = sorted({(r["category"], r["n"], r["case"]) for r in rows})
    cases = [c for _, _, c in cases]
    by = {(r["case"], r["method"]): r for r in rows}
    files = []

    fig, ax = plt.subplots(figsize=(7, 3.5))
    rates = [
        100 * np.mean([r["success"] for r in rows if r["method"] == m] or [0]) for m in methods
    ]
    ax.bar(labels, rates, color="C0")
    ax.set_ylabel("success [%]")
    ax.set_ylim(0, 105)
    ax.set_title("Success rate (plan found and passes sdar validate)")
    ax.tick_params(axis="x", labelrotation=15)
    files.append(_save(fig, out / "success_rate.png"))

    fig, ax = plt.subplots(figsize=(6, 3.5))
    cats = sorted({r["category"] for r in rows})
    data = []
    for cat in cats:
        vals = []
        for c in cases:
            s, b = by.get((c, "sdar")), by.get((c, "baseline_sdar_m"))
            if s and b and s["category"] == cat and s["success"] and b["success"]:
                vals.append(b["actions"] / max(1, s["actions"]))
        data.append(vals or [np.nan])
    ax.boxplot(data, tick_labels=cats)
    ax.axhline(1.0, color="r", ls="--", lw=1)
    ax.set_ylabel("actions: baseline / SDAR")
    ax.set_title("Action-count ratio by category (Fig. 7)")
    files.append(_save(fig, out / "actions_ratio.png"))

    fig, ax = plt.subplots(figsize=(max(7, 0.6 * len(cases)), 4))
    width = 0.8 / len(methods)
    x = np.arange(len(cases))
    for k, m in enumerate(methods):
        vals = [
            by[(c, m)]["makespan_s"] if (c, m) in by and by[(c, m)]["success"] else 0.0
            for c in cases
        ]
        ax.bar(x + k * width, vals, width, label=METHODS[m]["label"])
    ax.set_xticks(x + 0.4 - width / 2, cases, rotation=60, fontsize=7)
    ax.set_ylabel("execution time [s]")
    ax.set_title("Execution time per case (Fig. 5; missing bar = failed)")
    ax.legend(fontsize=7)
    files.append(_save(fig, out / "execution_time.png"))

    fig, ax = plt.subplots(figsize=(7, 3.5))
    others = [m for m in methods if m != "sdar"]
    data = []
    for m in others:
        vals = [
            by[(c, m)]["makespan_s"] / by[(c, "sdar")]["makespan_s"]
            for c in cases
            if (c, m) in by
            and (c, "sdar") in by
            and by[(c, m)]["success"]
            and by[(c, "sdar")]["success"]
        ]
        data.append(vals or [np.nan])
    if others:  # nothing to compare with when SDAR runs alone
        ax.boxplot(data, tick_labels=[METHODS[m]["label"] for m in others])
    ax.axhline(1.0, color="r", ls="--", lw=1)
    ax.set_ylabel("execution time / SDAR's")
    ax.set_title("Execution-time ratios (Fig. 8)")
    ax.tick_params(axis="x", labelrotation=10)
    files.append(_save(fig, out / "execution_time_ratio.png"))

    fig, ax = plt.subplots(figsize=(7, 3.5))
    ik = [sum(r["ik_time_s"] for r in rows if r["method"] == m) for m in methods]
    motion = [sum(r["motion_time_s"] for r in rows if r["method"] == m) for m in methods]
    total = [sum(r["plan_time_s"] for r in rows if r["method"] == m) for m in methods]
    rest = [max(0.0, t - a - b) for t, a, b in zip(total, ik, motion, strict=True)]
    ax.bar(labels, ik, label="batched IK (sub-task selection)")
    ax.bar(labels, motion, bottom=ik, label="paths + timing")
    ax.bar(
        labels,
        rest,
        bottom=[a + b for a, b in zip(ik, motion, strict=True)],
        label="task planning, grasps, checks",
    )
    ax.set_ylabel("planning time, summed over cases [s]")
    ax.set_title("Planning-time breakdown")
    ax.legend(fontsize=7)
    ax.tick_params(axis="x", labelrotation=15)
    files.append(_save(fig, out / "planning_time.png"))
    return files


def _save(fig, path: Path) -> str:
    fig.savefig(path, dpi=110, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path.name


def _optimum_cell(row: dict[str, Any]) -> str:
    """The proven optimum, else ``≥`` what A* proved at least, else a dash."""
    if row.get("single_arm_actions_grasp_room") is not None:
        return str(row["single_arm_actions_grasp_room"])
    if row.get("single_arm_actions_grasp_room_bound") is not None:
        return f"≥ {row['single_arm_actions_grasp_room_bound']}"
    return "–"


def machine_lines(doc: dict[str, Any]) -> list[str]:
    """What the machine was doing while the suite ran: the step times are wall-clock."""
    machine = doc.get("machine")
    if not machine:
        return []
    shares = {
        doc["methods"][m]: v
        for m, v in doc["summary"].get("planning_cpu_share", {}).items()
        if v is not None
    }
    text = f"Machine: {machine['cpus']} CPUs, {doc['workers']} workers"
    if machine.get("load_1min_mean") is not None:  # none when every row was resumed
        text += (
            f"; 1-minute load average {machine['load_1min_mean']} on average, "
            f"{machine['load_1min_max']} at most"
        )
    text += "."
    if shares:
        text += " Planning had a CPU " + ", ".join(
            f"{round(100 * v)} % of its wall time ({m})" for m, v in shares.items()
        )
        text += "."
        if min(round(100 * v) for v in shares.values()) < round(100 * LOADED_SHARE):
            text += (
                f" **Below {100 * LOADED_SHARE:.0f} %: other processes took CPU time from "
                "planning, so the step times here are longer than on an unloaded machine.**"
            )
    return [text, ""]


def report(doc: dict[str, Any], plots: Sequence[str]) -> str:
    """report.md: the tables and claims of the study, with the plots."""
    s = doc["summary"]
    methods = list(doc["methods"])
    lines = [
        f"# SDAR evaluation — suite `{doc['suite']}`",
        "",
        f"{len({r['case'] for r in doc['results']})} instances × {len(methods)} methods, "
        f"{doc['workers']} worker processes, {doc['wall_time_s']} s wall. Every plan is "
        "checked by `sdar validate`; a plan that fails it counts as a failure. Execution "
        "time = the plan's makespan (summed trajectory durations, gripper dwells included).",
        "",
        *machine_lines(doc),
        "| method | success | validated plans | step planning time median / p95 [s] | "
        "makespan, solved plans [s] | idle left / right [% of makespan] |",
        "|---|---|---|---|---|---|",
    ]
    for m in methods:
        t = s["step_plan_time_s"][m]
        times = f"{t['median']} / {t['p95']}" if t["median"] is not None else "—"
        idle = s["arm_idle_fraction"][m]
        idle_cell = f"{100 * idle['left']:.0f} / {100 * idle['right']:.0f}" if idle else "—"
        lines.append(
            f"| {doc['methods'][m]} | {100 * s['success_rate'][m]:.0f} % | "
            f"{s['validated'][m]} | {times} | {s['makespan_s'][m]} | "
            f"{idle_cell} |"
        )
    red = s["execution_time_reduction_vs_baseline_sdar_m"]
    lines += ["", "## Claims", ""]
    if red:
        lines.append(
            f"- Execution time, SDAR vs the baseline task planner with the same motion "
            f"planner (SDAR-M): {100 * red['mean']:.0f} % shorter on average over "
            f"{red['cases']} cases (range {100 * red['min']:.0f} % to {100 * red['max']:.0f} %; "
            "the paper reports over 60 % against its baseline)."
        )
    for cat, v in s["actions_ratio_baseline_over_sdar"].items():
        lines.append(
            f"- Actions, baseline / SDAR, category {cat}: mean {v['mean']}, min {v['min']} "
            f"({v['cases']} cases)."
        )
    for m, v in s["execution_time_ratio_over_sdar"].items():
        if v:
            lines.append(
                f"- Execution time of {doc['methods'][m]} / SDAR: mean {v['mean']} "
                f"({v['cases']} cases both solved)."
            )
    a = s.get("asynchronous")
    if a:
        t = a["schedule_time_s"]
        lines.append(
            f"- SDAR async against the synchronous plans it was scheduled from: makespan "
            f"{a['makespan_s']} s vs {a['synchronous_makespan_s']} s over {a['plans']} plans "
            f"({100 * a['reduction']:.1f} % shorter); {a['steps']} synchronous steps ran as "
            f"{a['blocks']} blocks; scheduling median {t['median']} s, p95 {t['p95']} s per plan."
        )
    f = s.get("floors")
    if f:
        lines.append(
            f"- SDAR against the bounds ({f['solved']} of {f['cases']} solved): actions ≤ "
            f"single-arm optimum n + |MFVS| on {f['actions_within_single_arm_optimum']}, ≤ the "
            f"single-arm optimum with grasp room on {f['actions_within_grasp_room_optimum']} "
            f"(≤ it + 10 % on {f['actions_within_grasp_room_optimum_plus_10pct']}; where A* "
            "did not prove it, against what it proved at least); steps ≤ "
            f"T_LB + 1 on {f['steps_within_lower_bound_plus_1']} (≤ the step bound with grasp "
            f"room + 1 on {f.get('steps_within_grasp_room_lower_bound_plus_1', '–')}: half "
            "the fewest dual-arm actions, where that is more than T_LB)."
        )
        if f.get("added_actions"):
            why = ", ".join(f"{k} {v}" for k, v in f["added_actions"].items())
            lines.append(
                f"- Actions of the solved plans that searched an order: {f['actions']}, of which "
                f"{f['actions'] - f['searched_actions']} beyond SDAR-T's order searched from "
                f"the start table ({f['searched_actions']}); by reason: {why}."
            )
    t = s["step_plan_time_s"].get("sdar") or s["step_plan_time_s"].get("sdar_async")
    if t and t["median"] is not None:
        lines.append(
            f"- SDAR planning time per dual-arm step: median {t['median']} s, p95 {t['p95']} s "
            "(the paper: about 5.7 s with cuRobo on an RTX 4090)."
        )
    wins = [
        r
        for r in doc["results"]
        if r["method"] == "baseline_sdar_m"
        and r["success"]
        and any(
            o["case"] == r["case"]
            and o["method"] == "sdar"
            and o["success"]
            and (o["actions"] > r["actions"] or o["makespan_s"] > r["makespan_s"])
            for o in doc["results"]
        )
    ]
    if wins:
        lines.append(
            "- Where the baseline wins (fewer actions or shorter execution than SDAR): "
            + ", ".join(r["case"] for r in wins)
            + "."
        )
    failures = [r for r in doc["results"] if not r["success"]]
    lines += ["", "## Per case", ""]
    lines += [
        "| case | method | success | actions (LB) | single-arm optimum with grasp room | "
        "steps (LB) | execution [s] | planning [s] | modes | status |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in doc["results"]:
        modes = ", ".join(f"{k[:4]} {v}" for k, v in r["modes"].items() if v)
        lines.append(
            f"| {r['case']} | {doc['methods'][r['method']]} | {'yes' if r['success'] else 'no'} "
            f"| {r['actions']} ({r['action_lower_bound']}) | {_optimum_cell(r)} | {r['steps']} "
            f"({r['step_lower_bound']}) | {r['makespan_s']:.1f} | {r['plan_time_s']:.1f} | "
            f"{modes} | {r['status']} |"
        )
    if failures:
        lines += ["", "## Failures", ""]
        lines += [
            f"- {r['case']} {doc['methods'][r['method']]}: {r['status']} — "
            f"{r['message'] or r['validate']}"
            for r in failures
        ]
    lines += replay_report(doc)
    lines += ["", "## Plots", ""] + [f"![{p}]({p})" for p in plots] + [""]
    return "\n".join(lines)
