"""Helpers for the ROS tests: every system runs on its own localhost-only domain, and every
process a test starts is stopped when the test ends."""
from __future__ import annotations

import atexit
import os
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "ros_ws" / "src" / "biped_bringup" / "config" / "demo_scenario.yaml"
_held: list = []


def fresh_domain() -> int:
    """A ROS domain of this test only: claimed as every launcher claims one
    (``biped_bringup.tools.domains``), and held until the test session ends."""
    from biped_bringup.tools.domains import claim
    lock = claim(None)
    _held.append(lock)
    return lock.domain


@atexit.register
def _release_domains() -> None:
    for lock in _held:
        lock.release()


def env_for(domain: int | None) -> dict:
    """The environment of a child on ``domain``; with None, on no domain of this shell: a
    launcher then claims a free one itself."""
    env = dict(os.environ)
    env.pop("ROS_DOMAIN_ID", None)
    if domain is not None:
        env["ROS_DOMAIN_ID"] = str(domain)
    else:
        env["BIPED_QUIET_DOMAIN"] = "1"
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return env


def fast_dds() -> bool:
    """Whether the nodes run on Fast DDS (tools/env.sh's default), whose event thread
    ``timing.thread_wakeups`` counts."""
    return os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") == "rmw_fastrtps_cpp"


def realtime_permitted() -> bool:
    """Whether a process here may have SCHED_FIFO at the launcher's RT_PRIORITY (asked of a
    child, so that this one stays as it is)."""
    from biped_bringup.tools.system import RT_PRIORITY
    return subprocess.run([sys.executable, "-c", "import sys; from biped_core.processes "
                           f"import realtime; sys.exit(0 if realtime({RT_PRIORITY}) else 1)"]
                          ).returncode == 0


def launch(out: Path, scenario: Path = DEMO, extra=(),
           timeout: float = 300) -> subprocess.CompletedProcess:
    """``biped-ros launch`` of ``scenario``, on a domain the launcher claims."""
    return subprocess.run(["biped-ros", "launch", "--scenario", str(scenario), "--out", str(out),
                           *extra], env=env_for(None), capture_output=True, text=True,
                          timeout=timeout)


@contextmanager
def ros_context(domain: int):
    """rclpy initialised in this process on ``domain`` (restored afterwards)."""
    import rclpy
    old = os.environ.get("ROS_DOMAIN_ID")
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    rclpy.init()
    try:
        yield
    finally:
        rclpy.try_shutdown()
        if old is not None:
            os.environ["ROS_DOMAIN_ID"] = old


@contextmanager
def running_system(tmp: Path, overrides: dict | None = None, record: bool = True):
    """A System plus a Client node in this process, ready; everything stopped afterwards."""
    from biped_bringup.tools.client import Client
    from biped_bringup.tools.system import System
    domain = fresh_domain()
    system = System(tmp, domain, overrides or {}, record=record)
    with ros_context(domain):
        client = Client("test_client")
        try:
            system.start()
            client.wait_ready(system)
            yield system, client
        finally:
            client.destroy_node()
            system.stop()


def spin_until(client, predicate, timeout: float = 20.0) -> bool:
    import rclpy
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        rclpy.spin_once(client, timeout_sec=0.05)
    return predicate()


NODE_EXECUTABLES = ("lib/biped_sim_node/biped_sim_node", "lib/controller_node/controller_node",
                    "lib/gait_manager_node/gait_manager_node", "lib/biped_bringup/biped_recorder")


def _of_this_session(pid: str) -> bool:
    """The process carries this test session's mark (conftest: BIPED_TEST_SESSION)."""
    mark = f"BIPED_TEST_SESSION={os.environ.get('BIPED_TEST_SESSION', '')}".encode()
    try:
        return mark in Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
    except OSError:                     # gone meanwhile
        return False


def session_processes(executables=NODE_EXECUTABLES) -> list[str]:
    """``pid args`` of each running process of ``executables`` that this test session
    started (another session's, or another pytest worker's, are not this test's)."""
    out = subprocess.run(["ps", "-ww", "-eo", "pid,args"], capture_output=True, text=True).stdout
    me = str(os.getpid())
    return [line.strip() for line in out.splitlines()
            if any(m in line for m in executables) and not line.strip().startswith(me)
            and _of_this_session(line.split()[0])]


def no_leftover_processes() -> list[str]:
    """The node processes this test session started that still run (none, after a test)."""
    return session_processes()


def signal_state(pid: int) -> str:
    """Each thread of process ``pid`` with its signal masks from /proc (pending, blocked,
    ignored, caught; hexadecimal, bit N-1 for signal N): why a stop was not taken."""
    lines = []
    for task in sorted(Path(f"/proc/{pid}/task").glob("*")):
        try:
            fields = (task / "status").read_text().splitlines()
            name = (task / "comm").read_text().strip()
        except OSError:                     # the thread has ended
            continue
        masks = [" ".join(f.split()) for f in fields
                 if f.startswith(("SigPnd", "ShdPnd", "SigBlk", "SigIgn", "SigCgt"))]
        lines.append(f"{task.name} {name}: {' '.join(masks)}")
    return "\n".join(lines)


def shared_memory(pids) -> list[str]:
    """Fast DDS's participant segments of processes ``pids`` (``dds_shm.own_segments``)."""
    from biped_bringup.dds_shm import own_segments
    return [name for pid in pids for name in own_segments(pid)]


def left_in_memory(segments) -> list[str]:
    """Those of ``segments`` still in /dev/shm (none, once their processes have ended)."""
    from biped_bringup.dds_shm import SHM_DIR
    return [n for n in segments if (SHM_DIR / n).exists() or (SHM_DIR / f"{n}_el").exists()]


def start_launcher(out: Path, *extra: str, env: dict | None = None) -> subprocess.Popen:
    """``biped-ros launch`` as a child process (its output in out.parent / (out.name + .log)),
    on a domain it claims (it prints it)."""
    log = open(out.parent / f"{out.name}.log", "w")
    return subprocess.Popen(["biped-ros", "launch", "--out", str(out), *extra],
                            env=env_for(None) if env is None else env, stdout=log,
                            stderr=subprocess.STDOUT, text=True)


def wait_for_text(path: Path, text: str, timeout: float = 60.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text(errors="replace"):
            return True
        time.sleep(0.2)
    return False


PY = sys.executable
