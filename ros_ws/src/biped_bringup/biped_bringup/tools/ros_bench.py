"""The ROS system's benchmarks (``biped-ros bench``, the ``ros`` group of ``make bench``): the
demo scenario at the control rate over ROS, timed by the simulator itself, against a floor
measured in the same run: a bare ping-pong between two processes served the way the
lockstep processes are (``pingpong``: one persistent wait set each, messages taken directly),
and the same ping-pong doing the loop's computation (the floor with work)."""
from __future__ import annotations

import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
from functools import partial
from pathlib import Path

from biped_bringup import topics as T
from biped_bringup.timing import CONTROLLER_PARTS, PARTS

CONFIG = Path(__file__).resolve().parents[2] / "config"


def demo_scenario() -> Path:
    """The demo's scenario (the source tree's, or the installed share folder's)."""
    name = "demo_scenario.yaml"
    if (CONFIG / name).is_file():
        return CONFIG / name
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory("biped_bringup")) / "config" / name


def run_child(cmd: list[str], env: dict, timeout: float, check: bool = False,
              preexec_fn=None) -> subprocess.CompletedProcess:
    """``subprocess.run(cmd)`` with its output captured, except that a stop of this command
    (KeyboardInterrupt) is a stop of the child too: SIGINT, and the child is waited for (at
    most a node's stop deadline and some). ``subprocess.run`` would SIGKILL it 0.25 s
    later: a launcher killed so left its nodes to end by themselves, seconds after this
    command had exited, and its own shared memory in /dev/shm (measured: a SIGTERM to
    ``biped-ros bench`` during a launch)."""
    from biped_bringup.nodeutil import STOP_DEADLINE
    with subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                          text=True, preexec_fn=preexec_fn) as proc:
        try:
            out, err = proc.communicate(timeout=timeout)
        except BaseException:
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
            try:
                proc.communicate(timeout=STOP_DEADLINE + 5)
            except BaseException:           # it does not stop, or a further stop of this one
                proc.kill()
                raise
            raise
    done = subprocess.CompletedProcess(cmd, proc.returncode, out, err)
    if check:
        done.check_returncode()
    return done


def launch_stats(scenario: Path, *extra: str) -> dict:
    """The simulator's statistics (sim_stats.json) of one launch of ``scenario`` (on a free
    domain the launcher claims itself), the controller's (controller_stats.json) under
    ``controller``."""
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
    env["BIPED_QUIET_DOMAIN"] = "1"
    with tempfile.TemporaryDirectory() as tmp:
        proc = run_child([sys.executable, "-m", "biped_bringup.tools.cli", "launch",
                          "--scenario", str(scenario), "--out", tmp, *extra], env, 900)
        if proc.returncode != 0:
            raise RuntimeError(f"the benchmark run failed: {proc.stdout[-500:]}"
                               f"{proc.stderr[-500:]}")
        stats = json.loads((Path(tmp) / "sim_stats.json").read_text())
        stats["controller"] = json.loads((Path(tmp) / "controller_stats.json").read_text())
        return stats


def rounds(runs: int, rt_priority: int = 0, work: bool = False,
           unrecorded: bool = False) -> tuple[list[dict], list[dict], list[dict], list[dict]]:
    """``runs`` launches of the demo scenario (under SCHED_FIFO at ``rt_priority``, 0:
    normal scheduling), each after a floor measured the same way (its two processes placed
    as the launcher places the simulator and the controller), with ``work`` after the floor
    with the loop's work, and with ``unrecorded`` followed by the same launch without the
    recorder (``--no-record``): their statistics, the floors, the floors with work
    (``roundtrip_floor``) and the unrecorded launches' statistics (empty lists where not
    asked for)."""
    stats, floors, worked, bare = [], [], [], []
    options = ("--rt-priority", str(rt_priority))
    for _ in range(runs):
        floor, *with_work = placed_floors(rt_priority, (False, True) if work else (False,))
        floors.append(floor)
        worked += with_work
        stats.append(launch_stats(demo_scenario(), *options))
        if unrecorded:
            bare.append(launch_stats(demo_scenario(), *options, "--no-record"))
    return stats, floors, worked, bare


def placed_floors(rt_priority: int = 0, works=(False,)) -> list[dict]:
    """A ``roundtrip_floor`` for each of ``works`` (with the loop's work or not), its two
    processes on the CPU a lockstep launch would take now, claimed while they run and
    released for the launch to claim."""
    from biped_bringup.tools.system import pin_loop
    cpu, claimed = pin_loop("auto", lockstep=True)
    try:
        return [roundtrip_floor(rt_priority=rt_priority, loop_cpu=cpu, work=w) for w in works]
    finally:
        if claimed is not None:
            claimed.release()


def work_floor(stats: list[dict], floors: list[dict], worked: list[dict]) -> dict:
    """The floor with the loop's work (``roundtrip_floor(work=True)``, measured in each round
    beside the bare floor): its period, its ratio to that round's floor (the least tick
    over floor this computation reaches over this middleware here), the tick over it (what
    the nodes add to that computation), the ping's publish and take, and the steps its
    plant walked (a fall: the work was not a walk's); the plant's step: in that ping's loop
    and in a loop without ROS just before it, on the simulator's CPU (``offline_plant``),
    and the node's plant part over the latter, per round."""
    return {"ros_work_floor_us": statistics.median(w["period"] for w in worked),
            "ros_work_floor_us_runs": [w["period"] for w in worked],
            "ros_work_floor_over_floor_runs": [w["period"] / f["us"]
                                               for w, f in zip(worked, floors)],
            "ros_tick_over_work_floor_runs": [st["ros_tick_us"] / w["period"]
                                              for st, w in zip(stats, worked)],
            "ros_work_floor_split_us": {p: statistics.median(w[p] for w in worked)
                                        for p in ("wait_take", "publish")},
            "ros_work_floor_steps": {k: sum(w[k] for w in worked)
                                     for k in ("impacts", "falls")},
            "ros_work_floor_plant_us_runs": [w["plant"] for w in worked],
            "ros_offline_plant_us_runs": [w["offline_plant"] for w in worked],
            "ros_tick_plant_over_offline_runs": [st["tick_plant_us_median"] / w["offline_plant"]
                                                 for st, w in zip(stats, worked)]}


def tick_over_floor(stats: list[dict], floors: list[dict]) -> list[float]:
    """Each run's tick over the floor of its round."""
    return [st["ros_tick_us"] / f["us"] for st, f in zip(stats, floors)]


def unrecorded_share(stats: list[dict], floors: list[dict], bare: list[dict]) -> dict:
    """The tick of the same demo without the recorder (``--no-record``, launched right after
    each round's recorded one) and its ratio to that round's floor, and what the recorder
    adds to the tick (the recorded tick less the unrecorded, per round): a second reader of
    both 1 kHz topics, and a process that writes and compresses them on the machine's two
    CPUs."""
    return {"ros_tick_us_unrecorded_runs": [b["ros_tick_us"] for b in bare],
            "ros_tick_over_floor_unrecorded_runs": tick_over_floor(bare, floors),
            "ros_recorder_tick_us_runs": [st["ros_tick_us"] - b["ros_tick_us"]
                                          for st, b in zip(stats, bare)]}


def compute_bound(stats: dict, floor: dict) -> float:
    """A run's floor with the loop's computation added (the simulator's conversion and
    plant step, the controller's conversion and control law: their medians), over the
    floor: the tick over floor of a loop whose only cost over the bare ping-pong were that
    computation: about the least ``ros_tick_over_floor`` a lockstep loop running this
    code can reach on this machine, each tick's computation being sequential."""
    work = sum(stats[f"tick_{p}_us_median"] for p in ("convert", "plant")) + \
        sum(stats["controller"][f"tick_{p}_us_median"] for p in ("convert", "control"))
    return (floor["us"] + work) / floor["us"]


def ros_bench(runs: int = 3) -> dict:
    """ros_lockstep_rtf and ros_tick_us (the median of ``runs`` runs, each listed: this
    machine is shared), the tick's split, and the tick over a floor measured just before
    each run (the floor itself moves by up to 2x within minutes here); the same under
    SCHED_FIFO (``--rt-priority``, ``_realtime`` keys, its floor scheduled alike); at
    normal scheduling, also the floor with the loop's work (``work_floor``) and the demo
    without the recorder (``unrecorded_share``); one run of the demo on MuJoCo's contact
    engine, one free-running (its deadline misses), and a round with the idle CPUs polling
    (``polling_round``)."""
    from biped_bringup.tools.system import LOOP_LAYOUT, RT_PRIORITY
    stats, floors, worked, bare = rounds(runs, work=True, unrecorded=True)
    rt_stats, rt_floors, _, _ = rounds(runs, RT_PRIORITY)
    unpinned = roundtrip_floor()
    mj = launch_stats(demo_scenario(), "--engine", "mujoco")
    free = launch_stats(demo_scenario(), "--free-running")
    polled = polling_round()

    def median(key: str, of: list[dict] = stats) -> float:
        return statistics.median(st[key] for st in of)

    def controller(key: str) -> float:
        return statistics.median(st["controller"][key] for st in stats)

    def us(of: list[dict]) -> list[float]:
        return [f["us"] for f in of]
    return {"ros_lockstep_rtf": median("real_time_factor"), "ros_tick_us": median("ros_tick_us"),
            "ros_roundtrip_floor_us": statistics.median(us(floors)),
            "ros_tick_over_floor": statistics.median(tick_over_floor(stats, floors)),
            "ros_lockstep_rtf_runs": [st["real_time_factor"] for st in stats],
            "ros_tick_us_runs": [st["ros_tick_us"] for st in stats],
            "ros_roundtrip_floor_us_runs": us(floors),
            "ros_roundtrip_floor_split_us": {p: statistics.median(f[p] for f in floors)
                                             for p in ("wait_take", "publish")},
            "ros_tick_over_floor_runs": tick_over_floor(stats, floors),
            "ros_tick_over_floor_compute_bound_runs": [compute_bound(st, f)
                                                       for st, f in zip(stats, floors)],
            **work_floor(stats, floors, worked),
            **unrecorded_share(stats, floors, bare),
            "ros_tick_round_trip_us": median("tick_round_trip_us_median"),
            "ros_tick_sim_work_us": median("tick_work_us_median"),
            "ros_tick_split_us": {p: median(f"tick_{p}_us_median") for p in PARTS},
            "ros_controller_work_us": controller("tick_work_us_median"),
            "ros_controller_split_us": {p: controller(f"tick_{p}_us_median")
                                        for p in CONTROLLER_PARTS},
            "ros_event_thread_wakeups_per_tick": event_thread_wakeups(stats, floors),
            "ros_markers_publish_us": median("markers_publish_us_median"),
            "ros_markers_us_per_tick": median("markers_publish_us_median")
            / stats[0]["markers_every_ticks"],
            "ros_ticks": stats[0]["ticks"],
            "ros_scheduling": stats[0]["scheduling"],
            "ros_loop_cpus": stats[0]["cpus"],
            "ros_loop_layout": LOOP_LAYOUT,
            "ros_roundtrip_floor_us_two_cpus": unpinned["us"],
            "ros_roundtrip_floor_late_fraction": unpinned["late_fraction"],
            "ros_lockstep_rtf_realtime": median("real_time_factor", rt_stats),
            "ros_lockstep_rtf_realtime_runs": [st["real_time_factor"] for st in rt_stats],
            "ros_tick_us_realtime_runs": [st["ros_tick_us"] for st in rt_stats],
            "ros_roundtrip_floor_us_realtime_runs": us(rt_floors),
            "ros_tick_over_floor_realtime_runs": tick_over_floor(rt_stats, rt_floors),
            "ros_scheduling_realtime": rt_stats[0]["scheduling"],
            "ros_free_running_miss_fraction": free["deadline_misses"] / free["ticks"],
            "ros_free_running_round_trip_us_p99": free["tick_round_trip_us_p99"],
            "ros_free_running_scheduling": free["scheduling"],
            "ros_lockstep_rtf_mujoco": mj["real_time_factor"],
            "ros_tick_us_mujoco": mj["ros_tick_us"], **polled}


def polling_round() -> dict:
    """One round with every idle CPU polling instead of halting (``--cpu-latency 0``: a
    floor measured under the bench's own request, then the demo in lockstep on the rigid
    plant and on MuJoCo's contact, each launched with the option): the floor, the tick, their
    ratio, the node's plant step and the real-time factors (``_polling`` keys); where the
    request is refused here (it needs root), why (``ros_polling_refused``) and no figures."""
    from biped_core.processes import LatencyRequest
    request = LatencyRequest(0)
    try:
        if request.refused:
            return {"ros_polling_refused": request.refused}
        floor, = placed_floors()
    finally:
        request.release()
    st = launch_stats(demo_scenario(), "--cpu-latency", "0")
    mj = launch_stats(demo_scenario(), "--cpu-latency", "0", "--engine", "mujoco")
    return {"ros_roundtrip_floor_us_polling": floor["us"],
            "ros_tick_us_polling": st["ros_tick_us"],
            "ros_tick_plant_us_polling": st["tick_plant_us_median"],
            "ros_tick_over_floor_polling": st["ros_tick_us"] / floor["us"],
            "ros_lockstep_rtf_polling": st["real_time_factor"],
            "ros_lockstep_rtf_mujoco_polling": mj["real_time_factor"]}


def event_thread_wakeups(stats: list[dict], floors: list[dict]) -> dict:
    """The middleware event thread's wake-ups per tick of the simulator and of the
    controller, and per round trip of the floor's ping (medians over the runs; None where not
    counted): each wake-up on a pinned loop preempts the publisher (README, Performance)."""
    return {"simulator": median_counted(st.get("event_thread_wakeups_per_tick") for st in stats),
            "controller": median_counted(st["controller"].get("event_thread_wakeups_per_tick")
                                 for st in stats),
            "floor_ping": median_counted(f["event_thread_wakeups"] for f in floors)}


def median_counted(values) -> float | None:
    """The median of the values that were measured (None: not measured; None if none was)."""
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else None


def roundtrip_floor(exchanges: int = 3000, runs: int = 3, rt_priority: int = 0,
                    loop_cpu: int | None = None, layout: str | None = None,
                    work: bool = False) -> dict:
    """ros_roundtrip_floor_us: a bare ping-pong between two processes with the lockstep QoS
    (``pingpong``), under SCHED_FIFO at ``rt_priority`` (0: normal scheduling), placed as
    the simulator (the ping) and the controller (the echo) with the loop on ``loop_cpu`` in
    ``layout`` (``system.node_cpus``; None: the launcher's default; ``loop_cpu`` None:
    wherever the system puts them), on a ROS domain of its own; with ``work``, each side
    doing its node's computation of a tick (``pingpong.Walker``, ``pingpong.Answerer``).
    The medians over ``runs`` runs of what the ping prints (``pingpong.FIELDS``): the
    median round trip (``us``), the fraction of round trips longer than the control period
    (``late_fraction``: a free-running loop's deadline misses, had it nothing to compute),
    the ping's median publish and wake-up to the answer's callback (``publish``,
    ``wait_take``) [us], its middleware event thread's wake-ups per round trip
    (``event_thread_wakeups``, None if not counted), the median period from one
    publication to the next (``period``) [us]; with ``work``, the steps its plant ended by
    an impact and otherwise (a fall, a stall), summed over the runs (``impacts``,
    ``falls``)."""
    from biped_bringup.tools.domains import claim
    from biped_bringup.tools.pingpong import FIELDS, parse
    from biped_bringup.tools.system import LOOP_LAYOUT, child_setup, node_cpus, ros_env

    def setup(node: str):                   # as the launcher sets that node up
        return partial(child_setup, os.getpid(), 0, rt_priority,
                       node_cpus(node, loop_cpu, layout or LOOP_LAYOUT))
    mode = ["work"] if work else []
    lock = claim(None)
    env = ros_env(lock.domain)
    echo = subprocess.Popen([sys.executable, "-m", "biped_bringup.tools.pingpong", "echo",
                             *mode], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, preexec_fn=setup(T.CONTROLLER_NODE))
    try:
        out = [parse(run_child([sys.executable, "-m", "biped_bringup.tools.pingpong", "ping",
                                str(exchanges), *mode], env, 300, check=True,
                               preexec_fn=setup(T.SIM_NODE)).stdout)
               for _ in range(runs)]
    finally:
        echo.terminate()
        echo.wait(10)
        lock.release()
    steps = ("impacts", "falls")
    floor = {key: median_counted(o[key] for o in out) for key in FIELDS if key not in steps}
    return floor | {key: int(sum(o[key] for o in out)) if work else None for key in steps}
