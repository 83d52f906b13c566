"""--cpu-latency: the PM QoS request on the CPUs' wake-up latency that a launch holds while
it runs (``processes.LatencyRequest``), released however its process ends."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

import rosutil
from rosutil import ROOT, env_for

DEVICE = "/dev/cpu_dma_latency"


def system_latency() -> int | None:
    """The latency the system's requests hold now [us] (None where it cannot be read)."""
    try:
        with open(DEVICE, "rb") as f:
            return int.from_bytes(f.read(4), sys.byteorder, signed=True)
    except OSError:
        return None


def holdable() -> bool:
    try:
        os.close(os.open(DEVICE, os.O_WRONLY))
    except OSError:
        return False
    return system_latency() is not None


def test_a_request_that_cannot_be_made_is_refused_with_its_reason(tmp_path):
    from biped_core.processes import LatencyRequest
    missing = tmp_path / "no_device"
    r = LatencyRequest(0, str(missing))
    assert r.fd is None and r.refused == f"{missing}: No such file or directory"
    assert r.describe() == f"the CPUs' wake-up latency is not held ({missing}: No such " \
        f"file or directory): the idle CPUs sleep as the system has them"
    r.release()                     # nothing held: nothing to release
    locked = tmp_path / "locked"
    locked.write_bytes(b"")
    locked.chmod(0o400)
    if os.geteuid() != 0:           # root may write any file
        assert LatencyRequest(0, str(locked)).refused.endswith("Permission denied; it needs root")


@pytest.mark.skipif(not holdable(), reason="the PM QoS device cannot be written here (root)")
def test_a_request_holds_the_latency_until_released_or_its_process_dies():
    from biped_core.processes import LatencyRequest
    before = system_latency()
    r = LatencyRequest(77)
    try:
        assert r.refused == "" and system_latency() == min(before, 77)
        assert r.describe() == f"no idle CPU sleeps deeper than it can leave in 77 µs while " \
            f"this runs ({DEVICE})"
    finally:
        r.release()
    assert system_latency() == before
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time\n"
         "from biped_core.processes import LatencyRequest\n"
         "r = LatencyRequest(0)\nprint(r.refused or 'held', flush=True)\ntime.sleep(60)"],
        stdout=subprocess.PIPE, text=True, env=env_for(None))
    try:
        assert holder.stdout.readline().strip() == "held"
        assert system_latency() == 0
    finally:
        holder.send_signal(signal.SIGKILL)       # no clean-up of its own: the kernel's
        holder.wait(10)
    assert system_latency() == before


@pytest.mark.ros
def test_a_launch_holds_the_request_while_it_runs_and_says_so(tmp_path):
    before = system_latency()
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text("gait: gait2\nsteps: 3\npolicy: adaptive\n")
    out = tmp_path / "run"
    proc = subprocess.Popen(["biped-ros", "launch", "--scenario", str(scenario), "--out",
                             str(out), "--cpu-latency", "0"], env=env_for(None), cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    seen = set()
    while proc.poll() is None:
        seen.add(system_latency())
        time.sleep(0.05)
    stdout, stderr = proc.communicate()
    assert proc.returncode == 0, stdout + stderr
    if holdable():
        assert "biped-ros: no idle CPU sleeps deeper than it can leave in 0 µs while this runs " \
            f"({DEVICE}: idle CPUs poll, each at 100 %)" in stdout
        assert 0 in seen and system_latency() == before
    else:
        assert "biped-ros: the CPUs' wake-up latency is not held" in stdout
    assert rosutil.no_leftover_processes() == []


@pytest.mark.ros
def test_a_stopped_launch_releases_the_request(tmp_path):
    """SIGTERM to a walk without a scenario: status 0, the request released, no process left."""
    before = system_latency()
    log = tmp_path / "out.log"
    with open(log, "w") as f:
        proc = subprocess.Popen(["biped-ros", "launch", "--out", str(tmp_path / "run"),
                                 "--no-record", "--cpu-latency", "0"], stdout=f,
                                stderr=subprocess.STDOUT, text=True, env=env_for(None),
                                cwd=ROOT)
    try:
        assert rosutil.wait_for_text(log, "Ctrl-C to stop", timeout=120), log.read_text()
        if holdable():
            assert system_latency() == 0
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=60) == 0, log.read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
    assert system_latency() == before
    assert "Traceback" not in log.read_text() and rosutil.no_leftover_processes() == []


def test_a_bad_cpu_latency_is_2_before_anything_starts(tmp_path, capsys):
    from biped_bringup.tools.cli import build_parser

    def expected(value: str) -> str:
        return f"biped-ros launch: error: argument --cpu-latency: expected a whole number of " \
            f"microseconds in 0..2000000000, got {value!r}"
    out = tmp_path / "run"
    proc = subprocess.run(["biped-ros", "launch", "--out", str(out), "--cpu-latency=-1"],
                          capture_output=True, text=True, env=env_for(None), cwd=ROOT,
                          timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().splitlines()[-1] == expected("-1")
    assert not out.exists()
    for value in ("fast", "2000000001", "１", ""):      # the same parser, in this process
        with pytest.raises(SystemExit) as stop:
            build_parser().parse_args(["launch", f"--cpu-latency={value}"])
        assert stop.value.code == 2
        assert capsys.readouterr().err.strip().splitlines()[-1] == expected(value)
    assert build_parser().parse_args(["launch", "--cpu-latency", "0"]).cpu_latency == 0


def test_the_bench_measures_a_round_with_the_idle_cpus_polling(monkeypatch):
    """``polling_round``: its floor under the bench's own request (held while it is measured,
    released before the launches, which hold theirs), the launches with --cpu-latency 0, and
    the ratio of their figures; where the request is refused, why and no figures."""
    from biped_bringup.tools import ros_bench, system
    from biped_core import processes
    held, launched = [], []

    class Request:
        refused = ""

        def __init__(self, us):
            held.append(us)

        def release(self):
            held.append("released")

    def floor(**kw):
        assert held == [0]                  # measured under the request
        return {"us": 100.0}

    def launch(_scenario, *extra):
        assert held == [0, "released"]
        launched.append(extra)
        return {"ros_tick_us": 250.0 if "mujoco" not in extra else 800.0,
                "tick_plant_us_median": 40.0, "real_time_factor": 3.0 if not launched[1:] else 1.2}
    monkeypatch.setattr(processes, "LatencyRequest", Request)
    monkeypatch.setattr(system, "pin_loop", lambda *a, **k: (None, None))
    monkeypatch.setattr(ros_bench, "roundtrip_floor", floor)
    monkeypatch.setattr(ros_bench, "launch_stats", launch)
    assert ros_bench.polling_round() == {
        "ros_roundtrip_floor_us_polling": 100.0, "ros_tick_us_polling": 250.0,
        "ros_tick_plant_us_polling": 40.0, "ros_tick_over_floor_polling": 2.5,
        "ros_lockstep_rtf_polling": 3.0, "ros_lockstep_rtf_mujoco_polling": 1.2}
    assert launched == [("--cpu-latency", "0"), ("--cpu-latency", "0", "--engine", "mujoco")]
    Request.refused = "/dev/cpu_dma_latency: Permission denied; it needs root"
    held.clear()
    launched.clear()
    assert ros_bench.polling_round() == {"ros_polling_refused": Request.refused}
    assert held == [0, "released"] and launched == []
