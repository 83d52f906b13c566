"""controller_node: the virtual-constraint feedback of the step the gait manager names.

Answers every HybridState with the TorqueCommand of eq. (11) (event-based output, eq. 12)
or eq. (22) (transition output, eq. 23), computed by biped_core.control. The output of a
step is built on its first tick, from the step's actual x+ and its StepCommand, and built
again on the tick the plant says its impact has resolved at (``impact_settled``: MuJoCo's
contact resolves an impact over the first ms of a step); a step's first tick is answered
only once its StepCommand has arrived. Messages carry the run's
identity: a state is answered only with a command of its own run. When no torque can be
computed (a singular decoupling matrix, a non-finite result) the controller publishes a
Fault, and the simulator ends the run with that reason.

The sensor path is the controller's: with ``noise_angle`` / ``noise_rate`` it sees each
state with seeded measurement noise (``biped_core.sensing``). ``artificial_delay`` and
``artificial_jitter`` hold every answer back by that long (a uniform jitter on top, seeded)
while the controller goes on answering the next states, as a slow link does (the answers
keep their order), so that a free-running simulator's tolerance of late torques can be
mapped. ``compensate_delay`` N: the command of each state is the law at the state it will act
on, N ticks later, predicted on the design model across the impact
(``biped_core.delay_compensation``), for a plant with a torque delay of N ticks.
"""
from __future__ import annotations

from biped_core.processes import not_sourced

try:
    import copy
    import math
    import time
    from collections import deque

    import numpy as np
    from rclpy.node import Node

    from biped_bringup import topics as T
    from biped_bringup.nodeutil import declare, run_node
    from biped_bringup.timing import CONTROLLER_PARTS, Split, gc_pauses, write_json
    from biped_bringup.waitloop import WaitLoop, lockstep_node
    from biped_core.control import Controller, Output, compile_kernels
    from biped_core.delay_compensation import DelayPredictor, compensated_ticks
    from biped_core.model import BipedModel
    from biped_core.modes import SimMode
    from biped_core.params import load_params
    from biped_core.sensing import NoiseSpec
    from biped_core.settings import StepSettings
    from biped_interfaces.msg import Fault, TorqueCommand
except ImportError as exc:                           # pragma: no cover - a user's set-up error
    not_sourced("controller_node", exc)


# The controller's node of its own (not the lockstep one) serves only its parameters: its
# executor is spun every 0.1 s, not every 20 ms (each spin costs ~0.6 ms on the 1 kHz loop's
# CPU here).
COLD_PERIOD = 0.1

PARAMETERS = (
    ("params_file", "", "robot parameter file ('' = shipped robot.yaml)"),
    ("noise_angle", 0.0, "sigma of the measurement noise on q1..q8 [rad]"),
    ("noise_rate", 0.0, "sigma of the measurement noise on dq1..dq8 [rad/s]"),
    ("noise_seed", 0, "seed of the measurement noise"),
    ("artificial_delay", 0.0, "hold every torque answer back this long [s]"),
    ("artificial_jitter", 0.0, "and by up to this much more, uniform and seeded [s]"),
    ("compensate_delay", 0, "predict the state each command acts on this many ticks ahead "
                            "(delay compensation; 0: none)"),
    ("stats_file", "", "write the wall-clock split of the controller's ticks (JSON) here "
                       "when it stops"),
)


class ControllerNode(Node):
    def __init__(self):
        super().__init__(T.CONTROLLER_NODE)
        p = self.p = declare(self, PARAMETERS)
        params = load_params(p.params_file or None)
        self.controller = Controller(BipedModel(params.robot), params.control)
        self.sensor = NoiseSpec(float(p.noise_angle), float(p.noise_rate),
                                int(p.noise_seed)).sensor(0)
        self.delay_rng = np.random.default_rng(int(p.noise_seed))
        ticks = compensated_ticks(p.compensate_delay, "compensate_delay")
        self.predictor = DelayPredictor(self.controller.model, ticks) if ticks else None
        # A prediction spans a few ticks from the state measured: no step time limit.
        self.predict_settings = StepSettings.from_params(params, math.inf,
                                                         mode=SimMode.SAMPLED) if ticks else None
        self.held: deque = deque()         # (due [monotonic s], TorqueCommand) held back
        compile_kernels()                  # loaded now, not on the first 1 kHz tick
        self.run_id: int | None = None     # the run of the latest StepCommand
        self.plans: dict = {}              # step -> (stamp of its first tick, StepPlan)
        self.outputs: dict[int, Output] = {}
        self.pending = None
        self.failed = False                # a Fault was published for this run
        self.pub = T.publisher(self, T.TORQUE, lean=True)
        self.cmd = TorqueCommand()
        self.pub_fault = T.publisher(self, T.FAULT)
        self.timing = Split(CONTROLLER_PARTS)   # the states answered as they arrived
        self.loop = None
        # The 1 kHz states (and the step commands they wait for) are served by a bare node
        # of their own (nodeutil).
        self.lockstep_node = lockstep_node(f"{T.CONTROLLER_NODE}_lockstep")
        T.subscription(self.lockstep_node, T.STATE, self.on_state, lean=True,
                       logger=self.get_logger())
        T.subscription(self.lockstep_node, T.STEP_COMMAND, self.on_step_command,
                       logger=self.get_logger())

    def on_step_command(self, msg) -> None:
        try:
            plan = T.msg_to_plan(msg)
        except ValueError as exc:
            self.get_logger().error(f"rejected StepCommand for step {msg.step_index}: {exc}")
            return
        if not (T.finite(plan.amplitude) and T.finite(plan.x_desired)):
            self.get_logger().error(f"rejected StepCommand for step {plan.step}: NaN values")
            return
        if msg.run_id != self.run_id:              # a new run (a reset): forget the old one
            self.run_id = msg.run_id
            self.plans.clear()
            self.outputs.clear()
            self.failed = False
            if self.predictor is not None:
                self.predictor.restart()
        # Keyed by step, with the stamp of the impact that starts it (= the stamp of the
        # step's first tick).
        self.plans[plan.step] = (T.stamp_ns(msg.header.stamp), plan)
        self.outputs.pop(plan.step, None)
        for old in [k for k in self.plans if k < plan.step - 2]:
            self.plans.pop(old)
            self.outputs.pop(old, None)
        if self.pending is not None and self.pending.run_id == self.run_id and \
                self.pending.step_index == plan.step and \
                T.stamp_ns(self.pending.header.stamp) == self.plans[plan.step][0]:
            pending, self.pending = self.pending, None
            self.answer(pending, timed=False)

    def wait_loop(self) -> WaitLoop:
        if self.p.artificial_delay or self.p.artificial_jitter:
            self.loop = WaitLoop(self.lockstep_node, self, self.next_due, self.publish_due,
                                 cold_period=COLD_PERIOD)
        else:
            self.loop = WaitLoop(self.lockstep_node, self, cold_period=COLD_PERIOD)
        return self.loop

    def close(self) -> None:
        """A stop writes the split of the ticks answered so far (``stats_file``)."""
        if self.p.stats_file and self.timing.tick.n:
            error = write_json(self.p.stats_file, {"ticks": self.timing.tick.n,
                                                   **self.timing.medians(),
                                                   "major_page_faults": self.timing.faults(),
                                                   "event_thread_wakeups_per_tick":
                                                       self.timing.event_wakeups(),
                                                   **gc_pauses().stats()})
            if error:
                self.get_logger().error(error)

    def next_due(self) -> float:
        return self.held[0][0] if self.held else time.monotonic() + 1.0

    def publish_due(self) -> None:
        now = time.monotonic()
        while self.held and self.held[0][0] <= now:
            self.pub.publish(self.held.popleft()[1])

    def on_state(self, msg) -> None:
        self.answer(msg, timed=self.loop is not None)

    def answer(self, msg, timed: bool) -> None:
        """Answer the state ``msg``; ``timed``: it has just been taken by the loop, and its
        answer's parts are timed from the loop's wake-up."""
        if timed:
            self.timing.start(self.loop.woke)
            self.timing.lap("wait_take")
        x = self.sensor.measure(T.state_vector(msg))
        if not T.finite(x):
            self.get_logger().error(f"rejected HybridState at step {msg.step_index}: NaN state")
            return
        if timed:
            self.timing.lap("convert")
        if msg.run_id != self.run_id:
            self.pending = msg              # answered once this run's StepCommand arrives
            return
        if self.failed:
            return
        step = int(msg.step_index)
        rebuild = msg.step_start or msg.impact_settled      # eq. (12): h_e from this state
        out = self.outputs.get(step) if not rebuild else None
        if out is None:
            stamp, plan = self.plans.get(step, (None, None))
            if plan is None or (msg.step_start and stamp != T.stamp_ns(msg.header.stamp)):
                self.pending = msg          # answered once this step's StepCommand arrives
                return
            if not rebuild:
                self.get_logger().warning(f"step {step}: first tick missed; the output starts "
                                          f"from the current state")
            try:
                out = self.outputs[step] = plan.output(x)
            except (ArithmeticError, ValueError) as exc:
                self.fault(msg, f"step {step}: the step's output cannot be built from its "
                                f"StepCommand and x+ ({type(exc).__name__}: {exc})")
                return
        try:
            # A step's output is kept only while its plan is (they are dropped together);
            # the plan's builder gives the output the predictor anticipates past the impact.
            u = self.controller.torque(out, x) if self.predictor is None else \
                self.predictor.command(self.controller, out, self.plans[step][1].output, x,
                                       step, int(msg.stance_leg), self.predict_settings)
        except (np.linalg.LinAlgError, ArithmeticError, ValueError) as exc:
            self.fault(msg, f"step {step}: no torque can be computed: {exc}")
            return
        if not T.finite(u):
            self.fault(msg, f"step {step}: the control law gave a non-finite torque")
            return
        cmd = self.cmd                      # one message, refilled: it is sent at publish
        cmd.step_index, cmd.effort, cmd.run_id = step, u, msg.run_id
        cmd.header.stamp = msg.header.stamp
        if self.p.artificial_delay or self.p.artificial_jitter:
            due = time.monotonic() + self.p.artificial_delay + \
                self.p.artificial_jitter * self.delay_rng.random()
            self.held.append((max(due, self.held[-1][0]) if self.held else due,
                              copy.deepcopy(cmd)))
            return
        if timed:
            self.timing.lap("control")
        self.pub.publish(cmd)
        if timed:
            self.timing.lap("publish")
            self.timing.done()

    def fault(self, state, reason: str) -> None:
        self.failed = True
        self.get_logger().error(reason)
        f = Fault(run_id=state.run_id, node=T.CONTROLLER_NODE, step_index=state.step_index,
                  reason=reason)
        f.header.stamp = state.header.stamp
        self.pub_fault.publish(f)


def main(args=None) -> None:
    run_node(ControllerNode, "controller_node", args)


if __name__ == "__main__":
    main()
