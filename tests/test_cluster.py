"""One way to run sweeps: the local process pool or a Dask cluster, the same numbers either
way, a lost worker retried; progress on long work; the robustness atlas."""
from __future__ import annotations

import contextvars
import json
import os
import pty
import select
import signal
import subprocess
import threading
import time

import numpy as np
import pytest

from biped_core import parallel
from biped_core.robustness import directions, robustness_maps

ROBUST = ("robustness", "--gait", "gait1", "--policy", "adaptive", "K1", "--sizes", "0.05",
          "0.2", "0.5", "--samples", "6", "--steps", "20", "--json")


def biped(*args, timeout=600):
    return subprocess.run(["biped", *args], capture_output=True, text=True, timeout=timeout)


def test_a_dask_cluster_gives_the_maps_of_the_local_pool():
    local = biped(*ROBUST)
    dask = biped(*ROBUST, "--cluster", "dask-local:2")
    assert local.returncode == 0, local.stderr
    assert dask.returncode == 0, dask.stderr
    assert json.loads(local.stdout)["maps"] == json.loads(dask.stdout)["maps"]


def test_the_atlas_maps_every_gait_of_the_library(library, tmp_path):
    proc = biped("robustness", "--gait", "all", "--sizes", "0.05", "--samples", "1",
                 "--steps", "8", "--out", str(tmp_path), "--json")
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert {m["gait"] for m in data["maps"]} == set(library.gaits)
    assert (tmp_path / "atlas.png").stat().st_size > 0
    assert json.loads((tmp_path / "atlas.json").read_text())["maps"] == data["maps"]


def test_a_worker_lost_mid_sweep_changes_nothing(params, library):
    sizes, samples = (0.05, 0.3), 6
    expected = robustness_maps(params, library, ["gait1"], ["adaptive"], sizes, samples,
                               steps=15)
    result: dict = {}
    with parallel.cluster("dask-local:2") as client:
        pids = client.run(os.getpid)                    # worker address -> pid
        # The cluster is this context's (a context variable): the thread runs in a copy of
        # it, else its sweep would go to the local pool and no Dask worker would hold a task.
        ctx = contextvars.copy_context()
        sweep = threading.Thread(target=lambda: ctx.run(lambda: result.update(
            maps=robustness_maps(params, library, ["gait1"], ["adaptive"], sizes, samples,
                                 steps=15))))
        sweep.start()
        victim, pid = next(iter(pids.items()))
        deadline, busy = time.monotonic() + 120.0, False
        while not busy and time.monotonic() < deadline:   # the victim holds a task now
            busy = bool(client.processing().get(victim))
            time.sleep(0.05)
        assert busy, "no task ever ran on the victim worker"
        os.kill(pid, 9)
        sweep.join(600)
    assert not sweep.is_alive()
    assert result["maps"] == expected


def test_seeds_are_drawn_per_start_not_per_worker():
    a = directions(1, (0.1, 0.2), 3, 6)
    b = directions(1, (0.1, 0.2), 3, 6)
    assert all(np.array_equal(x[1], y[1]) for x, y in zip(a, b))


def test_a_bad_cluster_is_refused_in_one_line():
    proc = biped("robustness", "--gait", "gait1", "--cluster", "dask-local:zero")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "--cluster" in proc.stderr


def test_progress_is_a_bar_on_a_terminal_and_lines_otherwise():
    args = ["biped", "robustness", "--gait", "gait1", "--sizes", "0.05", "--samples", "8",
            "--steps", "6", "--json"]
    master, slave = pty.openpty()
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=slave, close_fds=True)
    os.close(slave)
    seen = b""
    while True:
        ready, _, _ = select.select([master], [], [], 1.0)
        if ready:
            try:
                chunk = os.read(master, 4096)
            except OSError:
                break
            if not chunk:
                break
            seen += chunk
        elif proc.poll() is not None:
            break
    proc.wait(120)
    os.close(master)
    text = seen.decode(errors="replace")
    assert proc.returncode == 0
    assert "robustness:" in text and "task/s" in text and "|" in text, text
    piped = biped(*args[1:])
    assert "robustness: 8/8 (100 %)" in piped.stderr
    quiet = biped(*args[1:], "--quiet")
    assert "robustness:" not in quiet.stderr


def test_a_stopped_sweeps_pool_teardown_error_is_dropped_and_nothing_else():
    """CPython 3.11's process-pool manager thread may raise InvalidStateError when a stopped
    sweep ends its workers (a cancelled future); that one error prints no traceback, any
    other thread error still does."""
    from concurrent.futures import InvalidStateError

    from biped_core.parallel import _quiet_cancelled
    seen = []
    hook = _quiet_cancelled(lambda args: seen.append(args.exc_type))
    for exc in (InvalidStateError("CANCELLED"), ValueError("a real error")):
        def fail(e=exc):
            raise e
        t = threading.Thread(target=fail)
        old, threading.excepthook = threading.excepthook, hook
        try:
            t.start()
            t.join()
        finally:
            threading.excepthook = old
    assert seen == [ValueError]


def test_a_stop_that_comes_after_a_sweeps_last_check_still_stops_the_command():
    """A stop a sweep deferred (it came after the sweep's last look at it: its last results,
    its pool's shutdown) reaches the command's own handler as the sweep ends; before, the
    command went on as if nothing had come (1 stop in 10, a loop of short sweeps)."""
    def stop(*_):
        raise KeyboardInterrupt
    previous = signal.signal(signal.SIGTERM, stop)
    try:
        with pytest.raises(KeyboardInterrupt):
            with parallel._stops_deferred() as stopped:
                signal.raise_signal(signal.SIGTERM)      # deferred: the block goes on
                assert stopped()
        assert signal.getsignal(signal.SIGTERM) is stop
        with parallel._stops_deferred() as stopped:      # no stop: nothing raised
            assert not stopped()
    finally:
        signal.signal(signal.SIGTERM, previous)
