"""How every node of the system is run: init, spin, and a clean exit on Ctrl-C or SIGTERM."""
from __future__ import annotations

import os
import signal
import sys
import time
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.signals import SignalHandlerOptions

from biped_core.errors import BipedError


def _interrupt(_signum, _frame):
    raise KeyboardInterrupt


COLD_PERIOD = 0.005     # [s] how often the lockstep loop also serves the node's other entities


def lockstep_node(name: str) -> "rclpy.node.Node":
    """A bare node for a process's 1 kHz lockstep subscriptions: no parameter services, no
    rosout, and the QoS-event handler of its parameter-event publisher dropped, so that its
    wait set holds little more than those subscriptions."""
    from rclpy.node import Node
    hot = Node(name, start_parameter_services=False, enable_rosout=False)
    for waitable in list(hot.waitables):
        hot.remove_waitable(waitable)
    return hot


def spin_lockstep(hot, node) -> None:
    """Spin ``hot`` (the lockstep subscriptions) on every wake-up and ``node`` (services,
    timers, parameters, other topics) at most every ``COLD_PERIOD``, in this one thread.

    rclpy's executor rebuilds its wait set from every entity of its nodes on each wake-up;
    with a node's parameter services, QoS-event handlers and services that is most of a
    1 kHz tick's budget. (rclpy's experimental EventsExecutor would avoid it, but in this
    build of the wheels it spins a core at 100 % while idle.)"""
    from rclpy.executors import SingleThreadedExecutor
    fast, slow = SingleThreadedExecutor(), SingleThreadedExecutor()
    fast.add_node(hot)
    slow.add_node(node)
    context = node.context
    next_slow = 0.0
    while context.ok():
        fast.spin_once(timeout_sec=COLD_PERIOD)
        now = time.monotonic()
        if now >= next_slow:
            slow.spin_once(timeout_sec=0.0)
            next_slow = now + COLD_PERIOD


def run_node(factory: Callable[[], "rclpy.node.Node"], name: str, args=None,
             keep_context_on_signal: bool = False) -> None:
    """Create the node, spin it until shutdown, then call its ``close()`` if it has one.

    rclpy turns SIGINT and SIGTERM into a context shutdown; ``close`` runs either way. With
    ``keep_context_on_signal`` the signals raise KeyboardInterrupt instead, so ``close``
    still has a live context (the recorder drains its readers there); the node must wake
    up periodically (a timer) for the signal to be seen. A configuration error exits with
    status 2 and one line on stderr.
    """
    if keep_context_on_signal:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        signal.signal(signal.SIGINT, _interrupt)
        signal.signal(signal.SIGTERM, _interrupt)
    else:
        rclpy.init(args=args)
    node = None
    code = 0
    profile = os.environ.get("BIPED_PROFILE_DIR")
    profiler = None
    try:
        node = factory()
        if profile:                     # developer aid: a cProfile dump per node
            import cProfile
            profiler = cProfile.Profile()
            profiler.enable()
        hot = getattr(node, "lockstep_node", None)
        if hot is None:
            rclpy.spin(node)
        else:
            spin_lockstep(hot, node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except BipedError as exc:
        print(f"{name}: {exc}", file=sys.stderr)
        code = 2
    finally:
        if profiler is not None:
            profiler.disable()
            profiler.dump_stats(os.path.join(profile, f"{name}.prof"))
        if node is not None:
            close = getattr(node, "close", None)
            if close is not None:
                close()
            hot = getattr(node, "lockstep_node", None)
            if hot is not None:
                hot.destroy_node()
            node.destroy_node()
        rclpy.try_shutdown()
    if code:
        sys.exit(code)
