"""What the simulator publishes, built once: the 1 kHz state (one message, refilled) with the
clock and the joint states at their own rates and the markers behind one call, the impacts,
the statuses and the plant's description. The simulator node calls these; the messages
themselves are built in ``topics``."""
from __future__ import annotations

import time

import numpy as np

from biped_bringup import markers as M
from biped_bringup import topics as T


class PlantTopics:
    """The simulator's publishers. ``every``: the decimation of the clock, the joint states
    and the markers (the node's parameters ``clock_every``, ``joint_state_every``,
    ``markers_every``)."""

    def __init__(self, node, model, clock_every: int, joints_every: int, markers_every: int,
                 footprints: int):
        from biped_interfaces.msg import HybridState
        self.state, self.state_msg = T.publisher(node, T.STATE, lean=True), HybridState()
        self.impacts = T.publisher(node, T.IMPACT)
        self.statuses = T.publisher(node, T.SIM_STATUS)
        self.clock = T.publisher(node, T.CLOCK, lean=True)
        self.joints = T.publisher(node, T.JOINT_STATES, lean=True)
        self.plant_info = T.publisher(node, T.PLANT)
        self.markers = M.RobotMarkers(T.publisher(node, T.MARKERS), model, max(1, footprints))
        self.every = (clock_every, joints_every, markers_every)
        self.published_at = time.monotonic()      # when the last state went out
        self.after_start = True                   # ... and it was its step's first tick

    def tick(self, plant, run_id: int, tick: int, u: np.ndarray, timing) -> None:
        """The state of the plant's current tick, and what goes with it at this tick."""
        from rosgraph_msgs.msg import Clock
        msg = self.state_msg
        T.fill_state(msg, plant, run_id)
        now = time.monotonic()
        if not (msg.step_start or self.after_start):   # a step's first tick waits for its plan
            timing.period.add(now - self.published_at)
        self.published_at, self.after_start = now, msg.step_start
        self.state.publish(msg)
        clock_every, joints_every, markers_every = self.every
        if tick % clock_every == 0 or msg.step_start:
            self.clock.publish(Clock(clock=msg.header.stamp))
        if tick % joints_every == 0:
            self.joints.publish(T.joint_state_msg(plant, u, msg.header.stamp))
        timing.lap("publish")
        if tick % markers_every == 0:
            self.markers.robot(plant.x, msg.header.stamp, plant.step)
            timing.markers.add(timing.lap("markers"))

    def start(self, params, spec, plant, run_id: int, lockstep: bool, gait: str, x0,
              impact, limits) -> None:
        """A run's start: what the plant is, the markers' reset, the step-0 impact."""
        self.plant_info.publish(T.plant_info_msg(params, spec, run_id, plant.time, lockstep))
        self.markers.start(T.to_stamp(plant.time), gait)
        self.impacts.publish(T.impact_msg(0, run_id, plant, x0, impact, None, limits,
                                          reset_gait=gait))

    def impact(self, step: int, run_id: int, plant, x_minus, impact, record, limits,
               misses: int) -> None:
        self.markers.impact(x_minus, impact, T.to_stamp(plant.time), step)
        self.impacts.publish(T.impact_msg(step, run_id, plant, x_minus, impact, record,
                                          limits, deadline_misses=misses))

    def status(self, code: int, reason: str, run_id: int, step: int, t: float, ended: bool,
               misses: int) -> None:
        self.statuses.publish(T.status_msg(code, reason, run_id, step, t, ended, misses))

    def wait_delivered(self, timeout: float = 2.0) -> bool:
        """Wait (at most ``timeout`` s per topic) until every reliable reader has acknowledged
        what was published: a stop right after a run's end would otherwise tear down the
        writers while a lagging recorder still misses the last impact. False if it timed
        out or the context is gone."""
        from rclpy.duration import Duration
        ok = True
        for pub in (self.impacts, self.statuses, self.state, self.markers.pub):
            try:
                ok = pub.wait_for_all_acked(Duration(seconds=timeout)) and ok
            except Exception:           # noqa: BLE001 - the context ended (a signal): give up
                return False
        return ok

    def readers_matched(self, need: int) -> bool:
        """``need`` readers of the state and of the impacts are matched, and ``need - 1`` of
        the markers (the recorder: the controller does not read them)."""
        return self.state.get_subscription_count() >= need and \
            self.impacts.get_subscription_count() >= need and \
            self.markers.pub.get_subscription_count() >= need - 1


def push_impulse(impulse, limit: float) -> np.ndarray:
    """A push request's impulse [N s] (world axes), checked: ValueError saying what is wrong."""
    imp = np.asarray(impulse, dtype=float)
    if imp.shape != (3,) or not np.all(np.isfinite(imp)) or np.linalg.norm(imp) > limit:
        raise ValueError(f"impulse must be 3 finite numbers of norm at most {limit:g} N s")
    return imp
