"""How every node of the system is run: init, spin, and a clean exit on Ctrl-C or SIGTERM."""
from __future__ import annotations

import os
import signal
import sys
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.signals import SignalHandlerOptions

from biped_core.errors import BipedError


def _interrupt(_signum, _frame):
    raise KeyboardInterrupt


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
        # rclpy's experimental EventsExecutor spins a core at 100 % while idle in this
        # build of the wheels, so the plain single-threaded executor it is.
        rclpy.spin(node)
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
            node.destroy_node()
        rclpy.try_shutdown()
    if code:
        sys.exit(code)
