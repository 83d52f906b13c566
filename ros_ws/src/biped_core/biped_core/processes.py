"""How the project's processes start and stop: cleanly, from the first instant to the last.

Every console script enters through ``run``. A program's modules (scipy, Pinocchio, rclpy)
take seconds to import on a loaded machine: Python's own SIGINT handler would turn a
Ctrl-C that comes meanwhile into a traceback out of some library's import, and SIGTERM or
SIGHUP would kill the process by signal. ``run`` imports only ``signal``, ``ctypes`` and
``importlib`` itself (and the builtins ``_thread`` and ``time``), handles SIGINT, SIGTERM
and SIGHUP while the program's module is imported, and ends a program stopped there with
its own status (0 for a node, as after any stop; 130 for a command) and at most one line.
After the import:

* a node's handlers are its ``run_node``'s (a stop sets a flag, the node closes, status 0);
* a command (``interrupt=True``) gets KeyboardInterrupt for all three signals, so that a
  SIGTERM or SIGHUP takes the path a Ctrl-C takes: its sweeps stop their workers, its
  cluster is closed, it prints ``interrupted`` and exits 130.

A child process the project starts (a node of the launcher, a worker of a sweep's pool)
calls ``die_with_parent``: the kernel sends it SIGTERM when its parent ends, however the
parent ends (even SIGKILL), so that no child outlives the program that started it.
"""
from __future__ import annotations

import _thread
import ctypes
import importlib
import os
import signal
import sys
import time

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
PR_SET_PDEATHSIG = 1        # prctl(2) option: the signal a child gets when its parent dies


class _StoppedWhileStarting(BaseException):
    """Raised by a stop signal while the program's module is imported."""


_stops_seen: list[int] = []
_ending: list[bool] = []        # ``run`` ends the program as stopped: a stop changes nothing
INSIST_PERIOD = 0.1             # [s] how often a stop during the import is raised again


def _stop(signum, _frame) -> None:
    _stops_seen.append(signum)
    if _ending:                         # a second stop, while the first one ends the program,
        return                          # changes nothing
    if len(_stops_seen) == 1:
        _insist(signum)
    raise _StoppedWhileStarting


def _insist(signum: int) -> None:
    """Raise the stop again every ``INSIST_PERIOD`` until ``run`` ends the program, from a
    thread of its own. An import can drop it without a trace (measured: a SIGTERM that came
    while numpy.f2py's modules were compiled from source, imported by scipy's ``from numpy
    import *``, did not end the import, and the program ended as stopped only once the
    import was over, 4-7 s later on a loaded machine). Raised again, it ends the import at
    the next place Python can propagate it; the import has nothing to clean up."""
    main = _thread.get_ident()

    def again() -> None:
        while not _ending:
            time.sleep(INSIST_PERIOD)
            if not _ending:
                signal.pthread_kill(main, signum)
    _thread.start_new_thread(again, ())


_interrupts: list[int] = []


def _interrupt(signum, _frame) -> None:
    """A command's stop handler (``run(interrupt=True)``): KeyboardInterrupt, as Ctrl-C's own,
    and a note of the stop, so that one a library swallows (Python code that catches every
    exception, a finalizer Python runs between two bytecodes: the handler raises wherever
    the main thread is) still ends the command as stopped."""
    _interrupts.append(signum)
    raise KeyboardInterrupt


def _unraisable(info) -> None:
    """A stop raised where Python cannot propagate it (a callback of importlib's module
    locks, a finalizer: "Exception ignored in ...") is not printed: ``run`` sees it in
    ``_stops_seen`` or ``_interrupts``. A command's is delivered again (``_deliver_again``):
    dropped, it let the command's work go on to its end before the command ended as
    stopped (a fake command's finalizer in a test). Once a stop has come, the finalizers
    of the objects it interrupted may fail too (llvmlite's, half built when a stop came
    while numba compiled: "Exception ignored in ... AttributeError"); that is not printed
    either: the program's one line says how it ended."""
    if isinstance(info.exc_value, KeyboardInterrupt) and _interrupts:
        _deliver_again(_interrupts[-1])
    elif not (_interrupts or _stops_seen or
              isinstance(info.exc_value, (_StoppedWhileStarting, KeyboardInterrupt))):
        sys.__unraisablehook__(info)


def _deliver_again(signum: int) -> None:
    """Send stop ``signum`` once more to this thread (the main one: Python runs signal
    handlers there), from a thread of its own: its handler then raises at the main
    thread's next bytecode, out of the place that dropped the last one
    (``signal.raise_signal`` would run the handler at once, in the hook, which drops it
    again). Once the program's work is over the signal is ignored (``run``)."""
    try:
        _thread.start_new_thread(signal.pthread_kill, (_thread.get_ident(), signum))
    except RuntimeError:                    # the interpreter is finalizing: nothing to stop
        pass


def run(target: str, stopped_status: int = 0, stopped_line: str | None = None,
        interrupt: bool = False):
    """Import ``"module:function"`` with stop signals handled and return what the function
    returns. A stop during the import exits with ``stopped_status`` after printing
    ``stopped_line`` (if any) on stderr. Afterwards the handlers there were are restored,
    or with ``interrupt`` every stop signal raises KeyboardInterrupt (``_interrupt``); a
    program that then returns 0 although a stop came (a library swallowed it) ends with
    ``stopped_status`` and ``stopped_line`` all the same."""
    previous = {}
    module, _, function = target.partition(":")
    sys.unraisablehook = _unraisable
    try:
        try:            # a stop that comes as soon as its handler is set is handled here too
            for sig in STOP_SIGNALS:
                previous[sig] = signal.signal(sig, _stop)
            main = getattr(importlib.import_module(module), function)
        except Exception:
            if not _stopped_while_starting():
                raise
        if _stopped_while_starting():   # however the import wrapped the stop, or swallowed it
            raise _StoppedWhileStarting
        for sig, handler in previous.items():
            signal.signal(sig, _interrupt if interrupt else handler)
    except _StoppedWhileStarting:
        _ending.append(True)
        for sig in STOP_SIGNALS:             # a second signal now changes nothing
            signal.signal(sig, signal.SIG_IGN)
        if stopped_line:
            say(stopped_line)
        sys.exit(stopped_status)
    finally:
        if not interrupt:
            sys.unraisablehook = sys.__unraisablehook__
    try:
        code = main()
        if _interrupts and not code:        # a stop the program never saw
            if stopped_line:
                say(stopped_line)
            return stopped_status
        return code
    finally:
        # The program's work is over. As the interpreter finalizes, Python gives each signal
        # whose handler was Python's its default action back, and SIGINT's kills the process:
        # a stop that came then (a second Ctrl-C, 0.9-1.3 s after the first to `biped-ros
        # launch`) ended it by signal, with no line. Ignored, a stop now changes nothing.
        for sig in STOP_SIGNALS:
            signal.signal(sig, signal.SIG_IGN)


def _stopped_while_starting() -> bool:
    """Whether a stop signal came during the import. An error the import ends with then is
    that stop, however Python and the libraries wrapped it (pybind11 turns an exception
    raised while an extension module initializes, rclpy's, into ImportError; class creation
    turns one raised in a descriptor's ``__set_name__``, ``platform.uname_result``'s while
    numpy imports, into RuntimeError) or swallowed it."""
    return bool(_stops_seen)


NOT_SOURCED_HINT = ("Run `. tools/env.sh` from the repository (or source "
                    "ros_ws/install/setup.bash), or start the system with `biped-ros launch`.")


def not_sourced(program: str, exc: ImportError, hint: str = NOT_SOURCED_HINT):
    """What a program does when its imports fail: one line saying that the workspace is not
    sourced, exit 2. An ImportError a stop signal caused is that stop (``run`` ends the
    program as stopped), not a set-up error."""
    if _stopped_while_starting():
        raise _StoppedWhileStarting from None
    say(f"{program}: cannot import {exc.name!r}: the workspace is not sourced. {hint}")
    sys.exit(2)


def say(line: str, err: bool = True) -> None:
    """One line on stderr (or stdout); a terminal that went away (SIGHUP) is no reason for a
    traceback."""
    try:
        print(line, file=sys.stderr if err else sys.stdout, flush=True)
    except OSError:
        pass


def die_with_parent(parent: int) -> None:
    """In a child process of ``parent`` (its pid): SIGTERM from the kernel when the parent
    dies (PR_SET_PDEATHSIG), however it dies. A parent that died before the call (the child
    was adopted since) ends the child at once."""
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    if os.getppid() != parent:
        os._exit(0)


def realtime(priority: int, pid: int = 0) -> bool:
    """Put every thread of process ``pid`` (0: this one) under the real-time scheduler
    (SCHED_FIFO at ``priority``; the threads they start from now on inherit it), where the
    system permits it (root, CAP_SYS_NICE, or an rtprio limit: ``ulimit -r``); False where
    it does not."""
    try:
        threads = os.listdir(f"/proc/{pid or 'self'}/task")
    except OSError:
        return False
    for tid in threads:
        try:
            os.sched_setscheduler(int(tid), os.SCHED_FIFO, os.sched_param(priority))
        except ProcessLookupError:          # a thread that has ended since
            continue
        except OSError:
            return False
    return True


def scheduling(pid: int = 0) -> str:
    """How a process is scheduled: 'SCHED_FIFO <priority>' or 'SCHED_OTHER'."""
    try:
        policy = os.sched_getscheduler(pid)
        prio = os.sched_getparam(pid).sched_priority
    except OSError:
        return "unknown"
    name = {os.SCHED_FIFO: "SCHED_FIFO", os.SCHED_RR: "SCHED_RR"}.get(policy)
    return f"{name} {prio}" if name else "SCHED_OTHER"


CPU_LATENCY_DEVICE = "/dev/cpu_dma_latency"


class LatencyRequest:
    """Linux's PM QoS request on the CPUs' wake-up latency, as a real-time loop holds it
    (cyclictest does): while it is held, no idle CPU enters an idle state that takes longer
    than ``us`` microseconds to leave (0: idle CPUs poll instead of halting, at 100 % of
    each). The kernel drops the request when its file closes, however the process ends.
    Where the device cannot be opened or written (it needs root), nothing is held and
    ``refused`` says why."""

    def __init__(self, us: int, device: str = CPU_LATENCY_DEVICE):
        self.us, self.device, self.fd, self.refused = us, device, None, ""
        try:
            self.fd = os.open(device, os.O_WRONLY)
            os.write(self.fd, us.to_bytes(4, sys.byteorder, signed=True))
        except OSError as exc:
            self.release()
            needs = "; it needs root" if isinstance(exc, PermissionError) else ""
            self.refused = f"{device}: {exc.strerror or exc}{needs}"

    def describe(self) -> str:
        """What a program says of the request: held, or why not."""
        if self.refused:
            return (f"the CPUs' wake-up latency is not held ({self.refused}): the idle CPUs "
                    f"sleep as the system has them")
        return (f"no idle CPU sleeps deeper than it can leave in {self.us} µs while this runs "
                f"({self.device}{': idle CPUs poll, each at 100 %' if self.us == 0 else ''})")

    def release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


def handles_stop(pid: int) -> bool:
    """Whether process ``pid`` handles every stop signal itself yet (``SigCgt`` of
    /proc/PID/status): a program entered through ``run`` does from before its first import.
    A signal sent earlier would meet Python's own start-up. True where /proc cannot tell."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("SigCgt:"):
                    caught = int(line.split()[1], 16)
                    return all(caught >> (sig - 1) & 1 for sig in STOP_SIGNALS)
    except (OSError, ValueError, IndexError):
        pass
    return True


def await_handlers(pids, timeout: float = 2.0) -> None:
    """Wait up to ``timeout`` [s] until every process of ``pids`` handles stop signals, so
    that a stop sent right after a start is as clean as a later one."""
    import time
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not all(handles_stop(p) for p in pids):
        time.sleep(0.01)


def biped():
    """The ``biped`` command."""
    return run("biped_core.cli:main", 130, "biped: interrupted", interrupt=True)
