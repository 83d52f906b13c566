"""The topics of the system, their types and QoS, and message conversions.

One table, used by every node, the recorder and the replay, so that publishers,
subscribers and the log agree. Conversions between messages and the core's types live
here too; no formula does.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Time
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from biped_core.model import NQ, NU, NX, theta
from biped_core.modes import Phase, StepMode
from biped_core.supervisor import StepPlan

# Deep enough that a recorder lagging by a second of 1 kHz ticks loses nothing.
QOS_RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
# The lockstep pair. Transient-local: DDS can match a writer with a reader some time after
# the ROS graph lists the reader, and a volatile writer never sends what it wrote before the
# match; a first tick lost that way stalls the lockstep (and leaves it out of the log).
# Depth 2000: two seconds of 1 kHz ticks that a lagging recorder can still receive (a
# reliable writer drops from its history what is older, acknowledged or not).
QOS_LOCKSTEP = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
QOS_LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
QOS_CLOCK = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE)
# Markers: a viewer that joins late still gets the last impact's message, which holds every
# footprint of the run (the robot alone is sent some ten times between impacts).
QOS_MARKERS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
# /joint_states: 1000 messages are 10 000 ticks at the simulator's default joint_state_every
# (10), some 3 s of wall time at the fastest lockstep measured (a real-time factor of 3.4,
# 2026-12-24). At depth 100, 0.3 s there, a recorder that lagged lost 6 of them in one bench
# run that day.
QOS_SENSOR = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)


@dataclass(frozen=True)
class Topic:
    name: str
    type_name: str          # "pkg/msg/Type"
    qos: QoSProfile
    stamp_in_sequence: bool = False     # the stamp is that of the first element (an array)
    # One publisher per system: a gap in its DDS sequence numbers is a message the recorder
    # never received (a writer's history overflowed while the recorder lagged).
    sequenced: bool = False

    @property
    def msg_class(self):
        pkg, _, typ = self.type_name.split("/")
        module = __import__(f"{pkg}.msg", fromlist=[typ])
        return getattr(module, typ)


CLOCK = Topic("/clock", "rosgraph_msgs/msg/Clock", QOS_CLOCK)
JOINT_STATES = Topic("/joint_states", "sensor_msgs/msg/JointState", QOS_SENSOR,
                     sequenced=True)
STATE = Topic("/biped/state", "biped_interfaces/msg/HybridState", QOS_LOCKSTEP,
              sequenced=True)
TORQUE = Topic("/biped/torque_command", "biped_interfaces/msg/TorqueCommand",
               QOS_LOCKSTEP, sequenced=True)
IMPACT = Topic("/biped/impact", "biped_interfaces/msg/ImpactEvent", QOS_LATCHED)
STEP_COMMAND = Topic("/biped/step_command", "biped_interfaces/msg/StepCommand", QOS_LATCHED)
GAIT_STATUS = Topic("/biped/gait_status", "biped_interfaces/msg/GaitStatus", QOS_LATCHED)
SIM_STATUS = Topic("/biped/status", "biped_interfaces/msg/SimStatus", QOS_LATCHED)
FAULT = Topic("/biped/fault", "biped_interfaces/msg/Fault", QOS_LATCHED)
MARKERS = Topic("/biped/markers", "visualization_msgs/msg/MarkerArray", QOS_MARKERS,
                stamp_in_sequence=True)
PLANT = Topic("/biped/plant", "biped_interfaces/msg/PlantInfo", QOS_LATCHED)

ALL_TOPICS = (CLOCK, JOINT_STATES, STATE, TORQUE, IMPACT, STEP_COMMAND, GAIT_STATUS, SIM_STATUS,
              FAULT, MARKERS, PLANT)
BY_NAME = {t.name: t for t in ALL_TOPICS}

SIM_NODE = "biped_sim_node"
CONTROLLER_NODE = "controller_node"
MANAGER_NODE = "gait_manager_node"
RECORDER_NODE = "biped_recorder"

MODE_TO_MSG = {StepMode.EVENT: 0, StepMode.TRANSITION: 1, StepMode.NOMINAL: 2}
MSG_TO_MODE = {v: k for k, v in MODE_TO_MSG.items()}
PHASE_TO_MSG = {Phase.WALKING: 0, Phase.WAITING: 1, Phase.CONVERGING: 2}


def publisher(node, topic: Topic, lean: bool = False):
    """A publisher of ``topic`` with its QoS. ``lean``: without rclpy's default QoS-event
    handlers, which the executor would otherwise poll on every wake-up (for the 1 kHz
    lockstep topics, where that overhead is a large part of a tick)."""
    kw = {"event_callbacks": PublisherEventCallbacks(use_default_callbacks=False)} if lean else {}
    return node.create_publisher(topic.msg_class, topic.name, topic.qos, **kw)


def subscription(node, topic: Topic, callback, lean: bool = False, logger=None):
    """A subscription to ``topic`` with its QoS (``lean`` as for ``publisher``). A message
    whose callback raises is logged and dropped (``nodeutil.guarded``)."""
    from biped_bringup.nodeutil import guarded
    kw = {"event_callbacks": SubscriptionEventCallbacks(use_default_callbacks=False)} \
        if lean else {}
    cb = guarded(callback, topic.name, logger or node.get_logger())
    return node.create_subscription(topic.msg_class, topic.name, cb, topic.qos, **kw)


def service(node, srv_type, name: str, callback):
    """A service whose every request gets an answer (``nodeutil.answering``)."""
    from biped_bringup.nodeutil import answering
    return node.create_service(srv_type, name, answering(callback, name, node.get_logger()))


def to_stamp(t: float) -> Time:
    """Simulation time [s] as a ROS Time (nanoseconds rounded)."""
    ns = int(round(t * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def stamp_ns(stamp: Time) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def state_vector(msg) -> np.ndarray:
    """[q, dq] of a HybridState (16 floats)."""
    return np.concatenate([np.asarray(msg.q, dtype=float), np.asarray(msg.dq, dtype=float)])


def vector(values) -> np.ndarray:
    """A message's float array as a numpy vector."""
    return np.asarray(values, dtype=float)


def finite(values) -> bool:
    """Every value a finite number (a message's array or a numpy vector)."""
    return bool(np.isfinite(vector(values)).all())


def shared_domain(what: str) -> str:
    """Why a run ends FOREIGN_TRAFFIC: ``what`` was seen on this run's domain."""
    return (f"{what} on this ROS domain: two systems share it; give each its own "
            f"ROS_DOMAIN_ID")


# ---- the simulator's messages ----------------------------------------------------------------
def fill_state(msg, plant, run_id: int) -> None:
    """A HybridState of the plant's current tick (one message, refilled: rclpy sends it at
    publish)."""
    msg.header.stamp = to_stamp(plant.time)
    msg.run_id = run_id
    msg.step_index = plant.step
    msg.stance_leg = plant.stance
    msg.step_start = plant.step_time == 0.0
    msg.impact_settled = plant.impact_settled()
    msg.q = plant.x[:NQ]
    msg.dq = plant.x[NQ:]
    msg.theta = theta(plant.x[:NQ])


def impact_msg(step: int, run_id: int, plant, x_minus, impact, record, limits,
               reset_gait: str = "", deadline_misses: int = 0):
    """The ImpactEvent of the step ``step`` that ended at ``x_minus`` (step 0: a reset),
    with the physical margins of its ``record`` (None at a reset)."""
    from biped_interfaces.msg import ImpactEvent
    msg = ImpactEvent(step_index=step, run_id=run_id, reset_gait=reset_gait)
    msg.header.stamp = to_stamp(plant.time)
    msg.stance_leg_before = 1 - plant.stance if step else plant.stance
    msg.stance_leg_after = plant.stance
    msg.pre_impact_state = np.asarray(x_minus, dtype=float)
    msg.post_impact_state = impact.x_plus
    msg.step_length = impact.step_length
    msg.step_width = impact.step_width
    msg.impulse = impact.impulse
    msg.kinetic_energy_ratio = impact.kinetic_energy_ratio
    msg.liftoff_velocity = impact.liftoff_velocity
    nan = float("nan")
    msg.stance_slip = msg.stance_yaw = msg.impact_duration = msg.start_liftoff_velocity = nan
    if record is not None:
        msg.step_duration = record.duration
        msg.peak_torque = record.peak_torque
        msg.min_normal_force = record.min_normal_force
        msg.max_friction_ratio = record.max_friction_ratio
        msg.min_swing_height = record.min_swing_height
        msg.min_theta_dot = record.min_theta_dot
        msg.violations = [m.message(step) for m in record.violations(limits)]
        msg.saturated_ticks = int(record.saturated_ticks)
        msg.deadline_misses = int(deadline_misses)
        info = record.info
        for key in ("stance_slip", "stance_yaw", "impact_duration"):
            setattr(msg, key, float(info.get(key) if info.get(key) is not None else nan))
        msg.start_liftoff_velocity = float(info.get("liftoff_velocity", nan))
        msg.settled_state = [float(v) for v in info.get("settled_state") or []]
    return msg


def status_msg(code: int, reason: str, run_id: int, step: int, t: float, ended: bool,
               deadline_misses: int = 0):
    from biped_interfaces.msg import SimStatus
    msg = SimStatus(status=code, reason=reason, run_id=run_id, ended=ended, step_index=step,
                    deadline_misses=int(deadline_misses))
    msg.header.stamp = to_stamp(t)
    return msg


def joint_state_msg(plant, u, stamp):
    """/joint_states of the plant's state: the physical joints (the stance foot's too)."""
    from sensor_msgs.msg import JointState

    from biped_core.model import PHYSICAL_JOINTS, physical_joints
    js = JointState(name=list(PHYSICAL_JOINTS))
    js.header.stamp = stamp
    pos, vel, eff = physical_joints(plant.x[:NQ], plant.x[NQ:], u, plant.stance)
    js.position, js.velocity, js.effort = pos.tolist(), vel.tolist(), eff.tolist()
    return js


def plant_info_msg(params, spec, run_id: int, t: float, lockstep: bool):
    """The PlantInfo of a run: the engine and the plant's values beside the design model's."""
    from biped_interfaces.msg import PlantInfo
    d = spec.describe(params)
    msg = PlantInfo(run_id=run_id, engine=d["engine"], names=list(d["parameters"]),
                    plant_values=[v["plant"] for v in d["parameters"].values()],
                    design_values=[v["design"] for v in d["parameters"].values()],
                    torque_delay_ticks=d["torque_delay_ticks"], saturate=d["saturate"],
                    lockstep=bool(lockstep), plant_params=d.get("plant_params") or "")
    msg.header.stamp = to_stamp(t)
    return msg


def gait_status_dict(g) -> dict:
    """A GaitStatus as plain data (``biped-ros status``)."""
    phases = {v: k for k, v in PHASE_TO_MSG.items()}
    return {"next_step": g.step_index, "current_gait": g.current_gait,
            "target_gait": g.target_gait, "phase": phases.get(g.phase), "plan": list(g.plan),
            "gain_policy": g.gain_policy, "gain_index": g.gain_index,
            "error_norm": g.error_norm, "step_change": g.step_change, "converged": g.converged}


def sim_status_dict(s, names: dict[int, str]) -> dict:
    """A SimStatus as plain data; ``step`` is the step under way (or the last that ended)."""
    return {"status": names.get(s.status), "reason": s.reason, "run_id": s.run_id,
            "step": s.step_index, "ended": s.ended, "deadline_misses": s.deadline_misses,
            "time": stamp_ns(s.header.stamp) * 1e-9}


def plan_to_msg(plan: StepPlan, msg) -> None:
    """Fill a StepCommand from a core StepPlan."""
    msg.step_index = int(plan.step)
    msg.gait = plan.gait
    msg.mode = MODE_TO_MSG[plan.mode]
    msg.gain_index = int(plan.gain_index)
    amp = np.asarray(plan.amplitude, dtype=float)
    msg.beta = amp if plan.mode == StepMode.EVENT else np.zeros(NU)
    msg.xi = amp if plan.mode == StepMode.TRANSITION else np.zeros(NU)
    msg.desired_final_state = np.asarray(plan.x_desired, dtype=float)
    msg.has_h_start = plan.h_start is not None
    msg.h_start = (np.asarray(plan.h_start, dtype=float) if plan.h_start is not None
                   else np.zeros(NX))
    msg.error_norm = float(plan.error_norm)


def msg_to_plan(msg) -> StepPlan:
    """The core StepPlan a StepCommand carries."""
    mode = MSG_TO_MODE.get(int(msg.mode))
    if mode is None:
        raise ValueError(f"unknown StepCommand mode {msg.mode}")
    amp = np.asarray(msg.xi if mode == StepMode.TRANSITION else msg.beta, dtype=float)
    start = np.asarray(msg.h_start, dtype=float) if msg.has_h_start else None
    return StepPlan(step=int(msg.step_index), gait=msg.gait, mode=mode,
                    gain_index=int(msg.gain_index), amplitude=amp,
                    x_desired=np.asarray(msg.desired_final_state, dtype=float),
                    h_start=start, error_norm=float(msg.error_norm))


__all__ = ["ALL_TOPICS", "BY_NAME", "NQ", "NU", "NX"]
