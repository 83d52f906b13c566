"""Starting the system without the ROS command line: the three nodes and the recorder as
child processes on one ROS domain with localhost discovery, a client node that waits for
them, runs a scenario through their services, and stops them all cleanly.

Each node is started as ``ros2 run`` starts it: the executable ``lib/<package>/<name>`` of
its package's install prefix, found through the ament index. The children never outlive
the launcher: each asks the kernel for SIGTERM when its parent dies (PR_SET_PDEATHSIG),
however the launcher ends. A stop waits until each child handles stop signals (it does
from before its first import), so that stopping a system just started is clean too.
"""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import time
from collections import deque
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import rclpy
from ament_index_python.packages import (
    PackageNotFoundError,
    get_package_prefix,
    get_package_share_directory,
)
from rclpy.node import Node
from std_srvs.srv import Trigger

from biped_bringup import topics as T
from biped_bringup.nodeutil import STACK_FILE_ENV, STOP_DEADLINE, check_stop
from biped_bringup.scenario import Scenario
from biped_core.errors import BipedError
from biped_core.processes import await_handlers, die_with_parent
from biped_interfaces.msg import SimStatus
from biped_interfaces.srv import (
    ApplyPush,
    ListGaits,
    ResetSimulation,
    SetGainPolicy,
    TransitionToGait,
)

NODES = {  # name -> package (its lib/<package>/<name> and share/<package>/config/<name>.yaml)
    T.SIM_NODE: "biped_sim_node",
    T.CONTROLLER_NODE: "controller_node",
    T.MANAGER_NODE: "gait_manager_node",
    T.RECORDER_NODE: "biped_bringup",
}
HISTORY = 500           # the latest statuses and impacts a client keeps


def executable(package: str, name: str) -> Path:
    """``<prefix>/lib/<package>/<name>``, as ``ros2 run <package> <name>`` resolves it."""
    try:
        exe = Path(get_package_prefix(package)) / "lib" / package / name
    except PackageNotFoundError:
        raise BipedError(f"package {package!r} is not installed: the workspace is not built or "
                         f"not sourced (make setup; . tools/env.sh)") from None
    if not os.access(exe, os.X_OK):
        raise BipedError(f"no executable {exe}: rebuild the workspace (make setup)")
    return exe


STATUS_NAMES = {v: k for k, v in vars(SimStatus).items() if k.isupper() and isinstance(v, int)}


def ros_env(domain_id: int) -> dict:
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    # Publish from the calling thread: one thread hand-off less per message, about 75 us
    # less per lockstep round trip on this machine.
    env.setdefault("RMW_FASTRTPS_PUBLICATION_MODE", "SYNCHRONOUS")
    return env


def _param_args(values: dict) -> list[str]:
    out = []
    for k, v in values.items():
        if isinstance(v, bool):
            v = "true" if v else "false"
        elif isinstance(v, (list, tuple)):
            v = "[" + ", ".join(str(float(x)) if isinstance(x, float) else str(x) for x in v) + "]"
        out += ["-p", f"{k}:={v}"]
    return out


@dataclass
class System:
    """The child processes of one run."""

    out_dir: Path
    domain_id: int
    overrides: dict[str, dict] = field(default_factory=dict)
    record: bool = True
    procs: dict[str, subprocess.Popen] = field(default_factory=dict)
    killed: dict[str, float] = field(default_factory=dict)   # SIGKILLed at the stop, after [s]

    @property
    def log_path(self) -> Path:
        return self.out_dir / "run.mcap"

    def start(self) -> None:
        (self.out_dir / "logs").mkdir(parents=True, exist_ok=True)
        env = ros_env(self.domain_id)
        names = [n for n in NODES if self.record or n != T.RECORDER_NODE]
        for name in names:
            pkg = NODES[name]
            cfg = Path(get_package_share_directory(pkg)) / "config" / f"{name}.yaml"
            params = dict(self.overrides.get(name, {}))
            if name == T.RECORDER_NODE:
                params["output"] = str(self.log_path.resolve())
            cmd = [str(executable(pkg, name)), "--ros-args", "--params-file", str(cfg),
                   *_param_args(params)]
            env[STACK_FILE_ENV] = str(self.stack_path(name))
            with open(self.out_dir / "logs" / f"{name}.log", "wb") as log:
                # A session of its own: Ctrl-C in the terminal reaches the launcher only,
                # which then stops the children in order (the recorder last, so it sees
                # everything).
                self.procs[name] = subprocess.Popen(cmd, env=env, stdout=log,
                                                    stderr=subprocess.STDOUT,
                                                    start_new_session=True,
                                                    preexec_fn=partial(die_with_parent,
                                                                       os.getpid()))

    def dead(self) -> dict[str, int]:
        return {n: p.returncode for n, p in self.procs.items() if p.poll() is not None}

    def death(self, name: str, code: int, when: str = "") -> str:
        """One paragraph on a child that ended: how, and the end of its log."""
        how = f"exited with status {code}" if code >= 0 else \
            f"was killed by {signal.Signals(-code).name}"
        if code == -signal.SIGALRM:
            how += f" (its shutdown did not end within {STOP_DEADLINE} s{self.stuck_in(name)})"
        elif name in self.killed:
            how += (f" (the launcher's: it had not stopped {self.killed[name]:.0f} s after "
                    f"SIGINT{self.stuck_in(name)})")
        tail = self.log_tail(name)
        return f"{name} {how}{when} (log: {self.out_dir / 'logs' / (name + '.log')})" + \
            (f":\n{tail}" if tail.strip() else "")

    def stack_path(self, name: str) -> Path:
        return self.out_dir / "logs" / f"{name}.stack"

    def stuck_in(self, name: str) -> str:
        """', stuck in FUNCTION (FILE:LINE), stacks in PATH' from the stacks a node wrote
        before its deadline (nodeutil), or '' if it wrote none."""
        path = self.stack_path(name)
        try:
            text = path.read_text(errors="replace")
        except OSError:
            return ""
        lines = text.splitlines()
        start = next((i for i, ln in enumerate(lines) if ln.startswith("Current thread")), 0)
        for ln in lines[start:]:
            m = re.match(r'\s*File "(.+)", line (\d+) in (\S+)', ln)
            if m:
                return f", stuck in {m.group(3)} ({m.group(1)}:{m.group(2)}), stacks in {path}"
        return f", stacks in {path}" if text.strip() else ""

    def log_tail(self, name: str, lines: int = 15) -> str:
        try:
            text = (self.out_dir / "logs" / f"{name}.log").read_text(errors="replace")
        except OSError:
            return ""
        return "\n".join(text.splitlines()[-lines:])

    def stop(self, timeout: float = STOP_DEADLINE + 5.0) -> dict[str, int]:
        """SIGINT to each child in turn, the simulator first and the recorder last (so that
        it sees everything), each once the one before has exited: a node's DDS teardown
        then never races its peers' (those races hang a teardown now and then). SIGKILL
        whatever does not exit within ``timeout`` (longer than a node's own deadline, so
        that a node stuck in its shutdown normally ends itself, by SIGALRM). Returns the
        exit status of each child that did not stop cleanly (0)."""
        order = [n for n in self.procs if n != T.RECORDER_NODE] + \
            [n for n in self.procs if n == T.RECORDER_NODE]
        for n in order:
            p = self.procs[n]
            if p.poll() is not None:
                continue
            await_handlers([p.pid])
            p.send_signal(signal.SIGINT)
            start = time.monotonic()
            try:
                p.wait(timeout)
            except subprocess.TimeoutExpired:
                self.killed[n] = time.monotonic() - start
                p.kill()
                p.wait()
        return {n: p.returncode for n, p in self.procs.items() if p.returncode != 0}

    def __enter__(self) -> "System":
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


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

    def call(self, name: str, request, timeout: float = 10.0):
        client = self.clients_[name]
        if not client.wait_for_service(timeout_sec=timeout):
            raise BipedError(f"service {client.srv_name} is not available (is the system "
                             f"running on ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}?)")
        future = client.call_async(request)
        deadline = time.monotonic() + timeout
        while not future.done() and time.monotonic() < deadline:
            self.spin(0.05)
        if not future.done():
            raise BipedError(f"service {client.srv_name} did not answer within {timeout:g} s")
        return future.result()

    def wait_ready(self, system: System | None, timeout: float = 60.0) -> None:
        """Until every service answers and every node has subscribed to its inputs."""
        need = {T.STATE.name: 1 + bool(system and system.record),
                T.IMPACT.name: 1 + bool(system and system.record),
                T.STEP_COMMAND.name: 1, T.TORQUE.name: 1}
        deadline = time.monotonic() + timeout
        while True:
            missing = [c.srv_name for c in self.clients_.values() if not c.service_is_ready()]
            missing += [f"subscribers of {t}" for t, n in need.items()
                        if self.count_subscribers(t) < n]
            if not missing:
                return
            if system is not None and system.dead():
                name, code = next(iter(system.dead().items()))
                raise BipedError(system.death(name, code, " while starting"))
            if time.monotonic() > deadline:
                raise BipedError(f"the system did not come up within {timeout:g} s; missing: "
                                 f"{', '.join(missing)}")
            self.spin(0.1)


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
                say(f"after step {c.after_step}: {c.call} {c.args} -> "
                    f"{'accepted' if ok else 'REJECTED'}: {r.message}")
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
