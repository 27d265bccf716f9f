"""System-test harness: real node executables as separate processes, plus rclpy helpers."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
INSTALL = REPO / "install"

# Named timeouts [s]: how long the tests wait for each kind of event.
NODE_START_TIMEOUT = 90.0
SERVICE_CALL_TIMEOUT = 30.0
PROCESS_EXIT_TIMEOUT = 10.0
# After a new client sees its server, DDS may still be matching the reverse direction (the
# server's response writer to the client's reader); a response sent before that is lost.
DISCOVERY_SETTLE = 0.3


def executable(package: str, name: str) -> Path:
    """What ``ros2 run package name`` runs."""
    return INSTALL / package / "lib" / package / name


def ros_args(params: dict | None = None, params_file: Path | None = None) -> list[str]:
    """``--ros-args [--params-file F] -p k:=v ...`` (empty when there is nothing to pass)."""
    args: list[str] = []
    if params_file is not None:
        args += ["--params-file", str(params_file)]
    for key, value in (params or {}).items():
        args += ["-p", f"{key}:={value}"]
    return ["--ros-args", *args] if args else []


def run_to_exit(package: str, name: str, *args: str, timeout: float = PROCESS_EXIT_TIMEOUT * 3):
    """Run a node executable that is expected to exit; returns the CompletedProcess."""
    return subprocess.run(
        [str(executable(package, name)), *args],
        check=False,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=os.environ.copy(),
    )


class Launcher:
    """Node processes for a whole test module (share them across its cases).

    ``start(package, name, **params)`` starts one; ``stop()`` stops all, newest first.
    """

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.started: list[NodeProcess] = []

    def start(self, package: str, name: str, *, params_file: Path | None = None, **params):
        proc = NodeProcess(package, name, self.log_dir, params, params_file=params_file)
        self.started.append(proc)
        return proc

    def stop(self) -> None:
        for proc in reversed(self.started):
            proc.stop()
        self.started.clear()


def set_parameters(node, target: str, values: dict, *, timeout: float = SERVICE_CALL_TIMEOUT):
    """Set parameters of node ``target`` (e.g. ``/ur_driver_shim``) as ``ros2 param set`` does.

    Returns the list of rcl_interfaces/SetParametersResult, one per value.
    """
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    request = SetParameters.Request(
        parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
    )
    return call_service(
        node, SetParameters, f"{target}/set_parameters", request, timeout=timeout
    ).results


def get_parameters(node, target: str, names: list[str], *, timeout: float = SERVICE_CALL_TIMEOUT):
    """Current values of parameters of node ``target`` (Python values)."""
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python

    response = call_service(
        node,
        GetParameters,
        f"{target}/get_parameters",
        GetParameters.Request(names=names),
        timeout=timeout,
    )
    return [parameter_value_to_python(v) for v in response.values]


def send_goal(node, action_type, name: str, goal, *, feedback=None):
    """Send a goal and return ``(client, handle)`` once it is accepted (or rejected).

    The caller destroys the client when done with the goal.
    """
    from rclpy.action import ActionClient

    client = ActionClient(node, action_type, name)
    assert client.wait_for_server(timeout_sec=NODE_START_TIMEOUT), f"{name} never appeared"
    _settle(node)
    handle = spin_until(
        node, client.send_goal_async(goal, feedback_callback=feedback), SERVICE_CALL_TIMEOUT
    )
    return client, handle


class NodeProcess:
    """A node executable started in its own process group, log captured to a file."""

    def __init__(
        self,
        package: str,
        name: str,
        log_dir: Path,
        params: dict | None = None,
        *,
        params_file: Path | None = None,
    ):
        exe = executable(package, name)
        if not os.access(exe, os.X_OK):
            raise FileNotFoundError(f"{exe} is missing or not executable: run make setup")
        args = [str(exe), *ros_args(params, params_file)]
        self.log_path = log_dir / f"{package}.{name}.log"
        self._log = open(self.log_path, "w")
        self.process = subprocess.Popen(
            args,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            env=os.environ.copy(),
        )

    def alive(self) -> bool:
        return self.process.poll() is None

    def log(self) -> str:
        self._log.flush()
        return self.log_path.read_text()

    def kill(self) -> None:
        """Kill abruptly (a crashed process), as a fault-injection tool."""
        if self.alive():
            os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait(PROCESS_EXIT_TIMEOUT)

    def stop(self) -> None:
        """SIGINT, then SIGKILL the whole group if it does not exit in time."""
        if self.alive():
            os.killpg(self.process.pid, signal.SIGINT)
            try:
                self.process.wait(PROCESS_EXIT_TIMEOUT)
            except subprocess.TimeoutExpired:
                os.killpg(self.process.pid, signal.SIGKILL)
                self.process.wait(PROCESS_EXIT_TIMEOUT)
        self._log.close()


def call_service(
    node, srv_type, name: str, request, *, timeout: float = SERVICE_CALL_TIMEOUT, attempts=2
):
    """Call a service from the test process, waiting on its future with a named timeout.

    One client per service and node is kept and reused for the node's lifetime. A new
    client waits for discovery to settle; with ``attempts`` > 1 an unanswered request is
    sent again — pass ``attempts=1`` for a service that is not idempotent. The first
    response to a client that has just been created can be lost while DDS is still
    matching its response reader ("failed to send response (timeout)").
    """
    clients = node.__dict__.setdefault("_sdar_clients", {})
    new = name not in clients
    if new:
        clients[name] = node.create_client(srv_type, name)
    client = clients[name]
    assert client.wait_for_service(timeout_sec=NODE_START_TIMEOUT), f"{name} never appeared"
    if new:
        _settle(node)
    for _ in range(attempts - 1):
        future = client.call_async(request)
        if _spin_future(node, future, timeout):
            return future.result()
        client.remove_pending_request(future)
    return spin_until(node, client.call_async(request), timeout)


def _spin_future(node, future, timeout: float) -> bool:
    """Spin ``node`` until ``future`` is done or ``timeout`` [s] passed; True when done."""
    import rclpy

    executor = rclpy.executors.SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        executor.spin_until_future_complete(future, timeout_sec=timeout)
    finally:
        executor.remove_node(node)
    return future.done()


def spin_until(node, future, timeout: float):
    """Spin ``node`` until ``future`` is done; assert it finished within ``timeout`` [s]."""
    assert _spin_future(node, future, timeout), f"no answer within {timeout} s"
    return future.result()


def run_action(node, action_type, name: str, goal, *, timeout: float, feedback=None):
    """Send an action goal, wait for acceptance and the result; returns the result message."""
    from rclpy.action import ActionClient

    client = ActionClient(node, action_type, name)
    try:
        assert client.wait_for_server(timeout_sec=NODE_START_TIMEOUT), f"{name} never appeared"
        _settle(node)
        handle = spin_until(
            node, client.send_goal_async(goal, feedback_callback=feedback), SERVICE_CALL_TIMEOUT
        )
        assert handle.accepted, f"{name} rejected the goal"
        return spin_until(node, handle.get_result_async(), timeout).result
    finally:
        client.destroy()


@contextlib.contextmanager
def action_goal(node, action_type, name: str, goal):
    """Send an action goal and yield ``(handle, feedback)`` while it runs.

    ``feedback`` is the list of feedback messages received so far; the client is
    destroyed when the block ends.
    """
    from rclpy.action import ActionClient

    client = ActionClient(node, action_type, name)
    try:
        assert client.wait_for_server(timeout_sec=NODE_START_TIMEOUT), f"{name} never appeared"
        _settle(node)
        feedback: list = []
        handle = spin_until(
            node,
            client.send_goal_async(goal, feedback_callback=lambda f: feedback.append(f.feedback)),
            SERVICE_CALL_TIMEOUT,
        )
        assert handle.accepted, f"{name} rejected the goal"
        yield handle, feedback
    finally:
        client.destroy()


def _settle(node) -> None:
    """Spin ``node`` for DISCOVERY_SETTLE seconds (see the constant)."""
    import time

    end = time.monotonic() + DISCOVERY_SETTLE
    spin_while(node, lambda: time.monotonic() < end, DISCOVERY_SETTLE + 1.0)


def spin_while(node, condition, timeout: float) -> bool:
    """Spin ``node`` while ``condition()`` holds, at most ``timeout`` [s]; False on timeout."""
    import time

    import rclpy

    executor = rclpy.executors.SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    deadline = time.monotonic() + timeout
    try:
        while condition():
            if time.monotonic() > deadline:
                return False
            executor.spin_once(timeout_sec=0.05)
        return True
    finally:
        executor.remove_node(node)
