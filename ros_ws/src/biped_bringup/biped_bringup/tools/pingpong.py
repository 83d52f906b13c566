"""The floor under a lockstep tick: a bare rclpy ping-pong between two processes.

One process publishes a HybridState and waits for the TorqueCommand that answers it; the
other answers each state at once, computing nothing. Both use the lockstep topics' QoS,
lean publishers and subscriptions on bare nodes, and the loop the simulator and the
controller run (``waitloop.WaitLoop``: one persistent wait set, messages taken directly, a
second node spun every 20 ms). The median round trip is what rclpy and the middleware cost
per tick on this machine; a lockstep tick cannot be cheaper.

    python -m biped_bringup.tools.pingpong echo        # the answering side
    python -m biped_bringup.tools.pingpong ping N      # N round trips: prints the median [us],
                                                       # the fraction over the period, the
                                                       # ping's median publish and wake-up to
                                                       # its answer's callback [us], and its
                                                       # middleware event thread's wake-ups
                                                       # per round trip (-1: not counted)
    python -m biped_bringup.tools.pingpong echo work   # the same with the loop's own work
    python -m biped_bringup.tools.pingpong ping N work # (``Walker``, ``Answerer``); the ping
                                                       # also prints its median period
                                                       # (publish to publish) [us] and the
                                                       # steps its plant ended by an impact
                                                       # and otherwise (a fall, a stall), and
                                                       # its plant's median step in the loop
                                                       # and in a loop without ROS [us]

With ``work`` each side computes what its node computes at a tick, with none of the
nodes' other code: the ping steps the simulator's plant under the torque it receives,
publishes the state and then records and checks the tick (``Walker``); the echo answers each
state with the controller's torque (``Answerer``). Its period is the least tick this
computation reaches over this middleware here (``ros_work_floor_us``): the computation
costs more than its own time there, most likely as it leaves the middleware's path through
each process colder (see the README's Performance section).
"""
from __future__ import annotations

import statistics
import sys
import time

import numpy as np
import rclpy

from biped_bringup import topics as T
from biped_bringup.nodeutil import init_rclpy
from biped_bringup.timing import thread_wakeups, wakeups_per_tick
from biped_bringup.waitloop import WaitLoop, lockstep_node

PING = "/biped_pingpong/state"
PONG = "/biped_pingpong/torque"
WARMUP = 200
WORK_GAIT = "gait1"     # the gait the work walks: the demo's destination


class Walker:
    """The simulator's work of a tick, as its node does it in lockstep: the rigid plant of
    robot.yaml, started at ``WORK_GAIT``'s sampled fixed point, ticked under the torque
    received; the state published (``fill_state``) before the tick's records and checks
    (``settle``). A step that ends otherwise than by an impact (a fall, a stall) restarts
    the walk; ``impacts`` and ``falls`` count the steps that ended each way."""

    def __init__(self):
        from biped_core.integrator import compile_kernels
        from biped_core.library import load_library
        from biped_core.modes import SimMode
        from biped_core.params import load_params
        from biped_core.plants import PlantSpec, make_plant
        from biped_core.records import IMPACT
        from biped_core.settings import StepSettings
        self.impact = IMPACT
        params, library = load_params(), load_library()
        rate = params.control.control_rate
        gait = library.gait(WORK_GAIT)
        self.plant = make_plant(params, PlantSpec.from_options(params, "rigid", None),
                                StepSettings.from_params(params, gait.step_duration,
                                                         mode=SimMode.SAMPLED,
                                                         control_rate=rate))
        compile_kernels()
        self.x0 = library.references(SimMode.SAMPLED, rate)[WORK_GAIT]
        self.plant.reset(self.x0)
        self.impacts = self.falls = 0

    def tick(self, effort) -> None:
        """The tick under ``effort`` (the answer's torque), up to its state's publication."""
        res = self.plant.tick(T.vector(effort), defer=True)
        if res.event == self.impact:
            self.impacts += 1
        elif res.event is not None:
            self.falls += 1
            self.plant.reset(self.x0)

    def fill(self, msg) -> None:
        T.fill_state(msg, self.plant, 0)

    def settle(self) -> None:
        self.plant.settle()


class Answerer:
    """The controller's work of a tick, as its node does it: the state converted and checked,
    the output of eq. (12) built at a step's first tick towards ``WORK_GAIT``'s x* (no
    correction: beta = 0), and the torque of eq. (11)."""

    def __init__(self):
        from biped_core.control import Controller, compile_kernels, event_output
        from biped_core.library import load_library
        from biped_core.model import NU, BipedModel
        from biped_core.params import load_params
        params = load_params()
        self.controller = Controller(BipedModel(params.robot), params.control)
        self.event_output = event_output
        compile_kernels()
        self.x_star = load_library().gait(WORK_GAIT).x_star
        self.beta = np.zeros(NU)
        self.output = None

    def torque(self, msg):
        """The torque that answers the state ``msg`` (None where the state or the torque is
        not finite, or the decoupling matrix singular: the answer then repeats the last
        torque)."""
        x = T.state_vector(msg)
        if not T.finite(x):
            return None
        if msg.step_start or self.output is None:
            self.output = self.event_output(x, self.x_star, self.beta)
        try:
            u = self.controller.torque(self.output, x)
        except np.linalg.LinAlgError:
            return None
        return u if T.finite(u) else None


def offline_plant(ticks: int = 2000) -> float:
    """The plant's step (``Walker.tick``) in a closed loop with no middleware between its
    ticks: the ``Walker`` under the ``Answerer``'s torque, the two in this process, the
    state filled and the tick settled around each step as over ROS. The median [s] of
    ``ticks`` steps after a warm-up: what the simulator's plant part costs offline, on this
    process's CPU and at this moment (the bench sets the node's plant part against it)."""
    from biped_core.model import NU
    walker, answerer = Walker(), Answerer()
    msg = T.STATE.msg_class()
    u = np.zeros(NU)
    times: list[float] = []
    for k in range(WARMUP + ticks):
        walker.fill(msg)
        new = answerer.torque(msg)
        u = u if new is None else new
        start = time.perf_counter()
        walker.tick(u)
        if k >= WARMUP:
            times.append(time.perf_counter() - start)
        walker.settle()
    return statistics.median(times)


def _topic(base: T.Topic, name: str) -> T.Topic:
    return T.Topic(name, base.type_name, base.qos)


def _nodes(name: str):
    from rclpy.node import Node
    return lockstep_node(f"{name}_lockstep"), Node(name)


def echo(work: bool = False) -> None:
    hot, cold = _nodes("biped_pingpong_echo")
    pub = T.publisher(hot, _topic(T.TORQUE, PONG), lean=True)
    cmd = T.TORQUE.msg_class()
    answerer = Answerer() if work else None

    def answer(msg) -> None:
        if answerer is not None:
            u = answerer.torque(msg)
            if u is not None:
                cmd.effort = u
        cmd.header.stamp = msg.header.stamp
        cmd.step_index = msg.step_index
        pub.publish(cmd)
    T.subscription(hot, _topic(T.STATE, PING), answer, lean=True)
    try:
        WaitLoop(hot, cold).run()
    except KeyboardInterrupt:
        pass


def ping(n: int, work: bool = False, timeout: float = 30.0) -> dict:
    """``n`` exchanges after a warm-up: the median round trip [s] (``us``), the fraction of
    them longer than the control period of robot.yaml (``late_fraction``: the deadline
    misses of a free-running loop that computed nothing), the ping's own median publish and
    wake-up to its answer's callback (``publish``, ``wait_take``) [s]: the parts the
    simulator's split names alike; the ping's middleware event thread's wake-ups per
    exchange (``event_thread_wakeups``: ``timing.thread_wakeups``; None if not counted), as
    the nodes count theirs per tick; the median period from one publication to the next
    [s] (``period``: what the simulator's tick measures); with ``work``, the ``Walker``'s
    ``impacts`` and ``falls``, and the median of its plant's step [s] in this loop
    (``plant``, timed as the simulator's plant part) and, just before it, in a loop without
    ROS (``offline_plant``, by the function of that name); else None for these."""
    from biped_core.params import load_params
    period = 1.0 / load_params().control.control_rate
    offline = offline_plant() if work else None
    hot, cold = _nodes("biped_pingpong_ping")
    pub = T.publisher(hot, _topic(T.STATE, PING), lean=True)
    msg = T.STATE.msg_class()
    walker = Walker() if work else None
    plant: list[float] = []
    times: list[float] = []
    publish: list[float] = []
    take: list[float] = []
    periods: list[float] = []
    sent = [0.0]
    wakeups = [None]

    def send(k: int, effort=None) -> None:
        if k == WARMUP:
            wakeups[0] = thread_wakeups()
        if walker is not None:
            if effort is not None:
                start = time.perf_counter()
                walker.tick(effort)
                if k > WARMUP:
                    plant.append(time.perf_counter() - start)
            walker.fill(msg)
        msg.step_index = k
        now = time.perf_counter()
        if k > WARMUP:
            periods.append(now - sent[0])
        sent[0] = now
        pub.publish(msg)
        if k >= WARMUP:
            publish.append(time.perf_counter() - sent[0])
        if walker is not None:
            walker.settle()

    def answer(reply) -> None:
        if reply.step_index != msg.step_index:
            return
        if reply.step_index >= WARMUP:
            now = time.perf_counter()
            times.append(now - sent[0])
            take.append(now - loop.woke)
        if reply.step_index + 1 >= WARMUP + n:
            loop.finished = True
        else:
            send(reply.step_index + 1, reply.effort)
    T.subscription(hot, _topic(T.TORQUE, PONG), answer, lean=True)
    deadline = time.monotonic() + timeout
    while hot.count_subscribers(PING) < 1 or hot.count_publishers(PONG) < 1:
        if time.monotonic() > deadline:
            raise RuntimeError("the echo process did not come up")
        time.sleep(0.05)
    loop = WaitLoop(hot, cold, lambda: deadline + 60, lambda: setattr(loop, "finished", True))
    send(0)
    loop.run()
    if len(times) < n:
        raise RuntimeError("no answer from the echo process")
    return {"us": statistics.median(times),
            "late_fraction": sum(t > period for t in times) / len(times),
            "publish": statistics.median(publish), "wait_take": statistics.median(take),
            "event_thread_wakeups": wakeups_per_tick(wakeups[0], len(times)),
            "period": statistics.median(periods),
            "impacts": walker.impacts if walker else None,
            "falls": walker.falls if walker else None,
            "plant": statistics.median(plant) if walker else None,
            "offline_plant": offline}


# The ping's line: these values in this order, times in us, -1 for None.
FIELDS = ("us", "late_fraction", "publish", "wait_take", "event_thread_wakeups", "period",
          "impacts", "falls", "plant", "offline_plant")
MICROSECONDS = {"us", "publish", "wait_take", "period", "plant", "offline_plant"}


def line(result: dict) -> str:
    """The ping's result as the line it prints (``FIELDS``)."""
    def text(key: str) -> str:
        v = result[key]
        if v is None or isinstance(v, int):
            return str(-1 if v is None else v)
        return f"{1e6 * v:.1f}" if key in MICROSECONDS else f"{v:.5f}"
    return " ".join(text(k) for k in FIELDS)


def parse(text: str) -> dict:
    """The ping's printed line back as its values (times in us, None for -1)."""
    values = [float(v) for v in text.split()]
    if len(values) != len(FIELDS):
        raise ValueError(f"the ping printed {text!r}, not {len(FIELDS)} values")
    return {k: None if v < 0 else v for k, v in zip(FIELDS, values)}


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    init_rclpy()
    try:
        work = "work" in argv
        if argv and argv[0] == "echo":
            echo(work)
        else:
            print(line(ping(int(argv[1]) if len(argv) > 1 else 2000, work)))
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
