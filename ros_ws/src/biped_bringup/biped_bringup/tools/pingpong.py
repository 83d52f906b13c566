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
"""
from __future__ import annotations

import statistics
import sys
import time

import rclpy

from biped_bringup import topics as T
from biped_bringup.nodeutil import init_rclpy
from biped_bringup.timing import thread_wakeups, wakeups_per_tick
from biped_bringup.waitloop import WaitLoop, lockstep_node

PING = "/biped_pingpong/state"
PONG = "/biped_pingpong/torque"
WARMUP = 200


def _topic(base: T.Topic, name: str) -> T.Topic:
    return T.Topic(name, base.type_name, base.qos)


def _nodes(name: str):
    from rclpy.node import Node
    return lockstep_node(f"{name}_lockstep"), Node(name)


def echo() -> None:
    hot, cold = _nodes("biped_pingpong_echo")
    pub = T.publisher(hot, _topic(T.TORQUE, PONG), lean=True)
    cmd = T.TORQUE.msg_class()

    def answer(msg) -> None:
        cmd.header.stamp = msg.header.stamp
        cmd.step_index = msg.step_index
        pub.publish(cmd)
    T.subscription(hot, _topic(T.STATE, PING), answer, lean=True)
    try:
        WaitLoop(hot, cold).run()
    except KeyboardInterrupt:
        pass


def ping(n: int, timeout: float = 30.0) -> tuple[float, float, float, float, float | None]:
    """The median round trip of ``n`` exchanges after a warm-up [s], the fraction of them
    longer than the control period of robot.yaml (the deadline misses of a free-running
    loop that computed nothing), the ping's own median publish and wake-up to its
    answer's callback (the take) [s]: the parts the simulator's split names alike; and the
    ping's middleware event thread's wake-ups per exchange (``timing.thread_wakeups``; None
    if not counted), as the nodes count theirs per tick."""
    from biped_core.params import load_params
    period = 1.0 / load_params().control.control_rate
    hot, cold = _nodes("biped_pingpong_ping")
    pub = T.publisher(hot, _topic(T.STATE, PING), lean=True)
    msg = T.STATE.msg_class()
    times: list[float] = []
    publish: list[float] = []
    take: list[float] = []
    sent = [0.0]
    wakeups = [None]

    def send(k: int) -> None:
        if k == WARMUP:
            wakeups[0] = thread_wakeups()
        msg.step_index = k
        sent[0] = time.perf_counter()
        pub.publish(msg)
        if k >= WARMUP:
            publish.append(time.perf_counter() - sent[0])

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
            send(reply.step_index + 1)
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
    return (statistics.median(times), sum(t > period for t in times) / len(times),
            statistics.median(publish), statistics.median(take),
            wakeups_per_tick(wakeups[0], len(times)))


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    init_rclpy()
    try:
        if argv and argv[0] == "echo":
            echo()
        else:
            median, late, publish, take, wakeups = ping(int(argv[1]) if len(argv) > 1 else 2000)
            print(f"{1e6 * median:.1f} {late:.5f} {1e6 * publish:.1f} {1e6 * take:.1f} "
                  f"{-1.0 if wakeups is None else wakeups:.3f}")
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
