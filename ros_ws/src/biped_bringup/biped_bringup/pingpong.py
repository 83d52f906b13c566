"""The floor under a lockstep tick: a bare rclpy ping-pong between two processes.

One process publishes a HybridState and waits for the TorqueCommand that answers it; the
other answers each state at once, computing nothing. Both use the lockstep topics' QoS,
lean publishers and subscriptions on bare nodes, and one executor each, as the simulator
and the controller do. The median round trip is what rclpy and the middleware cost per
tick on this machine; a lockstep tick cannot be cheaper.

    python -m biped_bringup.pingpong echo        # the answering side
    python -m biped_bringup.pingpong ping N      # N round trips; prints the median [us]
"""
from __future__ import annotations

import statistics
import sys
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor

from biped_bringup import topics as T
from biped_bringup.nodeutil import install_stop_handlers, lockstep_node, stop_requested

PING = "/biped_pingpong/state"
PONG = "/biped_pingpong/torque"
WARMUP = 200


def _topic(base: T.Topic, name: str) -> T.Topic:
    return T.Topic(name, base.type_name, base.qos)


def echo() -> None:
    node = lockstep_node("biped_pingpong_echo")
    pub = T.publisher(node, _topic(T.TORQUE, PONG), lean=True)
    cmd = T.TORQUE.msg_class()

    def answer(msg) -> None:
        cmd.header.stamp = msg.header.stamp
        cmd.step_index = msg.step_index
        pub.publish(cmd)
    T.subscription(node, _topic(T.STATE, PING), answer, lean=True)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    try:
        while rclpy.ok() and not stop_requested():
            ex.spin_once(timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        ex.shutdown(timeout_sec=0.1)


def ping(n: int, timeout: float = 30.0) -> float:
    """The median round trip of ``n`` exchanges after a warm-up [s]."""
    node = lockstep_node("biped_pingpong_ping")
    pub = T.publisher(node, _topic(T.STATE, PING), lean=True)
    got = []
    T.subscription(node, _topic(T.TORQUE, PONG), lambda m: got.append(m.step_index),
                   lean=True)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    msg = T.STATE.msg_class()
    deadline = time.monotonic() + timeout
    while node.count_subscribers(PING) < 1 or node.count_publishers(PONG) < 1:
        if time.monotonic() > deadline:
            raise RuntimeError("the echo process did not come up")
        ex.spin_once(timeout_sec=0.05)
    times = []
    try:
        for k in range(WARMUP + n):
            msg.step_index = k
            t0 = time.perf_counter()
            pub.publish(msg)
            while not got or got[-1] != k:
                ex.spin_once(timeout_sec=1.0)
                if time.monotonic() > deadline + 60:
                    raise RuntimeError("no answer from the echo process")
            if k >= WARMUP:
                times.append(time.perf_counter() - t0)
    finally:
        ex.shutdown(timeout_sec=0.1)
    return statistics.median(times)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    from rclpy.signals import SignalHandlerOptions
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    install_stop_handlers()
    try:
        if argv and argv[0] == "echo":
            echo()
        else:
            print(f"{1e6 * ping(int(argv[1]) if len(argv) > 1 else 2000):.1f}")
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
