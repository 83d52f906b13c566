"""biped_sim_node: the plant. Integrates the hybrid dynamics under the torque it receives.

Lockstep (default): the state of tick k (stamp t_k) is published, and [t_k, t_k + dt] is
integrated only once the TorqueCommand stamped t_k arrives (zero-order hold). A wall-clock
timeout on that wait ends the run with LOCKSTEP_TIMEOUT. Real-time mode paces ticks by the
wall clock and holds the last torque. The mathematics is ``biped_core.plant.Plant``, the
same loop as the core's offline sampled mode; the physical constraints are those of
``biped_core.constraints``.

The simulator knows nothing of controllers, gains or gaits beyond what its messages say: a
reset names a gait for its initial state and step time, and every message of a run carries
the run's identity (``run_id``), so that traffic of another run is dropped and reported.
"""
from __future__ import annotations

import secrets
import time

from biped_core.processes import not_sourced

try:
    import numpy as np
    from rcl_interfaces.msg import ParameterDescriptor
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger

    from biped_bringup import markers as M
    from biped_bringup import topics as T
    from biped_bringup.nodeutil import lockstep_node, run_node
    from biped_core.constraints import PhysicalLimits
    from biped_core.errors import BipedError
    from biped_core.integrator import compile_kernels
    from biped_core.library import load_library
    from biped_core.model import (
        NQ,
        PHYSICAL_JOINTS,
        as_state,
        physical_joints,
        theta,
        to_model_axes,
    )
    from biped_core.modes import SimMode
    from biped_core.params import load_params
    from biped_core.plant import Plant, TickResult
    from biped_core.records import IMPACT
    from biped_core.settings import StepSettings
    from biped_core.world import WorldPlacement, body_points
    from biped_interfaces.msg import HybridState, ImpactEvent, SimStatus
    from biped_interfaces.srv import ApplyPush, ResetSimulation
except ImportError as exc:                           # pragma: no cover - a user's set-up error
    not_sourced("biped_sim_node", exc)

GRAPH_CHECK_PERIOD = 0.5     # [s] how often the node looks for a second run on its domain


class SimNode(Node):
    def __init__(self):
        super().__init__(T.SIM_NODE)

        def param(name, default, text):
            return self.declare_parameter(
                name, default, ParameterDescriptor(description=text)).value
        params_file = param("params_file", "", "robot parameter file ('' = shipped robot.yaml)")
        library_file = param("library_file", "", "gait library ('' = shipped library): the "
                             "initial states and step times a reset names")
        self.gait = param("gait", "gait2", "gait to start on")
        perturb = list(param("velocity_perturbation", [0.0],
                             "added to dq3..dq8 (6 values) or dq1..dq8 (8); [0.0] = none"))
        self.autostart = param("autostart", True, "start walking at launch")
        self.realtime = param("realtime", False, "pace ticks by the wall clock (no lockstep)")
        self.timeout = param("lockstep_timeout", 5.0, "wall seconds to wait for a torque [s]")
        self.match_timeout = param("match_timeout", 5.0, "wall seconds a reset waits for DDS to "
                                   "match the lockstep topics with the other nodes [s]")
        self.max_steps = param("max_steps", 0, "stop after this many steps (0: no limit)")
        self.breakpoints = set(param("breakpoints", [0],
                                     "pause before publishing these impacts (0: none)")) - {0}
        self.joint_state_every = max(1, param("joint_state_every", 10,
                                              "publish /joint_states every n ticks"))
        self.clock_every = max(1, param("clock_every", 10, "publish /clock every n ticks "
                                        "(HybridState stamps carry every tick's time)"))
        self.max_push = param("max_push_impulse", 5.0, "largest |impulse| ~/push accepts [N s]")
        self.stop_on_violation = param("stop_on_violation", False,
                                       "stop the run at the first broken physical constraint")
        rate = param("control_rate", 0.0, "tick rate [Hz] (0: the parameter file's)")
        self.stats_file = param("stats_file", "", "write wall-clock timing statistics of the "
                                "run (JSON) here when it ends ('' = none)")
        self.markers_every = max(1, param("markers_every", 25, "publish /biped/markers every "
                                          "n ticks (25: 40 Hz of simulated time at 1 kHz)"))
        # Each impact's markers repeat the latest footprints, so that a viewer that joins late
        # sees them; a bounded number keeps the message, and the publisher's history of
        # them, from growing with the walk. The log holds every footprint.
        self.footprints_kept = max(1, param("footprints_kept", 100, "footprints repeated "
                                            "in each impact's /biped/markers (the latest)"))

        self.params = load_params(params_file or None)
        self.library = load_library(library_file or None)
        self.rate = rate or self.params.control.control_rate
        self.plant = Plant.from_params(self.params, self.settings_for(self.gait))
        compile_kernels()                  # loaded now, not on the first 1 kHz tick
        self.references = self.library.references(SimMode.SAMPLED, self.rate)

        self.pub_state = T.publisher(self, T.STATE, lean=True)
        self.state_msg = HybridState()
        self.pub_impact = T.publisher(self, T.IMPACT)
        self.pub_status = T.publisher(self, T.SIM_STATUS)
        self.pub_clock = T.publisher(self, T.CLOCK, lean=True)
        self.pub_joints = T.publisher(self, T.JOINT_STATES, lean=True)
        self.pub_markers = T.publisher(self, T.MARKERS)
        self.world = WorldPlacement(keep=self.footprints_kept)
        self.label = ""                     # gait, mode, gain index: what GaitStatus says
        T.subscription(self, T.GAIT_STATUS, self.on_gait_status)
        # The 1 kHz torque answers are served by a bare node of their own (nodeutil).
        self.lockstep_node = lockstep_node(f"{T.SIM_NODE}_lockstep")
        self.sub_torque = T.subscription(self.lockstep_node, T.TORQUE, self.on_torque, lean=True,
                                         logger=self.get_logger())
        T.subscription(self, T.FAULT, self.on_fault)
        T.subscription(self, T.IMPACT, self.on_other_run)
        T.subscription(self, T.SIM_STATUS, self.on_other_run)
        T.service(self, ResetSimulation, "~/reset", self.on_reset)
        T.service(self, ApplyPush, "~/push", self.on_push)
        T.service(self, Trigger, "~/resume", self.on_resume)

        self.run_id = 0
        self.own_runs: set[int] = {0}
        self.running = False
        self.paused_impact: tuple | None = None
        self.pending_push: np.ndarray | None = None
        self.waiting_since = time.monotonic()
        self.round_trips = Stats()        # state published -> its torque received [s]
        self.tick_work = Stats()          # integration and publishing of one tick [s]
        self.marker_work = Stats()        # building and publishing the robot's markers [s]
        self.run_wall_start = time.monotonic()
        self.run_sim_start = 0.0
        self.tick_count = 0
        self.last_u = np.zeros(6)
        self.status(SimStatus.IDLE, "ready")
        if self.realtime:
            self.create_timer(self.plant.dt, self.on_realtime_tick)
        else:
            self.create_timer(0.05, self.on_watchdog)
        self.create_timer(GRAPH_CHECK_PERIOD, self.on_graph_check)
        self.autostart_timer = None
        if self.autostart:              # once the other nodes are there, however late
            x0 = self.initial_state(self.gait, perturb if any(perturb) else [], [])
            self.autostart_timer = self.create_timer(0.05, lambda: self.start_when_matched(x0))

    # ---- helpers --------------------------------------------------------------------------
    def settings_for(self, gait: str) -> StepSettings:
        """The sampled-mode settings of a run on ``gait``: its step time limit."""
        return StepSettings.from_params(self.params, self.library.gait(gait).step_duration,
                                        mode=SimMode.SAMPLED, control_rate=self.rate)

    def initial_state(self, gait: str, perturbation, state) -> np.ndarray:
        """x^-_0 from a gait plus a velocity perturbation, or a full state (validated)."""
        ref = self.references[self.library.gait(gait).name]
        if len(state):
            return as_state(state, "reset state")
        x0 = ref.copy()
        if len(perturbation):
            p = as_state(perturbation, "velocity perturbation", len(perturbation))
            if len(p) == 6:
                x0[NQ + 2:] += p
            elif len(p) == 8:
                x0[NQ:] += p
            else:
                raise BipedError(f"velocity perturbation: expected 6 (dq3..dq8) or 8 (dq1..dq8) "
                                 f"values, got {len(p)}")
        return x0

    def status(self, code: int, reason: str = "", step: int | None = None,
               ended: bool = False) -> None:
        msg = SimStatus(status=code, reason=reason, run_id=self.run_id, ended=ended,
                        step_index=self.plant.step if step is None else step)
        msg.header.stamp = T.to_stamp(self.plant.time)
        self.pub_status.publish(msg)
        if code in (SimStatus.FALLEN, SimStatus.CONSTRAINT_VIOLATED, SimStatus.LOCKSTEP_TIMEOUT,
                    SimStatus.FAULT, SimStatus.FOREIGN_TRAFFIC):
            self.get_logger().error(reason)

    def end(self, code: int, reason: str, step: int | None = None) -> None:
        """Stop the run with a terminal status."""
        self.running = False
        self.paused_impact = None
        self.write_stats()
        self.status(code, reason, step, ended=True)

    def partners_matched(self) -> bool:
        """DDS has matched the lockstep topics' other ends: a reader of the state and of the
        impacts, a writer of the torques. (The ROS graph can list a node before its endpoints
        match; a first tick sent then would reach no one, and the run would time out.)"""
        return bool(self.pub_state.get_subscription_count() and
                    self.pub_impact.get_subscription_count() and
                    (self.realtime or self.sub_torque.get_publisher_count()))

    def await_partners(self) -> None:
        """Up to ``match_timeout`` for ``partners_matched``; then the run starts regardless
        (with no controller, the lockstep timeout ends it and says so)."""
        t0 = time.monotonic()
        while not self.partners_matched() and time.monotonic() - t0 < self.match_timeout:
            time.sleep(0.01)
        waited = time.monotonic() - t0
        if waited > 0.1:
            self.get_logger().info(f"waited {waited:.2f} s for the lockstep topics to match"
                                   + ("" if self.partners_matched() else " (still unmatched)"))

    def start_when_matched(self, x0: np.ndarray) -> None:
        if self.partners_matched():
            self.start(self.gait, x0)

    def start(self, gait: str, x0: np.ndarray) -> None:
        if self.autostart_timer is not None:    # a reset before the autostart replaces it
            self.autostart_timer.cancel()
            self.autostart_timer = None
        self.plant.configure(self.settings_for(gait))
        impact = self.plant.reset(x0)
        self.run_id = new_run_id(self.own_runs)
        self.own_runs.add(self.run_id)
        self.run_wall_start = time.monotonic()
        self.run_sim_start = self.plant.time
        self.round_trips.clear()
        self.tick_work.clear()
        self.marker_work.clear()
        self.tick_count = 0
        self.gait = gait
        self.running = True
        self.world = WorldPlacement(keep=self.footprints_kept)
        self.label = gait
        stamp = T.to_stamp(self.plant.time)
        self.pub_markers.publish(M.array([M.clear(stamp), M.ground(stamp),
                                          M.footprint(stamp, self.world.footprints[0])]))
        self.publish_impact(0, x0, impact, None, reset_gait=gait)
        self.status(SimStatus.RUNNING)
        self.publish_state()

    def publish_state(self) -> None:
        p = self.plant
        msg = self.state_msg                # one message, refilled: it is sent at publish
        msg.header.stamp = T.to_stamp(p.time)
        msg.run_id = self.run_id
        msg.step_index = p.step
        msg.stance_leg = p.stance
        msg.step_start = p.step_time == 0.0
        msg.q = p.x[:NQ]
        msg.dq = p.x[NQ:]
        msg.theta = float(theta(p.x[:NQ]))
        self.waiting_since = time.monotonic()
        self.pub_state.publish(msg)
        if self.tick_count % self.clock_every == 0 or msg.step_start:
            self.pub_clock.publish(Clock(clock=msg.header.stamp))
        if self.tick_count % self.markers_every == 0:
            self.publish_markers(p.x, msg.header.stamp)
        if self.tick_count % self.joint_state_every == 0:
            js = JointState(name=list(PHYSICAL_JOINTS))
            js.header.stamp = msg.header.stamp
            pos, vel, eff = physical_joints(p.x[:NQ], p.x[NQ:], self.last_u, p.stance)
            js.position, js.velocity, js.effort = pos.tolist(), vel.tolist(), eff.tolist()
            self.pub_joints.publish(js)

    def publish_impact(self, step: int, x_minus, impact, record, reset_gait: str = "") -> None:
        msg = ImpactEvent(step_index=step, run_id=self.run_id, reset_gait=reset_gait)
        msg.header.stamp = T.to_stamp(self.plant.time)
        msg.stance_leg_before = 1 - self.plant.stance if step else self.plant.stance
        msg.stance_leg_after = self.plant.stance
        msg.pre_impact_state = np.asarray(x_minus, dtype=float)
        msg.post_impact_state = impact.x_plus
        msg.step_length = float(impact.swing_foot[0])
        msg.step_width = float(abs(impact.swing_foot[1]))
        msg.impulse = impact.impulse
        msg.kinetic_energy_ratio = impact.kinetic_energy_ratio
        msg.liftoff_velocity = impact.liftoff_velocity
        if record is not None:
            msg.step_duration = record.duration
            msg.peak_torque = record.peak_torque
            msg.min_normal_force = record.min_normal_force
            msg.max_friction_ratio = record.max_friction_ratio
            msg.min_swing_height = record.min_swing_height
            msg.min_theta_dot = record.min_theta_dot
            msg.violations = [m.message(step) for m in
                              record.violations(PhysicalLimits.from_params(self.params))]
        self.pub_impact.publish(msg)

    # ---- the tick ---------------------------------------------------------------------------
    def advance(self, u) -> None:
        if self.pending_push is not None:
            self.plant.push(self.pending_push)
            self.pending_push = None
        step = self.plant.step
        try:
            res: TickResult = self.plant.tick(u)
        except BipedError as exc:
            # A malformed torque is not applied; the tick waits for a valid one.
            self.get_logger().error(f"rejected torque command: {exc}")
            return
        self.last_u = np.asarray(u, dtype=float)
        self.tick_count += 1
        for m in res.violations:
            self.status(SimStatus.CONSTRAINT_VIOLATED, f"{m.message(step)} at t = "
                        f"{self.plant.time:.4f} s", step=step)
            if self.stop_on_violation:
                self.end(SimStatus.CONSTRAINT_VIOLATED, f"stopped: {m.message(step)}", step)
                return
        if res.event == "fall":
            self.end(SimStatus.FALLEN, res.reason, step)
            return
        if res.event == IMPACT:
            args = (step, res.record.x_minus, res.impact, res.record)
            if step in self.breakpoints:
                self.paused_impact = args
                self.status(SimStatus.PAUSED, f"paused after step {step}", step=step)
                return
            self.finish_impact(*args)
            return
        self.publish_state()

    def publish_markers(self, x, stamp, extra=()) -> None:
        """The robot at state x of the current step (and ``extra`` markers)."""
        t0 = time.monotonic()
        text = f"{self.label}  step {self.plant.step}"
        self.pub_markers.publish(M.array(
            M.robot(stamp, self.world, body_points(self.plant.model, x), text) + list(extra)))
        self.marker_work.add(time.monotonic() - t0)

    def finish_impact(self, step, x_minus, impact, record) -> None:
        # The robot at the impact, with its swing foot on the ground where the next step
        # stands, and every footprint of the run so far.
        stamp = T.to_stamp(self.plant.time)
        placed = self.world
        robot_at_impact = M.robot(stamp, placed, body_points(self.plant.model, x_minus),
                                  f"{self.label}  step {step}")
        placed.impact(impact.swing_foot, impact.swing_yaw)
        self.pub_markers.publish(M.array(robot_at_impact + [M.ground(stamp)] + [
            M.footprint(stamp, fp) for fp in placed.footprints]))
        self.publish_impact(step, x_minus, impact, record)
        if self.max_steps and step >= self.max_steps:
            self.end(SimStatus.STEP_LIMIT, f"walked {step} steps", step)
            return
        self.status(SimStatus.RUNNING)
        self.publish_state()

    # ---- callbacks ---------------------------------------------------------------------------
    def on_torque(self, msg) -> None:
        if not self.running or self.realtime or self.paused_impact is not None:
            return
        if msg.run_id != self.run_id or msg.step_index != self.plant.step or \
                T.stamp_ns(msg.header.stamp) != int(round(self.plant.time * 1e9)):
            return                                   # another run's, or an older tick's
        t0 = time.monotonic()
        self.round_trips.add(t0 - self.waiting_since)
        self.advance(np.asarray(msg.effort, dtype=float))
        self.tick_work.add(time.monotonic() - t0)

    def on_gait_status(self, msg) -> None:
        if msg.run_id == self.run_id:
            mode = T.MSG_TO_MODE.get(int(msg.step_mode), "?")
            self.label = f"{msg.current_gait}  {mode}  n = {msg.gain_index}"

    def on_fault(self, msg) -> None:
        if self.running and msg.run_id == self.run_id:
            self.end(SimStatus.FAULT, f"{msg.node}: {msg.reason}", int(msg.step_index))

    def on_other_run(self, msg) -> None:
        """An impact or status of a run this simulator never started: another system."""
        if msg.run_id not in self.own_runs and self.running:
            self.end(SimStatus.FOREIGN_TRAFFIC, f"messages of another run (run_id {msg.run_id}) "
                     f"on this ROS domain: two systems share it; give each its own "
                     f"ROS_DOMAIN_ID")

    def on_graph_check(self) -> None:
        if not self.running:
            return
        for topic in (T.STATE, T.TORQUE):
            n = self.count_publishers(topic.name)
            if n > 1:
                self.end(SimStatus.FOREIGN_TRAFFIC, f"{n} publishers of {topic.name} on this "
                         f"ROS domain: two systems share it; give each its own ROS_DOMAIN_ID")
                return

    def write_stats(self) -> None:
        if not self.stats_file or not self.tick_work.n:
            return
        import json
        wall = time.monotonic() - self.run_wall_start
        stats = {"ticks": self.tick_count, "sim_seconds": self.plant.time - self.run_sim_start,
                 "wall_seconds": wall,
                 "real_time_factor": (self.plant.time - self.run_sim_start) / wall,
                 "tick_round_trip_us_median": 1e6 * self.round_trips.median(),
                 "tick_work_us_median": 1e6 * self.tick_work.median(),
                 "ros_tick_us": 1e6 * (self.round_trips.median() + self.tick_work.median()),
                 "markers_publish_us_median": 1e6 * self.marker_work.median(),
                 "markers_every_ticks": self.markers_every}
        try:
            with open(self.stats_file, "w") as f:
                json.dump(stats, f, indent=2)
        except OSError as exc:
            self.get_logger().error(f"cannot write {self.stats_file}: {exc.strerror}")

    def on_realtime_tick(self) -> None:
        if self.running and self.paused_impact is None:
            self.advance(self.last_u)

    def on_watchdog(self) -> None:
        if self.running and self.paused_impact is None and \
                time.monotonic() - self.waiting_since > self.timeout:
            self.end(SimStatus.LOCKSTEP_TIMEOUT,
                     f"no torque command for the tick at t = {self.plant.time:.4f} s "
                     f"(step {self.plant.step}) within {self.timeout:g} s")

    def on_resume(self, _req, resp):
        if self.paused_impact is None:
            resp.success, resp.message = False, "not paused"
            return resp
        args, self.paused_impact = self.paused_impact, None
        self.finish_impact(*args)
        resp.success, resp.message = True, f"resumed after step {args[0]}"
        return resp

    def on_reset(self, req, resp):
        try:
            self.library.gait(req.gait)
            x0 = self.initial_state(req.gait, list(req.velocity_perturbation), list(req.state))
            self.paused_impact = None
            self.await_partners()
            self.start(req.gait, x0)
        except BipedError as exc:
            resp.success, resp.message = False, str(exc)
            return resp
        resp.success, resp.message, resp.run_id = True, f"walking {req.gait} from step 1", \
            self.run_id
        return resp

    def on_push(self, req, resp):
        imp = np.asarray(req.impulse, dtype=float)
        if not np.all(np.isfinite(imp)) or np.linalg.norm(imp) > self.max_push:
            resp.success = False
            resp.message = f"impulse must be finite and at most {self.max_push:g} N s"
            return resp
        if not self.running:
            resp.success, resp.message = False, "the simulation is not running"
            return resp
        self.pending_push = to_model_axes(imp, self.plant.stance)
        resp.success, resp.message = True, "applied at the next tick"
        return resp


class Stats:
    """A running median of timings in bounded memory: the samples of the run so far, kept
    at most ``cap`` (every other one dropped when full)."""

    def __init__(self, cap: int = 4096):
        self.cap, self.samples, self.n, self.stride, self._skip = cap, [], 0, 1, 0

    def add(self, v: float) -> None:
        self.n += 1
        self._skip += 1
        if self._skip < self.stride:
            return
        self._skip = 0
        self.samples.append(v)
        if len(self.samples) >= self.cap:
            self.samples = self.samples[::2]
            self.stride *= 2

    def median(self) -> float:
        return float(np.median(self.samples)) if self.samples else float("nan")

    def clear(self) -> None:
        self.samples, self.n, self.stride, self._skip = [], 0, 1, 0


def new_run_id(used: set[int]) -> int:
    """A fresh nonzero 32-bit identity for a run."""
    while True:
        rid = secrets.randbits(32)
        if rid not in used:
            return rid


def main(args=None) -> None:
    run_node(SimNode, "biped_sim_node", args)


if __name__ == "__main__":
    main()
