"""biped_sim_node: the plant. It advances the robot under the torque it receives.

Lockstep (the default): the state of tick k (stamp t_k) is published, and [t_k, t_k + dt]
is integrated once the TorqueCommand stamped t_k arrives (zero-order hold); a wall-clock
timeout on that wait ends the run with LOCKSTEP_TIMEOUT. Free-running (``lockstep: false``):
the plant runs on the wall clock, on the latest torque received (``free_running``). Plant:
``biped_core.plants``.

It knows nothing of controllers, gains or gaits beyond its messages: a reset names a gait for
its initial state and step time; every message carries its run's ``run_id`` (another run's
traffic is dropped and reported).
"""
from __future__ import annotations

import sys
import time

from biped_core.processes import not_sourced, scheduling

try:
    import numpy as np
    from rclpy.node import Node
    from std_srvs.srv import Trigger

    from biped_bringup import topics as T
    from biped_bringup.nodeutil import declare, new_run_id, run_node, wait_until
    from biped_bringup.plant_topics import PlantTopics, push_impulse
    from biped_bringup.timing import RunTiming
    from biped_bringup.waitloop import WaitLoop, lockstep_node
    from biped_core.errors import BipedError
    from biped_core.integrator import compile_kernels
    from biped_core.library import load_library
    from biped_core.model import relabel_torque, to_model_axes
    from biped_core.modes import SimMode
    from biped_core.params import load_params
    from biped_core.plant import FALL
    from biped_core.plants import PlantSpec, initial_state, make_plant
    from biped_core.records import IMPACT
    from biped_core.settings import StepSettings
    from biped_interfaces.msg import SimStatus
    from biped_interfaces.srv import ApplyPush, ResetSimulation
    from biped_sim_node.free_running import FreeRunning
    from biped_sim_node.parameters import PARAMETERS
except ImportError as exc:                           # pragma: no cover - a user's set-up error
    not_sourced("biped_sim_node", exc)

GRAPH_CHECK_PERIOD = 0.5     # [s] how often the node looks for a second run on its domain
ENDS = (SimStatus.FALLEN, SimStatus.CONSTRAINT_VIOLATED, SimStatus.LOCKSTEP_TIMEOUT,
        SimStatus.FAULT, SimStatus.FOREIGN_TRAFFIC)


class SimNode(FreeRunning, Node):
    def __init__(self):
        super().__init__(T.SIM_NODE)
        p = self.p = declare(self, PARAMETERS)
        self.params = load_params(p.params_file or None)
        self.library = load_library(p.library_file or None)
        self.rate = p.control_rate or self.params.control.control_rate
        self.spec = PlantSpec.from_options(self.params, p.engine, p.plant_params or None,
                                           delay_ticks=p.torque_delay_ticks,
                                           saturate=p.saturate_torque)
        self.plant = make_plant(self.params, self.spec, self.settings_for(p.gait))
        self.limits = self.plant.limits
        compile_kernels()                  # loaded now, not on the first 1 kHz tick
        self.references = self.library.references(SimMode.SAMPLED, self.rate, self.spec.engine)
        self.breakpoints = set(p.breakpoints) - {0}
        self.out = PlantTopics(self, self.plant.model, p.clock_every, p.joint_state_every,
                               p.markers_every, p.footprints_kept)
        self.lockstep_node = lockstep_node(f"{T.SIM_NODE}_lockstep")
        self.sub_torque = T.subscription(self.lockstep_node, T.TORQUE, self.on_torque,
                                         lean=True, logger=self.get_logger())
        T.subscription(self, T.GAIT_STATUS, self.on_gait_status)
        T.subscription(self, T.FAULT, self.on_fault)
        T.service(self, ResetSimulation, "~/reset", self.on_reset)
        T.service(self, ApplyPush, "~/push", self.on_push)
        T.service(self, Trigger, "~/resume", self.on_resume)
        self.run_id, self.own_runs, self.running = 0, {0}, False
        self.paused_impact, self.pending_push = None, None
        self.next_tick = time.monotonic()
        self.timing, self.last_u, self.step_misses = RunTiming(0.0), np.zeros(6), 0
        self.armed, self.outbox, self.impact_at, self.awaited, self.answered = \
            False, None, None, None, False     # awaited: the state published last
        self.sent: dict = {}              # free-running: (step, stamp) -> its publication
        self.status(SimStatus.IDLE, "ready")
        self.create_timer(0.05, self.on_watchdog)
        self.create_timer(GRAPH_CHECK_PERIOD, self.on_graph_check)
        self.autostart_timer = None
        if p.autostart:                 # once the other nodes are there, however late
            perturb = list(p.velocity_perturbation)
            start = self.initial_state(p.gait, perturb if any(perturb) else [], [])
            self.autostart_timer = self.create_timer(0.05,
                                                     lambda: self.start_when_matched(start))

    def wait_loop(self) -> WaitLoop:
        self.loop = WaitLoop(self.lockstep_node, self) if self.p.lockstep else \
            WaitLoop(self.lockstep_node, self, lambda: self.next_tick, self.on_free_tick)
        return self.loop

    # ---- helpers --------------------------------------------------------------------------
    def settings_for(self, gait: str) -> StepSettings:
        """The sampled-mode settings of a run on ``gait``: its step time limit."""
        return StepSettings.from_params(self.params, self.library.gait(gait).step_duration,
                                        mode=SimMode.SAMPLED, control_rate=self.rate)

    def initial_state(self, gait: str, perturbation, state) -> tuple:
        """(x0, carry) of a run: a given state (the engine's default carry), or the gait's
        reference on this engine, perturbed, with its orbit's carry (``Gait.engine_carry``)."""
        g = self.library.gait(gait)
        carry = None if len(state) else g.engine_carry(self.spec.engine, self.rate)
        return initial_state(self.references[g.name], perturbation, state), carry

    def status(self, code: int, reason: str = "", step: int | None = None,
               ended: bool = False) -> None:
        self.out.status(code, reason, self.run_id, self.plant.step if step is None else step,
                        self.plant.time, ended, self.timing.misses)
        if code in ENDS:
            self.get_logger().error(reason)

    def end(self, code: int, reason: str, step: int | None = None) -> None:
        """Stop the run with a terminal status."""
        self.running, self.paused_impact = False, None
        self.write_stats()
        self.status(code, reason, step, ended=True)

    def write_stats(self) -> None:
        if self.p.stats_file and self.timing.tick.n:
            error = self.timing.write(self.p.stats_file, self.plant.time, self.p.markers_every,
                                      "lockstep" if self.p.lockstep else "free-running",
                                      scheduling())
            if error:
                print(f"biped_sim_node: {error}", file=sys.stderr)

    def close(self) -> None:
        """A stop ends the run under way: its statistics written, its messages delivered."""
        if self.running:
            self.write_stats()
        self.out.wait_delivered()

    def partners_matched(self) -> bool:
        """DDS has matched the lockstep topics' other ends: ``readers`` readers of the state
        and of the impacts, a writer of the torques (a first tick sent earlier would reach no
        one, and a recorder matched late would miss the run's start)."""
        return self.out.readers_matched(max(1, self.p.readers)) and \
            bool(self.sub_torque.get_publisher_count())

    def start_when_matched(self, start: tuple) -> None:
        if self.partners_matched():
            self.start(self.p.gait, *start)

    def start(self, gait: str, x0: np.ndarray, carry: np.ndarray | None) -> None:
        if self.autostart_timer is not None:    # a reset before the autostart replaces it
            self.autostart_timer.cancel()
            self.autostart_timer = None
        self.plant.configure(self.settings_for(gait))
        self.plant.start_carry = carry
        impact = self.plant.reset(x0)
        self.run_id = new_run_id(self.own_runs)
        self.own_runs.add(self.run_id)
        self.timing, self.running = RunTiming(self.plant.time), True
        self.step_misses, self.next_tick = 0, time.monotonic() + self.plant.dt
        self.armed, self.outbox = False, None     # free-running: until the first torque
        self.sent.clear()
        self.impact_at = None
        self.out.start(self.params, self.spec, self.plant, self.run_id, self.p.lockstep, gait,
                       x0, impact, self.limits)
        self.status(SimStatus.RUNNING)
        self.publish_state()

    def publish_state(self) -> None:
        """The state of the plant's current tick; the torque that answers it is awaited."""
        self.awaited = (self.plant.step, int(round(self.plant.time * 1e9)))
        self.answered = False
        self.out.tick(self.plant, self.run_id, self.timing.ticks, self.last_u, self.timing)
        if not self.p.lockstep:
            self.sent_at(self.awaited, self.out.published_at)

    # ---- the tick ---------------------------------------------------------------------------
    def advance(self, u) -> None:
        if self.pending_push is not None:
            self.plant.push(self.pending_push)
            self.pending_push = None
        step = self.plant.step
        try:
            # Lockstep, a tick within its step publishes the next state before its record
            # and checks (TickPlant.settle): they overlap the controller's work.
            res = self.plant.tick(u, defer=self.p.lockstep)
        except BipedError as exc:
            # A malformed torque is not applied; the tick waits for a valid one.
            self.get_logger().error(f"rejected torque command: {exc}")
            return
        self.timing.lap("plant")
        self.last_u = np.asarray(u, dtype=float)
        if res.event == IMPACT:             # the drives hold each physical joint's torque
            self.last_u = relabel_torque(self.last_u, 1 - self.plant.stance, self.plant.stance)
        self.timing.ticks += 1
        published = res.event is None and self.p.lockstep
        if published:
            self.publish_state()
            res.violations += self.plant.settle()
        self.judge(res, step, published)

    def judge(self, res, step: int, published: bool) -> None:
        """What a tick of step ``step`` broke, and how it ended: a violation's status, a fall,
        an impact; the next state, unless ``published`` (free-running: at its deadline)."""
        for m in res.violations:                     # a tick's value: the first crossing
            self.status(SimStatus.CONSTRAINT_VIOLATED, f"{m.message(step)} first at t = "
                        f"{self.plant.time:.4f} s (the step's extreme: its ImpactEvent)",
                        step=step)
            if self.p.stop_on_violation:
                return self.end(SimStatus.CONSTRAINT_VIOLATED, f"stopped: {m.message(step)}",
                                step)
        self.timing.lap("records")
        if res.event == FALL:
            return self.end(SimStatus.FALLEN, res.reason, step)
        if res.event == IMPACT:
            args = (step, res.record.x_minus, res.impact, res.record, self.step_misses)
            self.step_misses = 0
            if step in self.breakpoints:
                self.paused_impact = args
                return self.status(SimStatus.PAUSED, f"paused after step {step}", step=step)
            return self.emit(lambda: self.finish_impact(*args))
        if not published:
            self.emit(self.publish_state)

    def emit(self, publish) -> None:
        """Publish what a tick produced: at once in lockstep; free-running, at the tick's
        deadline, when the wall clock reaches the state's time (``on_free_tick``)."""
        if self.p.lockstep:
            publish()
        else:
            self.outbox = publish

    def finish_impact(self, step, x_minus, impact, record, misses) -> None:
        self.out.impact(step, self.run_id, self.plant, x_minus, impact, record, self.limits,
                        misses)
        if self.p.max_steps and step >= self.p.max_steps:
            return self.end(SimStatus.STEP_LIMIT, f"walked {step} steps", step)
        self.status(SimStatus.RUNNING)
        self.armed, self.impact_at = False, time.monotonic()   # free-running: the clock waits
        self.publish_state()                                  # for the new step's torque

    # ---- callbacks ---------------------------------------------------------------------------
    def on_torque(self, msg) -> None:
        if not self.running or self.paused_impact is not None or msg.run_id != self.run_id:
            return                                   # another run's, or none is walking
        mine = (msg.step_index, T.stamp_ns(msg.header.stamp)) == self.awaited
        if not self.p.lockstep:
            return self.on_free_torque(msg, mine)
        if not mine:
            return                                   # an older tick's
        self.timing.start(self.loop.woke)
        self.timing.lap("wait_take")
        waited = time.monotonic() - self.out.published_at
        self.timing.round_trip.add(waited)
        if self.out.after_start:            # a step's first tick: it waited for its plan
            self.timing.impact_wait.add(waited)
        u = T.vector(msg.effort)
        self.timing.lap("convert")
        self.timed(lambda: self.advance(u), start=False)

    def timed(self, work, start: bool = True) -> None:
        """``work()``, a tick's work, timed as a whole (and its parts from now, ``start``)."""
        t0 = time.perf_counter()
        if start:
            self.timing.start()
        work()
        self.timing.done(since=t0)

    def on_gait_status(self, msg) -> None:
        if msg.run_id == self.run_id:
            mode = T.MSG_TO_MODE.get(int(msg.step_mode), "?")
            self.out.markers.label = f"{msg.current_gait}  {mode}  n = {msg.gain_index}"

    def on_fault(self, msg) -> None:
        if self.running and msg.run_id == self.run_id:
            self.end(SimStatus.FAULT, f"{msg.node}: {msg.reason}", int(msg.step_index))

    def on_graph_check(self) -> None:
        """A second publisher of the lockstep topics: another system (or a replay) on this
        domain, counted in the ROS graph."""
        for topic in (T.STATE, T.TORQUE) if self.running else ():
            n = self.count_publishers(topic.name)
            if n > 1:
                return self.end(SimStatus.FOREIGN_TRAFFIC,
                                T.shared_domain(f"{n} publishers of {topic.name}"))

    def on_watchdog(self) -> None:
        waiting = self.p.lockstep or not self.armed      # free-running: the first torque
        if self.running and self.paused_impact is None and waiting and \
                time.monotonic() - self.out.published_at > self.p.lockstep_timeout:
            self.end(SimStatus.LOCKSTEP_TIMEOUT,
                     f"no torque command for the tick at t = {self.plant.time:.4f} s "
                     f"(step {self.plant.step}) within {self.p.lockstep_timeout:g} s")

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
            start = self.initial_state(req.gait, list(req.velocity_perturbation),
                                       list(req.state))
            self.paused_impact = None        # DDS matches within match_timeout, or the run
            wait_until(self.partners_matched, self.p.match_timeout)   # starts regardless
            self.start(req.gait, *start)
        except BipedError as exc:
            resp.success, resp.message = False, str(exc)
            return resp
        resp.success, resp.message = True, f"walking {req.gait} from step 1"
        resp.run_id = self.run_id
        return resp

    def on_push(self, req, resp):
        try:
            imp = push_impulse(req.impulse, self.p.max_push_impulse)
        except ValueError as exc:
            resp.success, resp.message = False, str(exc)
            return resp
        if not self.running:
            resp.success, resp.message = False, "the simulation is not running"
        else:
            self.pending_push = to_model_axes(imp, self.plant.stance)
            resp.success, resp.message = True, "applied at the next tick"
        return resp


def main(args=None) -> None:
    run_node(SimNode, "biped_sim_node", args)
