"""The executor-less loop of a process with 1 kHz lockstep topics (the simulator's and the
controller's, and the bench's ping-pong): ``lockstep_node`` holds those topics, and
``WaitLoop`` serves them from one persistent wait set."""
from __future__ import annotations

import time

from biped_bringup.nodeutil import on_stop, stop_requested
from biped_bringup.timing import freeze_start_up

COLD_PERIOD = 0.02      # [s] how often the lockstep loop serves the node's other entities


def lockstep_node(name: str):
    """A bare node for a process's 1 kHz lockstep subscriptions: no parameter services, no
    rosout, and the QoS-event handler of its parameter-event publisher dropped, so that its
    wait set holds little more than those subscriptions."""
    from rclpy.node import Node
    hot = Node(name, start_parameter_services=False, enable_rosout=False)
    dropped = list(hot.waitables)
    for waitable in dropped:
        hot.remove_waitable(waitable)
    for pub in hot.publishers:                 # destroy_node would remove them once more
        pub.event_handlers = [h for h in pub.event_handlers if h not in dropped]
    return hot


class WaitLoop:
    """The loop of a process with 1 kHz lockstep topics, in one thread and without an executor
    on the hot path.

    ``hot`` (a ``lockstep_node``) holds the lockstep subscriptions: they are served from one
    wait set that lives as long as the loop, with a guard condition that a stop signal
    triggers; their messages are taken directly from the subscription (as
    ``rclpy.wait_for_message`` does) and handed to the subscription's callback. rclpy's
    executor would instead rebuild its wait set from every entity of its nodes on each
    wake-up, most of a tick's budget. ``node`` (services, timers, parameters, the other
    topics) keeps an executor, spun from the same thread at most every ``cold_period``
    (``COLD_PERIOD`` unless said: a spin costs 0.3-0.6 ms here, as rclpy's executor collects
    every entity of its nodes again in Python each time). Once due, a spin waits (at most one
    period) for room: the moment just after the hot path's work, and before a deadline only
    if the recent spins' peak fits (free-running, a spin in the way of a tick made the
    tick late: see the README).
    ``deadline()`` (optional) is the monotonic time by which ``on_deadline()`` must run (the
    free-running simulator's next tick)."""

    def __init__(self, hot, node, deadline=None, on_deadline=None,
                 cold_period: float = COLD_PERIOD):
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.guard_condition import GuardCondition
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
        self.hot, self.node = hot, node
        self.context = node.context
        self.subs = list(hot.subscriptions)
        self.stop_guard = GuardCondition(None, None, self.context)
        self.wait_set = _rclpy.WaitSet(len(self.subs), 1, 0, 0, 0, 0, self.context.handle)
        self.cold = SingleThreadedExecutor(context=self.context)
        self.cold.add_node(node)
        self.cold_period = cold_period
        self.deadline, self.on_deadline = deadline, on_deadline
        self.woke = time.perf_counter()        # when the last wait returned
        self.cold_cost = 0.0                   # a cold spin's recent peak duration [s]
        self.finished = False                  # a callback ends the loop by setting it

    def _cold_now(self, worked: bool, now: float, due: float) -> bool:
        """Whether the cold work, due at ``due``, runs now: when it has room, just after the
        hot path's work (an answer published, a tick taken: the other process's turn, or the
        slack before the next deadline) and, with a ``deadline()``, with time for it before
        that deadline; or when it has waited a whole period for room."""
        if now < due:
            return False
        room = worked and (self.deadline is None or
                           self.deadline() - time.monotonic() > self.cold_cost)
        return room or now >= due + self.cold_period

    def _take(self, sub) -> None:
        while True:
            with sub.handle:
                got = sub.handle.take_message(sub.msg_type, sub.raw)
            if got is None:
                return
            sub.callback(got[0])

    def run(self) -> None:
        ws, guard = self.wait_set, self.stop_guard
        freeze_start_up()
        on_stop.append(guard.trigger)
        next_cold = 0.0
        try:
            while self.context.ok() and not stop_requested() and not self.finished:
                now = time.monotonic()
                # Once due, the cold work waits for a moment that has room for it (at most
                # one cold period): it then does not delay what comes next on the hot path.
                wake = next_cold if now < next_cold else next_cold + self.cold_period
                if self.deadline is not None:
                    wake = min(wake, self.deadline())
                ws.clear_entities()
                for sub in self.subs:
                    with sub.handle:
                        ws.add_subscription(sub.handle)
                with guard.handle:
                    ws.add_guard_condition(guard.handle)
                ws.wait(max(0, int((wake - now) * 1e9)))
                self.woke = time.perf_counter()
                ready = ws.get_ready_entities("subscription")
                worked = False
                for sub in self.subs:
                    if sub.handle.pointer in ready:
                        self._take(sub)
                        worked = True
                now = time.monotonic()
                if self.deadline is not None and now >= self.deadline():
                    self.on_deadline()
                    worked = True
                if self._cold_now(worked, now, next_cold):
                    t = time.monotonic()
                    self.cold.spin_once(timeout_sec=0.0)
                    now = time.monotonic()
                    self.cold_cost = max(now - t, 0.9 * self.cold_cost)
                    next_cold = now + self.cold_period
        finally:
            on_stop.remove(guard.trigger)
            # Release the executor while the context lives: collected after shutdown, it
            # would complain on stderr.
            self.cold.shutdown(timeout_sec=0.1)
            guard.destroy()
