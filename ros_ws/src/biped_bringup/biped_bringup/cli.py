"""``biped-ros``: launch the system, call its services, watch it, replay a log.

    biped-ros launch [--scenario FILE] [--out DIR] [--domain-id N] [--report] [--foxglove PORT]
    biped-ros transition GAIT [--no-transition-controller] [--baseline direct|naive]
    biped-ros status
    biped-ros gaits
    biped-ros policy POLICY
    biped-ros replay LOG.mcap [--rate R]

The client commands talk to a running system on this shell's ROS_DOMAIN_ID (localhost).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from datetime import datetime
from pathlib import Path

from biped_core.processes import not_sourced, say


def _imports():
    try:
        import rclpy  # noqa: F401

        import biped_interfaces  # noqa: F401
    except ImportError as exc:
        not_sourced("biped-ros", exc, "Run `. tools/env.sh` from the repository (it is what "
                                      "`make demo` does).")


def _say(text: str, err: bool = False) -> None:
    """A line on stdout (or stderr), as every program of the project prints one."""
    say(text, err)


def _init_rclpy() -> None:
    """rclpy without its own signal handlers: SIGINT, SIGTERM and SIGHUP all raise
    KeyboardInterrupt here, so every stop takes the same clean path."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from biped_bringup.nodeutil import install_stop_handlers
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    install_stop_handlers()


def _client():
    from biped_bringup.launcher import Client
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    from biped_bringup.domains import check_domain
    check_domain(int(os.environ.get("ROS_DOMAIN_ID", "0") or 0))
    _init_rclpy()
    return Client()


def _requested_domain(args) -> int | None:
    """The domain asked for: --domain-id, else this shell's ROS_DOMAIN_ID, else None."""
    from biped_core.errors import InputError
    if args.domain_id is not None:
        return args.domain_id
    env = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if not env:
        return None
    try:
        return int(env)
    except ValueError:
        raise InputError(f"ROS_DOMAIN_ID={env!r} is not an integer") from None


def cmd_launch(args) -> int:
    """Exit status: 0 for a scenario that ended with STEP_LIMIT and broke no physical
    constraint, or a walk stopped by a signal that broke none; 1 for a run that went wrong
    (a fall, a fault, a timeout, another run's traffic, a broken constraint, a node that
    died); 2 for bad input; 130 for a scenario interrupted before its end."""
    import rclpy

    from biped_bringup import topics as T
    from biped_bringup.domains import check_domain, claim
    from biped_bringup.launcher import Client, System, run_scenario
    from biped_bringup.live import HOST as LIVE_HOST
    from biped_bringup.live import check_port
    from biped_bringup.scenario import Scenario, load_scenario
    from biped_core.errors import BipedError, InputError
    from biped_core.library import load_library
    from biped_core.params import load_params
    from biped_core.paths import output_dir
    scenario = load_scenario(args.scenario) if args.scenario else None
    files = {}
    if args.params:
        load_params(args.params)                        # bad input ends here, in one line
        files["params_file"] = str(Path(args.params).resolve())
    if args.library:
        library = load_library(args.library)
        files["library_file"] = str(Path(args.library).resolve())
        library.gait((scenario or Scenario()).gait)
    if args.foxglove is not None:
        if args.no_record:
            raise InputError("--foxglove serves what the recorder records: it cannot be used "
                             "with --no-record")
        check_port(args.foxglove)
    requested = _requested_domain(args)
    if requested is not None:
        check_domain(requested)                         # before any folder is made
    out_path = Path(args.out or Path("runs") / datetime.now().strftime("%Y%m%d-%H%M%S"))
    existed = out_path.exists()
    out = output_dir(out_path, "run folder")
    try:
        lock = claim(requested)
    except BipedError:
        if not existed and not any(out.iterdir()):     # a refused run leaves nothing behind
            out.rmdir()
        raise
    domain = lock.domain
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    sc = scenario or Scenario()
    overrides = {
        T.SIM_NODE: {"autostart": False, "gait": sc.gait, "realtime": sc.realtime,
                     "max_steps": sc.steps if scenario else 0,
                     "breakpoints": sc.breakpoints or [0],
                     "stats_file": str((out / "sim_stats.json").resolve()), **files},
        T.MANAGER_NODE: {"gain_policy": sc.policy, **files},
        T.CONTROLLER_NODE: {k: v for k, v in files.items() if k == "params_file"},
        T.RECORDER_NODE: {"foxglove_port": args.foxglove or 0},
    }
    _say(f"biped-ros: ROS_DOMAIN_ID={domain}, localhost discovery; output in {out}/")
    if args.foxglove is not None:
        _say(f"biped-ros: live view for Foxglove's app: Open connection → Foxglove WebSocket "
             f"→ ws://{LIVE_HOST}:{args.foxglove}")
    if args.domain_id is None and not os.environ.get("BIPED_QUIET_DOMAIN"):
        _say(f"biped-ros: to talk to this run from another shell: export ROS_DOMAIN_ID={domain}")
    system = System(out, domain, overrides, record=not args.no_record)
    _init_rclpy()
    client = Client("biped_launcher")
    result, failure, interrupted = None, None, False
    try:
        system.start()
        client.wait_ready(system)
        _say("biped-ros: all nodes ready")
        if scenario is None:
            failure = walk_until_stopped(client, system, sc.gait)
        else:
            if args.scenario:
                (out / "scenario.yaml").write_text(Path(args.scenario).read_text())
            result = run_scenario(client, system, scenario, say=_say)
            _say(f"biped-ros: {result['status']} after {result['steps']} steps "
                 f"({result['sim_seconds']:.2f} s simulated in {result['wall_seconds']:.2f} s)"
                 + (f": {result['reason']}" if result["reason"] else ""))
    except KeyboardInterrupt:
        interrupted = True
        _say("biped-ros: stopping the nodes")
    except BipedError as exc:
        failure = str(exc)
    finally:
        client.destroy_node()
        rclpy.try_shutdown()
        unclean = system.stop()
        lock.release()
    for name, code in unclean.items():
        if failure is None or name not in failure:
            failure = failure or system.death(name, code)
            if name not in failure:
                _say(f"biped-ros: {system.death(name, code, ' at the stop')}", err=True)
    if system.record and not system.log_path.is_file():
        if interrupted and failure is None:      # stopped while the recorder was starting
            _say(f"biped-ros: interrupted before the recorder had written "
                 f"{system.log_path}", err=True)
            return 130
        failure = failure or f"the recorder wrote no log {system.log_path}"
    if args.report and system.record and system.log_path.is_file():
        failure = report(system.log_path, out, failure, args.params)
    elif system.record and system.log_path.is_file() and failure is None:
        failure = log_damage(system.log_path)
    if failure is not None:
        _say(f"biped-ros: the run failed: {failure}", err=True)
        return 1
    if result is not None:
        if result["status"] != "STEP_LIMIT":
            _say(f"biped-ros: the run failed: {result['status']}: {result['reason']}", err=True)
            return 1
        if not result["physically_valid"]:
            _say(f"biped-ros: the run broke a physical limit ({len(result['violations'])} "
                 f"violation(s)), first: {result['violations'][0]}", err=True)
            return 1
    if interrupted and scenario is not None:
        _say("biped-ros: interrupted before the scenario ended", err=True)
        return 130
    broken = [m.reason for m in client.violations]
    if broken:
        _say(f"biped-ros: the walk broke a physical limit ({len(broken)} violation(s)), "
             f"first: {broken[0]}", err=True)
        return 1
    return 0


def walk_until_stopped(client, system, gait: str) -> str | None:
    """Walk ``gait`` until a signal (KeyboardInterrupt); returns why the run failed if it
    did first: a node that died, or a run that ended by itself (a fall, a fault, a lockstep
    timeout, another run's traffic). Each broken physical constraint is printed."""

    from biped_bringup.launcher import STATUS_NAMES
    from biped_interfaces.srv import ResetSimulation
    r = client.call("reset", ResetSimulation.Request(gait=gait), timeout=30.0)
    if not r.success:
        return f"reset refused: {r.message}"
    _say(f"biped-ros: walking {gait} ({r.message}); Ctrl-C to stop")
    seen = 0
    while True:
        client.spin(0.2)
        for m in list(client.violations)[seen:]:
            if m.run_id == r.run_id:
                _say(f"biped-ros: {m.reason}", err=True)
        seen = len(client.violations)
        dead = system.dead()
        if dead:
            name, code = next(iter(dead.items()))
            return system.death(name, code, " during the run")
        st = client.run_status(r.run_id)
        if st is not None and st.ended:
            return f"{STATUS_NAMES.get(st.status, st.status)}: {st.reason}"


def log_damage(log_path: Path) -> str | None:
    """Why the run's log is not complete (cut short, damaged, or missing messages the run
    sent), or None."""
    from biped_core.errors import BipedError
    from biped_core.mcaplog import read_log
    try:
        log = read_log(log_path, decode=False, topics=())    # read through, nothing kept
    except BipedError as exc:
        return str(exc)
    return None if log.complete else f"the log {log_path} is damaged: {log.damage}"


def report(log_path: Path, out: Path, failure: str | None,
           params: str | None = None) -> str | None:
    """Build the run's report from its log; a damaged log is a failure of its own."""
    from biped_core.errors import BipedError
    from biped_core.params import load_params
    from biped_core.report import build_report, format_table
    try:
        summary = build_report(log_path, out / "report", load_params(params))
    except BipedError as exc:
        return failure or f"no report: {exc}"
    _say(format_table(summary["steps_table"]))
    _say(f"biped-ros: log {log_path}, report {out / 'report'}/")
    if not summary["complete"] and failure is None:
        return f"the log {log_path} is damaged: {summary['damage']}"
    return failure


def cmd_transition(args) -> int:
    from biped_interfaces.srv import TransitionToGait
    c = _client()
    r = c.call("transition_to_gait", TransitionToGait.Request(
        target_gait=args.gait, use_transition_controller=not args.no_transition_controller,
        baseline=args.baseline))
    print(json.dumps({"accepted": r.accepted, "message": r.message, "first_step": r.first_step,
                      "plan": list(r.plan), "xi": list(r.xi)}, indent=2))
    return 0 if r.accepted else 1


def cmd_policy(args) -> int:
    from biped_interfaces.srv import SetGainPolicy
    r = _client().call("set_gain_policy", SetGainPolicy.Request(policy=args.policy))
    print(json.dumps({"accepted": r.accepted, "message": r.message}))
    return 0 if r.accepted else 1


def cmd_gaits(args) -> int:
    from biped_interfaces.srv import ListGaits
    r = _client().call("list_gaits", ListGaits.Request())
    print(json.dumps({"current_gait": r.current_gait, "gaits": [
        {"name": n, "source": s, "step_length": L, "speed": v, "step_duration": T}
        for n, s, L, v, T in zip(r.names, r.sources, r.step_lengths, r.speeds, r.step_durations)],
        "transitions": list(r.transitions)}, indent=2))
    return 0


def cmd_status(args) -> int:

    from biped_bringup.launcher import STATUS_NAMES
    from biped_bringup.topics import PHASE_TO_MSG
    c = _client()
    # The latched topics deliver their history first, oldest first: listen until it has all
    # arrived (nothing new for QUIET s), then report the latest message of each.
    quiet = 0.3
    deadline = time.monotonic() + args.timeout
    last, n = time.monotonic(), -1
    while time.monotonic() < deadline:
        c.spin(0.05)
        count = c.received
        if count != n:
            n, last = count, time.monotonic()
        elif c.gait_status is not None and c.sim_status is not None and \
                time.monotonic() - last > quiet:
            break
    phases = {v: k for k, v in PHASE_TO_MSG.items()}
    out = {}
    if c.gait_status is not None:
        g = c.gait_status
        out["gait_status"] = {"step_index": g.step_index, "current_gait": g.current_gait,
                              "target_gait": g.target_gait, "phase": phases.get(g.phase),
                              "plan": list(g.plan), "gain_policy": g.gain_policy,
                              "gain_index": g.gain_index, "error_norm": g.error_norm,
                              "converged": g.converged}
    if c.sim_status is not None:
        s = c.sim_status
        out["sim_status"] = {"status": STATUS_NAMES.get(s.status), "reason": s.reason,
                             "run_id": s.run_id, "step_index": s.step_index,
                             "time": s.header.stamp.sec + 1e-9 * s.header.stamp.nanosec}
    if not out:
        print(f"biped-ros: no status within {args.timeout:g} s on ROS_DOMAIN_ID="
              f"{os.environ.get('ROS_DOMAIN_ID', '0')}", file=sys.stderr)
        return 1
    print(json.dumps(out, indent=2))
    return 0


def cmd_replay(args) -> int:
    import math

    from biped_bringup.replay import Replayer
    from biped_core.errors import BipedError, InputError
    if not (math.isfinite(args.rate) and args.rate >= 0):
        raise InputError(f"--rate must be a finite number >= 0 (0: as fast as possible), "
                         f"got {args.rate}")
    _init_rclpy()
    node = Replayer(args.log)
    if args.wait:
        node.wait_for_subscribers(list(node.publishers_), args.wait)
    n = node.run(args.rate)
    time.sleep(0.5)              # let reliable deliveries finish before the process exits
    _say(f"replayed {n} messages from {args.log}")
    if not node.log.complete:
        raise BipedError(f"the log {args.log} is damaged: {node.log.damage}; replayed the "
                         f"{n} messages before it")
    return 0


def ros_bench(scenario: Path | None = None, runs: int = 3) -> dict:
    """ros_lockstep_rtf and ros_tick_us: the demo scenario at the control rate, measured by
    the simulator's own wall clock (the launcher's start-up excluded). The median of
    ``runs`` runs (this machine is shared, single runs scatter by about 10 %), each listed."""
    import statistics
    import subprocess
    import tempfile

    from biped_bringup.launcher import ros_env
    scenario = scenario or Path(__file__).resolve().parents[1] / "config" / "demo_scenario.yaml"
    if not scenario.is_file():
        from ament_index_python.packages import get_package_share_directory
        scenario = Path(get_package_share_directory("biped_bringup")) / "config" / \
            "demo_scenario.yaml"
    domain = 200 + os.getpid() % 30
    all_stats = []
    for _ in range(runs):
        with tempfile.TemporaryDirectory() as tmp:
            proc = subprocess.run([sys.executable, "-m", "biped_bringup.cli", "launch",
                                   "--scenario", str(scenario), "--out", tmp, "--domain-id",
                                   str(domain)], env=ros_env(domain), capture_output=True,
                                  text=True, timeout=600)
            if proc.returncode != 0:
                raise RuntimeError(f"the benchmark run failed: {proc.stdout[-500:]}"
                                   f"{proc.stderr[-500:]}")
            all_stats.append(json.loads((Path(tmp) / "sim_stats.json").read_text()))

    def median(key: str) -> float:
        return statistics.median(st[key] for st in all_stats)
    floor = roundtrip_floor(domain)
    return {"ros_lockstep_rtf": median("real_time_factor"), "ros_tick_us": median("ros_tick_us"),
            "ros_roundtrip_floor_us": floor,
            "ros_tick_over_floor": median("ros_tick_us") / floor,
            "ros_lockstep_rtf_runs": [st["real_time_factor"] for st in all_stats],
            "ros_tick_round_trip_us": median("tick_round_trip_us_median"),
            "ros_markers_publish_us": median("markers_publish_us_median"),
            "ros_markers_us_per_tick": median("markers_publish_us_median")
            / all_stats[0]["markers_every_ticks"],
            "ros_tick_sim_work_us": median("tick_work_us_median"),
            "ros_ticks": all_stats[0]["ticks"]}


def roundtrip_floor(domain: int, exchanges: int = 3000, runs: int = 3) -> float:
    """ros_roundtrip_floor_us: the median round trip of a bare rclpy ping-pong between two
    processes with the lockstep QoS (``pingpong``), the median of ``runs`` runs [us]."""
    import statistics
    import subprocess

    from biped_bringup.launcher import ros_env
    env = ros_env(domain)
    echo = subprocess.Popen([sys.executable, "-m", "biped_bringup.pingpong", "echo"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        out = [float(subprocess.run([sys.executable, "-m", "biped_bringup.pingpong", "ping",
                                     str(exchanges)], env=env, capture_output=True,
                                    text=True, timeout=300, check=True).stdout)
               for _ in range(runs)]
    finally:
        echo.terminate()
        echo.wait(10)
    return statistics.median(out)


def cmd_bench(args) -> int:
    from biped_core import bench
    from biped_core.library import load_library
    from biped_core.params import load_params
    from biped_core.serialize import plain as jsonable
    extra = {"ros": ros_bench}
    result = bench.run(load_params(args.params), load_library(args.library), args.only, extra)
    print(json.dumps(jsonable(result), indent=2))
    bench.check(result)
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="biped-ros", description="Run and talk to the biped "
                                 "system without the ROS command line.")
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("launch", help="start the nodes and the recorder (and run a scenario)")
    p.add_argument("--scenario", help="scenario YAML (default: walk until Ctrl-C)")
    p.add_argument("--out", help="output folder (default runs/<timestamp>)")
    p.add_argument("--domain-id", type=int, help="ROS domain (default: this shell's "
                   "ROS_DOMAIN_ID, or else a free one, printed)")
    p.add_argument("--report", action="store_true", help="build the report from the log")
    p.add_argument("--no-record", action="store_true")
    p.add_argument("--library", help="gait library of the simulator and the gait manager "
                                     "(default: the shipped one)")
    p.add_argument("--params", help="robot parameter file of every node (default: the "
                                    "shipped robot.yaml)")
    p.add_argument("--foxglove", type=int, metavar="PORT", help="also serve the live topics "
                   "to Foxglove's app on this port of 127.0.0.1 (a Foxglove WebSocket server)")
    p.set_defaults(func=cmd_launch)
    p = sub.add_parser("transition", help="request a transition to GAIT")
    p.add_argument("gait")
    p.add_argument("--no-transition-controller", action="store_true")
    p.add_argument("--baseline", choices=("direct", "naive"), default="direct")
    p.set_defaults(func=cmd_transition)
    p = sub.add_parser("status", help="the latest GaitStatus and SimStatus")
    p.add_argument("--timeout", type=float, default=5.0)
    p.set_defaults(func=cmd_status)
    p = sub.add_parser("gaits", help="the gaits the manager holds")
    p.set_defaults(func=cmd_gaits)
    p = sub.add_parser("policy", help="set the gain policy (adaptive, K1..K4, none)")
    p.add_argument("policy")
    p.set_defaults(func=cmd_policy)
    p = sub.add_parser("replay", help="republish a log's messages")
    p.add_argument("log")
    p.add_argument("--rate", type=float, default=1.0, help="0: as fast as possible")
    p.add_argument("--wait", type=float, default=0.0,
                   help="wait up to this long [s] for subscribers first")
    p.set_defaults(func=cmd_replay)
    p = sub.add_parser("bench", help="all benchmarks (core and ROS lockstep) as one JSON object")
    p.add_argument("--params")
    p.add_argument("--library")
    p.add_argument("--only", nargs="+")
    p.set_defaults(func=cmd_bench)
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from biped_core.errors import BipedError, ComputationError
    try:
        _imports()
        return args.func(args)
    except ComputationError as exc:     # a computation that did not reach its goal
        _say(f"biped-ros: failed: {exc}", err=True)
        return 1
    except BipedError as exc:
        _say(f"biped-ros: error: {exc}", err=True)
        return 2
    except KeyboardInterrupt:
        _say("biped-ros: interrupted", err=True)
        return 130
    except Exception as exc:            # noqa: BLE001 - one line; BIPED_DEBUG=1 for more
        if os.environ.get("BIPED_DEBUG"):
            raise
        _say(f"biped-ros: internal error: {type(exc).__name__}: {exc} (BIPED_DEBUG=1 shows "
             f"the traceback)", err=True)
        return 1


if __name__ == "__main__":
    sys.exit(main())
