"""A long run keeps every process's memory flat (``make soak``; about 10 minutes here)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

import rosutil

pytestmark = [pytest.mark.ros, pytest.mark.soak]
STEPS = 1000
WARMUP = 60.0            # [s] of the run before the first sample: imports, first allocations
GROWTH_LIMIT_MB = 10.0


def rss_mb(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def children(pid: int) -> dict[str, int]:
    out = subprocess.run(["ps", "-ww", "-o", "pid=,args=", "--ppid", str(pid)], capture_output=True,
                         text=True).stdout
    found = {}
    for line in out.splitlines():
        p, args = line.strip().split(" ", 1)
        for exe in rosutil.NODE_EXECUTABLES:
            if exe in args:
                found[exe.rsplit("/", 1)[1]] = int(p)
    return found


def peak_rss_mb(args: list[str], env=None) -> float:
    """The peak resident memory of a command run to its end [MB] (it must succeed)."""
    code = ("import resource, subprocess, sys; p = subprocess.run(sys.argv[1:], "
            "capture_output=True); print(p.returncode, "
            "resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")
    out = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                         env=env, timeout=1800).stdout.split()
    assert out and out[0] == "0", (args, out)
    return int(out[1]) / 1024.0


def test_a_1000_step_run_keeps_every_process_flat(tmp_path):
    scenario = tmp_path / "soak.yaml"
    scenario.write_text(yaml.safe_dump({"gait": "gait2", "steps": STEPS, "policy": "adaptive"}))
    out = tmp_path / "run"
    proc = rosutil.start_launcher(out, "--scenario", str(scenario))
    samples: dict[str, list[tuple[float, float]]] = {}
    t0 = time.monotonic()
    while proc.poll() is None:
        time.sleep(5.0)
        t = time.monotonic() - t0
        if t < WARMUP:
            continue
        for name, pid in {"launcher": proc.pid, **children(proc.pid)}.items():
            mb = rss_mb(pid)
            if mb is not None:
                samples.setdefault(name, []).append((t, mb))
    assert proc.returncode == 0, (tmp_path / "run.log").read_text()[-2000:]
    run = json.loads((out / "run.json").read_text())
    assert run["steps"] == STEPS
    report = {}
    for name, s in samples.items():
        growth = s[-1][1] - s[0][1]
        minutes = (s[-1][0] - s[0][0]) / 60.0
        report[name] = {"first_mb": s[0][1], "last_mb": s[-1][1], "growth_mb": growth,
                        "mb_per_min": growth / minutes if minutes > 0 else 0.0}
    (Path(os.environ.get("BIPED_SOAK_REPORT", tmp_path / "soak.json"))).write_text(
        json.dumps(report, indent=2))
    print(json.dumps(report, indent=2))
    assert set(report) >= {"launcher", "biped_sim_node", "controller_node", "gait_manager_node",
                           "biped_recorder"}
    for name, r in report.items():
        assert r["growth_mb"] < GROWTH_LIMIT_MB, (name, r)
    # Reading it back: the report and the replay of the 1000-step log need at most 1.5 x
    # what they need for a 100-step one.
    short = tmp_path / "short"
    scenario.write_text(yaml.safe_dump({"gait": "gait2", "steps": 100, "policy": "adaptive"}))
    assert rosutil.launch(short, scenario=scenario).returncode == 0
    env = rosutil.env_for(rosutil.fresh_domain())
    peaks = {}
    for name, log in (("short", short / "run.mcap"), ("long", out / "run.mcap")):
        peaks[name] = (peak_rss_mb(["biped", "report", str(log), "--out",
                                    str(tmp_path / f"report-{name}")]),
                       peak_rss_mb(["biped-ros", "replay", str(log), "--rate", "0"], env))
    print(json.dumps({"report_mb": [peaks["short"][0], peaks["long"][0]],
                      "replay_mb": [peaks["short"][1], peaks["long"][1]]}))
    assert peaks["long"][0] <= 1.5 * peaks["short"][0], peaks
    assert peaks["long"][1] <= 1.5 * peaks["short"][1], peaks
