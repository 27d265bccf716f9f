"""The evaluation suite's pipeline on one small instance: every method, files, claims."""

import json
from pathlib import Path

from sdar_motion_planner.evaluation import METHODS, Case, run_suite, suite_cases

CELL = Path(__file__).resolve().parents[2] / "config" / "cell.yaml"


def test_suites_cover_the_papers_categories():
    assert {c.category for c in suite_cases("paper")} == set("RSDM")
    assert all(c.n == 12 for c in suite_cases("paper") if c.category == "M")
    assert max(c.n for c in suite_cases("scale")) == 40


def test_suite_writes_results_report_and_plots(tmp_path):
    doc = run_suite("unit", tmp_path, cell_file=CELL, workers=2, cases=[Case("D", 4, 0)])
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["format"] == "sdar-bench/1"
    assert {r["method"] for r in results["results"]} == set(METHODS)
    sdar = next(r for r in results["results"] if r["method"] == "sdar")
    assert sdar["success"] and sdar["validate"] == "valid"
    for key in (
        "category",
        "n",
        "actions",
        "action_lower_bound",
        "steps",
        "step_lower_bound",
        "makespan_s",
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
    ratio = doc["summary"]["actions_ratio_baseline_over_sdar"]["D"]["mean"]
    assert ratio == round(baseline["actions"] / sdar["actions"], 3)
    report = (tmp_path / "report.md").read_text()
    assert "Execution time, SDAR vs the baseline task planner" in report
    for png in (
        "success_rate",
        "actions_ratio",
        "execution_time",
        "execution_time_ratio",
        "planning_time",
    ):
        assert (tmp_path / f"{png}.png").stat().st_size > 1000
