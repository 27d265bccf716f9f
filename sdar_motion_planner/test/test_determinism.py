"""A plan is the same whatever the machine's speed or load, and whatever was planned
before it in the same process.

SDAR-M's budgets are counts (OMPL's state checks per query, the candidates a step tries
synchronously), not times: a plan must not change when the clock runs fast. Each run is
its own process, one of them with a clock that jumps 10 s at every reading, as on a
machine thousands of times slower. With the 1.5 s wall-clock budget SDAR-M had before,
this table's plan changed under that clock (and, at times, from one ordinary run to the
next). A long-running process (the motion_planner_node) must answer the same question
the same way after other work: OMPL's random numbers are process-wide, and before each
query was seeded from itself a plan made after another plan in the process differed
from the same plan made first.
"""

import json
import subprocess
import sys

_RUN = """
import json, sys, time
if sys.argv[1] == "slow":
    real, calls = time.perf_counter, [0]
    def slow():
        calls[0] += 1
        return real() + 10.0 * calls[0]
    time.perf_counter = time.monotonic = slow
from sdar_description.cell import load_cell
from sdar_motion_planner.evaluation import case_instance, suite_cases
from sdar_motion_planner.tamp import plan_instance
cell = load_cell(sys.argv[2])
cases = {c.name: c for name in ("dense", "paper") for c in suite_cases(name)}
for name in sys.argv[3:]:  # planned first, in the same process
    plan_instance(case_instance(cases[name], cell), cell)
case = cases["R8-s0-dense"]
result = plan_instance(case_instance(case, cell), cell)
steps = [s.to_dict() for s in result.steps]
for step in steps:
    for key in [k for k in step if k.endswith("_time_s")]:
        del step[key]  # plan_time_s, ik_time_s, motion_time_s: the clock's
print(json.dumps({"status": result.status, "steps": steps}, default=str))
"""


def _plan(clock: str, cell_file: str, *before: str) -> dict:
    done = subprocess.run(
        [sys.executable, "-c", _RUN, clock, cell_file, *before],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    # OMPL's wall-time guard (10 s a query) is the one clock left; it must not decide here.
    assert "guard" not in done.stderr, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_plan_does_not_depend_on_the_clock(cell_file):
    real, slow = _plan("real", cell_file), _plan("slow", cell_file)
    assert real["status"] == slow["status"] == "SUCCEEDED"
    assert len(real["steps"]) == len(slow["steps"]) == 6
    # Moves, modes, trajectories and gripper events alike.
    assert real["steps"] == slow["steps"]


def test_plan_does_not_depend_on_what_the_process_planned_before(cell_file):
    first = _plan("real", cell_file)
    after = _plan("real", cell_file, "R6-s0", "R10-s0")
    assert first["status"] == after["status"] == "SUCCEEDED"
    assert first["steps"] == after["steps"]
