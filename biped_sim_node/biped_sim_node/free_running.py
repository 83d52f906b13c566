"""The free-running mode of the simulator node (``lockstep: false``), mixed into ``SimNode``.

At t_k the state of tick k is published and [t_k, t_k + dt] integrated at once under the
torque the drives hold: the answer to the state of tick k - 1 if it came before t_k (a
one-tick computation delay), else an older one, and that tick is a deadline miss, counted
per step. At a run's start and at each impact the clock waits for the step's first torque,
which acts over the step's first tick (``impact_wait_ms``). The same drives offline:
``biped_core.actuators.Actuators(free_running=P)``.
"""
from __future__ import annotations

import time

from biped_bringup import topics as T
from biped_core.errors import BipedError
from biped_core.model import NU, as_state

SENT_KEPT = 64       # states whose publication time is kept, for the age of a late answer


class FreeRunning:
    """The node's free-running callbacks: ``on_free_torque`` (a torque taken from the
    lockstep subscription) and ``on_free_tick`` (the wall clock reached the next tick)."""

    def sent_at(self, state: tuple, when: float) -> None:
        """The state (step, stamp) went out at ``when``: its answer's round trip is timed
        whenever it comes, late or not (the statistics of in-time answers alone would hide
        the tail that misses)."""
        self.sent[state] = when
        if len(self.sent) > SENT_KEPT:
            self.sent.pop(next(iter(self.sent)))

    def on_free_torque(self, msg, mine: bool) -> None:
        """Free-running: a valid torque of the current step is what the drives hold from now
        on; a step's first answer starts the clock and acts over the step's first tick."""
        now = time.monotonic()
        sent = self.sent.pop((msg.step_index, T.stamp_ns(msg.header.stamp)), None)
        if sent is not None:
            self.timing.round_trip.add(now - sent)
        if msg.step_index != self.plant.step:
            return                                   # an earlier step's
        try:
            u = as_state(T.vector(msg.effort), "torque command", NU)
        except BipedError as exc:
            self.get_logger().error(f"rejected torque command: {exc}")
            return
        self.last_u = u
        if not mine or self.answered:
            return
        self.answered = True
        if not self.armed:                           # the controller answers: the clock runs
            self.armed, self.next_tick = True, now + self.plant.dt
            if self.impact_at is not None:
                self.timing.impact_wait.add(now - self.impact_at)
            self.timed(lambda: self.advance(u))

    def on_free_tick(self) -> None:
        """A free-running tick: publish the last tick's state, integrate the next under the
        torque held (a deadline miss without an answer to the previous state by now)."""
        now = time.monotonic()
        late = now - self.next_tick
        self.next_tick = max(self.next_tick + self.plant.dt, now)
        if self.running and self.paused_impact is None and self.armed and \
                self.outbox is not None:
            if self.outbox == self.publish_state:      # not a step's end: its record is
                self.timing.woke_late(late, self.plant.step,    # built first, and the
                                      self.plant.time)               # clock waits
            self.timed(self.free_tick)

    def free_tick(self) -> None:
        fresh = self.answered
        out, self.outbox = self.outbox, None
        out()                                        # the state (or the impact: disarmed)
        if self.running and self.armed and self.paused_impact is None:
            if not fresh:
                self.timing.miss(self.plant.step, self.plant.time)
                self.step_misses += 1
            self.advance(self.last_u)

