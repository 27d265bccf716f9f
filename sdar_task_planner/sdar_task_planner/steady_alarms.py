"""Steady-clock sleeps and deadlines for rclpy coroutines, from one persistent timer.

A coroutine run by rclpy's executor cannot use ``asyncio.sleep``; creating a timer per
sleep and destroying it afterwards races with a ``MultiThreadedExecutor`` that is
waiting on that timer in another thread — rclpy then raises ``RCLError: failed to check
timer ready: timer argument is null`` from ``spin()`` and the node dies (seen under load
in the end-to-end tests). :class:`SteadyAlarms` creates one timer on the steady clock at
start-up and never destroys it; sleeps and deadlines are entries in a list it serves.
The steady clock keeps watchdogs running when ``/clock`` (sim time) stops.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future


class SteadyAlarms:
    """Sleeps and deadlines on the steady clock, served by one timer of ``node``.

    Args:
        node: the node that owns the timer.
        period: the timer's period [s]: the resolution of every sleep and deadline.
    """

    def __init__(self, node: Node, *, period: float = 0.01) -> None:
        self._lock = threading.Lock()
        self._due: list[tuple[float, Callable[[], None]]] = []
        self._timer = node.create_timer(
            period,
            self._tick,
            clock=Clock(clock_type=ClockType.STEADY_TIME),
            callback_group=ReentrantCallbackGroup(),
        )

    def at(self, deadline: float, callback: Callable[[], None]) -> None:
        """Call ``callback`` from the executor once ``time.monotonic()`` passes ``deadline``."""
        with self._lock:
            self._due.append((deadline, callback))

    async def sleep(self, seconds: float) -> None:
        """Sleep ``seconds`` on the steady clock (awaited in an rclpy coroutine)."""
        future = Future()
        self.at(time.monotonic() + seconds, lambda: future.done() or future.set_result(True))
        await future

    def _tick(self) -> None:
        now = time.monotonic()
        with self._lock:
            ready = [cb for t, cb in self._due if t <= now]
            self._due = [(t, cb) for t, cb in self._due if t > now]
        for callback in ready:
            callback()
