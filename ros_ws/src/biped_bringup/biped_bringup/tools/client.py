"""A ROS client of a running system: its services, its statuses, and a scenario made of its
service calls (``run_scenario``)."""
from __future__ import annotations

import json
import os
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import rclpy
from rclpy.node import Node
from std_srvs.srv import Trigger

from biped_bringup import topics as T
from biped_bringup.nodeutil import check_stop
from biped_bringup.tools.scenario import Scenario
from biped_bringup.tools.system import STATUS_NAMES, System
from biped_core.errors import BipedError
from biped_interfaces.msg import SimStatus
from biped_interfaces.srv import (
    ApplyPush,
    ListGaits,
    ResetSimulation,
    SetGainPolicy,
    TransitionToGait,
)

HISTORY = 500           # the latest statuses and impacts a client keeps
ANSWER_WAIT = 1.0       # [s] how long wait_ready waits for an answer before it asks again


class Client(Node):
    """Service clients and status subscriptions of a running system."""

    def __init__(self, name: str = "biped_client"):
        super().__init__(name)
        sim, mgr = f"/{T.SIM_NODE}", f"/{T.MANAGER_NODE}"
        self.clients_ = {
            "reset": self.create_client(ResetSimulation, f"{sim}/reset"),
            "push": self.create_client(ApplyPush, f"{sim}/push"),
            "resume": self.create_client(Trigger, f"{sim}/resume"),
            "transition_to_gait": self.create_client(TransitionToGait, f"{mgr}/transition_to_gait"),
            "list_gaits": self.create_client(ListGaits, f"{mgr}/list_gaits"),
            "set_gain_policy": self.create_client(SetGainPolicy, f"{mgr}/set_gain_policy"),
        }
        self.sim_status = None
        self.gait_status = None
        self.received = 0                   # status messages of either kind
        self.impacts: deque = deque(maxlen=HISTORY)
        self.status_history: deque = deque(maxlen=HISTORY)
        self.violations: deque = deque(maxlen=HISTORY)
        self.faults: deque = deque(maxlen=HISTORY)
        self.create_subscription(T.SIM_STATUS.msg_class, T.SIM_STATUS.name, self._on_sim,
                                 T.SIM_STATUS.qos)
        self.create_subscription(T.GAIT_STATUS.msg_class, T.GAIT_STATUS.name, self._on_gait,
                                 T.GAIT_STATUS.qos)
        self.create_subscription(T.IMPACT.msg_class, T.IMPACT.name,
                                 lambda m: self.impacts.append(m), T.IMPACT.qos)
        self.create_subscription(T.FAULT.msg_class, T.FAULT.name,
                                 lambda m: self.faults.append(m), T.FAULT.qos)

    def _on_sim(self, msg) -> None:
        self.sim_status = msg
        self.received += 1
        self.status_history.append(msg)
        if msg.status == SimStatus.CONSTRAINT_VIOLATED:
            self.violations.append(msg)

    def spin(self, timeout: float) -> None:
        """Serve this node's callbacks for up to ``timeout``; KeyboardInterrupt after a stop
        signal (SIGINT, SIGTERM, SIGHUP)."""
        check_stop()
        rclpy.spin_once(self, timeout_sec=timeout)
        check_stop()

    def run_status(self, run_id: int):
        """The latest SimStatus of run ``run_id`` (None before its first)."""
        return next((m for m in reversed(self.status_history) if m.run_id == run_id), None)

    def _on_gait(self, msg) -> None:
        self.gait_status = msg
        self.received += 1

    def _request(self, name: str, request, timeout: float):
        """Send ``request`` to the service ``name`` and serve callbacks until it is answered
        or ``timeout`` passes: its future (withdrawn if unanswered)."""
        client = self.clients_[name]
        future = client.call_async(request)
        deadline = time.monotonic() + timeout
        while not future.done() and time.monotonic() < deadline:
            self.spin(0.05)
        if not future.done():
            client.remove_pending_request(future)
        return future

    def call(self, name: str, request, timeout: float = 10.0):
        client = self.clients_[name]
        if not client.wait_for_service(timeout_sec=timeout):
            raise BipedError(f"service {client.srv_name} is not available (is the system "
                             f"running on ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}?)")
        future = self._request(name, request, timeout)
        if not future.done():
            raise BipedError(f"service {client.srv_name} did not answer within {timeout:g} s")
        return future.result()

    def wait_ready(self, system: System | None, timeout: float = 60.0) -> None:
        """Until every service is matched, every node has subscribed to its inputs, and a
        request has been answered (``service_is_ready`` sees the server's request reader;
        a response sent before the server has matched this client's response reader is
        lost, and a first call then waited in vain: list_gaits, once, under load)."""
        need = {T.STATE.name: 1 + bool(system and system.record),
                T.IMPACT.name: 1 + bool(system and system.record),
                T.STEP_COMMAND.name: 1, T.TORQUE.name: 1}
        deadline = time.monotonic() + timeout
        while True:
            missing = [c.srv_name for c in self.clients_.values() if not c.service_is_ready()]
            missing += [f"subscribers of {t}" for t, n in need.items()
                        if self.count_subscribers(t) < n]
            if not missing:
                # list_gaits changes nothing: asked again until it answers
                if self._request("list_gaits", ListGaits.Request(), ANSWER_WAIT).done():
                    if system is not None:
                        system.note_segments()
                    return
                missing = [f"an answer of {self.clients_['list_gaits'].srv_name}"]
            if system is not None and system.dead():
                name, code = next(iter(system.dead().items()))
                raise BipedError(system.death(name, code, " while starting"))
            if time.monotonic() > deadline:
                raise BipedError(f"the system did not come up within {timeout:g} s; missing: "
                                 f"{', '.join(missing)}")
            self.spin(0.1)


@dataclass
class Remote:
    """Nodes started elsewhere (the compose file's containers, ``ros2 run``): a scenario sees
    them only through their topics, and the log is their recorder's."""
    out_dir: Path
    record: bool = True

    def dead(self) -> dict[str, int]:
        return {}

    def note_segments(self) -> None:
        """Their shared memory is their own host's to clean (``System.note_segments``)."""


def make_request(call: str, args: dict):
    if call == "transition_to_gait":
        return TransitionToGait.Request(
            target_gait=args["target"],
            use_transition_controller=args.get("use_transition_controller", True),
            baseline=args.get("baseline", "direct"))
    if call == "set_gain_policy":
        return SetGainPolicy.Request(policy=args["policy"])
    if call == "push":
        return ApplyPush.Request(impulse=[float(v) for v in args["impulse"]])
    raise BipedError(f"unknown call {call!r}")


def response_dict(resp) -> dict:
    return {k: (list(v) if hasattr(v, "__len__") and not isinstance(v, str) else v)
            for k, v in ((s, getattr(resp, s)) for s in resp.get_fields_and_field_types())}


def run_scenario(client: Client, system: System, scenario: Scenario,
                 timeout_per_step: float = 30.0, say=print) -> dict:
    """Reset onto the scenario's gait, make its calls after their steps, until it ends."""
    resp = client.call("reset", ResetSimulation.Request(
        gait=scenario.gait, velocity_perturbation=list(scenario.perturbation), state=[]),
        timeout=30.0)
    if not resp.success:
        raise BipedError(f"reset refused: {resp.message}")
    run = resp.run_id
    calls_done = []
    pending = {k: [c for c in scenario.calls if c.after_step == k] for k in scenario.breakpoints}
    t0 = time.monotonic()
    last_step = 0
    deadline = time.monotonic() + timeout_per_step
    while True:
        client.spin(0.05)
        st = client.run_status(run)
        mine = [m for m in list(client.impacts)[-3:] if m.run_id == run]
        if mine and mine[-1].step_index != last_step:
            last_step = mine[-1].step_index
            deadline = time.monotonic() + timeout_per_step
        if st is not None and st.status == SimStatus.PAUSED and st.step_index in pending:
            for c in pending.pop(st.step_index):
                r = client.call(c.call, make_request(c.call, c.args))
                calls_done.append({"after_step": c.after_step, "call": c.call, "args": c.args,
                                   "response": response_dict(r)})
                ok = getattr(r, "accepted", getattr(r, "success", False))
                calls_done[-1]["as_expected"] = ok == (c.expect == "accepted")
                say(f"after step {c.after_step}: {c.call} {c.args} -> "
                    f"{'accepted' if ok else 'REJECTED'}: {r.message}"
                    + ("" if calls_done[-1]["as_expected"] else
                       f" (the scenario expects it {c.expect})"))
            client.call("resume", Trigger.Request())
            deadline = time.monotonic() + timeout_per_step
        if st is not None and st.ended:
            break
        if system.dead():
            name, code = next(iter(system.dead().items()))
            raise BipedError(system.death(name, code, " during the run"))
        if time.monotonic() > deadline:
            raise BipedError(f"no progress for {timeout_per_step:g} s after step {last_step}")
    wall = time.monotonic() - t0
    end = st
    violations = [m.reason for m in client.violations if m.run_id == run]
    result = {"status": STATUS_NAMES.get(end.status, str(end.status)), "reason": end.reason,
              "run_id": run, "steps": int(end.step_index), "wall_seconds": wall,
              "sim_seconds": T.stamp_ns(end.header.stamp) * 1e-9, "calls": calls_done,
              "physically_valid": not violations, "violations": violations}
    (system.out_dir / "run.json").write_text(json.dumps(result, indent=2))
    return result
