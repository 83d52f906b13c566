"""The ROS 2 system, end to end, with the nodes as separate processes (issue: ROS system)."""
from __future__ import annotations

import json
import os
import signal
import statistics
import subprocess
import time

import numpy as np
import pytest
import yaml

from biped_core.constraints import PhysicalLimits
from biped_core.hybrid import Simulator
from biped_core.mcaplog import read_log
from biped_core.modes import RunStatus
from biped_core.report import step_table
from biped_core.supervisor import GaitSupervisor
from biped_core.walking import walk

import rosutil

pytestmark = pytest.mark.ros


def impacts(out):
    return [m.msg for m in read_log(out / "run.mcap").topic("/biped/impact")]


def commands(out):
    return {m.msg.step_index: m.msg for m in read_log(out / "run.mcap").topic(
        "/biped/step_command")}


def test_demo_transitions_at_step5_and_converges_to_gait1(demo_runs, params, library):
    out = demo_runs[0]
    run = json.loads((out / "run.json").read_text())
    assert run["status"] == "STEP_LIMIT" and run["steps"] == 20
    assert sorted(p.name for p in (out / "logs").iterdir()) == [   # no stacks: stops in time
        "biped_recorder.log", "biped_sim_node.log", "controller_node.log",
        "gait_manager_node.log"]
    call = run["calls"][0]
    assert call["after_step"] == 5 and call["response"]["accepted"]
    rows = step_table(read_log(out / "run.mcap"), PhysicalLimits.from_params(params))
    assert [r["step"] for r in rows] == list(range(1, 21))
    assert all(r["gait"] == "gait2" and r["mode"] == "event" for r in rows[:5])
    assert rows[5]["mode"] == "transition" and rows[5]["gait"] == "gait1"   # step 6
    assert all(r["violations"] == [] for r in rows)
    ev = impacts(out)
    assert ev[6].step_index == 6 and commands(out)[6].mode == 1
    assert len({e.run_id for e in ev}) == 1 and ev[0].run_id != 0
    # Converged to gait 1 (the sampled loop's fixed point) within 8 steps of the request.
    ref = library.references("sampled", params.control.control_rate)["gait1"]
    errs = {e.step_index: np.linalg.norm(np.asarray(e.pre_impact_state) - ref) for e in ev[1:]}
    assert min(k for k, e in errs.items() if k > 5 and e < 1e-3) <= 5 + 8
    assert errs[20] < 1e-3
    summary = json.loads((out / "report" / "summary.json").read_text())
    assert summary["falls"] == [] and summary["final_status"] == "STEP_LIMIT"
    assert summary["physically_valid"] is True and run["physically_valid"] is True
    for name in ("phase_portraits.png", "torques.png", "convergence.png", "steps.md"):
        assert (out / "report" / name).stat().st_size > 0


def test_ros_loop_equals_the_core_sampled_simulation(demo_runs, params, library, settings):
    sim = Simulator.from_params(params)
    st = settings("gait2", mode="sampled")
    sup = GaitSupervisor.from_params(params, library, "gait2", "adaptive",
                                     library.references("sampled", params.control.control_rate))
    core = walk(sim, sup, sup.reference("gait2"), 20, st,
                requests={5: ("gait1", True, "direct")})
    ros = impacts(demo_runs[0])[1:]
    cmds = commands(demo_runs[0])
    assert len(ros) == len(core.steps) == 20
    for e, rec, plan in zip(ros, core.steps, core.plans):
        assert np.max(np.abs(np.asarray(e.pre_impact_state) - rec.x_minus)) < 1e-6
        assert cmds[e.step_index].mode == {"event": 0, "transition": 1, "nominal": 2}[plan.mode]


def test_lockstep_is_deterministic(demo_runs):
    a, b = (impacts(out) for out in demo_runs)
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert x.step_index == y.step_index
        assert list(x.pre_impact_state) == list(y.pre_impact_state)
        assert list(x.post_impact_state) == list(y.post_impact_state)
        assert (x.header.stamp.sec, x.header.stamp.nanosec) == \
            (y.header.stamp.sec, y.header.stamp.nanosec)


def test_the_controller_times_its_answers_within_the_simulators_round_trip(demo_runs):
    """controller_stats.json splits the controller's work of a tick; that work lies within
    the round trip the simulator measured from the state's publication to its torque, and
    every state the loop took and answered at once is counted: a step's first state may
    wait for its StepCommand and is answered untimed, and the run's last state may be
    answered after the simulator's last tick."""
    from biped_bringup.timing import CONTROLLER_PARTS
    for out in demo_runs:
        sim = json.loads((out / "sim_stats.json").read_text())
        ctl = json.loads((out / "controller_stats.json").read_text())
        steps = len(impacts(out)) + 1
        assert sim["ticks"] - steps <= ctl["ticks"] <= sim["ticks"] + 1
        work = ctl["tick_work_us_median"]
        assert 0.0 < work < sim["tick_round_trip_us_median"]
        for part in CONTROLLER_PARTS:
            assert 0.0 < ctl[f"tick_{part}_us_median"] <= work


def test_each_loop_node_counts_its_middleware_event_threads_wakeups(demo_runs):
    """Both loop nodes report the wake-ups of Fast DDS's event thread per tick: reliable
    delivery wakes it about four times a round trip (best effort almost never), so at least
    about one a tick."""
    if not rosutil.fast_dds():
        pytest.skip("the event thread counted is Fast DDS's")
    from biped_bringup.tools.ros_bench import event_thread_wakeups
    runs = []
    for out in demo_runs:
        sim = json.loads((out / "sim_stats.json").read_text())
        sim["controller"] = json.loads((out / "controller_stats.json").read_text())
        for stats in (sim, sim["controller"]):
            assert 0.5 < stats["event_thread_wakeups_per_tick"] < 50.0
        runs.append(sim)
    # the bench's medians over the runs, a floor that did not count left out
    got = event_thread_wakeups(runs, [{"event_thread_wakeups": 3.5},
                                      {"event_thread_wakeups": None}])
    assert got == {"simulator": statistics.median(r["event_thread_wakeups_per_tick"]
                                                  for r in runs),
                   "controller": statistics.median(r["controller"]
                                                   ["event_thread_wakeups_per_tick"]
                                                   for r in runs),
                   "floor_ping": 3.5}


def test_a_threads_wakeups_are_counted_by_its_name():
    """``thread_wakeups`` adds up the voluntary context switches of this process's threads
    whose name begins with the prefix: a thread named so that sleeps 30 times wakes 30 times
    more; a name no thread has gives None."""
    import threading

    from biped_bringup.timing import thread_wakeups, wakeups_per_tick
    named, go, done = threading.Event(), threading.Event(), threading.Event()

    def sleeper():
        with open(f"/proc/self/task/{threading.get_native_id()}/comm", "w") as f:
            f.write("biped.wake")
        named.set()
        go.wait()
        for _ in range(30):
            time.sleep(0.001)
        done.set()
        go.clear()
        go.wait(5)                      # alive until counted
    t = threading.Thread(target=sleeper, daemon=True)
    t.start()
    assert named.wait(5)
    before = thread_wakeups("biped.wake")
    go.set()
    assert done.wait(5)
    after, rate = thread_wakeups("biped.wake"), wakeups_per_tick(before, 30, "biped.wake")
    go.set()
    t.join(5)
    assert before is not None and after - before >= 30 and rate >= 1.0
    assert thread_wakeups("biped.no-such-thread") is None
    assert wakeups_per_tick(None, 30) is None


def test_a_tick_that_ended_early_leaves_its_parts_uncounted():
    """A tick's parts count with the tick (``Split.done``): a state left waiting for its
    plan, its work cut short, adds nothing to the parts' medians."""
    from biped_bringup.timing import Split
    split = Split(("wait_take", "control"))
    split.start()
    split.lap("wait_take")                   # ended here: no done()
    split.start()
    split.lap("wait_take")
    split.lap("control")
    split.done()
    assert split.tick.n == 1
    assert split.parts["wait_take"].n == split.parts["control"].n == 1
    since = time.perf_counter()
    split.start()
    split.lap("control")
    split.done(since=since)
    assert split.tick.n == 2 and split.parts["wait_take"].n == 1
    assert split.parts["control"].n == 2


def test_the_collectors_pauses_are_counted_per_generation():
    """``gc_pauses`` counts each collection by generation with its longest pause, and a
    reset (a run's start) forgets the earlier ones."""
    import gc

    from biped_bringup.timing import gc_pauses
    watch = gc_pauses()
    assert gc_pauses() is watch                 # one per process
    watch.reset()
    gc.collect()
    stats = watch.stats()
    assert stats["gc_collections"][2] == 1 and stats["gc_pause_us_max"][2] > 0.0
    watch.reset()
    assert watch.stats() == {"gc_collections": [0, 0, 0], "gc_pause_us_max": [0.0, 0.0, 0.0]}


def _on_disk(path) -> bool:
    """Whether ``path`` lies on a disk-backed file system (not tmpfs or ramfs)."""
    path = os.path.realpath(path)
    with open("/proc/mounts") as f:
        mounts = [line.split()[1:3] for line in f]
    fs = max(((m, t) for m, t in mounts if path == m or path.startswith(m.rstrip("/") + "/")),
             key=lambda mt: len(mt[0]))[1]
    return fs not in ("tmpfs", "ramfs")


def test_a_page_read_from_disk_is_counted_as_a_major_fault(tmp_path):
    """``Split.faults`` counts the process's major page faults since the split began: a
    page of a file dropped from the page cache, read through a mapping, is one."""
    import mmap
    import tempfile

    from biped_bringup.timing import CONTROLLER_PARTS, Split
    where = next((d for d in (tmp_path, os.path.dirname(os.path.dirname(__file__)))
                  if _on_disk(d)), None)
    if where is None:
        pytest.skip("no disk-backed directory to read a page from")
    with tempfile.TemporaryFile(dir=where) as f:
        f.write(os.urandom(1 << 20))
        f.flush()
        os.fsync(f.fileno())
        os.posix_fadvise(f.fileno(), 0, 0, os.POSIX_FADV_DONTNEED)
        split = Split(CONTROLLER_PARTS)
        with mmap.mmap(f.fileno(), 0, prot=mmap.PROT_READ) as pages:
            sum(pages[i] for i in range(0, len(pages), mmap.PAGESIZE))
    assert split.faults() >= 1


def test_the_kept_deadline_misses_are_bounded():
    """Every miss is counted, but only the first ``MISSES_KEPT`` keep their step and time, so a
    run that misses every tick for hours holds a bounded list."""
    from biped_bringup.timing import MISSES_KEPT, RunTiming
    timing = RunTiming(sim_start=0.0)
    for k in range(MISSES_KEPT + 500):
        timing.miss(1 + k // 1000, 1e-3 * k)
    assert timing.misses == MISSES_KEPT + 500 and len(timing.misses_at) == MISSES_KEPT
    assert timing.misses_at[0] == [1, 0.0] and timing.misses_at[-1] == [2, 1e-3 * (MISSES_KEPT - 1)]


def test_the_latest_wake_up_is_kept_with_its_tick():
    """The simulator's worst lateness is every tick's maximum, with its step and time, even
    when the median's bounded samples have dropped that tick (a 69 ms stall among 10 000
    ticks of 10 us)."""
    from biped_bringup.timing import RunTiming
    timing = RunTiming(sim_start=0.0)
    for k in range(10_000):
        timing.woke_late(0.069 if k == 1 else 1e-5, 1 + k // 1000, 1e-3 * k)
    assert max(timing.wake_late.samples) < 0.069            # the sampling dropped it
    stats = timing.stats(10.0, 25, "free-running")
    assert stats["wake_late_us_max"] == pytest.approx(69_000.0)
    assert stats["wake_late_max_at"] == [1, 1e-3] and stats["wake_late_us_median"] < 11.0


def test_the_computation_of_a_tick_is_less_than_the_tick(demo_runs):
    """The bench's compute bound over a run's own tick: the simulator's conversion and plant
    step and the controller's conversion and control law (``compute_bound``'s parts) are
    part of the tick, so they add up to less than it."""
    from biped_bringup.tools.ros_bench import compute_bound
    for out in demo_runs:
        stats = json.loads((out / "sim_stats.json").read_text())
        stats["controller"] = json.loads((out / "controller_stats.json").read_text())
        assert 1.0 < compute_bound(stats, {"us": stats["ros_tick_us"]}) < 2.0


def test_the_demo_runs_at_normal_priority_and_a_refused_real_time_node_is_named(demo_runs,
                                                                               tmp_path):
    """By default the simulator runs at normal priority. Asked for, SCHED_FIFO comes once
    the nodes are ready (``make_realtime``), to every node but the recorder, and a node
    that then runs without it is named."""
    from biped_bringup.tools.system import RT_PRIORITY, System
    assert json.loads((demo_runs[0] / "sim_stats.json").read_text())["scheduling"] == \
        "SCHED_OTHER"
    system = System(tmp_path, 0, {}, rt_priority=0)
    system.procs = {name: subprocess.Popen(["sleep", "30"])
                    for name in ("controller_node", "biped_recorder")}
    try:
        assert system.make_realtime() == []
        assert system.scheduling() == {"controller_node": "SCHED_OTHER",
                                       "biped_recorder": "SCHED_OTHER"}
        system.rt_priority = 100                 # no such priority: refused on any machine
        assert system.make_realtime() == ["controller_node"]
        system.rt_priority = RT_PRIORITY
        refused = system.make_realtime()
        assert system.scheduling()["biped_recorder"] == "SCHED_OTHER"        # never asks
        if rosutil.realtime_permitted():
            assert refused == [] and \
                system.scheduling()["controller_node"] == f"SCHED_FIFO {RT_PRIORITY}"
        else:
            assert refused == ["controller_node"]
    finally:
        for proc in system.procs.values():
            proc.kill()
            proc.wait()


def test_the_lockstep_simulator_has_its_cpu_alone_and_the_others_keep_off_it(demo_runs,
                                                                             tmp_path,
                                                                             monkeypatch):
    """In lockstep the simulator is pinned to one CPU, claimed per run (two runs at once get
    two), the controller and the other nodes to the rest (``together``: the controller on
    the simulator's CPU); free-running, or with 'none', nothing is pinned; a CPU the
    launcher may not use is refused."""
    from biped_bringup.tools import domains
    from biped_bringup.tools.system import (
        NO_FREE_CPU,
        System,
        check_loop_cpu,
        loop_placement,
        pin_loop,
    )
    from biped_core.errors import InputError
    mine = os.sched_getaffinity(0)
    for out in demo_runs:           # unpinned only if other runs' loops (tests) held every CPU
        cpus = json.loads((out / "sim_stats.json").read_text())["cpus"]
        held = NO_FREE_CPU in (out / "launch.out").read_text()
        assert cpus == (sorted(mine) if len(mine) < 2 or held else [cpus[0]])
        assert cpus[0] in mine
    monkeypatch.setattr(domains, "LOCK_DIR", tmp_path / "locks")   # not the live runs' claims
    assert pin_loop("none", True) == (None, None)
    assert loop_placement("none", None, True, "apart") is None
    assert loop_placement("auto", None, False, "apart") is None       # free-running
    assert "on CPU 3," in loop_placement("auto", 3, True, "apart")
    assert loop_placement("auto", None, True, "apart") == (NO_FREE_CPU if len(mine) > 1
                                                           else None)
    assert pin_loop("auto", False) == (None, None)
    assert pin_loop(min(mine), False) == (min(mine), None)      # asked for: pinned anyway
    assert check_loop_cpu("auto") == "auto" and check_loop_cpu(min(mine)) == min(mine)
    with pytest.raises(InputError, match="may run on CPUs"):
        check_loop_cpu(max(mine) + 1)
    if len(mine) < 2:
        assert pin_loop("auto", True) == (None, None)
        return
    monkeypatch.setattr(domains, "max_frequency", lambda cpu: 0)   # as on this VM
    first, held = pin_loop("auto", True)
    second, held2 = pin_loop("auto", True)
    assert first == max(mine) and second in mine and second != first
    held.release()
    held2.release()
    slow = max(mine)                    # an efficient core: the fast ones are taken first
    monkeypatch.setattr(domains, "max_frequency", lambda cpu: 1 if cpu == slow else 2)
    faster, held = pin_loop("auto", True)
    assert faster != slow
    held.release()
    system = System(tmp_path, 0, {}, loop_cpu=first)
    assert system.cpus("biped_sim_node") == {first}
    for other in ("controller_node", "gait_manager_node", "biped_recorder"):
        assert system.cpus(other) == mine - {first}
    together = System(tmp_path, 0, {}, loop_cpu=first, loop_layout="together")
    assert together.cpus("biped_sim_node") == together.cpus("controller_node") == {first}
    assert together.cpus("gait_manager_node") == together.cpus("biped_recorder") == \
        mine - {first}
    assert System(tmp_path, 0, {}).cpus("biped_sim_node") is None


def test_the_bench_floor_is_a_ping_pong_placed_as_the_launcher_places_the_loop(monkeypatch):
    """The floor under ``ros_tick_over_floor``, in a short run: a bare ping-pong whose ping
    runs where the launcher runs the simulator and whose echo where it runs the controller,
    in either layout."""
    from biped_bringup.tools import system
    from biped_bringup.tools.ros_bench import roundtrip_floor
    placed, real = [], system.node_cpus
    monkeypatch.setattr(system, "node_cpus", lambda *a: placed.append(a) or real(*a))
    cpu = max(os.sched_getaffinity(0))
    for layout in system.LOOP_LAYOUTS:
        floor = roundtrip_floor(exchanges=200, runs=1, loop_cpu=cpu, layout=layout)
        assert 0.0 < floor["us"] < 50_000.0 and 0.0 <= floor["late_fraction"] <= 1.0
        # the ping's publish and its wake-up to the answer's callback lie within a round trip
        assert 0.0 < floor["publish"] + floor["wait_take"] < floor["us"]
        if rosutil.fast_dds():
            assert floor["event_thread_wakeups"] > 0.5     # about one a write at least
    assert placed == [(node, cpu, layout) for layout in system.LOOP_LAYOUTS
                      for node in ("controller_node", "biped_sim_node")]


def test_the_floor_with_work_walks_the_plant_under_the_controllers_torques():
    """The floor with the loop's work (``ros_work_floor_us``), in a short run: its ping steps
    the simulator's plant under the torques its echo computes with the controller's law,
    and the plant walks (its steps end in impacts, none in a fall). Its period holds the
    ping's tick as well as the round trip, and so its plant's step, timed in the loop and
    in a loop without ROS before it; a bare floor walks nothing and times no step."""
    from biped_bringup.tools.ros_bench import roundtrip_floor
    cpu = max(os.sched_getaffinity(0))
    worked = roundtrip_floor(exchanges=800, runs=1, loop_cpu=cpu, work=True)
    assert worked["falls"] == 0 and worked["impacts"] >= 2     # 1 s of a ~0.34 s step
    assert 0.0 < worked["us"] < worked["period"] < 50_000.0
    # the plant's step, in the loop and in a loop of its own, lies within the period
    assert 0.0 < worked["plant"] < worked["period"]
    assert 0.0 < worked["offline_plant"] < worked["period"]
    bare = roundtrip_floor(exchanges=200, runs=1, loop_cpu=cpu)
    assert bare["impacts"] is None and bare["falls"] is None and bare["period"] > 0.0
    assert bare["plant"] is None and bare["offline_plant"] is None


def test_the_pings_line_carries_each_value_and_says_which_are_missing():
    """The ping's printed line is the protocol between it and the bench: every field in
    order, times in microseconds, -1 for a value not measured; a short line is refused."""
    from biped_bringup.tools.pingpong import FIELDS, line, parse
    result = {"us": 120e-6, "late_fraction": 0.001, "publish": 31e-6, "wait_take": 11e-6,
              "event_thread_wakeups": None, "period": 121e-6, "impacts": 3, "falls": 0,
              "plant": 41e-6, "offline_plant": None}
    assert parse(line(result)) == {"us": 120.0, "late_fraction": 0.001, "publish": 31.0,
                                   "wait_take": 11.0, "event_thread_wakeups": None,
                                   "period": 121.0, "impacts": 3.0, "falls": 0.0,
                                   "plant": 41.0, "offline_plant": None}
    with pytest.raises(ValueError, match=f"not {len(FIELDS)} values"):
        parse("120.0 0.001")


def test_the_bench_sets_the_tick_against_the_floor_with_work():
    """``work_floor``: per round, the floor with work over that round's floor and the tick
    over the floor with work; the ping's steps summed (a fall shows)."""
    from biped_bringup.tools.ros_bench import work_floor
    stats = [{"ros_tick_us": 220.0, "tick_plant_us_median": 60.0},
             {"ros_tick_us": 230.0, "tick_plant_us_median": 66.0}]
    floors = [{"us": 110.0}, {"us": 115.0}]
    worked = [{"period": 200.0, "publish": 40.0, "wait_take": 16.0, "impacts": 9, "falls": 0,
               "plant": 52.0, "offline_plant": 48.0},
              {"period": 230.0, "publish": 42.0, "wait_take": 18.0, "impacts": 8, "falls": 1,
               "plant": 56.0, "offline_plant": 60.0}]
    got = work_floor(stats, floors, worked)
    assert got["ros_work_floor_us"] == 215.0
    assert got["ros_work_floor_over_floor_runs"] == [200.0 / 110.0, 2.0]
    assert got["ros_tick_over_work_floor_runs"] == [1.1, 1.0]
    assert got["ros_work_floor_split_us"] == {"wait_take": 17.0, "publish": 41.0}
    assert got["ros_work_floor_steps"] == {"impacts": 17, "falls": 1}
    assert got["ros_work_floor_plant_us_runs"] == [52.0, 56.0]
    assert got["ros_offline_plant_us_runs"] == [48.0, 60.0]
    assert got["ros_tick_plant_over_offline_runs"] == [1.25, 1.1]


def test_the_bench_measures_each_round_without_the_recorder_too(monkeypatch):
    """``rounds(unrecorded=True)``: each round's recorded launch is followed by the same
    launch with --no-record (and only then); ``unrecorded_share`` sets each against its
    round's floor and the recorded tick."""
    from biped_bringup.tools import ros_bench
    launches = []

    def launch(_scenario, *extra):
        launches.append(extra)
        return {"ros_tick_us": 300.0 if "--no-record" in extra else 360.0}
    monkeypatch.setattr(ros_bench, "launch_stats", launch)
    monkeypatch.setattr(ros_bench, "placed_floors", lambda _prio, works: [{"us": 150.0}])
    stats, floors, worked, bare = ros_bench.rounds(2, unrecorded=True)
    assert launches == [("--rt-priority", "0"), ("--rt-priority", "0", "--no-record")] * 2
    assert worked == [] and len(stats) == len(bare) == 2
    got = ros_bench.unrecorded_share(stats, floors, bare)
    assert got == {"ros_tick_us_unrecorded_runs": [300.0, 300.0],
                   "ros_tick_over_floor_unrecorded_runs": [2.0, 2.0],
                   "ros_recorder_tick_us_runs": [60.0, 60.0]}
    launches.clear()
    assert ros_bench.rounds(1)[3] == [] and launches == [("--rt-priority", "0")]


@pytest.mark.wall_clock         # alone: real-time nodes would take the CPU of other tests' runs
def test_rt_priority_runs_the_loops_nodes_real_time_where_permitted(tmp_path):
    """With --rt-priority the simulator runs under SCHED_FIFO at that priority where a
    process here may have it, else at normal priority and the launcher says so."""
    from biped_bringup.tools.system import RT_PRIORITY
    out = tmp_path / "rt"
    proc = rosutil.launch(out, extra=("--rt-priority", str(RT_PRIORITY)))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    stats = json.loads((out / "sim_stats.json").read_text())
    if rosutil.realtime_permitted():
        assert stats["scheduling"] == f"SCHED_FIFO {RT_PRIORITY}"
        assert "not permitted" not in proc.stdout
    else:
        assert stats["scheduling"] == "SCHED_OTHER"
        assert "real-time scheduling is not permitted here" in proc.stdout


def test_mcap_log_is_a_ros2_bag(demo_runs):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    path = demo_runs[0] / "run.mcap"
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        summary = reader.get_summary()
        assert header.profile == "ros2"
        topics = [c.topic for c in summary.channels.values()]
        assert len(topics) == len(set(topics))                    # one channel per topic
        assert {"/biped/state", "/biped/torque_command", "/biped/impact", "/biped/step_command",
                "/biped/gait_status", "/biped/status", "/clock", "/joint_states"} <= set(topics)
        for ch in summary.channels.values():
            assert ch.message_encoding == "cdr"
            schema = summary.schemas[ch.schema_id]
            assert schema.encoding == "ros2msg"
            qos = yaml.safe_load(ch.metadata["offered_qos_profiles"])
            assert qos and {"reliability", "durability", "history", "depth"} <= set(qos[0])
        state_schema = next(summary.schemas[c.schema_id] for c in summary.channels.values()
                            if c.topic == "/biped/state")
        assert state_schema.name == "biped_interfaces/msg/HybridState"
        assert "MSG: std_msgs/Header" in state_schema.data.decode()
        assert "MSG: builtin_interfaces/Time" in state_schema.data.decode()
        decoded = list(reader.iter_decoded_messages(topics=["/biped/impact"]))
    assert [m.decoded_message.step_index for m in decoded] == list(range(21))
    # Log time is simulation time, and messages carry exactly their CDR payload.
    for _s, _c, msg, dec in decoded:
        stamp = dec.header.stamp.sec * 10 ** 9 + dec.header.stamp.nanosec
        assert msg.log_time == stamp
    run = json.loads((demo_runs[0] / "run.json").read_text())
    assert decoded[-1].decoded_message.step_index == run["steps"]


def test_log_decodes_to_what_was_published(tmp_path, library):
    """A live subscriber and the log see the same ImpactEvents."""
    from biped_interfaces.srv import ResetSimulation
    with rosutil.running_system(tmp_path, {"biped_sim_node": {"autostart": False,
                                                              "max_steps": 4}}) as (system, c):
        r = c.call("reset", ResetSimulation.Request(gait="gait1",
                                                    velocity_perturbation=[0.02] * 6), 30)
        assert r.success, r.message
        assert rosutil.spin_until(c, lambda: c.sim_status is not None and
                                  c.sim_status.status == RunStatus.STEP_LIMIT and
                                  len(c.impacts) >= 5, 60)
        live = [(m.step_index, list(m.pre_impact_state)) for m in c.impacts]
    logged = [(m.step_index, list(m.pre_impact_state)) for m in impacts(tmp_path)]
    assert logged == live and len(live) == 5


def test_bad_requests_are_rejected_and_change_nothing(tmp_path):
    from biped_interfaces.srv import ResetSimulation, SetGainPolicy, TransitionToGait
    with rosutil.running_system(tmp_path, {"biped_sim_node": {"autostart": False}},
                                record=False) as (system, c):
        assert c.call("reset", ResetSimulation.Request(gait="gait2"), 30).success
        assert rosutil.spin_until(c, lambda: c.gait_status is not None)
        r = c.call("transition_to_gait", TransitionToGait.Request(
            target_gait="gait9", use_transition_controller=True))
        assert not r.accepted and "unknown gait 'gait9'" in r.message
        assert c.gait_status.target_gait == "gait2"
        r = c.call("transition_to_gait", TransitionToGait.Request(
            target_gait="gait1", use_transition_controller=True))
        assert r.accepted and list(r.plan) == ["gait2", "gait1"] and len(r.xi) == 6
        r2 = c.call("transition_to_gait", TransitionToGait.Request(
            target_gait="gait2", use_transition_controller=True))
        assert not r2.accepted and "already under way" in r2.message
        r = c.call("set_gain_policy", SetGainPolicy.Request(policy="K7"))
        assert not r.accepted and "unknown gain policy" in r.message
        # Malformed reset states: rejected, and the walk goes on.
        step_before = c.impacts[-1].step_index
        for req in (ResetSimulation.Request(gait="gait2", state=[0.1] * 15),
                    ResetSimulation.Request(gait="gait2", state=[float("nan")] * 16),
                    ResetSimulation.Request(gait="gait2", velocity_perturbation=[0.1] * 5),
                    ResetSimulation.Request(gait="nope")):
            r = c.call("reset", req, 30)
            assert not r.success and r.message
        assert rosutil.spin_until(c, lambda: c.impacts[-1].step_index >= step_before + 2)
        assert all(m.step_index != 0 for m in c.impacts if m.step_index > step_before)
        assert c.sim_status.status == RunStatus.RUNNING


def test_multi_hop_transition_over_ros(tmp_path, params, library):
    """gait2 -> L12 is no neighbour pair: the manager plans gait2, L14, L13, L12, returns the
    plan, publishes what is left of it in GaitStatus, and walks it hop by hop."""
    from biped_interfaces.msg import GaitStatus
    from biped_interfaces.srv import ResetSimulation, TransitionToGait
    with rosutil.running_system(tmp_path, {"biped_sim_node": {"autostart": False}},
                                record=False) as (system, c):
        seen: list[tuple[str, tuple[str, ...]]] = []
        c.create_subscription(GaitStatus, "/biped/gait_status",
                              lambda m: seen.append((m.current_gait, tuple(m.plan))), 10)
        assert c.call("reset", ResetSimulation.Request(gait="gait2"), 30).success
        assert rosutil.spin_until(c, lambda: c.gait_status is not None)
        r = c.call("transition_to_gait", TransitionToGait.Request(
            target_gait="L12", use_transition_controller=True))
        assert r.accepted, r.message
        assert list(r.plan) == ["gait2", "L14", "L13", "L12"] and len(r.xi) == 3 * 6
        assert rosutil.spin_until(c, lambda: c.gait_status.current_gait == "L12" and
                                  c.gait_status.phase == 0 and c.gait_status.converged, 120)
        assert c.sim_status.status == RunStatus.RUNNING          # no fall, no violation
    gaits = [g for g, _ in seen]
    visited = [g for i, g in enumerate(gaits) if i == 0 or g != gaits[i - 1]]
    assert visited == ["gait2", "L14", "L13", "L12"]
    assert ("gait2", ("L14", "L13", "L12")) in seen and ("L13", ("L12",)) in seen


def test_killing_the_controller_gives_a_lockstep_timeout(tmp_path):
    from biped_interfaces.srv import ResetSimulation
    # The timeout leaves room for the manager and the controller to discover each other
    # (about 2 s at worst here), which the simulator cannot wait for.
    with rosutil.running_system(tmp_path, {"biped_sim_node": {"autostart": False,
                                                              "lockstep_timeout": 4.0}},
                                record=False) as (system, c):
        assert c.call("reset", ResetSimulation.Request(gait="gait1"), 30).success
        assert rosutil.spin_until(c, lambda: len(c.impacts) >= 2)
        system.procs["controller_node"].kill()
        assert rosutil.spin_until(c, lambda: c.sim_status.status == RunStatus.LOCKSTEP_TIMEOUT, 20)
        assert "no torque command" in c.sim_status.reason
        n = len(c.impacts)
        assert system.procs["biped_sim_node"].poll() is None     # it stops, it does not hang
        rosutil.spin_until(c, lambda: False, 1.0)
        assert len(c.impacts) == n


def test_replay_republishes_the_impact_events(demo_runs):
    import rclpy

    from biped_bringup import topics as T
    domain = rosutil.fresh_domain()
    got = []
    with rosutil.ros_context(domain):
        node = rclpy.create_node("replay_listener")
        node.create_subscription(T.IMPACT.msg_class, T.IMPACT.name, got.append, T.IMPACT.qos)
        proc = subprocess.Popen(["biped-ros", "replay", str(demo_runs[0] / "run.mcap"),
                                 "--rate", "0", "--wait", "10"], env=rosutil.env_for(domain),
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            rosutil.spin_until(node, lambda: len(got) >= 21, 60)
        finally:
            out, _ = proc.communicate(timeout=60)
        node.destroy_node()
    assert proc.returncode == 0, out
    ref = impacts(demo_runs[0])
    assert [list(m.pre_impact_state) for m in got] == [list(m.pre_impact_state) for m in ref]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_recorder_file_survives_sigterm_and_kill(tmp_path, sig):
    from biped_interfaces.srv import ResetSimulation
    with rosutil.running_system(tmp_path, {"biped_sim_node": {"autostart": False},
                                           "biped_recorder": {"chunk_kb": 16}}) as (system, c):
        assert c.call("reset", ResetSimulation.Request(gait="gait1"), 30).success
        # Five seen, so that impact 3 (a step earlier) has surely reached the recorder too:
        # the client's receipt of the latest one says nothing of the recorder's.
        assert rosutil.spin_until(c, lambda: len(c.impacts) >= 5, 60)
        rec = system.procs["biped_recorder"]
        rec.send_signal(sig)
        rec.wait(20)
        seen = {m.step_index for m in c.impacts}
    log = read_log(tmp_path / "run.mcap")
    steps = {m.msg.step_index for m in log.topic("/biped/impact")}
    if sig == signal.SIGTERM:
        assert log.complete                               # finished properly
        assert {0, 1, 2, 3} <= steps
    else:
        assert not log.complete                           # cut short, read up to the end
        assert len(log.topic("/biped/state")) > 100
    assert steps <= seen


def test_a_node_without_the_workspace_sourced_says_so():
    env = dict(os.environ)
    env["PYTHONPATH"] = ""
    proc = subprocess.run([rosutil.PY, "-m", "controller_node.node"], env=env,
                          capture_output=True, text=True, timeout=60,
                          cwd=str(rosutil.ROOT / "controller_node"))
    assert proc.returncode != 0
    assert "the workspace is not sourced" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_a_scenario_runs_against_nodes_started_elsewhere(tmp_path):
    """``biped-ros scenario`` (the compose file's scenario service): the demo's calls made to
    nodes it did not start, the simulator given the scenario's pause and length."""
    import rosutil
    sim = {"autostart": False, "max_steps": 20, "breakpoints": [5]}
    with rosutil.running_system(tmp_path / "sys", {"biped_sim_node": sim}) as (system, _c):
        proc = subprocess.run(["biped-ros", "scenario", str(rosutil.DEMO), "--out",
                               str(tmp_path / "sc")],
                              env=rosutil.env_for(system.domain_id), capture_output=True,
                              text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    run = json.loads((tmp_path / "sc" / "run.json").read_text())
    assert run["status"] == "STEP_LIMIT" and run["steps"] == 20 and run["physically_valid"]
    assert run["calls"][0]["response"]["accepted"]
    bad = subprocess.run(["biped-ros", "scenario", str(tmp_path / "none.yaml"), "--out",
                          str(tmp_path / "x")], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
