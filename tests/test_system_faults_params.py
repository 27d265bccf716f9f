"""System faults: node start-up with bad parameters and configuration files.

A node started with a bad value, a missing or malformed cell file or an unreadable
params file prints one line on stderr naming the parameter (or file) and the value,
and exits with code 2 — no traceback. Every node also starts from its own
``config/params/<node>.yaml`` with ``--ros-args --params-file`` and then answers.
"""

from __future__ import annotations

import pytest
from harness import Launcher, call_service, ros_args
from helpers import REPO

pytestmark = pytest.mark.system

SHIM = ("sdar_ur_driver_shim", "ur_driver_shim_node")
BRIDGE = ("sdar_sim_bridge", "sim_bridge_node")
TASKS = ("sdar_task_planner", "task_planner_node")
MOTION = ("sdar_motion_planner", "motion_planner_node")
PARAMS = REPO / "config" / "params"


@pytest.fixture(scope="module")
def bad_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad_config")
    (d / "cell.yaml").write_text("arms: [unclosed\n  base: {\n")
    (d / "params.yaml").write_text("ur_driver_shim: {ros__parameters: [\n")
    (d / "instance.yaml").write_text("format: sdar-instance/1\nobjects: []\n")
    return d


CASES = [
    ("shim-missing-cell-file", SHIM, {"cell_file": "/nonexistent/cell.yaml"},
     ["'cell_file' = '/nonexistent/cell.yaml'", "does not exist"]),
    ("shim-malformed-cell-file", SHIM, {"cell_file": "{bad}/cell.yaml"},
     ["'cell_file'", "not valid YAML"]),
    ("shim-negative-timeout", SHIM, {"joint_state_timeout": -1.0},
     ["'joint_state_timeout' = -1.0"]),
    ("shim-nan-path-tolerance", SHIM, {"path_tolerance": "nan"},
     ["'path_tolerance' = nan", "finite"]),
    ("shim-integer-for-a-double", SHIM, {"stop_time": 1},
     ["'stop_time' = 1", "expected a double"]),
    ("shim-reversed-gripper-range", SHIM, {"gripper_joint_range": "[0.04, 0.0]"},
     ["gripper_joint_range", "low < high"]),
    ("shim-same-prefix-for-both-arms", SHIM, {"right_prefix": "left_"},
     ["'left_prefix' and 'right_prefix' are both 'left_'"]),
    ("bridge-objects-rate-zero", BRIDGE, {"objects_rate": 0.0},
     ["'objects_rate' = 0.0", "> 0"]),
    ("bridge-unknown-camera", BRIDGE, {"render_camera": "side"},
     ["'render_camera' = 'side'", "one of ['top', 'oblique']"]),
    ("bridge-missing-cell-file", BRIDGE, {"cell_file": "/nonexistent/cell.yaml"},
     ["'cell_file' = '/nonexistent/cell.yaml'"]),
    ("bridge-missing-instance-file", BRIDGE, {"instance_file": "/nonexistent/i.yaml"},
     ["'instance_file' = '/nonexistent/i.yaml'", "does not exist"]),
    ("bridge-instance-without-objects", BRIDGE, {"instance_file": "{bad}/instance.yaml"},
     ["'instance_file'", "objects"]),
    ("bridge-real-time-factor-negative", BRIDGE, {"real_time_factor": -2.0},
     ["'real_time_factor' = -2.0"]),
    ("task-planner-negative-service-timeout", TASKS, {"service_timeout": -1.0},
     ["'service_timeout' = -1.0"]),
    ("task-planner-zero-max-steps", TASKS, {"max_steps": 0}, ["'max_steps' = 0"]),
    ("task-planner-malformed-cell-file", TASKS, {"cell_file": "{bad}/cell.yaml"},
     ["'cell_file'", "not valid YAML"]),
    ("motion-planner-missing-cell-file", MOTION, {"cell_file": "/nonexistent/cell.yaml"},
     ["'cell_file' = '/nonexistent/cell.yaml'"]),
    ("motion-planner-zero-ompl-timeout", MOTION, {"ompl_timeout": 0.0},
     ["'ompl_timeout' = 0.0", "> 0"]),
    ("motion-planner-zero-ompl-checks", MOTION, {"ompl_checks": 0},
     ["'ompl_checks' = 0", ">= 1"]),
    ("motion-planner-zero-together-tries", MOTION, {"together_tries": 0},
     ["'together_tries' = 0", ">= 1"]),
    ("motion-planner-negative-margin", MOTION, {"collision_margin": -0.01},
     ["'collision_margin' = -0.01"]),
]  # fmt: skip


PARAMS_FILE_CASES = [
    ("missing-params-file", "/nonexistent/params.yaml", ["--params-file /nonexistent/params.yaml"]),
    ("malformed-params-file", "{bad}/params.yaml", ["{bad}/params.yaml", "not valid YAML"]),
]


@pytest.fixture(scope="module")
def exits(bad_files):
    """Every start-up case run at once (each is a process that exits): id → result."""
    import subprocess

    from harness import executable

    def fill(text: str) -> str:
        return str(text).replace("{bad}", str(bad_files))

    commands = {
        case_id: [str(executable(*exe)), *ros_args({k: fill(v) for k, v in params.items()})]
        for case_id, exe, params, _ in CASES
    }
    for case_id, path, _ in PARAMS_FILE_CASES:
        commands[case_id] = [str(executable(*SHIM)), "--ros-args", "--params-file", fill(path)]
    procs = {
        case_id: subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for case_id, cmd in commands.items()
    }
    results = {}
    for case_id, proc in procs.items():
        try:
            out, err = proc.communicate(timeout=120)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, err = proc.communicate()
        results[case_id] = subprocess.CompletedProcess(proc.args, proc.returncode, out, err)
    return results, fill


def _one_line_exit_2(proc, words) -> None:
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout
    for word in words:
        assert word in lines[0], lines[0]


@pytest.mark.parametrize(
    ("case_id", "words"), [(c[0], c[3]) for c in CASES], ids=[c[0] for c in CASES]
)
def test_bad_start_up_value_exits_2_with_one_line(exits, case_id, words):
    results, fill = exits
    _one_line_exit_2(results[case_id], [fill(w) for w in words])


@pytest.mark.parametrize(
    ("case_id", "words"),
    [(c[0], c[2]) for c in PARAMS_FILE_CASES],
    ids=[c[0] for c in PARAMS_FILE_CASES],
)
def test_bad_params_file_exits_2_with_one_line(exits, case_id, words):
    results, fill = exits
    _one_line_exit_2(results[case_id], [fill(w) for w in words])


@pytest.fixture(scope="module")
def from_params_files(tmp_path_factory, ros_context):
    """All four nodes started from their config/params/*.yaml (and nothing else)."""
    import time

    import rclpy

    launcher = Launcher(tmp_path_factory.mktemp("params_files"))
    procs = {
        "sim_bridge": launcher.start(*BRIDGE, params_file=PARAMS / "sim_bridge.yaml"),
        "ur_driver_shim": launcher.start(*SHIM, params_file=PARAMS / "ur_driver_shim.yaml"),
        "task_planner": launcher.start(*TASKS, params_file=PARAMS / "task_planner.yaml"),
        "motion_planner": launcher.start(*MOTION, params_file=PARAMS / "motion_planner.yaml"),
    }
    node = rclpy.create_node(f"faults_params_client_{time.monotonic_ns()}", context=ros_context)
    try:
        yield node, procs
    finally:
        node.destroy_node()
        launcher.stop()


def _yaml_values(name: str) -> dict:
    import yaml

    data = yaml.safe_load((PARAMS / f"{name}.yaml").read_text())
    return data[name]["ros__parameters"]


@pytest.mark.parametrize("name", ["sim_bridge", "ur_driver_shim", "task_planner", "motion_planner"])
def test_node_starts_from_its_params_file_and_answers(from_params_files, name):
    from harness import get_parameters

    node, procs = from_params_files
    values = _yaml_values(name)
    got = get_parameters(node, f"/{name}", list(values))
    for (key, want), have in zip(values.items(), got, strict=True):
        assert have == pytest.approx(want) if isinstance(want, float) else have == want, key
    assert procs[name].alive(), procs[name].log()
    if name == "task_planner":
        from sdar_interfaces.srv import PlanTask

        resp = call_service(node, PlanTask, "/sdar/plan_task", PlanTask.Request())
        assert resp.status == PlanTask.Response.INVALID_REQUEST or resp.message


def test_two_driver_params_file_is_accepted_by_the_shim(tmp_path):
    """The README's real two-driver configuration parses and the shim starts with it."""
    launcher = Launcher(tmp_path)
    try:
        shim = launcher.start(*SHIM, params_file=PARAMS / "ur_driver_shim.two_drivers.yaml")
        import time

        deadline = time.monotonic() + 20.0
        while "driver shim ready" not in shim.log() and time.monotonic() < deadline:
            assert shim.alive(), shim.log()
            time.sleep(0.2)
        assert "/left_ur/scaled_joint_trajectory_controller/joint_trajectory" in shim.log()
    finally:
        launcher.stop()
