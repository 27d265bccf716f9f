import json

import pytest
from sdar_motion_planner.cli import main


def test_generate_then_plan_task_only(tmp_path, capsys):
    inst = tmp_path / "s8.yaml"
    assert (
        main(["generate", "--category", "S", "--objects", "8", "--seed", "3", "--out", str(inst)])
        == 0
    )
    plan = tmp_path / "plan.json"
    assert main(["plan", "--task-only", str(inst), "--out", str(plan)]) == 0
    doc = json.loads(plan.read_text())
    assert doc["format"] == "sdar-plan/1" and doc["success"] and doc["status"] == "SUCCEEDED"
    m = doc["metrics"]
    assert m["steps"] == m["step_lower_bound"] == len(doc["steps"])
    assert m["actions"] == sum(len(s["moves"]) for s in doc["steps"]) == 9
    assert len(doc["joint_names"]) == 12
    assert doc["cell"]["workspace"] == {"x": [-0.22, 0.22], "y": [-0.27, 0.27]}
    assert all("trajectory" not in s for s in doc["steps"])
    assert "SUCCEEDED" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "reason"),
    [
        (["plan", "--task-only", "missing.yaml", "--out", "x.json"], "does not exist"),
        (["generate", "--category", "D", "--objects", "2", "--out", "x.yaml"], "at least 4"),
        (["bench"], "choose a benchmark"),
    ],
)
def test_bad_input_exits_nonzero_with_one_line(tmp_path, monkeypatch, capsys, argv, reason):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and reason in err


def test_infeasible_instance_is_rejected(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        "format: sdar-instance/1\nobjects:\n"
        "  - {id: 0, shape: box, size: [0.04, 0.04, 0.05], start: [0, 0, 0], goal: [0.1, 0, 0]}\n"
        "  - {id: 1, shape: box, size: [0.04, 0.04, 0.05], start: [0.01, 0, 0],"
        " goal: [-0.1, 0, 0]}\n"
    )
    assert main(["plan", "--task-only", str(bad), "--out", str(tmp_path / "p.json")]) == 1
    assert "start: objects 0 and 1 overlap" in capsys.readouterr().err


def test_micro_bench_reports_the_contract_keys(capsys):
    assert main(["bench", "--micro", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["ik_queries_per_s"] > 0 and out["collision_checks_per_s"] > 0
    assert out["collision_objects"] == 12
