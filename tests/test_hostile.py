"""A run that went wrong never reports success: the hostile cases of the system, each
numbered as in the issue that listed them."""
from __future__ import annotations

import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from biped_core.errors import BipedError
from biped_core.library import DEFAULT_LIBRARY_FILE
from biped_core.mcaplog import empty_log, read_log
from biped_core.modes import RunStatus
from biped_core.paths import DEFAULT_PARAMS_FILE

import rosutil

pytestmark = pytest.mark.ros
DEMO = str(rosutil.DEMO)


def biped(*args, timeout=300):
    return subprocess.run(["biped", *args], capture_output=True, text=True, timeout=timeout)


def biped_ros(*args, env=None, timeout=120):
    return subprocess.run(["biped-ros", *args], capture_output=True, text=True, timeout=timeout,
                          env=env)


def one_clean_line(proc, code=2, *fragments):
    """Exit ``code`` with one line on stderr, no traceback, naming each fragment."""
    assert proc.returncode == code, (proc.returncode, proc.stdout[-500:], proc.stderr[-800:])
    assert "Traceback" not in proc.stderr + proc.stdout
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    for f in fragments:
        assert f in proc.stderr, (f, proc.stderr)


@pytest.fixture(scope="module")
def demo_log(demo_runs):
    return demo_runs[1] / "run.mcap"


def steps_table(out: Path) -> list[tuple]:
    rows = json.loads((out / "report" / "summary.json").read_text())["steps_table"]
    return [(r["step"], r["gait"], r["mode"], r["gain_index"], r["error_norm"]) for r in rows]


# ---- 1. two runs on one host ---------------------------------------------------------------
def test_two_launches_at_once_each_take_a_free_domain_and_walk_their_own_run(tmp_path):
    env = dict(os.environ)
    env.pop("ROS_DOMAIN_ID", None)
    outs = [tmp_path / "a", tmp_path / "b"]
    procs = [subprocess.Popen(["biped-ros", "launch", "--scenario", DEMO, "--out", str(o),
                               "--report"], env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True) for o in outs]
    texts = [p.communicate(timeout=300)[0] for p in procs]
    for p, t in zip(procs, texts):
        assert p.returncode == 0, t
    domains = [t.split("ROS_DOMAIN_ID=")[1].split(",")[0] for t in texts]
    assert domains[0] != domains[1]
    a, b = (steps_table(o) for o in outs)
    assert a == b and len(a) == 20
    assert a[-1][4] < 1e-10                           # converged to gait 1's fixed point
    for o in outs:
        log = read_log(o / "run.mcap")
        assert len(log.topic("/biped/torque_command")) == len(log.topic("/biped/state"))


def test_two_systems_on_one_domain_are_caught(tmp_path):
    """Forced onto one domain, the runs see each other's traffic and one of them stops with
    FOREIGN_TRAFFIC; neither reports a normal end."""
    from biped_bringup.tools.system import System
    from biped_interfaces.srv import ResetSimulation
    with rosutil.running_system(tmp_path / "a", {"biped_sim_node": {"autostart": False}},
                                record=False) as (system_a, c):
        assert c.call("reset", ResetSimulation.Request(gait="gait2"), 30).success
        other = System(tmp_path / "b", system_a.domain_id,
                       {"biped_sim_node": {"autostart": True}}, record=False)
        other.start()
        try:
            assert rosutil.spin_until(c, lambda: any(
                m.status == RunStatus.FOREIGN_TRAFFIC for m in c.status_history), 60)
        finally:
            other.stop()
    foreign = [m for m in c.status_history if m.status == RunStatus.FOREIGN_TRAFFIC]
    assert foreign and "publishers of /biped/" in foreign[0].reason, foreign


MODES = {"lockstep": (), "free-running": ("--free-running",)}
# The free-running runs meet wall-clock deadlines: they run alone (conftest: wall_clock).
MODE_PARAMS = [pytest.param("lockstep"),
               pytest.param("free-running", marks=pytest.mark.wall_clock)]


def walking_launcher(tmp_path, settle: float = 1.0, mode: str = "lockstep"):
    """``biped-ros launch`` into tmp_path/run, once it walks (and ``settle`` s more), in
    lockstep or free-running: (process, its log)."""
    proc = rosutil.start_launcher(tmp_path / "run", *MODES[mode])
    log = tmp_path / "run.log"
    assert rosutil.wait_for_text(log, "Ctrl-C to stop", 60), log.read_text()
    time.sleep(settle)
    return proc, log


# ---- 2. any failed node fails the run ------------------------------------------------------
@pytest.mark.parametrize("mode", MODE_PARAMS)
@pytest.mark.parametrize("victim", ["gait_manager_node", "biped_sim_node", "biped_recorder"])
def test_a_node_killed_while_walking_fails_the_run(tmp_path, victim, mode):
    proc, log = walking_launcher(tmp_path, mode=mode)
    mine = rosutil.session_processes([f"/{victim} "])
    assert mine, "the victim is not running"
    segments = rosutil.shared_memory(int(line.split()[0]) for line in mine)
    assert segments, "the victim holds no shared memory of Fast DDS"
    for line in mine:
        os.kill(int(line.split()[0]), signal.SIGKILL)
    proc.wait(60)
    text = log.read_text()
    assert proc.returncode == 1, text
    assert victim in text and "SIGKILL" in text and "Traceback" not in text
    assert rosutil.no_leftover_processes() == []
    assert rosutil.left_in_memory(segments) == []       # the launcher removed them


# ---- 3. signals ----------------------------------------------------------------------------
@pytest.mark.parametrize("mode", MODE_PARAMS)
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_every_stop_signal_stops_everything_cleanly(tmp_path, sig, mode):
    proc, log = walking_launcher(tmp_path, mode=mode)
    proc.send_signal(sig)
    proc.wait(60)
    assert proc.returncode == 0, log.read_text()
    assert rosutil.no_leftover_processes() == []
    out = tmp_path / "run"
    for f in [log, *(out / "logs").glob("*.log")]:
        assert "Traceback" not in f.read_text(), f
    assert read_log(out / "run.mcap").complete


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_stops_that_keep_coming_until_the_launcher_has_exited_change_nothing(tmp_path, sig):
    """Ctrl-C pressed again and again: the first stop stops everything, the others (one
    every 50 ms until the launcher has exited, its interpreter's finalization included,
    where Python gives a signal its default action back) change nothing. Before, the
    launcher then died by the signal, with no line."""
    proc, log = walking_launcher(tmp_path, settle=0.5)
    sent = 0
    while proc.poll() is None and sent < 1200:
        proc.send_signal(sig)
        sent += 1
        time.sleep(0.05)
    proc.wait(10)
    assert sent > 3 and proc.returncode == 0, (sent, proc.returncode, log.read_text())
    assert rosutil.no_leftover_processes() == []
    out = tmp_path / "run"
    for f in [log, *(out / "logs").glob("*.log")]:
        assert "Traceback" not in f.read_text(), f
    assert read_log(out / "run.mcap").complete


SLOW_TO_STOP = """
import signal, sys, time
def stop(*_):
    time.sleep(0.5)                     # an orderly stop takes its time
    open(sys.argv[1], "w").write("stopped")
    sys.exit(0)
signal.signal(signal.SIGINT, stop)
time.sleep(60)
"""


def test_a_stopped_bench_stops_its_child_and_waits_for_it(tmp_path):
    """``biped-ros bench`` stopped while a launch (or a ping) of its own runs: the child gets
    SIGINT and is waited for; subprocess.run would have SIGKILLed it 0.25 s later, and a
    launcher killed so leaves its nodes running after the bench has exited."""
    from biped_bringup.tools.ros_bench import run_child

    def interrupt(*_):
        raise KeyboardInterrupt
    previous = signal.signal(signal.SIGALRM, interrupt)
    signal.setitimer(signal.ITIMER_REAL, 1.0)       # the stop, while the child runs
    t0 = time.monotonic()
    try:
        with pytest.raises(KeyboardInterrupt):
            run_child([rosutil.PY, "-c", SLOW_TO_STOP, str(tmp_path / "end")],
                      dict(os.environ), 60)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    assert (tmp_path / "end").read_text() == "stopped"
    assert time.monotonic() - t0 > 1.4


def test_a_launch_stopped_while_its_nodes_start_is_clean_and_says_what_it_kept(tmp_path):
    """Ctrl-C as soon as the recorder's process exists (it still imports its modules): the
    nodes stop without a traceback, and the launcher says whether a log was written."""
    proc = rosutil.start_launcher(tmp_path / "run", "--scenario", DEMO)
    log = tmp_path / "run.log"
    deadline = time.monotonic() + 60
    while not rosutil.session_processes(["/biped_recorder "]) and \
            time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.01)
    proc.send_signal(signal.SIGINT)
    proc.wait(60)
    text = log.read_text()
    assert proc.returncode == 130, text
    assert rosutil.no_leftover_processes() == []
    out = tmp_path / "run"
    for f in [log, *(out / "logs").glob("*.log")]:
        assert "Traceback" not in f.read_text(), f
    if "interrupted before anything was recorded" in text:    # stopped before its first
        assert empty_log(out / "run.mcap")                    # message: a complete, empty file
        with pytest.raises(BipedError, match="no records"):
            read_log(out / "run.mcap")
    elif (out / "run.mcap").is_file():
        assert read_log(out / "run.mcap").complete
        assert "interrupted before the scenario ended" in text
    else:
        assert "interrupted before the recorder had written" in text


@pytest.mark.parametrize("mode", MODE_PARAMS)
def test_children_never_outlive_a_killed_launcher(tmp_path, mode):
    from biped_bringup.dds_shm import remove_dead
    proc, _ = walking_launcher(tmp_path, settle=0.0, mode=mode)
    children = rosutil.shared_memory(int(ln.split()[0]) for ln in rosutil.session_processes())
    own = rosutil.shared_memory([proc.pid])
    assert len(children) == 4 and len(own) == 1, (children, own)
    proc.kill()
    proc.wait(10)
    # The guarantee: a child ends by itself at the latest STOP_DEADLINE after its stop (it
    # gets SIGTERM when the launcher dies); it normally ends within a second or two.
    from biped_bringup.nodeutil import STOP_DEADLINE
    deadline = time.monotonic() + STOP_DEADLINE + 5
    while rosutil.no_leftover_processes() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert rosutil.no_leftover_processes() == []
    # Each child removed its own shared memory. The killed launcher could not remove its own
    # (its peers' Fast DDS sometimes does): what is left of it goes now.
    assert rosutil.left_in_memory(children) == []
    remove_dead(own)


HOLDER = """
import fcntl, sys, time
from pathlib import Path
from biped_bringup import dds_shm
lock = open(sys.argv[1])                          # what a participant's process holds
fcntl.flock(lock, fcntl.LOCK_EX)
print(dds_shm.own_segments(), flush=True)
if sys.argv[2] == "leave":
    print(dds_shm.remove_own(Path(sys.argv[1]).parent), flush=True)
else:
    time.sleep(60)
"""


def test_the_shared_memory_of_a_dead_process_is_removed_and_a_live_ones_kept(tmp_path):
    """``dds_shm`` on segments of its own making: a lock file held by a live process keeps its
    segment; a free one (its owner dead) and a process's own, as it leaves, are removed."""
    from biped_bringup import dds_shm
    live, dead, left = (f"fastrtps_{c * 16}" for c in "abc")
    for name in (live, dead, left):
        (tmp_path / name).write_bytes(b"segment")
        (tmp_path / f"{name}_el").touch()
    holder = subprocess.Popen([rosutil.PY, "-c", HOLDER, str(tmp_path / f"{live}_el"), "hold"],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "[]"        # not in /dev/shm: not its own
        assert dds_shm.own_segments(holder.pid, tmp_path) == [live]
        assert dds_shm.remove_dead([live, dead, "fastrtps_" + "d" * 16], tmp_path) == [dead]
        assert sorted(p.name for p in tmp_path.iterdir()) == [live, f"{live}_el", left,
                                                               f"{left}_el"]
    finally:
        holder.kill()
        holder.wait()
    assert dds_shm.remove_dead([live], tmp_path) == [live]
    leaving = subprocess.run([rosutil.PY, "-c", HOLDER, str(tmp_path / f"{left}_el"), "leave"],
                             capture_output=True, text=True, timeout=60)
    assert leaving.stdout.split("\n")[1] == f"['{left}']", leaving
    assert list(tmp_path.iterdir()) == []
    assert dds_shm.own_segments(10 ** 9) == []                   # no such process


STUCK_NODE = """
import time
from rclpy.node import Node
from biped_bringup import nodeutil
nodeutil.STOP_DEADLINE = 2
class Stuck(Node):
    def __init__(self):
        super().__init__("stuck_node")
        print("spinning", flush=True)
    def close(self):
        time.sleep(600)         # a shutdown that never returns
nodeutil.run_node(Stuck, "stuck_node")
"""


def test_a_node_whose_shutdown_hangs_is_ended_by_its_deadline_and_says_where(tmp_path):
    """The node ends itself by SIGALRM at its deadline; a second before, it writes its
    stacks to the file the launcher names, and the launcher's line names the function it
    hung in (no traceback in the line, none in the node's log)."""
    from biped_bringup.dds_shm import remove_dead
    from biped_bringup.nodeutil import STACK_FILE_ENV
    from biped_bringup.tools.system import System
    system = System(tmp_path, 0, {})
    (tmp_path / "logs").mkdir()
    env = rosutil.env_for(rosutil.fresh_domain())
    env[STACK_FILE_ENV] = str(system.stack_path("stuck_node"))
    proc = subprocess.Popen([rosutil.PY, "-c", STUCK_NODE], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    assert proc.stdout.readline().strip() == "spinning"
    segments = rosutil.shared_memory([proc.pid])
    t0 = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(30)
    finally:
        proc.kill()
        remove_dead(segments)            # a launcher's stop would (this test is not one)
    assert proc.returncode == -signal.SIGALRM
    assert time.monotonic() - t0 > 1.5      # the node's own deadline, not an early exit
    assert "Traceback" not in proc.stdout.read()
    line = system.death("stuck_node", proc.returncode)
    assert "SIGALRM" in line and "stuck in close (<string>:" in line, line
    assert "Traceback" not in line


NESTED_SIGNALS = """
import signal, sys
from biped_bringup import nodeutil
nodeutil.install_stop_handlers()
nested = []
def a_signal_at_every_line(frame, event, arg):
    # what a second signal does when it arrives between two bytecodes of the first handler
    if event == "line" and not nested:
        nested.append(frame.f_code.co_name)
        nodeutil._request_stop(signal.SIGTERM, None)
        nested.pop()
    return a_signal_at_every_line
sys.settrace(a_signal_at_every_line)
nodeutil._request_stop(signal.SIGTERM, None)
sys.settrace(None)
print("stopped" if nodeutil.stop_requested() else "not stopped")
"""


def test_a_stop_signal_that_interrupts_another_ones_handler_changes_nothing():
    """A launcher that dies sends its nodes several signals at once (the kernel's SIGTERM,
    a hang-up), and Python runs a handler between two bytecodes of the one before: the
    handler must take no lock the first may hold (a recorder once hung that way, four
    handlers deep in threading.Event.set, until its deadline ended it 20 s later)."""
    proc = subprocess.run([rosutil.PY, "-c", NESTED_SIGNALS], capture_output=True, text=True,
                          timeout=10)
    assert proc.returncode == 0 and proc.stdout.strip() == "stopped", proc.stderr


def _controller_executable() -> str:
    from ament_index_python.packages import get_package_prefix
    return str(Path(get_package_prefix("controller_node")) / "lib" / "controller_node" /
               "controller_node")


def test_a_node_run_alone_stops_on_ctrl_c_with_status_0(tmp_path):
    import rclpy
    domain = rosutil.fresh_domain()
    proc = subprocess.Popen([_controller_executable()], env=rosutil.env_for(domain),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        with rosutil.ros_context(domain):           # it is up: its node is in the graph
            watcher = rclpy.create_node("watcher")
            deadline = time.monotonic() + 60
            while "controller_node" not in watcher.get_node_names() and \
                    time.monotonic() < deadline:
                rclpy.spin_once(watcher, timeout_sec=0.1)
            up = "controller_node" in watcher.get_node_names()
            watcher.destroy_node()
        proc.send_signal(signal.SIGINT)
        text, _ = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert up
    assert proc.returncode == 0 and "Traceback" not in text, text


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_a_stop_the_instant_its_handler_is_set_is_clean(sig):
    """A signal that arrives the moment ``processes.run`` has set its handler (here sent by
    the process itself right then), and a second one after it, end the program with its
    stopped status and its one line: no traceback."""
    code = f"""
import os, signal, sys
from biped_core import processes
real = signal.signal
def signal_then_stop(s, handler):
    old = real(s, handler)
    if s == {int(sig)} and handler is processes._stop:
        os.kill(os.getpid(), s)
        os.kill(os.getpid(), s)
    return old
processes.signal.signal = signal_then_stop
processes.run("json:dumps", 130, "prog: interrupted", interrupt=True)
print("not stopped")
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60)
    assert (proc.returncode, proc.stdout, proc.stderr) == (130, "", "prog: interrupted\n")


def _stopped(cmd, env, sig, delay: float = 0.0) -> tuple[int, str, str]:
    """``cmd`` started and sent ``sig`` ``delay`` s after it handles stop signals: its exit
    status, its output (and, if it still ran 5 s after the signal, its threads' signal
    state then), and its memory map when it began to handle them."""
    from biped_core.processes import handles_stop
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    try:
        deadline = time.monotonic() + 20
        while not handles_stop(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.002)
        loaded = Path(f"/proc/{proc.pid}/maps").read_text()
        time.sleep(delay)
        proc.send_signal(sig)
        try:
            text, _ = proc.communicate(timeout=5)
        except subprocess.TimeoutExpired:       # still running: how its threads took the stop
            state = rosutil.signal_state(proc.pid)
            text, _ = proc.communicate(timeout=25)
            text += f"\n{sig!r} sent {delay} s after the handlers; 5 s later:\n{state}"
    finally:
        proc.kill()
    return proc.returncode, text, loaded


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_a_stop_while_a_program_still_imports_its_modules_is_clean(sig):
    """The signal comes as soon as the program handles it: scipy, Pinocchio and rclpy are
    still being imported then (a second or more)."""
    env = rosutil.env_for(rosutil.fresh_domain())
    for cmd, status, line in (([_controller_executable()], 0, ""),
                              (["biped", "simulate", "--gait", "gait1"], 130,
                               "biped: interrupted"),
                              (["biped-ros", "status"], 130, "biped-ros: interrupted")):
        code, text, loaded = _stopped(cmd, env, sig)
        assert "pinocchio" not in loaded and "rclpy" not in loaded, cmd   # still importing
        assert code == status, (cmd, text)
        assert text.strip() == line, (cmd, text)


@pytest.mark.parametrize("cmd, line", [
    (["biped-ros", "status"], "biped-ros: interrupted"),
    (["biped", "simulate", "--gait", "gait1", "--steps", "5000"], "biped: interrupted")])
def test_a_stop_at_any_moment_of_a_commands_start_is_clean(cmd, line):
    """A SIGTERM at eight moments from the handlers' installation to well into the work:
    the whole start, the command's own imports after ``processes.run`` has returned its
    main included (``biped-ros`` imported numpy there, outside ``exit_status``, and a stop
    then ended with a KeyboardInterrupt traceback), ends with status 130 and one line.
    5000 steps (18 s here), so that the work outlasts the last moment on any machine: 200
    steps printed their table 1.72 s after the start on a fresh clone here, and a stop
    after a command's work has ended changes nothing (``processes.run``)."""
    env = rosutil.env_for(rosutil.fresh_domain())
    for delay in (0.05, 0.15, 0.3, 0.45, 0.6, 0.8, 1.0, 1.3):
        code, text, _ = _stopped(cmd, env, signal.SIGTERM, delay)
        assert (code, text.strip()) == (130, line), (delay, text[-1500:])


def _run_fake(tmp_path, source: str, args: str) -> subprocess.CompletedProcess:
    """A program of module ``source`` (written as fake_mod.py in ``tmp_path``) entered as
    the project's are, ``processes.run('fake_mod:main', ARGS)``, its exit status what that
    returns."""
    (tmp_path / "fake_mod.py").write_text(source)
    code = (f"import sys; sys.path.insert(0, {str(tmp_path)!r}); "
            f"from biped_core.processes import run; sys.exit(run('fake_mod:main'{args}))")
    return subprocess.run([rosutil.PY, "-c", code], capture_output=True, text=True, timeout=60)


FAKE_EXTENSION = """
import os, signal, time
from biped_core.processes import not_sourced
try:
    try:                                    # an extension module initializing (rclpy's)...
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(5)
    except BaseException as exc:            # ...wraps what it meets in ImportError (pybind11)
        raise ImportError("initialization failed") from exc
except ImportError as exc:
    not_sourced("fake_node", exc)
def main():
    print("ran")
"""


FAKE_CLASS = """
import os, signal, time
class Descriptor:
    def __set_name__(self, owner, name):    # Python wraps what this raises in RuntimeError
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(5)
class Result:                               # as platform.uname_result (numpy imports it)
    processor = Descriptor()
def main():
    print("ran")
"""


@pytest.mark.parametrize("module", [FAKE_EXTENSION, FAKE_CLASS], ids=["extension", "class"])
@pytest.mark.parametrize("status,line", [(0, ""), (130, "fake: interrupted")])
def test_a_stop_that_an_import_wraps_in_another_error_is_a_stop(tmp_path, module, status,
                                                                 line):
    """Not 'cannot import None: the workspace is not sourced' (exit 1), as a recorder
    stopped while rclpy initialized once said, nor a traceback of a RuntimeError, as a
    controller stopped while numpy created a class once printed: the program ends as
    stopped."""
    proc = _run_fake(tmp_path, module, f", {status}, {line or None!r}")
    assert proc.returncode == status, proc.stderr
    assert proc.stdout == "" and proc.stderr.strip() == line


FAKE_DROPPING = """
import os, signal, time
try:
    os.kill(os.getpid(), signal.SIGTERM)
    time.sleep(1)
except BaseException:
    pass                                    # an import that drops what it meets...
time.sleep(8)                               # ...and takes its time over the rest
def main():
    print("ran")
"""


@pytest.mark.parametrize("status,line", [(0, ""), (130, "fake: interrupted")])
def test_a_stop_that_an_import_drops_still_ends_it_at_once(tmp_path, status, line):
    """A stop during the import that the import drops (a SIGTERM while numpy.f2py was
    compiled from source once did not end it) is raised again until the program ends: it
    ended as stopped only once the import was over, 4-7 s later."""
    t0 = time.monotonic()
    proc = _run_fake(tmp_path, FAKE_DROPPING, f", {status}, {line or None!r}")
    took = time.monotonic() - t0
    assert proc.returncode == status, proc.stderr
    assert proc.stdout == "" and proc.stderr.strip() == line
    assert took < 6, took                   # not after the import's 8 s


SWALLOWED = """
import os, signal, time
class Finalized:
    def __del__(self):                      # Python runs the stop's handler in here...
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(1)                       # ...and drops what it raises
def work():
    Finalized()
    print("done", flush=True)
    for _ in range(200):                    # 20 s of bytecode and sleeps
        time.sleep(0.1)
    print("still going", flush=True)
def main():
    from biped_core.commands import exit_status
    return exit_status("fake", work)
"""


def test_a_stop_that_a_library_swallows_still_ends_the_command_as_stopped(tmp_path):
    """A command's stop raises KeyboardInterrupt wherever its main thread is. Python drops
    one raised in a finalizer or in a callback of importlib's module locks (and prints
    "Exception ignored in ..."): the command went on to the end (a ``biped simulate``
    stopped while it imported walked its 18 s) and ended with status 0. Now the stop is
    delivered again and raised where it can propagate: the command stops there, with 130,
    its line and nothing else on stderr. Library code that catches every exception keeps
    it; the command ends with 130 all the same."""
    command = ", 130, 'fake: interrupted', interrupt=True"
    t0 = time.monotonic()
    proc = _run_fake(tmp_path, SWALLOWED, command)
    # It stops where the stop is raised again, "done"'s own print at the earliest
    assert proc.stdout.startswith("done") and "still going" not in proc.stdout, proc.stdout
    assert proc.returncode == 130 and proc.stderr.strip() == "fake: interrupted", proc.stderr
    assert time.monotonic() - t0 < 20
    proc = _run_fake(tmp_path, "import os, signal\ndef main():\n    try:\n"
                     "        os.kill(os.getpid(), signal.SIGTERM)\n"
                     "    except BaseException:\n        pass\n    return 0\n", command)
    assert proc.returncode == 130 and proc.stderr.strip() == "fake: interrupted", proc.stderr


HALF_BUILT = """
import os, signal, time
class Half:
    def __init__(self):
        os.kill(os.getpid(), signal.SIGTERM)    # the stop comes while it is built...
        time.sleep(1)
        self.handle = 1
    def __del__(self):
        del self.handle                         # ...and its finalizer fails (llvmlite's did)
def main():
    from biped_core.commands import exit_status
    return exit_status("fake", Half)
"""


def test_what_a_stop_leaves_half_built_fails_to_finalize_quietly(tmp_path):
    """A stop while numba compiled once printed llvmlite's "Exception ignored in ...
    AttributeError" traceback after the command's line: an object the stop interrupted in
    its constructor failed in its finalizer. After a stop, that is not printed."""
    proc = _run_fake(tmp_path, HALF_BUILT, ", 130, 'fake: interrupted', interrupt=True")
    assert proc.returncode == 130 and proc.stderr.strip() == "fake: interrupted", proc.stderr
    assert proc.stdout == ""


def test_a_missing_module_still_says_the_workspace_is_not_sourced(tmp_path):
    proc = _run_fake(tmp_path, "from biped_core.processes import not_sourced\ntry:\n"
                     "    import no_such_module_here\nexcept ImportError as exc:\n"
                     "    not_sourced('fake_node', exc)\ndef main(): pass\n", "")
    assert proc.returncode == 2
    assert proc.stderr.startswith("fake_node: cannot import 'no_such_module_here': the "
                                  "workspace is not sourced.")
    assert "Traceback" not in proc.stderr

# ---- 4., 5., 6. requests and messages that used to kill or wedge a node ---------------------
def test_hostile_resets_get_answers_and_a_torque_violation_is_reported_as_such(tmp_path):
    import rclpy

    from biped_bringup import topics as T
    from biped_interfaces.msg import HybridState, ImpactEvent
    from biped_interfaces.srv import ApplyPush, ResetSimulation
    with rosutil.running_system(tmp_path, {"biped_sim_node": {"autostart": False}}) \
            as (system, c):
        for state in ([1.0] * 16, [1e300] * 16):
            r = c.call("reset", ResetSimulation.Request(gait="gait2", state=state), 30)
            assert isinstance(r.success, bool) and r.message     # an answer, either way
            rosutil.spin_until(c, lambda: False, 1.0)
            assert system.dead() == {}
        r = c.call("reset", ResetSimulation.Request(gait="gait2"), 30)
        assert r.success
        run = r.run_id
        assert rosutil.spin_until(c, lambda: sum(m.run_id == run for m in c.impacts) >= 3, 60)
        # 6: a NaN impact from the future must not wedge the manager
        pub_i = c.create_publisher(ImpactEvent, T.IMPACT.name, T.IMPACT.qos)
        imp = ImpactEvent(run_id=run, step_index=10 ** 6)
        imp.header.stamp.sec = 10 ** 9
        imp.pre_impact_state = [float("nan")] * 16
        pub_i.publish(imp)
        n = sum(m.run_id == run for m in c.impacts)
        assert rosutil.spin_until(c, lambda: sum(m.run_id == run for m in c.impacts) >= n + 3,
                                  60), "the manager is wedged"
        # 5: a push the controller answers beyond the torque limit. The push lands at the
        # next tick, whatever the phase of the step: 0.3 N s sideways broke the friction cone
        # and then nothing else at some phases (1 run in 8 under load); after 1.5 N s the
        # next impact fails to lift off and the torque leaps past the limit (6 of 6).
        assert c.call("push", ApplyPush.Request(impulse=[0.0, 1.5, 0.0])).success
        assert rosutil.spin_until(c, lambda: any(
            m.run_id == run and m.status in (RunStatus.FALLEN, RunStatus.CONSTRAINT_VIOLATED,
                                              RunStatus.LOCKSTEP_TIMEOUT)
            for m in c.status_history), 60)
        rosutil.spin_until(c, lambda: False, 2.0)
        statuses = [m for m in c.status_history if m.run_id == run]
        assert not any(m.status == RunStatus.LOCKSTEP_TIMEOUT for m in statuses)
        assert any(m.status == RunStatus.CONSTRAINT_VIOLATED and "torque" in m.reason
                   for m in statuses), \
            "; ".join(f"{m.status}: {m.reason}" for m in statuses if m.reason)
        r = c.call("reset", ResetSimulation.Request(gait="gait2"), 30)
        assert r.success and r.run_id != run
        assert rosutil.spin_until(c, lambda: sum(m.run_id == r.run_id for m in c.impacts) >= 4,
                                  60), "a reset after a violation must walk"
        # 6: a HybridState with a negative stamp must not end the recorder; a second
        # publisher of the lockstep state is another system, and the run says so
        pub_s = c.create_publisher(HybridState, T.STATE.name, T.STATE.qos)
        bad = HybridState(run_id=r.run_id)
        bad.header.stamp.sec = -1
        rosutil.spin_until(c, lambda: c.count_subscribers(T.STATE.name) >= 2, 10)
        pub_s.publish(bad)
        assert rosutil.spin_until(c, lambda: any(
            m.run_id == r.run_id and m.status == RunStatus.FOREIGN_TRAFFIC
            for m in c.status_history), 30)
        rclpy.spin_once(c, timeout_sec=0.1)
        assert system.dead() == {}
    assert system.stop() == {}
    log = read_log(tmp_path / "run.mcap")
    assert log.complete, log.damage


# ---- 8. status is the latest ---------------------------------------------------------------
def test_status_reports_the_latest_step(tmp_path):
    from biped_interfaces.srv import ResetSimulation
    with rosutil.running_system(tmp_path, {"biped_sim_node": {"autostart": False}},
                                record=False) as (system, c):
        assert c.call("reset", ResetSimulation.Request(gait="gait2"), 30).success
        assert rosutil.spin_until(c, lambda: len(c.impacts) >= 12, 60)
        before = c.impacts[-1].step_index
        proc = biped_ros("status", env=rosutil.env_for(system.domain_id))
        assert proc.returncode == 0, proc.stderr
        step = json.loads(proc.stdout)["gait_status"]["next_step"]
        # A step the walk has reached: once this client has taken the impacts that waited
        # while the command ran (seconds of them on a loaded machine: 0.2 s of spinning
        # once took it to step 40 of the status's 50).
        reached = rosutil.spin_until(c, lambda: c.impacts[-1].step_index + 1 >= step, 30)
        assert reached, (step, c.impacts[-1].step_index)
    # Not the first status of the run, nor a stale one: a step of the command's lifetime
    # (the walk goes on while the command starts and stops; the status names the step
    # being walked, one past the last impact).
    assert before <= step and before >= 10


# ---- 9. damaged logs -----------------------------------------------------------------------
def test_an_empty_log_is_told_from_its_summary_and_nothing_else_is_empty(demo_log, tmp_path):
    """A finished log that holds no message (a recorder stopped before the first) is empty;
    the demo's log, a log cut short, a missing file and a file that is no log are not."""
    from mcap.writer import Writer
    empty = tmp_path / "empty.mcap"
    with open(empty, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="test")
        w.finish()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(demo_log.read_bytes()[:5000])
    assert empty_log(empty)
    assert not any(empty_log(p) for p in (demo_log, cut, tmp_path / "none.mcap", DEMO))


def test_damaged_logs_give_one_clear_line_or_a_partial_result(demo_log, tmp_path):
    data = demo_log.read_bytes()
    rng = random.Random(7)
    cases = {"empty": b"", "head": data[:10], "half": data[:len(data) // 2]}
    for i in range(6):
        cut = rng.randrange(20, len(data) - 1)
        cases[f"cut{i}"] = data[:cut]
    for i in range(8):
        b = bytearray(data)
        pos = rng.randrange(100, len(data) - 200)
        b[pos] ^= 0xFF
        cases[f"flip{i}"] = bytes(b)
    for name, blob in cases.items():
        (tmp_path / f"{name}.mcap").write_bytes(blob)
    # Two reports at a time (each waits on its own process): the cases are independent.
    from concurrent.futures import ThreadPoolExecutor
    with ThreadPoolExecutor(2) as pool:
        procs = dict(zip(cases, pool.map(lambda name: biped(
            "report", str(tmp_path / f"{name}.mcap"), "--out", str(tmp_path / f"r_{name}")),
            cases)))
    for name, proc in procs.items():
        assert proc.returncode == 2, (name, proc.stdout[-300:], proc.stderr)
        one_clean_line(proc, 2)
        if name == "empty":
            assert "empty" in proc.stderr
    one_clean_line(biped("report", str(tmp_path), "--out", str(tmp_path / "r")), 2, "folder")
    proc = biped_ros("replay", str(tmp_path / "half.mcap"), "--rate", "0",
                     env=rosutil.env_for(rosutil.fresh_domain()))
    assert proc.returncode == 2 and "damaged" in proc.stderr and "Traceback" not in proc.stderr
    intact = read_log(demo_log)
    assert intact.complete and intact.damage == ""


# ---- 10. unwritable outputs, checked before the work ---------------------------------------
def test_unwritable_outputs_are_refused_before_the_work(demo_log):
    bad = "/proc/biped/x"               # /proc exists; nothing can be created in it
    for args in (("report", str(demo_log), "--out", bad),
                 ("robustness", "--gait", "gait1", "--out", bad),
                 ("reproduce", "--out", bad),
                 ("gait", "design", "--step-length", "0.165", "--name", "g", "--out",
                  bad + "/lib.yaml")):
        proc = biped(*args)             # one line and no progress: refused before the work
        one_clean_line(proc, 2, "cannot create the")
        assert bad in proc.stderr
    proc = biped_ros("launch", "--out", bad, "--domain-id", str(rosutil.fresh_domain()))
    one_clean_line(proc, 2, "cannot create the")


# ---- 11., 12. inputs -----------------------------------------------------------------------
@pytest.mark.parametrize("args,fragment", [
    (("demo", "--steps", "0"), "--steps"),
    (("demo", "--steps", "-3"), "--steps"),
    (("simulate", "--gait", "gait1", "--steps", "1000000"), "--steps"),
    (("transition", "simulate", "--from", "gait2", "--to", "gait1", "--steps", "0"), "--steps"),
    (("robustness", "--gait", "gait1", "--steps", "0"), "--steps"),
    (("simulate", "--gait", "gait1", "--perturb-velocity", "1e9"), "perturbation"),
])
def test_counts_and_sizes_out_of_range_are_refused(args, fragment):
    one_clean_line(biped(*args), 2, fragment)


def test_a_sampled_walk_from_a_strange_state_reports_what_happens():
    proc = biped("simulate", "--gait", "gait1", "--mode", "sampled", "--steps", "3", "--state",
                 ",".join(["1.0"] * 16), "--json")
    assert "Traceback" not in proc.stderr
    assert proc.returncode in (0, 2), proc.stderr
    if proc.returncode == 0:
        d = json.loads(proc.stdout)
        assert d["fell"] is not None or d["physically_valid"] is False


def test_damaged_input_files_are_refused_in_one_line(tmp_path):
    text = DEFAULT_LIBRARY_FILE.read_text()
    (tmp_path / "half.yaml").write_text(text[:len(text) // 2].rsplit("\n  L", 1)[0] + "\n")
    one_clean_line(biped("gait", "list", "--library", str(tmp_path / "half.yaml")), 2,
                   "incomplete")
    doc = yaml.safe_load(text)
    for value in (-1.0, 0.0):
        doc["gaits"]["gait1"]["computed"]["step_duration"] = value
        (tmp_path / "neg.yaml").write_text(yaml.safe_dump(doc))
        one_clean_line(biped("gait", "list", "--library", str(tmp_path / "neg.yaml")), 2,
                       "step_duration")
    (tmp_path / "noise.bin").write_bytes(bytes(np.random.default_rng(3).integers(
        0, 256, 4000, dtype=np.uint8)))
    noise = str(tmp_path / "noise.bin")
    for args in (("gait", "list", "--params", noise), ("gait", "list", "--library", noise)):
        one_clean_line(biped(*args), 2)
    one_clean_line(biped_ros("launch", "--scenario", noise, "--domain-id",
                             str(rosutil.fresh_domain())), 2)
    (tmp_path / "bad.yaml").write_text("robot: [1, 2\ncontrol: {")
    one_clean_line(biped("gait", "list", "--params", str(tmp_path / "bad.yaml")), 2, "line")
    params = yaml.safe_load(DEFAULT_PARAMS_FILE.read_text())
    params["limits"]["torque"] = -1
    (tmp_path / "p.yaml").write_text(yaml.safe_dump(params))
    one_clean_line(biped("simulate", "--gait", "gait1", "--params", str(tmp_path / "p.yaml")),
                   2, "limits.torque")


def test_ros_command_inputs_are_checked(demo_log, tmp_path):
    env = rosutil.env_for(rosutil.fresh_domain())
    one_clean_line(biped_ros("replay", str(demo_log), "--rate", "nan", env=env), 2, "--rate")
    # refused before anything is made: no run folder under runs/ of the working directory
    proc = subprocess.run(["biped-ros", "launch", "--domain-id", "999"], capture_output=True,
                          text=True, timeout=120, env=env, cwd=tmp_path)
    one_clean_line(proc, 2, "ROS_DOMAIN_ID")
    assert list(tmp_path.iterdir()) == []
    assert shutil.which("biped-ros")


def test_a_log_missing_messages_the_run_sent_is_not_complete(tmp_path):
    """The recorder counts the gaps in the sequence numbers of the one-publisher topics
    (state, torque) and writes the count into the log; the log then reads as damaged, and
    the launcher's check says what is missing."""
    from types import SimpleNamespace

    from mcap.writer import Writer

    from biped_bringup import topics as T
    from biped_bringup.log.recorder import RecorderNode
    from biped_bringup.tools.launch import log_damage
    from biped_core.mcaplog import LOST_METADATA
    said = []
    rec = SimpleNamespace(lost={}, _last_seq={}, get_logger=lambda: SimpleNamespace(
        error=said.append))
    for seq in (5, 6, 7, 11, 12, 16):               # counted from the first one received
        RecorderNode._count_lost(rec, T.STATE, {"publication_sequence_number": seq})
    RecorderNode._count_lost(rec, T.TORQUE, {"publication_sequence_number": None})
    assert rec.lost == {T.STATE.name: 6} and len(said) == 1       # 8..10 and 13..15, said once
    good, bad = tmp_path / "good.mcap", tmp_path / "bad.mcap"
    for path, lost in ((good, {}), (bad, rec.lost)):
        with open(path, "wb") as f:
            w = Writer(f)
            w.start(profile="ros2")
            sid = w.register_schema("std_msgs/msg/Empty", "ros2msg", b"")
            cid = w.register_channel(T.STATE.name, "cdr", sid)
            w.add_message(cid, log_time=1, publish_time=1, data=b"\x00\x01\x00\x00")
            w.add_metadata(LOST_METADATA, {"lost": json.dumps(lost)})
            w.finish()
    assert read_log(good, decode=False).complete and log_damage(good) is None
    log = read_log(bad, decode=False)
    assert not log.complete
    assert "never received 6 on /biped/state" in log.damage
    assert "never received 6 on /biped/state" in log_damage(bad)
