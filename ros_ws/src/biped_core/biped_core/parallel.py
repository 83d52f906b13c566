"""One way to run a sweep: ``pmap``, a parallel map over a concurrent.futures executor.

Every sweep of the core (the Jacobians of the Poincare map, the gait-design gradients, the
library build, the robustness map, the trade-off sweep) maps a module-level function over
a list of tasks with ``pmap``. Each task carries everything it needs (the parameters, the
states, its seed), so that the result does not depend on which worker runs it or on how
many there are: a sweep gives the same numbers on the local process pool and on a Dask
cluster. A worker keeps one ``Simulator`` per parameter set (``simulator``).

Where the tasks run:

* by default, a process pool over this machine's cores, created for the sweep;
* inside ``with cluster(spec):``, the executor ``spec`` names: ``local`` (the default
  pool), ``dask-local:N`` (a Dask LocalCluster of N worker processes, stopped at the end)
  or ``tcp://HOST:PORT`` (a running Dask scheduler). Dask retries a task whose worker was
  lost.

A stopped sweep (Ctrl-C, SIGTERM, SIGHUP, an error) ends the workers of its pool at once,
and a worker ends with its parent however the parent ends: no worker outlives its sweep.

Progress goes to stderr: a tqdm bar on a terminal, a line every ~10 % otherwise, nothing
with ``set_quiet(True)``.
"""
from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from concurrent.futures import (
    FIRST_COMPLETED,
    Executor,
    InvalidStateError,
    ProcessPoolExecutor,
    wait,
)
from contextlib import contextmanager
from contextvars import ContextVar
from functools import lru_cache
from typing import Any, Callable, Iterable

from .errors import InputError
from .processes import STOP_SIGNALS, die_with_parent

MIN_PARALLEL = 4            # fewer tasks than this run in this process
DASK_RETRIES = 3            # resubmissions of a task whose worker died

_executor: ContextVar[Executor | None] = ContextVar("biped_executor", default=None)
_quiet: ContextVar[bool] = ContextVar("biped_quiet", default=False)


@lru_cache(maxsize=8)
def simulator(params, plant=None):
    """The worker's Simulator for a parameter set and plant (built once per process)."""
    from .hybrid import Simulator
    return Simulator.from_params(params, plant)


def set_quiet(quiet: bool) -> None:
    """Turn the progress display of every later sweep off (or on again)."""
    _quiet.set(bool(quiet))


class Progress:
    """done/total, rate and ETA on stderr: tqdm on a terminal; otherwise a line once the
    sweep's tasks are handed out (``started``: a log shows at once what is running) and one
    per ~10 %."""

    def __init__(self, total: int, desc: str | None):
        self.total, self.desc, self.done = total, desc, 0
        self.bar = None
        self._next = 0.1
        self._t0 = time.monotonic()
        if desc is None or _quiet.get() or total == 0:
            self.desc = None
        elif sys.stderr.isatty():
            from tqdm import tqdm
            try:
                cols, rows = os.get_terminal_size(sys.stderr.fileno())
            except OSError:
                cols = rows = 0
            # A terminal that reports no size (a bare pseudo-terminal) still gets a bar.
            self.bar = tqdm(total=total, desc=desc, unit="task", file=sys.stderr, leave=False,
                            ncols=cols if cols > 0 else 80, nrows=rows if rows > 0 else 24)

    def started(self) -> None:
        if self.bar is None and self.desc is not None:
            print(f"{self.desc}: 0/{self.total} tasks", file=sys.stderr, flush=True)

    def update(self) -> None:
        self.done += 1
        if self.bar is not None:
            self.bar.update(1)
        elif self.desc is not None and self.done >= self._next * self.total:
            dt = time.monotonic() - self._t0
            rate = self.done / dt if dt > 0 else float("inf")
            eta = (self.total - self.done) / rate if rate > 0 else float("inf")
            print(f"{self.desc}: {self.done}/{self.total} ({100 * self.done / self.total:.0f} %), "
                  f"{rate:.2f} tasks/s, ETA {eta:.0f} s", file=sys.stderr, flush=True)
            while self._next * self.total <= self.done:
                self._next += 0.1

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


@contextmanager
def _stops_deferred():
    """Within the block, a stop signal whose handler raises (KeyboardInterrupt) only sets a
    flag; the block checks it at safe points (the callable it gets) and raises there. A
    KeyboardInterrupt raised inside concurrent.futures' own locking can leave a future's
    lock held, and the executor's shutdown then waits forever for its manager thread, which
    waits for that lock (measured: Ctrl-C just after a sweep handed out its tasks hung the
    command in 2 of 3 tries). A stop the block did not raise (it came after the block's last
    check: the sweep's last results, its pool's shutdown) is delivered to the handler there
    was as the block ends: it is a stop all the same (measured: lost in 1 of 10 stops of a
    loop of short sweeps before). Ignored and default (fatal) signals are left as they are."""
    got: list[int] = []
    previous = {}
    if threading.current_thread() is threading.main_thread():
        for sig in STOP_SIGNALS:
            if callable(signal.getsignal(sig)):
                previous[sig] = signal.signal(sig, lambda signum, _frame: got.append(signum))
    try:
        yield lambda: bool(got)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if got:                             # reached only when the block ended without raising
        signal.raise_signal(got[0])


def _collect(futures: list, progress: Progress, stopped) -> list:
    progress.started()
    try:
        pending = set(futures)
        while pending:
            if stopped():
                raise KeyboardInterrupt
            done, pending = wait(pending, timeout=0.1, return_when=FIRST_COMPLETED)
            for _ in done:
                progress.update()
        return [f.result() for f in futures]
    except BaseException:
        for f in futures:
            f.cancel()
        raise


def pmap(fn: Callable[[Any], Any], tasks: Iterable, desc: str | None = None,
         workers: int | None = None) -> list:
    """[fn(t) for t in tasks], in order, computed in parallel.

    ``fn`` must be a module-level function and each task picklable. ``desc`` names the
    sweep in the progress display (None: no display)."""
    tasks = list(tasks)
    progress = Progress(len(tasks), desc)
    try:
        executor = _executor.get()
        if executor is not None:
            with _stops_deferred() as stopped:
                return _collect([executor.submit(fn, t) for t in tasks], progress, stopped)
        workers = workers or os.cpu_count() or 1
        if workers <= 1 or len(tasks) < MIN_PARALLEL:
            out = []
            progress.started()
            for t in tasks:
                out.append(fn(t))
                progress.update()
            return out
        with _stops_deferred() as stopped:
            pool = ProcessPoolExecutor(min(workers, len(tasks)),
                                       mp_context=mp.get_context("fork"), initializer=_pool_worker)
            previous_hook = threading.excepthook
            try:
                return _collect([pool.submit(fn, t) for t in tasks], progress, stopped)
            except BaseException:
                threading.excepthook = _quiet_cancelled(previous_hook)
                _end_workers(pool)
                raise
            finally:
                pool.shutdown(wait=True, cancel_futures=True)   # joins its manager thread
                threading.excepthook = previous_hook
    finally:
        progress.close()


def _pool_worker() -> None:
    """A worker of the local pool: a stop is its parent's to handle (SIGINT and SIGHUP, sent
    to the terminal's whole process group, are ignored here), and it ends with its parent,
    however the parent ends (SIGTERM at its default action)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    die_with_parent(mp.parent_process().pid)


def _quiet_cancelled(previous):
    """A thread excepthook that drops the InvalidStateError of CPython 3.11's process-pool
    manager thread, which, when the workers of a stopped sweep are ended, sets an exception
    on a future the sweep has cancelled and prints that thread's traceback (seen once in a
    Ctrl-C of `biped robustness`); anything else goes to ``previous``."""
    def hook(args) -> None:
        if not issubclass(args.exc_type, InvalidStateError):
            previous(args)
    return hook


def _end_workers(pool: ProcessPoolExecutor) -> None:
    """A sweep stopped (Ctrl-C, SIGTERM, an error): end its workers now instead of waiting
    for the tasks they are in. (concurrent.futures has no public call for it: its worker
    processes are ``_processes``.)"""
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        if proc.is_alive():
            proc.terminate()


def parse_cluster(spec: str | None) -> tuple[str, Any]:
    """("local", None), ("dask-local", N) or ("dask", address); InputError otherwise."""
    if spec is None or spec == "local":
        return "local", None
    if spec.startswith("dask-local:"):
        try:
            n = int(spec.split(":", 1)[1])
        except ValueError:
            n = 0
        if n < 1:
            raise InputError(f"--cluster {spec}: expected dask-local:N with N >= 1 workers")
        return "dask-local", n
    if spec.startswith("tcp://") and ":" in spec[6:]:
        return "dask", spec
    raise InputError(f"--cluster {spec!r}: expected local, dask-local:N or tcp://HOST:PORT")


@contextmanager
def cluster(spec: str | None, timeout: float = 30.0, announce=None):
    """Run every ``pmap`` inside the block on the executor ``spec`` names; ``announce`` says
    at once what a connection to a scheduler waits for, and how long at most."""
    kind, arg = parse_cluster(spec)
    if kind == "local":
        yield None
        return
    if kind == "dask" and announce is not None:
        announce(f"connecting to the Dask scheduler {arg} (giving up after {timeout:g} s)")
    import logging

    from dask.distributed import Client, LocalCluster
    for name in ("distributed", "tornado"):
        logging.getLogger(name).setLevel(logging.ERROR)
    local = None
    try:
        if kind == "dask-local":
            local = LocalCluster(n_workers=arg, threads_per_worker=1, processes=True,
                                 dashboard_address=None, silence_logs=logging.ERROR)
            client = Client(local, timeout=timeout)
        else:
            client = Client(arg, timeout=timeout)
    except (OSError, TimeoutError) as exc:
        if local is not None:
            local.close()
        raise InputError(f"--cluster {spec}: cannot reach the Dask scheduler ({exc})") from None
    token = _executor.set(client.get_executor(retries=DASK_RETRIES, pure=False))
    try:
        yield client
    finally:
        _executor.reset(token)
        client.close()
        if local is not None:
            local.close()
