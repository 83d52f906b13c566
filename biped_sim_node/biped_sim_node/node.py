"""biped_sim_node: the plant. Integrates the hybrid dynamics under the torque it receives.

Lockstep (default): the state of tick k (stamp t_k) is published, and [t_k, t_k + dt] is
integrated only once the TorqueCommand stamped t_k arrives (zero-order hold). A wall-clock
timeout on that wait ends the run with LOCKSTEP_TIMEOUT. Real-time mode paces ticks by the
wall clock and holds the last torque. The mathematics is biped_core.hybrid.Plant.
"""
from __future__ import annotations

import sys
import time

try:
    import numpy as np
    from rcl_interfaces.msg import ParameterDescriptor
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from biped_bringup import topics as T
    from biped_bringup.nodeutil import lockstep_node, run_node
    from biped_core.errors import BipedError
    from biped_core.hybrid import Plant, Simulator, TickResult, settings_from_params
    from biped_core.library import load_library
    from biped_core.model import (NQ, PHYSICAL_JOINTS, as_state, physical_joints, theta,
                                  to_model_axes)
    from biped_core.params import load_params
    from biped_core.supervisor import GaitSupervisor, walk
    from biped_interfaces.msg import HybridState, ImpactEvent, SimStatus
    from biped_interfaces.srv import ApplyPush, ResetSimulation
    from std_srvs.srv import Trigger
except ImportError as exc:                           # pragma: no cover - a user's set-up error
    sys.exit(f"biped_sim_node: cannot import {exc.name!r}: the workspace is not sourced. Run "
             f"`. tools/env.sh` from the repository (or source ros_ws/install/setup.bash), or "
             f"start the system with `biped-ros launch`.")

MODE_NAMES = {v: k for k, v in T.MODE_TO_MSG.items()}


class SimNode(Node):
    def __init__(self):
        super().__init__(T.SIM_NODE)

        def param(name, default, text):
            return self.declare_parameter(
                name, default, ParameterDescriptor(description=text)).value
        params_file = param("params_file", "", "robot parameter file ('' = shipped robot.yaml)")
        library_file = param("library_file", "", "gait library ('' = shipped library)")
        self.gait = param("gait", "gait2", "gait to start on")
        perturb = list(param("velocity_perturbation", [0.0],
                             "added to dq3..dq8 (6 values) or dq1..dq8 (8); [0.0] = none"))
        self.autostart = param("autostart", True, "start walking at launch")
        self.realtime = param("realtime", False, "pace ticks by the wall clock (no lockstep)")
        self.timeout = param("lockstep_timeout", 5.0, "wall seconds to wait for a torque [s]")
        self.max_steps = param("max_steps", 0, "stop after this many steps (0: no limit)")
        self.breakpoints = set(param("breakpoints", [0],
                                     "pause before publishing these impacts (0: none)")) - {0}
        self.joint_state_every = max(1, param("joint_state_every", 10,
                                              "publish /joint_states every n ticks"))
        self.clock_every = max(1, param("clock_every", 10, "publish /clock every n ticks "
                                        "(HybridState stamps carry every tick's time)"))
        self.max_push = param("max_push_impulse", 5.0, "largest |impulse| ~/push accepts [N s]")
        self.stop_on_violation = param("stop_on_violation", False,
                                       "stop the run at a constraint violation")
        rate = param("control_rate", 0.0, "tick rate [Hz] (0: the parameter file's)")
        self.stats_file = param("stats_file", "", "write wall-clock timing statistics of the "
                                "run (JSON) here when it ends ('' = none)")

        self.params = load_params(params_file or None)
        self.library = load_library(library_file or None)
        self.library.gait(self.gait)
        settings = settings_from_params(self.params, self.library.gait(self.gait).step_duration,
                                        mode="sampled",
                                        control_rate=rate or self.params.control.control_rate)
        self.plant = Plant(Simulator.from_params(self.params), settings, self.params)
        self.references = self.library.reference_points("sampled", settings.control_rate)

        self.pub_state = T.publisher(self, T.STATE, lean=True)
        self.pub_impact = T.publisher(self, T.IMPACT)
        self.pub_status = T.publisher(self, T.SIM_STATUS)
        self.pub_clock = T.publisher(self, T.CLOCK, lean=True)
        self.pub_joints = T.publisher(self, T.JOINT_STATES, lean=True)
        # The 1 kHz torque answers are served by a bare node of their own (nodeutil).
        self.lockstep_node = lockstep_node(f"{T.SIM_NODE}_lockstep")
        T.subscription(self.lockstep_node, T.TORQUE, self.on_torque, lean=True)
        self.create_service(ResetSimulation, "~/reset", self.on_reset)
        self.create_service(ApplyPush, "~/push", self.on_push)
        self.create_service(Trigger, "~/resume", self.on_resume)

        self.running = False
        self.paused_impact: tuple | None = None
        self.pending_push: np.ndarray | None = None
        self.waiting_since = time.monotonic()
        self.round_trips: list[float] = []      # state published -> its torque received [s]
        self.tick_work: list[float] = []        # integration and publishing of one tick [s]
        self.run_wall_start = time.monotonic()
        self.run_sim_start = 0.0
        self.tick_count = 0
        self.last_u = np.zeros(6)
        self.step_mode: dict[int, tuple[str, int]] = {}
        T.subscription(self, T.STEP_COMMAND, self.on_step_command)
        self.status(SimStatus.IDLE, "ready")
        if self.realtime:
            self.create_timer(self.plant.dt, self.on_realtime_tick)
        else:
            self.create_timer(0.05, self.on_watchdog)
        if self.autostart:
            x0 = self.initial_state(self.gait, perturb if any(perturb) else [], [])
            self.start(self.gait, x0)

    # ---- helpers --------------------------------------------------------------------------
    def initial_state(self, gait: str, perturbation, state) -> np.ndarray:
        """x^-_0 from a gait plus a velocity perturbation, or a full state (validated)."""
        ref = self.references.get(gait, self.library.gait(gait).x_star)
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

    def status(self, code: int, reason: str = "", step: int | None = None) -> None:
        msg = SimStatus(status=code, reason=reason,
                        step_index=self.plant.step if step is None else step)
        msg.header.stamp = T.to_stamp(self.plant.time)
        self.pub_status.publish(msg)
        if code in (SimStatus.FALLEN, SimStatus.CONSTRAINT_VIOLATED, SimStatus.LOCKSTEP_TIMEOUT):
            self.get_logger().error(reason)

    def start(self, gait: str, x0: np.ndarray) -> None:
        impact = self.plant.reset(x0)
        self.run_wall_start = time.monotonic()
        self.run_sim_start = self.plant.time
        self.round_trips.clear()
        self.tick_work.clear()
        self.gait = gait
        self.running = True
        self.publish_impact(0, x0, impact, None, gait, 0)
        self.status(SimStatus.RUNNING)
        self.publish_state()

    def publish_state(self) -> None:
        p = self.plant
        msg = HybridState()
        msg.header.stamp = T.to_stamp(p.time)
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
        if self.tick_count % self.joint_state_every == 0:
            js = JointState(name=list(PHYSICAL_JOINTS))
            js.header.stamp = msg.header.stamp
            pos, vel, eff = physical_joints(p.x[:NQ], p.x[NQ:], self.last_u, p.stance)
            js.position, js.velocity, js.effort = pos.tolist(), vel.tolist(), eff.tolist()
            self.pub_joints.publish(js)

    def publish_impact(self, step: int, x_minus, impact, record, gait: str, mode: int) -> None:
        msg = ImpactEvent(step_index=step, gait=gait, mode=mode)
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
            # A NaN or out-of-range torque is not applied; the tick waits for a valid one.
            self.status(SimStatus.CONSTRAINT_VIOLATED, f"rejected torque command: {exc}")
            return
        self.last_u = np.asarray(u, dtype=float)
        self.tick_count += 1
        for v in res.violations:
            self.status(SimStatus.CONSTRAINT_VIOLATED, v)
            if self.stop_on_violation:
                self.running = False
                return
        if res.event == "fall":
            self.running = False
            self.status(SimStatus.FALLEN, res.reason, step=step)
            return
        if res.event == "impact":
            gait, mode = self.step_mode.pop(step, (self.gait, 0))
            args = (step, res.record.x_minus, res.impact, res.record, gait, mode)
            if step in self.breakpoints:
                self.paused_impact = args
                self.status(SimStatus.PAUSED, f"paused after step {step}", step=step)
                return
            self.finish_impact(*args)
            return
        self.publish_state()

    def finish_impact(self, step, x_minus, impact, record, gait, mode) -> None:
        self.publish_impact(step, x_minus, impact, record, gait, mode)
        if self.max_steps and step >= self.max_steps:
            self.running = False
            self.write_stats()
            self.status(SimStatus.STEP_LIMIT, f"walked {step} steps", step=step)
            return
        self.status(SimStatus.RUNNING)
        self.publish_state()

    # ---- callbacks ---------------------------------------------------------------------------
    def on_torque(self, msg) -> None:
        if not self.running or self.realtime or self.paused_impact is not None:
            return
        if T.stamp_ns(msg.header.stamp) != int(round(self.plant.time * 1e9)) or \
                msg.step_index != self.plant.step:
            return                                   # an answer to an older tick
        t0 = time.monotonic()
        self.round_trips.append(t0 - self.waiting_since)
        self.advance(np.asarray(msg.effort, dtype=float))
        self.tick_work.append(time.monotonic() - t0)

    def write_stats(self) -> None:
        if not self.stats_file or not self.tick_work:
            return
        import json
        wall = time.monotonic() - self.run_wall_start
        stats = {"ticks": self.tick_count, "sim_seconds": self.plant.time - self.run_sim_start,
                 "wall_seconds": wall,
                 "real_time_factor": (self.plant.time - self.run_sim_start) / wall,
                 "tick_round_trip_us_median": 1e6 * float(np.median(self.round_trips)),
                 "tick_work_us_median": 1e6 * float(np.median(self.tick_work)),
                 "ros_tick_us": 1e6 * float(np.median(self.round_trips)
                                            + np.median(self.tick_work))}
        with open(self.stats_file, "w") as f:
            json.dump(stats, f, indent=2)

    def on_realtime_tick(self) -> None:
        if self.running and self.paused_impact is None:
            self.advance(self.last_u)

    def on_step_command(self, msg) -> None:
        self.step_mode[int(msg.step_index)] = (msg.gait, int(msg.mode))

    def on_watchdog(self) -> None:
        if self.running and self.paused_impact is None and \
                time.monotonic() - self.waiting_since > self.timeout:
            self.running = False
            self.status(SimStatus.LOCKSTEP_TIMEOUT,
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
            self.check_basin(req.gait, x0)
        except BipedError as exc:
            resp.success, resp.message = False, str(exc)
            return resp
        self.paused_impact = None
        self.start(req.gait, x0)
        resp.success, resp.message = True, f"walking {req.gait} from step 1"
        return resp

    def check_basin(self, gait: str, x0: np.ndarray) -> None:
        """Reject an initial state from which the core's own simulation falls within three
        steps under the adaptive event-based controller."""
        sim = Simulator.from_params(self.params)
        sup = GaitSupervisor(self.library, gait, "adaptive",
                             self.params.feedback.algorithm_epsilon,
                             fixed_points=self.references)
        res = walk(sim, sup, x0, 3, self.plant.settings)
        if res.fell:
            raise BipedError(f"the initial state is outside the basin of attraction of {gait}: "
                             f"the offline check falls ({res.fell})")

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


def main(args=None) -> None:
    run_node(SimNode, "biped_sim_node", args)


if __name__ == "__main__":
    main()
