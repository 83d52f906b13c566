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

from biped_core.model import NQ, NU, NX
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
QOS_SENSOR = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,      # 1 s at 100 Hz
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

ALL_TOPICS = (CLOCK, JOINT_STATES, STATE, TORQUE, IMPACT, STEP_COMMAND, GAIT_STATUS, SIM_STATUS,
              FAULT, MARKERS)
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


def finite(values) -> bool:
    """Every value a finite number (a message's array or a numpy vector)."""
    return bool(np.isfinite(np.asarray(values, dtype=float)).all())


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
