"""Starting the system without the ROS command line: the three nodes and the recorder as
child processes on one ROS domain with localhost discovery, and stopping them all cleanly
(the ROS client that talks to them is ``client``).

Each node is started as ``ros2 run`` starts it: the executable ``lib/<package>/<name>`` of
its package's install prefix, found through the ament index. The children never outlive
the launcher: each asks the kernel for SIGTERM when its parent dies (PR_SET_PDEATHSIG),
however the launcher ends. A stop waits until each child handles stop signals (it does
from before its first import), so that stopping a system just started is clean too.
"""
from __future__ import annotations

import os
import re
import signal
import subprocess
import time
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

from ament_index_python.packages import (
    PackageNotFoundError,
    get_package_prefix,
    get_package_share_directory,
)

from biped_bringup import topics as T
from biped_bringup.dds_shm import own_segments, remove_dead
from biped_bringup.nodeutil import STACK_FILE_ENV, STOP_DEADLINE
from biped_core.errors import BipedError, InputError
from biped_core.processes import await_handlers, die_with_parent, realtime, scheduling
from biped_interfaces.msg import SimStatus

NODES = {  # name -> package (its lib/<package>/<name> and share/<package>/config/<name>.yaml)
    T.SIM_NODE: "biped_sim_node",
    T.CONTROLLER_NODE: "controller_node",
    T.MANAGER_NODE: "gait_manager_node",
    T.RECORDER_NODE: "biped_bringup",
}
HISTORY = 500           # the latest statuses and impacts a client keeps
# The recorder runs at a lower scheduling priority than the nodes of the 1 kHz loop: on a
# machine with fewer cores than busy processes, its batches of 1 kHz messages otherwise
# take the CPU from the simulator, the controller and the gait manager when they are due.
RECORDER_NICE = 10
# With --rt-priority N the other nodes (the 1 kHz loop and the gait manager, which the clock
# waits for at each impact) run under the real-time scheduler, SCHED_FIFO at priority N,
# where the system permits it, as a robot's control loop does: no process of normal priority
# then takes their core when a tick is due. A free-running run does so by default, at
# RT_PRIORITY: it is rate-bound (its loop takes some 70 % of one core at 1 kHz, the rest is
# the recorder's), and a deadline is all it has (one-off, 2026-12-18, the demo on this
# 2-core VM: 0.32-1.57 % of the ticks missed in ten runs, against 4.0-5.7 % in three at
# normal priority the same hour). Lockstep does not: there the loop takes all of its CPU
# while it runs, and two systems at once on two cores left the recorder (normal priority)
# no CPU for seconds, and its log lost messages (measured; the launcher then failed the
# run, naming the count).
RT_PRIORITY = 20
# In lockstep the simulator and the controller take turns, never both at work. Where each
# wakes the other costs what it costs on the machine: across two CPUs an inter-processor
# interrupt, on one a context switch that also evicts the other's caches. ``apart`` (the
# default) gives the simulator its CPU alone and runs the controller with the other nodes on
# the rest; ``together`` pins both to the loop's CPU. Measured here (one-off, 2026-12-18, a
# 2-core AMD EPYC VM, the demo, interleaved, three runs each): the lockstep tick 537-576 us
# apart against 665-707 us together (SCHED_FIFO 20: 456-465 against 604-611), a bare
# ping-pong 235-239 us against 353-357 us. (An earlier 2-core VM measured the other way:
# ping-pong 183-275 us on one CPU, 307-561 us on two.) Free-running, the plant's step
# overlaps the controller's work, so nothing is pinned (measured under SCHED_FIFO 20, two
# demo runs each: 1-2 of 6773 ticks missed unpinned, 92-121 apart, 307-330 together; on the
# earlier VM, five runs each, 7.2-11.4 % together against 0.56-0.92 % unpinned).
LOOP_LAYOUT = "apart"     # the default
LOOP_LAYOUTS = {          # what the launcher says of each
    "apart": "the 1 kHz loop's simulator on CPU {cpu}, its controller and the other nodes "
             "on the others",
    "together": "the 1 kHz loop (simulator and controller) on CPU {cpu}, the other nodes on "
                "the others"}
NO_FREE_CPU = ("every CPU is held by another run's 1 kHz loop: this run's nodes are not "
               "pinned")
LOOP_NODES = (T.SIM_NODE, T.CONTROLLER_NODE)


def node_cpus(name: str, loop_cpu: int | None, layout: str) -> set[int] | None:
    """The CPUs node ``name`` may run on (None: wherever the launcher may) with the loop on
    ``loop_cpu`` (None: nothing pinned) in ``layout``: the simulator there (and the
    controller, ``together``), the others on the rest."""
    if loop_cpu is None:
        return None
    if name == T.SIM_NODE or (layout == "together" and name in LOOP_NODES):
        return {loop_cpu}
    return (os.sched_getaffinity(0) - {loop_cpu}) or None


def loop_priority(choice: int | None, lockstep: bool) -> int:
    """The SCHED_FIFO priority of the nodes but the recorder for --rt-priority ``choice``
    (None: 0, normal scheduling, in lockstep; RT_PRIORITY free-running)."""
    if choice is not None:
        return choice
    return 0 if lockstep else RT_PRIORITY


def check_loop_cpu(choice):
    """--loop-cpu ``choice`` ('auto', 'none' or a CPU's number), checked with a launch's other
    inputs: InputError for a CPU this process may not run on."""
    mine = os.sched_getaffinity(0)
    if choice not in ("auto", "none") and choice not in mine:
        raise InputError(f"--loop-cpu {choice}: this process may run on CPUs "
                         f"{', '.join(map(str, sorted(mine)))} only")
    return choice


def pin_loop(choice, lockstep: bool):
    """(the CPU of the 1 kHz loop, or None; its claim, or None) for a checked
    --loop-cpu ``choice`` (``check_loop_cpu``): 'auto' (lockstep on a machine of two CPUs or
    more: the fastest free one, ``domains.claim_cpu``), 'none', or a CPU's number."""
    from biped_bringup.tools.domains import claim_cpu
    mine = os.sched_getaffinity(0)
    if choice == "none" or (choice == "auto" and (not lockstep or len(mine) < 2)):
        return None, None
    if choice == "auto":
        lock = claim_cpu(mine)
        return (lock.domain, lock) if lock is not None else (None, None)
    return choice, None


def loop_placement(choice, cpu: int | None, lockstep: bool, layout: str) -> str | None:
    """What the launcher says of where the 1 kHz loop runs (``pin_loop``'s ``cpu`` for the
    --loop-cpu ``choice``): its CPU in ``layout``, or that other runs' loops hold every CPU;
    None where nothing is pinned by design."""
    if cpu is not None:
        return LOOP_LAYOUTS[layout].format(cpu=cpu)
    if choice == "auto" and lockstep and len(os.sched_getaffinity(0)) > 1:
        return NO_FREE_CPU
    return None


def child_setup(parent: int, nice: int, rt_priority: int, cpus: set[int] | None) -> None:
    """A child's set-up before it runs its program (``preexec_fn``): it dies with
    ``parent``, runs on ``cpus`` (None: anywhere), at ``nice`` and, where permitted, under
    SCHED_FIFO at ``rt_priority`` (0: normal scheduling)."""
    die_with_parent(parent)
    if cpus:
        os.sched_setaffinity(0, cpus)
    if nice:
        os.nice(nice)
    if rt_priority:
        realtime(rt_priority)             # where not permitted, the launcher says so


def executable(package: str, name: str) -> Path:
    """``<prefix>/lib/<package>/<name>``, as ``ros2 run <package> <name>`` resolves it."""
    try:
        exe = Path(get_package_prefix(package)) / "lib" / package / name
    except PackageNotFoundError:
        raise BipedError(f"package {package!r} is not installed: the workspace is not built or "
                         f"not sourced (make setup; . tools/env.sh)") from None
    if not os.access(exe, os.X_OK):
        raise BipedError(f"no executable {exe}: rebuild the workspace (make setup)")
    return exe


STATUS_NAMES = {v: k for k, v in vars(SimStatus).items() if k.isupper() and isinstance(v, int)}


def ros_env(domain_id: int) -> dict:
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    # Fast DDS's publication mode and writer profile come from tools/env.sh, the environment
    # of every command and container.
    return env


def _param_args(values: dict) -> list[str]:
    out = []
    for k, v in values.items():
        if isinstance(v, bool):
            v = "true" if v else "false"
        elif isinstance(v, (list, tuple)):
            v = "[" + ", ".join(str(float(x)) if isinstance(x, float) else str(x) for x in v) + "]"
        elif isinstance(v, str) and not v:
            v = "''"                             # an empty string (ROS reads values as YAML)
        out += ["-p", f"{k}:={v}"]
    return out


@dataclass
class System:
    """The child processes of one run."""

    out_dir: Path
    domain_id: int
    overrides: dict[str, dict] = field(default_factory=dict)
    record: bool = True
    rt_priority: int = 0                # SCHED_FIFO of the nodes but the recorder (0: none)
    loop_cpu: int | None = None         # the CPU of the loop (None: unpinned)
    loop_layout: str = LOOP_LAYOUT      # of LOOP_LAYOUTS: the simulator alone on it, or
                                        # with the controller
    procs: dict[str, subprocess.Popen] = field(default_factory=dict)
    killed: dict[str, float] = field(default_factory=dict)   # SIGKILLed at the stop, after [s]
    segments: dict[str, list[str]] = field(default_factory=dict)   # Fast DDS's, per node

    @property
    def log_path(self) -> Path:
        return self.out_dir / "run.mcap"

    def cpus(self, name: str) -> set[int] | None:
        """The CPUs node ``name`` may run on (``node_cpus``)."""
        return node_cpus(name, self.loop_cpu, self.loop_layout)

    def start(self) -> None:
        (self.out_dir / "logs").mkdir(parents=True, exist_ok=True)
        env = ros_env(self.domain_id)
        names = [n for n in NODES if self.record or n != T.RECORDER_NODE]
        for name in names:
            pkg = NODES[name]
            cfg = Path(get_package_share_directory(pkg)) / "config" / f"{name}.yaml"
            params = dict(self.overrides.get(name, {}))
            if name == T.RECORDER_NODE:
                params["output"] = str(self.log_path.resolve())
            if name == T.SIM_NODE:          # a reset waits for the recorder as well
                params.setdefault("readers", 2 if self.record else 1)
            cmd = [str(executable(pkg, name)), "--ros-args", "--params-file", str(cfg),
                   *_param_args(params)]
            env[STACK_FILE_ENV] = str(self.stack_path(name))
            # Real-time only once ready (``make_realtime``): their start-up (imports, kernels)
            # under SCHED_FIFO held both CPUs for ~3 s here, the rest of the machine starved.
            nice = RECORDER_NICE if name == T.RECORDER_NODE else 0
            with open(self.out_dir / "logs" / f"{name}.log", "wb") as log:
                # A session of its own: Ctrl-C in the terminal reaches the launcher only,
                # which then stops the children in order (the recorder last, so it sees
                # everything).
                self.procs[name] = subprocess.Popen(cmd, env=env, stdout=log,
                                                    stderr=subprocess.STDOUT,
                                                    start_new_session=True,
                                                    preexec_fn=partial(child_setup,
                                                                       os.getpid(), nice, 0,
                                                                       self.cpus(name)))

    def note_segments(self) -> None:
        """Every node is up (``Client.wait_ready``), its DDS participant with it: note each
        one's shared-memory segments, which ``stop`` removes if it dies without them."""
        for name, proc in self.procs.items():
            self.segments[name] = self.segments.get(name) or own_segments(proc.pid)

    def scheduling(self) -> dict[str, str]:
        """How each running child is scheduled ('SCHED_FIFO 20', 'SCHED_OTHER')."""
        return {n: scheduling(p.pid) for n, p in self.procs.items() if p.poll() is None}

    def make_realtime(self) -> list[str]:
        """Once the nodes are ready: every thread of each node but the recorder under
        SCHED_FIFO at ``rt_priority`` (0: none); the nodes that then run without it (not
        permitted here)."""
        if not self.rt_priority:
            return []
        for name, proc in self.procs.items():
            if name != T.RECORDER_NODE:
                realtime(self.rt_priority, proc.pid)
        return [n for n, s in self.scheduling().items()
                if n != T.RECORDER_NODE and not s.startswith("SCHED_FIFO")]

    def dead(self) -> dict[str, int]:
        return {n: p.returncode for n, p in self.procs.items() if p.poll() is not None}

    def death(self, name: str, code: int, when: str = "") -> str:
        """One paragraph on a child that ended: how, and the end of its log."""
        how = f"exited with status {code}" if code >= 0 else \
            f"was killed by {signal.Signals(-code).name}"
        if code == -signal.SIGALRM:
            how += f" (its shutdown did not end within {STOP_DEADLINE} s{self.stuck_in(name)})"
        elif name in self.killed:
            how += (f" (the launcher's: it had not stopped {self.killed[name]:.0f} s after "
                    f"SIGINT{self.stuck_in(name)})")
        tail = self.log_tail(name)
        return f"{name} {how}{when} (log: {self.out_dir / 'logs' / (name + '.log')})" + \
            (f":\n{tail}" if tail.strip() else "")

    def stack_path(self, name: str) -> Path:
        return self.out_dir / "logs" / f"{name}.stack"

    def stuck_in(self, name: str) -> str:
        """', stuck in FUNCTION (FILE:LINE), stacks in PATH' from the stacks a node wrote
        before its deadline (nodeutil), or '' if it wrote none."""
        path = self.stack_path(name)
        try:
            text = path.read_text(errors="replace")
        except OSError:
            return ""
        lines = text.splitlines()
        start = next((i for i, ln in enumerate(lines) if ln.startswith("Current thread")), 0)
        for ln in lines[start:]:
            m = re.match(r'\s*File "(.+)", line (\d+) in (\S+)', ln)
            if m:
                return f", stuck in {m.group(3)} ({m.group(1)}:{m.group(2)}), stacks in {path}"
        return f", stacks in {path}" if text.strip() else ""

    def log_tail(self, name: str, lines: int = 15) -> str:
        try:
            text = (self.out_dir / "logs" / f"{name}.log").read_text(errors="replace")
        except OSError:
            return ""
        return "\n".join(text.splitlines()[-lines:])

    def stop(self, timeout: float = STOP_DEADLINE + 5.0) -> dict[str, int]:
        """SIGINT to each child in turn, the simulator first and the recorder last (so that
        it sees everything), each once the one before has exited: a node's DDS teardown
        then never races its peers' (those races hang a teardown now and then). SIGKILL
        whatever does not exit within ``timeout`` (longer than a node's own deadline, so
        that a node stuck in its shutdown normally ends itself, by SIGALRM). Returns the
        exit status of each child that did not stop cleanly (0). Then the shared memory of
        those that died without tearing DDS down (``dds_shm``) goes too."""
        self.note_segments()                   # a stop while the nodes were starting
        order = [n for n in self.procs if n != T.RECORDER_NODE] + \
            [n for n in self.procs if n == T.RECORDER_NODE]
        for n in order:
            p = self.procs[n]
            if p.poll() is not None:
                continue
            await_handlers([p.pid])
            p.send_signal(signal.SIGINT)
            start = time.monotonic()
            try:
                p.wait(timeout)
            except subprocess.TimeoutExpired:
                self.killed[n] = time.monotonic() - start
                p.kill()
                p.wait()
        for segments in self.segments.values():
            remove_dead(segments)
        return {n: p.returncode for n, p in self.procs.items() if p.returncode != 0}

    def __enter__(self) -> "System":
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
