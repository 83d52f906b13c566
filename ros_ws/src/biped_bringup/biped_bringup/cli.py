"""``biped-ros``: launch the system, call its services, watch it, replay a log.

    biped-ros launch [--scenario FILE] [--out DIR] [--domain-id N] [--report]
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

NOT_SOURCED = ("biped-ros: cannot import {name!r}: the workspace is not sourced. Run "
               "`. tools/env.sh` from the repository (it is what `make demo` does).")


def _imports():
    try:
        import rclpy  # noqa: F401

        import biped_interfaces  # noqa: F401
    except ImportError as exc:
        sys.exit(NOT_SOURCED.format(name=exc.name))


def _client():
    import rclpy

    from biped_bringup.launcher import Client
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    rclpy.init()
    return Client()


def cmd_launch(args) -> int:
    import rclpy

    from biped_bringup import topics as T
    from biped_bringup.launcher import Client, System, run_scenario
    from biped_bringup.scenario import Scenario, load_scenario

    scenario = load_scenario(args.scenario) if args.scenario else None
    out = Path(args.out or Path("runs") / datetime.now().strftime("%Y%m%d-%H%M%S"))
    domain = args.domain_id if args.domain_id is not None else \
        int(os.environ.get("ROS_DOMAIN_ID", "0"))
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    sc = scenario or Scenario()
    overrides = {
        T.SIM_NODE: {"autostart": False, "gait": sc.gait, "realtime": sc.realtime,
                     "max_steps": sc.steps if scenario else 0,
                     "breakpoints": sc.breakpoints or [0],
                     "stats_file": str((out / "sim_stats.json").resolve())},
        T.MANAGER_NODE: {"gain_policy": sc.policy},
    }
    print(f"biped-ros: ROS_DOMAIN_ID={domain}, localhost discovery; output in {out}/")
    system = System(out, domain, overrides, record=not args.no_record)
    rclpy.init()
    client = Client("biped_launcher")
    result = None
    try:
        system.start()
        client.wait_ready(system)
        print("biped-ros: all nodes ready")
        if scenario is None:
            from biped_interfaces.srv import ResetSimulation
            r = client.call("reset", ResetSimulation.Request(gait=sc.gait), timeout=30.0)
            print(f"biped-ros: walking {sc.gait} ({r.message}); Ctrl-C to stop")
            while not system.dead():
                rclpy.spin_once(client, timeout_sec=0.2)
        else:
            if args.scenario:
                (out / "scenario.yaml").write_text(Path(args.scenario).read_text())
            result = run_scenario(client, system, scenario)
            print(f"biped-ros: {result['status']} after {result['steps']} steps "
                  f"({result['sim_seconds']:.2f} s simulated in {result['wall_seconds']:.2f} s)"
                  + (f": {result['reason']}" if result["reason"] else ""))
    except KeyboardInterrupt:
        print("biped-ros: interrupted; stopping the nodes")
    finally:
        client.destroy_node()
        rclpy.try_shutdown()
        system.stop()
    if args.report and system.record:
        from biped_core.params import load_params
        from biped_core.report import build_report, format_table
        summary = build_report(system.log_path, out / "report", load_params())
        print(format_table(summary["steps_table"]))
        print(f"biped-ros: log {system.log_path}, report {out / 'report'}/")
    if result is not None:
        if result["status"] != "STEP_LIMIT":
            print(f"biped-ros: the run failed: {result['status']}: {result['reason']}",
                  file=sys.stderr)
            return 1
        if not result["physically_valid"]:
            print(f"biped-ros: the run broke a physical limit ({len(result['violations'])} "
                  f"violation(s)), first: {result['violations'][0]}", file=sys.stderr)
            return 1
    return 0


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
    import rclpy

    from biped_bringup.launcher import STATUS_NAMES
    from biped_bringup.topics import PHASE_TO_MSG
    c = _client()
    deadline = time.monotonic() + args.timeout
    while time.monotonic() < deadline and (c.gait_status is None or c.sim_status is None):
        rclpy.spin_once(c, timeout_sec=0.1)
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
                             "step_index": s.step_index,
                             "time": s.header.stamp.sec + 1e-9 * s.header.stamp.nanosec}
    if not out:
        print(f"biped-ros: no status within {args.timeout:g} s on ROS_DOMAIN_ID="
              f"{os.environ.get('ROS_DOMAIN_ID', '0')}", file=sys.stderr)
        return 1
    print(json.dumps(out, indent=2))
    return 0


def cmd_replay(args) -> int:
    import rclpy

    from biped_bringup.replay import Replayer
    rclpy.init()
    node = Replayer(args.log)
    if args.wait:
        node.wait_for_subscribers(list(node.publishers_), args.wait)
    n = node.run(args.rate)
    time.sleep(0.5)              # let reliable deliveries finish before the process exits
    print(f"replayed {n} messages from {args.log}")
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
    return {"ros_lockstep_rtf": median("real_time_factor"), "ros_tick_us": median("ros_tick_us"),
            "ros_lockstep_rtf_runs": [st["real_time_factor"] for st in all_stats],
            "ros_tick_round_trip_us": median("tick_round_trip_us_median"),
            "ros_tick_sim_work_us": median("tick_work_us_median"),
            "ros_ticks": all_stats[0]["ticks"]}


def cmd_bench(args) -> int:
    from biped_core import bench
    from biped_core.analysis import jsonable
    from biped_core.library import load_library
    from biped_core.params import load_params
    extra = {"ros": ros_bench}
    result = bench.run(load_params(args.params), load_library(args.library), args.only, extra)
    print(json.dumps(jsonable(result), indent=2))
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="biped-ros", description="Run and talk to the biped "
                                 "system without the ROS command line.")
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("launch", help="start the nodes and the recorder (and run a scenario)")
    p.add_argument("--scenario", help="scenario YAML (default: walk until Ctrl-C)")
    p.add_argument("--out", help="output folder (default runs/<timestamp>)")
    p.add_argument("--domain-id", type=int)
    p.add_argument("--report", action="store_true", help="build the report from the log")
    p.add_argument("--no-record", action="store_true")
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
    _imports()
    from biped_core.errors import BipedError
    try:
        return args.func(args)
    except BipedError as exc:
        print(f"biped-ros: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
