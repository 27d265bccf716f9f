"""The evaluation suite's pipeline on one small instance: every method, files, claims."""

import json
import os
from pathlib import Path

from sdar_motion_planner.evaluation import DEFAULT_METHODS, Case, run_case, suite_cases
from sdar_motion_planner.evaluation_report import machine_lines
from sdar_motion_planner.evaluation_runner import run_suite
from sdar_motion_planner.evaluation_summary import cpu_share

CELL = Path(__file__).resolve().parents[2] / "config" / "cell.yaml"


def test_suites_cover_the_papers_categories():
    assert {c.category for c in suite_cases("paper")} == set("RSDM")
    assert all(c.n == 12 for c in suite_cases("paper") if c.category == "M")
    assert max(c.n for c in suite_cases("scale")) == 40


def test_suite_writes_results_report_and_plots(tmp_path):
    doc = run_suite("unit", tmp_path, cell_file=CELL, workers=2, cases=[Case("D", 4, 0)])
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["format"] == "sdar-bench/1"
    assert {r["method"] for r in results["results"]} == set(DEFAULT_METHODS)
    sdar = next(r for r in results["results"] if r["method"] == "sdar")
    assert sdar["success"] and sdar["validate"] == "valid"
    # Every SDAR plan is replayed in the mesh simulation and held to the floor.
    replay = sdar["replay"]
    assert set(replay["contacts"]) == {"arm_arm", "arm_table", "arm_object", "held_object"}
    assert len(replay["objects"]) == 4 and replay["sim_time_s"] > 0
    assert results["summary"]["replay"]["plans"] == 1
    for key in (
        "category",
        "n",
        "actions",
        "action_lower_bound",
        "steps",
        "step_lower_bound",
        "makespan_s",
        "arm_idle_fraction",
        "plan_time_s",
        "step_plan_times_s",
        "ik_time_s",
        "modes",
    ):
        assert key in sdar
    baseline = next(r for r in results["results"] if r["method"] == "baseline_sdar_m")
    # Two 2-cycles: the single-arm optimum buffers one object per cycle.
    assert baseline["success"] and baseline["actions"] == baseline["single_arm_actions"] == 6
    assert sdar["actions"] >= sdar["action_lower_bound"] == 4
    # The single-arm reference with grasp room: the same 6 on this open table.
    assert sdar["single_arm_actions_grasp_room"] == 6
    # Two arms swap both 2-cycles: 4 actions, so at least 2 steps (T_LB says 2 too).
    assert sdar["dual_arm_actions_grasp_room"] == 4
    assert sdar["step_lower_bound_grasp_room"] == max(sdar["step_lower_bound"], 2)
    # Proven, so what A* proved at least is the optimum itself.
    assert sdar["single_arm_actions_grasp_room_bound"] == 6
    assert sdar["dual_arm_actions_grasp_room_bound"] == 4
    # The optima were computed once for the four methods and kept for the others.
    (kept,) = (tmp_path / "references").iterdir()
    assert json.loads(kept.read_text()) == {
        "single_arm": 6,
        "dual_arm": 4,
        "single_arm_bound": 6,
        "dual_arm_bound": 4,
    }
    assert all(r["dual_arm_actions_grasp_room"] == 4 for r in results["results"])
    floors = results["summary"]["floors"]
    assert floors["cases"] == floors["solved"] == 1
    assert floors["actions_within_single_arm_optimum"] == int(sdar["actions"] <= 6)
    assert floors["steps_within_lower_bound_plus_1"] == int(
        sdar["steps"] <= sdar["step_lower_bound"] + 1
    )
    assert floors["steps_within_grasp_room_lower_bound_plus_1"] == int(
        sdar["steps"] <= sdar["step_lower_bound_grasp_room"] + 1
    )
    ratio = doc["summary"]["actions_ratio_baseline_over_sdar"]["D"]["mean"]
    assert ratio == round(baseline["actions"] / sdar["actions"], 3)
    idle = results["summary"]["arm_idle_fraction"]["sdar"]
    assert idle == sdar["arm_idle_fraction"] and 0.0 <= idle["left"] < 1.0
    assert results["summary"]["makespan_s"]["sdar"] == round(sdar["makespan_s"], 2)
    # What the machine was doing: CPUs, load, and how much of a CPU planning had.
    assert results["machine"]["cpus"] == os.cpu_count()
    assert results["machine"]["load_1min_max"] >= results["machine"]["load_1min_mean"] >= 0
    assert 0 < sdar["plan_cpu_s"] <= 1.5 * sdar["plan_time_s"]
    assert results["summary"]["planning_cpu_share"]["sdar"] == cpu_share([sdar])
    report = (tmp_path / "report.md").read_text()
    assert f"Machine: {os.cpu_count()} CPUs, 2 workers" in report
    assert "idle left / right" in report
    assert "Execution time, SDAR vs the baseline task planner" in report
    assert "Replay in the mesh simulation" in report
    assert "SDAR against the bounds (1 of 1 solved)" in report
    for png in (
        "success_rate",
        "actions_ratio",
        "execution_time",
        "execution_time_ratio",
        "planning_time",
    ):
        assert (tmp_path / f"{png}.png").stat().st_size > 1000


def test_failing_and_hanging_cases_are_recorded_and_the_suite_goes_on(tmp_path):
    kwargs = {"cell_file": CELL, "workers": 2, "methods": ["sdar"], "replay": False}
    cases = [Case("X", 4, 0), Case("X", 5, 0)]  # "X": no such category, the cases raise
    doc = run_suite("unit", tmp_path / "a", cases=cases, **kwargs)
    assert [r["status"] for r in doc["results"]] == ["ERROR", "ERROR"]
    ran = run_case((str(CELL), Case("D", 4, 0), "sdar", False))
    for r in doc["results"]:  # a failed case's row has every field a run's row has
        assert set(r) - {"traceback"} == set(ran) - {"_plan"}
    assert all("X" in r["message"] and r["wall_time_s"] > 0 for r in doc["results"])
    report = (tmp_path / "a" / "report.md").read_text()
    assert "X4-s0" in report and "X5-s0" in report
    streamed = (tmp_path / "a" / "results.jsonl").read_text().splitlines()
    assert json.loads(streamed[0])["format"] == "sdar-bench-stream/1" and len(streamed) == 3
    doc = run_suite("unit", tmp_path / "b", cases=[Case("D", 4, 0)], case_timeout=0.5, **kwargs)
    (row,) = doc["results"]
    assert row["status"] == "TIMEOUT" and "0.5 s" in row["message"] and not row["success"]


def test_an_interrupted_suite_resumes_from_its_stream(tmp_path):
    cases = [Case("X", 4, 0), Case("X", 5, 0)]
    kwargs = {"cell_file": CELL, "workers": 1, "methods": ["sdar"], "replay": False}
    run_suite("unit", tmp_path, cases=cases[:1], **kwargs)
    stream = tmp_path / "results.jsonl"
    header = json.loads(stream.read_text().splitlines()[0])
    # The interrupted run: the same settings, one of two cases done, a line cut short.
    header["cases"] = [c.name for c in cases]
    lines = stream.read_text().splitlines()
    stream.write_text("\n".join([json.dumps(header), lines[1], '{"case": "X5']) + "\n")
    doc = run_suite("unit", tmp_path, cases=cases, **kwargs)
    assert doc["resumed"] == 1
    assert sorted(r["case"] for r in doc["results"]) == ["X4-s0", "X5-s0"]
    # Other settings: nothing is resumed.
    doc = run_suite("unit", tmp_path, cases=cases, **{**kwargs, "replay": True})
    assert doc["resumed"] == 0 and len(doc["results"]) == 2


def test_bench_runs_a_users_instance_files(tmp_path, capsys):
    from sdar_description.cell import load_cell
    from sdar_motion_planner.cli import main
    from sdar_task_planner.generators import generate
    from sdar_task_planner.instance_io import save_instance

    tables = tmp_path / "tables"
    tables.mkdir()
    save_instance(generate("D", 4, 0, load_cell(CELL).tabletop), tables / "my-table.yaml")
    (tables / "notes.txt").write_text("not an instance")  # ignored: not *.yaml/*.json
    out = tmp_path / "out"
    argv = ["bench", "--instances", str(tables), "--methods", "sdar", "--out", str(out)]
    assert main(["--cell", str(CELL), *argv]) == 0
    assert "SDAR: success 100 %" in capsys.readouterr().out
    (row,) = json.loads((out / "results.json").read_text())["results"]
    assert row["case"] == "my-table" and row["n"] == 4 and row["validate"] == "valid"
    assert row["replay"]["holds"] and (out / "plans" / "my-table_sdar.json").is_file()


def test_bench_names_a_bad_instance_file_before_running_anything(tmp_path, capsys):
    from sdar_motion_planner.cli import main

    bad = tmp_path / "overlap.yaml"
    obj = {"shape": "cylinder", "size": [0.05, 0.05, 0.06], "goal": [0.1, 0.1, 0.0]}
    objects = [{"id": k, "start": [0.01 * k, 0.0, 0.0], **obj} for k in (0, 1)]
    bad.write_text(json.dumps({"format": "sdar-instance/1", "name": "o", "objects": objects}))
    empty = tmp_path / "empty"
    empty.mkdir()
    out = str(tmp_path / "out")
    for path, expected in (
        (bad, "overlap.yaml: start: objects 0 and 1 overlap"),
        (empty, "no instance files"),
        (tmp_path / "missing.yaml", "no such instance file or directory"),
    ):
        code = main(["--cell", str(CELL), "bench", "--instances", str(path), "--out", out])
        assert code == 1 and expected in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_the_optimum_tool_proves_a_tables_fewest_actions_or_says_none(tmp_path):
    import subprocess
    import sys

    from sdar_task_planner.arrangement import Instance, ObjectSpec, Pose2, Shape
    from sdar_task_planner.instance_io import save_instance

    # Two boxes that trade places: one arm needs a buffer (3 actions), two arms swap (2).
    objects = {i: ObjectSpec(i, Shape.BOX, (0.04, 0.04, 0.05)) for i in range(2)}
    start = {0: Pose2(-0.1, 0.0, 0.0), 1: Pose2(0.1, 0.0, 0.0)}
    path = tmp_path / "swap.yaml"
    save_instance(Instance("swap", "custom", objects, start, {0: start[1], 1: start[0]}), path)
    tool = [sys.executable, str(CELL.parents[1] / "tools" / "grasp_room_optimum.py")]

    def run(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [*tool, *args], capture_output=True, text=True, timeout=300, check=False
        )

    assert run(str(path)).stdout.startswith("swap: 3 (")
    assert run(str(path), "--swaps").stdout.startswith("swap: 2 (")
    # A packed 12-object table is not proven in 10 nodes: no optimum is claimed, only
    # what A* proved necessary: at least its 12 objects, at most the optimum, 16.
    out = run("--suite", "dense", "--case", "R12-s0-dense", "--budget", "10")
    assert out.returncode == 0 and out.stdout.startswith("R12-s0-dense: none, at least ")
    least = int(out.stdout.split("at least ")[1].split()[0])
    assert 12 <= least <= 16
    bad = run("--suite", "dense", "--case", "R13-s0")
    assert bad.returncode == 2 and "no case ['R13-s0'] in suite 'dense'" in bad.stderr


def test_a_tables_optima_are_read_from_the_cache_or_computed_when_it_is_unreadable(tmp_path):
    from sdar_description.cell import load_cell
    from sdar_motion_planner.references import cached_references
    from sdar_task_planner.generators import generate

    cell = load_cell(CELL)
    inst = generate("D", 4, 0, cell.tabletop)
    first = cached_references(inst, CELL, cell, tmp_path)
    assert first == (6, 4, 6, 4)
    (kept,) = tmp_path.iterdir()
    # What is kept is what is read.
    kept.write_text(
        '{"single_arm": null, "dual_arm": 5, "single_arm_bound": 5, "dual_arm_bound": 5}'
    )
    assert cached_references(inst, CELL, cell, tmp_path) == (None, 5, 5, 5)
    for unreadable in ("{not json", '{"single_arm": 7, "dual_arm": 5}'):  # or from before
        kept.write_text(unreadable)
        assert cached_references(inst, CELL, cell, tmp_path) == (6, 4, 6, 4)
        assert json.loads(kept.read_text())["single_arm_bound"] == 6
    # Another table has its own entry; no cache computes.
    other = generate("D", 5, 0, cell.tabletop)
    cached_references(other, CELL, cell, tmp_path)
    assert len(list(tmp_path.iterdir())) == 2
    assert cached_references(inst, CELL, cell, None) == (6, 4, 6, 4)


def test_the_report_says_when_step_times_were_taken_on_a_loaded_machine():
    rows = [
        {"plan_time_s": 10.0, "plan_cpu_s": 4.0},
        {"plan_time_s": 10.0, "plan_cpu_s": 6.0},
        {"plan_time_s": 3.0, "plan_cpu_s": None},  # a failure row: no CPU time
    ]
    assert cpu_share(rows) == 0.5
    assert cpu_share([{"plan_time_s": 2.0}]) is None  # rows of a stream from before
    doc = {
        "workers": 2,
        "methods": {"sdar": "SDAR"},
        "machine": {"cpus": 2, "load_1min_mean": 3.1, "load_1min_max": 4.0},
        "summary": {"planning_cpu_share": {"sdar": 0.5}},
    }
    (loaded, _) = machine_lines(doc)
    assert "load average 3.1 on average, 4.0 at most" in loaded
    assert "50 % of its wall time (SDAR)" in loaded and "longer than on an unloaded" in loaded
    doc["summary"]["planning_cpu_share"]["sdar"] = 0.97
    (quiet, _) = machine_lines(doc)
    assert "97 %" in quiet and "unloaded" not in quiet
    assert machine_lines({**doc, "machine": None}) == []
    # A run that only resumed rows sampled no load: the report says nothing of it.
    resumed = {**doc, "machine": {"cpus": 2, "load_1min_mean": None, "load_1min_max": None}}
    assert "load" not in machine_lines(resumed)[0]
    doc["summary"]["planning_cpu_share"]["sdar"] = 0.896  # prints as 90 %: not flagged
    assert "unloaded" not in machine_lines(doc)[0]


def test_where_no_optimum_is_proven_plans_are_held_to_what_astar_proved():
    from sdar_motion_planner.evaluation_report import _optimum_cell
    from sdar_motion_planner.evaluation_summary import summarise_floors

    row = {
        "success": True,
        "actions": 44,
        "single_arm_actions": 30,  # n + |MFVS|
        "single_arm_actions_grasp_room": None,
        "single_arm_actions_grasp_room_bound": 41,
        "steps": 23,
        "step_lower_bound": 15,
        "added_actions": {},
    }
    floors = summarise_floors([row])
    # 44 > 41, but 44 <= 1.1 * 41: within 10 % of the optimum, whatever it is.
    assert floors["actions_within_grasp_room_optimum"] == 0
    assert floors["actions_within_grasp_room_optimum_plus_10pct"] == 1
    assert (
        summarise_floors([{**row, "actions": 46}])["actions_within_grasp_room_optimum_plus_10pct"]
        == 0
    )
    assert _optimum_cell(row) == "≥ 41"
    assert _optimum_cell({**row, "single_arm_actions_grasp_room": 42}) == "42"
    assert _optimum_cell({**row, "single_arm_actions_grasp_room_bound": None}) == "–"
