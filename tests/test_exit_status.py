"""The exit-status contract of the README, one representative of each class for each program
(``biped``, ``biped-ros``, the nodes): bad input 2, goal not reached 1, interrupted 130 (a
node run alone: 0), and a reader that goes away (a closed pipe) is no error."""
from __future__ import annotations

import os
import signal
import subprocess
import time

import pytest

from rosutil import DEMO, ROOT, env_for, fresh_domain, no_leftover_processes, wait_for_text


def last_line(text: str) -> str:
    lines = [ln for ln in text.strip().splitlines() if ln.strip()]
    return lines[-1] if lines else ""


def run(args, env=None, timeout=300) -> subprocess.CompletedProcess:
    return subprocess.run(args, capture_output=True, text=True, timeout=timeout,
                          env=env or env_for(None), cwd=ROOT)


def scenario(tmp_path, text: str):
    path = tmp_path / "scenario.yaml"
    path.write_text(text)
    return str(path)


def test_biped_bad_input_is_2_with_one_line():
    proc = run(["biped", "simulate", "--gait", "nosuch"])
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and proc.stderr.startswith("biped: ")
    assert "nosuch" in proc.stderr and "Traceback" not in proc.stderr


def test_biped_goal_not_reached_is_1_with_a_failed_line():
    """No MuJoCo orbit of L20 from its own walk without feedback (it falls): a computation
    on valid input that does not reach its goal."""
    proc = run(["biped", "gains", "--engine", "mujoco", "--gait", "L20", "--quiet"])
    assert proc.returncode == 1, proc.stderr
    assert last_line(proc.stderr).startswith("biped: failed: no mujoco orbit of L20")
    assert "Traceback" not in proc.stderr


def test_biped_a_walk_that_breaks_a_constraint_is_a_result_with_status_0():
    """The naive switch gait 2 -> gait 1 slips in step 4: the walk and its verdict are what
    the command computes (exit 0, the verdict on stdout and in --json); `biped-ros launch`
    ends such a run with 1 (``test_biped_ros_a_run_that_breaks_a_constraint_is_1...``)."""
    proc = run(["biped", "transition", "simulate", "--from", "gait2", "--to", "gait1",
                "--baseline", "naive"])
    assert proc.returncode == 0, proc.stderr
    assert last_line(proc.stdout).endswith("NOT physically valid"), proc.stdout[-500:]
    assert proc.stderr == ""


@pytest.mark.ros
def test_biped_ros_bad_input_is_2_before_anything_starts(tmp_path):
    out = tmp_path / "run"
    proc = run(["biped-ros", "launch", "--out", str(out), "--scenario",
                scenario(tmp_path, "gait: nosuch\nsteps: 3\n")])
    assert proc.returncode == 2, proc.stderr
    assert last_line(proc.stderr).startswith("biped-ros: ") and "nosuch" in proc.stderr
    assert not out.exists()                    # nothing started, no run folder
    assert no_leftover_processes() == []


@pytest.mark.ros
def test_biped_ros_goal_not_reached_is_1(tmp_path):
    """A scripted call the system refuses: the scenario did not run as written."""
    proc = run(["biped-ros", "launch", "--out", str(tmp_path / "run"), "--scenario",
                scenario(tmp_path, "gait: gait2\nsteps: 4\ncalls:\n"
                                   "  - {after_step: 1, call: transition_to_gait, "
                                   "target: gait2}\n")])
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "the scenario did not run as written" in last_line(proc.stderr)
    assert no_leftover_processes() == []


def test_biped_ros_a_run_that_falls_is_1_and_its_report_says_so(tmp_path):
    """A walk that falls (gait 2 from 2 rad/s on each joint rate: step 1 stalls) ends
    biped-ros with 1 and one line naming the fall; `biped report` of its log says it too."""
    out = tmp_path / "run"
    proc = run(["biped-ros", "launch", "--out", str(out), "--scenario",
                scenario(tmp_path, "gait: gait2\nsteps: 3\n"
                                   "perturbation: [2.0, -2.0, 2.0, -2.0, 2.0, -2.0]\n")])
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert last_line(proc.stderr).startswith("biped-ros: the run failed: FALLEN"), proc.stderr
    rep = run(["biped", "report", str(out / "run.mcap"), "--out", str(tmp_path / "rep")])
    said = rep.stdout + rep.stderr
    assert "the run FELL: step 1" in said and "Traceback" not in said, said
    assert no_leftover_processes() == []


def test_biped_ros_a_run_that_breaks_a_constraint_is_1_with_one_line(tmp_path):
    """A walk that breaks a physical limit and walks on (gait 1 with a torque delay of two
    ticks: its swing foot dips 0.34 mm below the ground after each lift-off) reaches its
    STEP_LIMIT, and the launch still ends with 1 and one line naming the first violation."""
    proc = run(["biped-ros", "launch", "--out", str(tmp_path / "run"), "--delay-ticks", "2",
                "--scenario", scenario(tmp_path, "gait: gait1\nsteps: 3\n")])
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "STEP_LIMIT after 3 steps" in proc.stdout, proc.stdout
    line = last_line(proc.stderr)
    assert line.startswith("biped-ros: the run broke a physical limit"), proc.stderr
    assert "swing-foot height" in line and "Traceback" not in proc.stderr
    assert no_leftover_processes() == []


def _interrupt(args, ready: str | None, tmp_path, env=None) -> tuple[int, str]:
    """Start ``args``, SIGINT it once its output shows ``ready`` (None: after 3 s; a node
    stops with 0 whenever the signal comes, even while it imports)."""
    log = tmp_path / "out.log"
    with open(log, "w") as f:
        proc = subprocess.Popen(args, stdout=f, stderr=subprocess.STDOUT, text=True,
                                env=env or env_for(None), cwd=ROOT)
    try:
        if ready is None:
            time.sleep(3.0)
        else:
            assert wait_for_text(log, ready, timeout=120), log.read_text()
        proc.send_signal(signal.SIGINT)
        status = proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    return status, log.read_text()


def test_biped_interrupted_is_130(tmp_path):
    code, text = _interrupt(["biped", "robustness", "--gait", "gait1", "--policy", "K1",
                               "--samples", "400", "--steps", "30"], "robustness", tmp_path)
    assert code == 130, text
    assert last_line(text) == "biped: interrupted" and "Traceback" not in text


@pytest.mark.ros
def test_biped_ros_interrupted_is_130(tmp_path):
    code, text = _interrupt(["biped-ros", "launch", "--scenario", str(DEMO), "--out",
                             str(tmp_path / "run")], "after step 5", tmp_path)
    assert code == 130, text
    assert "interrupted before the scenario ended" in last_line(text)
    assert "Traceback" not in text and no_leftover_processes() == []


@pytest.mark.ros
def test_a_node_alone_bad_input_is_2_and_interrupted_is_0(tmp_path):
    env = env_for(fresh_domain())
    exe = str(ROOT / "ros_ws" / "install" / "biped_sim_node" / "lib" / "biped_sim_node" /
              "biped_sim_node")
    proc = run([exe, "--ros-args", "-p", "params_file:=/nonexistent/robot.yaml"], env=env)
    assert proc.returncode == 2, proc.stderr
    assert "/nonexistent/robot.yaml" in last_line(proc.stderr)
    assert "Traceback" not in proc.stderr
    code, text = _interrupt([exe], None, tmp_path, env=env)
    assert code == 0 and "Traceback" not in text


@pytest.mark.parametrize("args", [["biped", "gait", "list"], ["biped-ros", "launch", "--help"],
                                  ["biped", "gains", "--gait", "gait1"]])
def test_a_reader_that_goes_away_is_no_error(args):
    """The pipe's reader closes before the command writes: status 0, nothing on stderr."""
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env=env_for(None), cwd=ROOT)
    proc.stdout.close()
    try:
        _, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert err.decode().strip() == ""


def test_every_promised_status_is_in_the_readme():
    readme = (ROOT / "README.md").read_text()
    for row in ("| 0 |", "| 1 |", "| 2 |", "| 130 |"):
        assert row in readme


def test_an_unreachable_scheduler_is_named_at_once():
    """--cluster tcp://...: the line saying what it waits for, and for how long, comes before
    the wait (then Ctrl-C ends it: 130)."""
    proc = subprocess.Popen(["biped", "robustness", "--gait", "gait1", "--cluster",
                             "tcp://127.0.0.1:9"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env_for(None), cwd=ROOT)
    try:
        first = proc.stderr.readline()
        assert "tcp://127.0.0.1:9" in first and "giving up after 30 s" in first, first
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=60) == 130
    finally:
        if proc.poll() is None:
            proc.kill()


def test_bench_takes_json_as_every_subcommand_does():
    from biped_core.cli import build_parser
    args = build_parser().parse_args(["bench", "--json"])
    assert args.json


@pytest.mark.ros
def test_a_launch_leaves_no_domain_lock_behind(tmp_path):
    """The launcher removes its domain's and its CPU's lock files. A file of the same name
    may exist afterwards only as another run's claim (another test's launch, in the other
    worker, may take the domain freed a moment ago): it then holds that run's pid, never
    this launcher's (seen once in CI, domain 93)."""
    import re

    from biped_bringup.tools.domains import LOCK_DIR
    proc = subprocess.Popen(["biped-ros", "launch", "--out", str(tmp_path / "run"),
                             "--scenario", scenario(tmp_path, "gait: gait1\nsteps: 2\n")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env_for(None), cwd=ROOT)
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, out + err

    def not_ours(path):
        try:
            holder = path.read_text().strip()
        except FileNotFoundError:
            return True
        return holder != str(proc.pid)
    domain = int(re.search(r"ROS_DOMAIN_ID=(\d+)", out).group(1))
    assert not_ours(LOCK_DIR / f"domain-{domain}.lock")
    if len(os.sched_getaffinity(0)) > 1:        # the loop's CPU was claimed, and released
        cpu = int(re.search(r"the 1 kHz loop's simulator on CPU (\d+)", out).group(1))
        assert not_ours(LOCK_DIR / f"cpu-{cpu}.lock")


@pytest.mark.parametrize("program", ["biped", "biped-ros"])
def test_a_stop_while_the_parser_is_built_is_130_in_one_line(program, monkeypatch, capsys):
    """Building a command's parser imports modules, after the stop handlers are in place
    (seen once in CI: a SIGINT there reached the user as a traceback)."""
    import importlib
    cli = importlib.import_module("biped_core.cli" if program == "biped" else
                                  "biped_bringup.tools.cli")

    def stopped():
        raise KeyboardInterrupt
    monkeypatch.setattr(cli, "build_parser", stopped)
    assert cli.main(["--help"]) == 130
    assert capsys.readouterr().err == f"{program}: interrupted\n"


@pytest.mark.ros
def test_a_loop_cpu_this_process_may_not_use_is_2_before_anything_starts(tmp_path):
    out = tmp_path / "run"
    cpu = max(os.sched_getaffinity(0)) + 1      # (a plant of its own: nothing written either)
    proc = run(["biped-ros", "launch", "--out", str(out), "--loop-cpu", str(cpu),
                "--model-error", "m3=+0.1"])
    assert proc.returncode == 2, proc.stderr
    assert last_line(proc.stderr) == f"biped-ros: error: --loop-cpu {cpu}: this process may " \
        f"run on CPUs {', '.join(map(str, sorted(os.sched_getaffinity(0))))} only"
    assert not out.exists()
    bad = run(["biped-ros", "launch", "--out", str(out), "--loop-cpu", "fast"])
    assert bad.returncode == 2 and "expected auto, none or a CPU's number" in bad.stderr


def test_a_file_error_during_the_work_is_1_with_the_files_name(capsys):
    """A run folder deleted under a launch: its run.json cannot be written at the end (once
    'internal error: FileNotFoundError ...'); a file error without a name stays internal."""
    from biped_core.commands import exit_status

    def lost():
        raise FileNotFoundError(2, "No such file or directory", "/tmp/gone/run.json")
    assert exit_status("biped-ros", lost) == 1
    err = capsys.readouterr().err
    assert err == "biped-ros: failed: /tmp/gone/run.json: No such file or directory\n"

    def unnamed():
        raise OSError("no name")
    assert exit_status("biped", unnamed) == 1
    assert capsys.readouterr().err.startswith("biped: internal error: OSError: no name")
