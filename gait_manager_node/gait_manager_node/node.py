"""gait_manager_node: the gait library, Algorithm 1 at every impact, transition sequencing.

At each ImpactEvent (x^-_k) it asks the core's GaitSupervisor for the plan of step k + 1
(event-based beta from the gain policy, or a transition step) and publishes it as a
StepCommand, then a GaitStatus. Requests come through ~/transition_to_gait,
~/set_gain_policy and ~/list_gaits; a rejected request changes nothing. Every message is
checked before it changes anything: impacts of another run, out of order or not finite
are dropped with a warning, and a plan that cannot be made is published as a Fault.

The manager never reads the plant's parameters. It is told whose orbits and gains to walk
with (``orbit``: the design model's, or those the library holds of an engine's own step
map), how to judge convergence (``convergence``: to the library's reference, or by the
step-to-step change where the plant walks an orbit of its own), and, on its sensor path,
the measurement noise of the x^- it plans from.
"""
from __future__ import annotations

from biped_core.processes import not_sourced

try:
    from rclpy.node import Node

    from biped_bringup import topics as T
    from biped_bringup.nodeutil import declare, run_node
    from biped_core.errors import BipedError
    from biped_core.library import load_library
    from biped_core.modes import Convergence, SimMode, choice
    from biped_core.params import load_params
    from biped_core.scheduler import check_policy
    from biped_core.sensing import NoiseSpec
    from biped_core.supervisor import GaitSupervisor
    from biped_interfaces.msg import Fault, GaitStatus, StepCommand
    from biped_interfaces.srv import ListGaits, SetGainPolicy, TransitionToGait
except ImportError as exc:                           # pragma: no cover - a user's set-up error
    not_sourced("gait_manager_node", exc)


PARAMETERS = (
    ("params_file", "", "robot parameter file ('' = shipped robot.yaml)"),
    ("library_file", "", "gait library ('' = shipped library)"),
    ("gain_policy", "adaptive", "adaptive, K1..K4 or none"),
    ("control_rate", 0.0, "the simulator's tick rate [Hz] (0: the parameter file's); selects "
                          "the sampled-loop fixed points"),
    ("hop_tolerance", 0.0, "the convergence at which a transition step may start (0: the "
                           "convergence tolerance)"),
    ("orbit", "rigid", "whose orbits and gains: rigid (the design model's) or an engine's "
                       "own from the library (mujoco)"),
    ("convergence", "reference", "reference: to the library's orbit; step-to-step: the "
                                 "step-to-step change, where the plant has an orbit of its own"),
    ("noise_angle", 0.0, "sigma of the measurement noise on q1..q8 of x^- [rad]"),
    ("noise_rate", 0.0, "sigma of the measurement noise on dq1..dq8 of x^- [rad/s]"),
    ("noise_seed", 0, "seed of the measurement noise"),
    ("settle", False, "judge convergence by the step-to-step change to the settle tolerance "
                      "(feedback.settle_tol), as under noise: a plant whose ticks are not "
                      "deterministic (a free-running simulator)"),
)


class GaitManagerNode(Node):
    def __init__(self):
        super().__init__(T.MANAGER_NODE)
        p = self.p = declare(self, PARAMETERS)
        self.policy, self.hop_tolerance = p.gain_policy, p.hop_tolerance
        self.params = load_params(p.params_file or None)
        rate = p.control_rate or self.params.control.control_rate
        self.convergence = choice(Convergence, p.convergence, "convergence")
        noise = NoiseSpec(float(p.noise_angle), float(p.noise_rate), int(p.noise_seed))
        self.sensor, self.noisy = noise.sensor(1), noise.active or bool(p.settle)
        library = load_library(p.library_file or None)
        self.references = library.references(SimMode.SAMPLED, rate, p.orbit)
        self.library = library.for_engine(p.orbit, rate)
        for gait in self.library.gaits.values():
            check_policy(self.policy, list(gait.gains))
        self.supervisor: GaitSupervisor | None = None
        self.run_id: int | None = None
        self.last_step = -1
        self.pub_cmd = T.publisher(self, T.STEP_COMMAND)
        self.pub_status = T.publisher(self, T.GAIT_STATUS)
        self.pub_fault = T.publisher(self, T.FAULT)
        T.subscription(self, T.IMPACT, self.on_impact)
        T.service(self, TransitionToGait, "~/transition_to_gait", self.on_transition)
        T.service(self, ListGaits, "~/list_gaits", self.on_list)
        T.service(self, SetGainPolicy, "~/set_gain_policy", self.on_policy)

    def new_supervisor(self, gait: str) -> GaitSupervisor:
        return GaitSupervisor.from_params(self.params, self.library, gait, self.policy,
                                          self.references, self.hop_tolerance or None,
                                          self.convergence, self.noisy)

    def on_impact(self, msg) -> None:
        step = int(msg.step_index)
        if not (T.finite(msg.pre_impact_state) and T.finite(msg.post_impact_state)):
            self.get_logger().warning(f"dropped an impact of step {step}: NaN values")
            return
        if step == 0:                                    # a reset: a new run begins
            if msg.run_id == self.run_id:
                return                                   # a repeat (transient local)
            try:
                supervisor = self.new_supervisor(msg.reset_gait)
            except BipedError as exc:
                self.fault(msg, f"cannot plan for gait {msg.reset_gait!r}: {exc}")
                return
            self.supervisor, self.run_id, self.last_step = supervisor, msg.run_id, 0
        elif self.supervisor is None or msg.run_id != self.run_id:
            self.get_logger().warning(f"dropped an impact of step {step} of run {msg.run_id}: "
                                      f"not the run under way ({self.run_id})")
            return
        elif step <= self.last_step:
            return                                       # a repeat (transient local)
        elif step != self.last_step + 1:
            self.get_logger().warning(f"impact of step {step} out of order "
                                      f"(expected {self.last_step + 1})")
            return
        self.supervisor.next_step = step + 1
        self.last_step = step
        try:
            plan = self.supervisor.plan_step(self.sensor.measure(
                T.vector(msg.pre_impact_state)))
        except BipedError as exc:
            self.fault(msg, f"step {step + 1}: no plan: {exc}")
            return
        cmd = StepCommand(run_id=msg.run_id)
        T.plan_to_msg(plan, cmd)
        cmd.header.stamp = msg.header.stamp
        self.pub_cmd.publish(cmd)
        self.publish_status(msg.header.stamp)

    def fault(self, impact, reason: str) -> None:
        self.get_logger().error(reason)
        f = Fault(run_id=impact.run_id, node=T.MANAGER_NODE, step_index=impact.step_index,
                  reason=reason)
        f.header.stamp = impact.header.stamp
        self.pub_fault.publish(f)

    def publish_status(self, stamp=None) -> None:
        if self.supervisor is None:
            return
        s = self.supervisor.status()
        msg = GaitStatus(run_id=self.run_id, step_index=self.supervisor.next_step,
                         current_gait=s["gait"], target_gait=s["target"],
                         phase=T.PHASE_TO_MSG[s["phase"]], plan=s["hops"],
                         gain_policy=s["policy"], gain_index=s["gain_index"],
                         step_mode=T.MODE_TO_MSG[s["mode"]], error_norm=s["error_norm"],
                         step_change=s["step_change"], converged=s["converged"])
        if stamp is not None:
            msg.header.stamp = stamp
        self.pub_status.publish(msg)

    def on_transition(self, req, resp):
        if self.supervisor is None:
            resp.accepted, resp.message = False, "no walk under way (the simulator has not started)"
            return resp
        r = self.supervisor.request_transition(req.target_gait, req.use_transition_controller,
                                               req.baseline or "direct")
        resp.accepted, resp.message = r.accepted, r.message
        if r.accepted:
            resp.first_step = max(r.first_step, 0)
            resp.plan = r.path
            resp.xi = [float(v) for xi in r.xi for v in xi]
            self.get_logger().info(f"transition to {req.target_gait} accepted: path {r.path}")
            self.publish_status()
        else:
            self.get_logger().warning(f"transition to {req.target_gait!r} rejected: {r.message}")
        return resp

    def on_list(self, _req, resp):
        gaits = list(self.library.gaits.values())
        resp.names = [g.name for g in gaits]
        resp.sources = [g.source for g in gaits]
        resp.step_lengths = [g.step_length for g in gaits]
        resp.speeds = [g.speed for g in gaits]
        resp.step_durations = [g.step_duration for g in gaits]
        resp.transitions = [f"{a}->{b}" for (a, b), tr in self.library.transitions.items()
                            if tr.feasible]
        resp.current_gait = self.supervisor.gait if self.supervisor else ""
        return resp

    def on_policy(self, req, resp):
        try:
            for gait in self.library.gaits.values():
                check_policy(req.policy, list(gait.gains))
            if self.supervisor is not None:
                self.supervisor.set_policy(req.policy)
        except BipedError as exc:
            resp.accepted, resp.message = False, str(exc)
            return resp
        self.policy = req.policy
        resp.accepted, resp.message = True, f"gain policy {req.policy} from the next step"
        self.publish_status()
        return resp


def main(args=None) -> None:
    run_node(GaitManagerNode, "gait_manager_node", args)


if __name__ == "__main__":
    main()
