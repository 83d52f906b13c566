"""How every node of the system is run: init, spin, and a clean stop on any signal.

A node stops cleanly on SIGINT, SIGTERM and SIGHUP alike: the signal only sets a flag, the
spin loop sees it within ``HEARTBEAT`` and leaves, the node's ``close()`` runs with the ROS
context still alive (the recorder finishes its file there), and the process exits 0
without a traceback. (Raising from the signal handler instead could interrupt rclpy in the
middle of a call into C++.) A configuration error exits 2 with one line; an unexpected
exception exits 1 with one line naming it (the launcher reports the node and its status).
Whatever the shutdown then hangs in (a DDS teardown whose peers vanished at the same time),
the kernel ends the process ``STOP_DEADLINE`` after the stop began (SIGALRM), so that no
node outlives its run. Two seconds before that, the stacks of the process are written to the
file ``BIPED_STACK_FILE`` names (the launcher names one per child, next to its log), so
that a stop that hung says where.
"""
from __future__ import annotations

import faulthandler
import functools
import os
import secrets
import signal
import sys
import time
from types import SimpleNamespace
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.signals import SignalHandlerOptions

from biped_bringup.dds_shm import remove_own
from biped_bringup.timing import freeze_start_up
from biped_core.errors import BipedError
from biped_core.processes import STOP_SIGNALS

HEARTBEAT = 0.1         # [s] a node wakes at least this often, so that a signal is seen


STOP_DEADLINE = 20      # [s] a node still alive this long after a stop request is ended
                        # by the kernel (SIGALRM): a DDS teardown that hangs cannot keep it


STACK_FILE_ENV = "BIPED_STACK_FILE"     # where a stuck stop's stacks go (not the log)

_stopping = False        # a stop was requested (set from a signal handler only: no lock)
_deadline: int | None = None
_stack_file = None
on_stop: list[Callable[[], None]] = []       # what a stop wakes (a wait set's guard condition)


def _arm_deadline() -> None:
    if _deadline is not None:
        _dump_stacks_later(max(1, _deadline - 2))
        signal.alarm(_deadline)     # SIGALRM at its default action: no Python needed to end


def _dump_stacks_later(seconds: int) -> None:
    """faulthandler writes every thread's stack to ``$BIPED_STACK_FILE`` in ``seconds``,
    unless the process has ended by then (from C, so a hang in C++ does not stop it)."""
    global _stack_file
    path = os.environ.get(STACK_FILE_ENV)
    if not path or _stack_file is not None:
        return
    try:
        _stack_file = open(path, "w")
    except OSError:
        return
    faulthandler.dump_traceback_later(seconds, exit=False, file=_stack_file)


def _discard_stacks() -> None:
    """A stop that ended in time: no stacks are written, and no empty file is left."""
    global _stack_file
    if _stack_file is None:
        return
    faulthandler.cancel_dump_traceback_later()
    _stack_file.close()
    try:
        os.unlink(_stack_file.name)
    except OSError:
        pass
    _stack_file = None


def _request_stop(_signum, _frame) -> None:
    """A signal handler that takes no lock: when the launcher dies, its children get several
    stop signals at once, and a handler that interrupts another one (Python runs it between
    two bytecodes of the first) would wait forever for a lock the first holds (measured: a
    recorder stuck in threading.Event.set, four handlers deep, until its deadline ended it).
    The first signal acts; the others change nothing."""
    global _stopping
    if _stopping:
        return
    _stopping = True
    _arm_deadline()
    for wake in on_stop:
        wake()


def install_stop_handlers(deadline: int | None = None) -> None:
    """SIGINT, SIGTERM and SIGHUP all request a stop (``stop_requested``): one clean way.
    With a ``deadline`` [s], the process ends that long after the request at the latest
    (killed by SIGALRM), whatever its shutdown is stuck in."""
    global _deadline, _stopping
    _deadline = deadline
    _stopping = False
    for sig in STOP_SIGNALS:
        signal.signal(sig, _request_stop)


def stop_requested() -> bool:
    return _stopping


def check_stop() -> None:
    """Raise KeyboardInterrupt here, at a safe point, if a stop signal came."""
    if _stopping:
        raise KeyboardInterrupt


def guarded(callback: Callable, what: str, logger) -> Callable:
    """``callback`` that logs and drops whatever one message makes it raise, so that no
    single message ends or wedges a node."""
    @functools.wraps(callback)
    def run(*args):
        try:
            return callback(*args)
        except KeyboardInterrupt:
            raise
        except Exception as exc:            # noqa: BLE001 - a bad message, not a bad node
            logger.error(f"dropped a message on {what}: {type(exc).__name__}: {exc}")
    return run


def answering(callback: Callable, name: str, logger) -> Callable:
    """A service callback that always answers: an unexpected exception becomes a refusal
    (``success`` or ``accepted`` false) with the reason, and changes nothing more."""
    @functools.wraps(callback)
    def run(req, resp):
        try:
            return callback(req, resp)
        except KeyboardInterrupt:
            raise
        except Exception as exc:            # noqa: BLE001 - every request gets an answer
            logger.error(f"{name}: request refused: {type(exc).__name__}: {exc}")
            for field in ("success", "accepted"):
                if hasattr(resp, field):
                    setattr(resp, field, False)
            resp.message = f"refused: {type(exc).__name__}: {exc}"
            return resp
    return run


def new_run_id(used: set[int]) -> int:
    """A fresh nonzero 32-bit identity for a run."""
    while True:
        rid = secrets.randbits(32)
        if rid and rid not in used:
            return rid


def wait_until(predicate: Callable[[], bool], timeout: float) -> bool:
    """Poll ``predicate`` every 10 ms for up to ``timeout`` [s]; its last value."""
    t0 = time.monotonic()
    while not predicate() and time.monotonic() - t0 < timeout:
        time.sleep(0.01)
    return predicate()


def declare(node, table) -> SimpleNamespace:
    """Declare a node's parameters from its table of (name, default, description): their
    values (the defaults, or what --ros-args and the params file say)."""
    from rcl_interfaces.msg import ParameterDescriptor
    return SimpleNamespace(**{
        name: node.declare_parameter(name, default, ParameterDescriptor(description=text)).value
        for name, default, text in table})


def init_rclpy() -> None:
    """rclpy in a command (not a node) without its own signal handlers: SIGINT, SIGTERM and
    SIGHUP all raise KeyboardInterrupt at the next safe point, one clean path for every stop."""
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    install_stop_handlers()


def spin(node) -> None:
    """Spin ``node`` until a stop signal."""
    from rclpy.executors import SingleThreadedExecutor
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    try:
        while node.context.ok() and not _stopping:
            ex.spin_once(timeout_sec=HEARTBEAT)
    finally:
        ex.shutdown(timeout_sec=0.1)


def _leave_with_the_system(code: int) -> None:
    """End the process now, its ``close()`` done but no DDS teardown: its parent (the
    launcher) is gone, and every node of the system stops at the same moment. Torn down all
    at once, rclpy's ``destroy_node`` hangs now and then in Fast DDS (measured: a controller
    stuck there until its deadline ended it, 20 s later); nobody is left to be told."""
    _discard_stacks()
    remove_own()                        # the launcher that would have removed them is gone
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def run_node(factory: Callable[[], "rclpy.node.Node"], name: str, args=None) -> None:
    """Create the node, spin it until a stop signal, then call its ``close()`` if it has one.

    The loop looks for a stop signal at least every ``HEARTBEAT``. Exit status: 0
    after a signal, 2 with one line on a configuration error, 1 with one line on anything
    else (a node that crashed)."""
    install_stop_handlers(STOP_DEADLINE)
    parent = os.getppid()
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:            # noqa: BLE001 - malformed ROS arguments: one line
        print(f"{name}: cannot start: {type(exc).__name__}: {exc}", file=sys.stderr)
        sys.exit(2)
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
        loop = getattr(node, "wait_loop", None)
        if loop is None:
            # the gait manager and the recorder: out of the collector's way as the loops are
            # (a full collection under SCHED_FIFO would hold a CPU for tens of ms)
            freeze_start_up()
            spin(node)
        else:
            loop().run()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except BipedError as exc:
        print(f"{name}: {exc}", file=sys.stderr)
        code = 2
    except Exception as exc:            # noqa: BLE001 - one line, not a traceback
        print(f"{name}: stopped by an unexpected error: {type(exc).__name__}: {exc}",
              file=sys.stderr)
        code = 1
    finally:
        for sig in STOP_SIGNALS:        # a second signal during close() is not an error
            signal.signal(sig, signal.SIG_IGN)
        if not _stopping:               # an error ends the node: bound its shutdown too
            _arm_deadline()
        if profiler is not None:
            profiler.disable()
            profiler.dump_stats(os.path.join(profile, f"{name}.prof"))
        if node is not None:
            close = getattr(node, "close", None)
            if close is not None:
                close()
            if os.getppid() != parent:
                _leave_with_the_system(code)
            hot = getattr(node, "lockstep_node", None)
            if hot is not None:
                hot.destroy_node()
            node.destroy_node()
        rclpy.try_shutdown()
        _discard_stacks()
    sys.exit(code)
