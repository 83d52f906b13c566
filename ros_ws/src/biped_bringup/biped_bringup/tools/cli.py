"""``biped-ros``: launch the system, call its services, watch it, replay a log, benchmark it.

    biped-ros launch [--scenario FILE] [--out DIR] [--domain-id N] [--report] [--foxglove PORT]
                     [--engine E] [--plant-params FILE] [--free-running] ...
    biped-ros scenario FILE --out DIR        (against nodes started elsewhere: compose)
    biped-ros transition GAIT [--no-transition-controller] [--baseline direct|naive]
    biped-ros status | gaits | policy POLICY
    biped-ros replay LOG.mcap [--rate R]
    biped-ros bench [--only GROUP ...]

The client commands talk to a running system on this shell's ROS_DOMAIN_ID (localhost).
Exit status: 0 done; 1 a run that went wrong or a request refused; 2 bad input; 130
interrupted; a reader that closes the pipe ends the command quietly (0).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

from biped_core.commands import exit_status, parse_args
from biped_core.processes import not_sourced, say


def _imports():
    try:
        import rclpy  # noqa: F401

        import biped_interfaces  # noqa: F401
    except ImportError as exc:
        not_sourced("biped-ros", exc, "Run `. tools/env.sh` from the repository (it is what "
                                      "`make demo` does).")


def _client():
    from biped_bringup.nodeutil import init_rclpy
    from biped_bringup.tools.client import Client
    from biped_bringup.tools.domains import check_domain
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    check_domain(int(os.environ.get("ROS_DOMAIN_ID", "0") or 0))
    init_rclpy()
    return Client()


def _print(data: dict) -> None:
    print(json.dumps(data, indent=2))


def cmd_launch(args) -> int:
    from biped_bringup.tools.launch import run
    return run(args)


def cmd_scenario(args) -> int:
    from biped_bringup.tools.launch import attach
    return attach(args)


def cmd_transition(args) -> int:
    from biped_interfaces.srv import TransitionToGait
    r = _client().call("transition_to_gait", TransitionToGait.Request(
        target_gait=args.gait, use_transition_controller=not args.no_transition_controller,
        baseline=args.baseline))
    _print({"accepted": r.accepted, "message": r.message, "first_step": r.first_step,
            "plan": list(r.plan), "xi": list(r.xi)})
    return 0 if r.accepted else 1


def cmd_policy(args) -> int:
    from biped_interfaces.srv import SetGainPolicy
    r = _client().call("set_gain_policy", SetGainPolicy.Request(policy=args.policy))
    _print({"accepted": r.accepted, "message": r.message})
    return 0 if r.accepted else 1


def cmd_gaits(args) -> int:
    from biped_interfaces.srv import ListGaits
    r = _client().call("list_gaits", ListGaits.Request())
    gaits = sorted(({"name": n, "source": s, "step_length": L, "speed": v, "step_duration": T}
                    for n, s, L, v, T in zip(r.names, r.sources, r.step_lengths, r.speeds,
                                             r.step_durations)),
                   key=lambda g: (g["step_length"], g["name"]))
    _print({"current_gait": r.current_gait, "gaits": gaits, "transitions": list(r.transitions)})
    return 0


def cmd_status(args) -> int:
    from biped_bringup import topics as T
    from biped_bringup.tools.system import STATUS_NAMES
    c = _client()
    # The latched topics deliver their history first, oldest first: listen until it has all
    # arrived (nothing new for QUIET s), then report the latest message of each.
    quiet, deadline = 0.3, time.monotonic() + args.timeout
    last, n = time.monotonic(), -1
    while time.monotonic() < deadline:
        c.spin(0.05)
        if c.received != n:
            n, last = c.received, time.monotonic()
        elif c.gait_status is not None and c.sim_status is not None and \
                time.monotonic() - last > quiet:
            break
    out = {}
    if c.gait_status is not None:
        out["gait_status"] = T.gait_status_dict(c.gait_status)
    if c.sim_status is not None:
        out["sim_status"] = T.sim_status_dict(c.sim_status, STATUS_NAMES)
    if not out:
        say(f"biped-ros: no status within {args.timeout:g} s on ROS_DOMAIN_ID="
            f"{os.environ.get('ROS_DOMAIN_ID', '0')}")
        return 1
    _print(out)
    return 0


def cmd_replay(args) -> int:
    import math

    from biped_bringup.log.replay import Replayer
    from biped_bringup.nodeutil import init_rclpy
    from biped_core.errors import BipedError, InputError
    if not (math.isfinite(args.rate) and args.rate >= 0):
        raise InputError(f"--rate must be a finite number >= 0 (0: as fast as possible), "
                         f"got {args.rate}")
    init_rclpy()
    node = Replayer(args.log)
    if args.wait:
        node.wait_for_subscribers(list(node.publishers_), args.wait)
    n = node.run(args.rate)
    time.sleep(0.5)              # let reliable deliveries finish before the process exits
    say(f"replayed {n} messages from {args.log}", err=False)
    if not node.complete:
        raise BipedError(f"the log {args.log} is damaged: {node.damage}; replayed the "
                         f"{n} messages before it")
    return 0


def cmd_bench(args) -> int:
    from biped_bringup.tools.ros_bench import ros_bench
    from biped_core import bench
    from biped_core.library import load_library
    from biped_core.params import load_params
    from biped_core.serialize import plain
    result = bench.run(load_params(args.params), load_library(args.library), args.only,
                       {"ros": ros_bench})
    _print(plain(result))
    bench.check(result)
    return 0


MAX_LATENCY_US = 2_000_000_000     # Linux's PM QoS: its default, "no constraint"


def _rt_priority(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = -1
    if not 0 <= n <= 99:
        raise argparse.ArgumentTypeError(f"expected a priority in 0..99, got {text!r}")
    return n


def _microseconds(text: str) -> int:
    if not (text.isascii() and text.isdigit() and int(text) <= MAX_LATENCY_US):
        raise argparse.ArgumentTypeError(f"expected a whole number of microseconds in "
                                         f"0..{MAX_LATENCY_US}, got {text!r}")
    return int(text)


def _loop_cpu(text: str):
    if text in ("auto", "none"):
        return text
    if not text.isdigit():
        raise argparse.ArgumentTypeError(f"expected auto, none or a CPU's number, got {text!r}")
    return int(text)


def _launch_options(p: argparse.ArgumentParser) -> None:
    from biped_bringup.tools.system import LOOP_LAYOUT, LOOP_LAYOUTS, RT_PRIORITY
    from biped_core.modes import Engine
    from biped_core.plants import GAINS
    p.add_argument("--scenario", help="scenario YAML (default: walk until Ctrl-C)")
    p.add_argument("--out", help="output folder (default runs/<timestamp>)")
    p.add_argument("--domain-id", type=int, help="ROS domain (default: this shell's "
                   "ROS_DOMAIN_ID, or else a free one, printed)")
    p.add_argument("--report", action="store_true", help="build the report from the log")
    p.add_argument("--no-record", action="store_true", help="start no recorder: no log")
    p.add_argument("--library", help="gait library of the simulator and the gait manager "
                                     "(default: the shipped one)")
    p.add_argument("--params", help="robot parameter file of every node (default: the "
                                    "shipped robot.yaml)")
    p.add_argument("--rt-priority", type=_rt_priority, default=None, metavar="N",
                   help=f"run the simulator, the controller and the gait manager under the "
                        f"real-time scheduler, SCHED_FIFO priority N (1-99), where the "
                        f"system permits it; 0: normal scheduling (default: 0 in lockstep, "
                        f"{RT_PRIORITY} free-running)")
    p.add_argument("--loop-cpu", type=_loop_cpu, default="auto", metavar="CPU",
                   help="the CPU of the 1 kHz loop, the other nodes on the rest: auto "
                        "(default: in lockstep, on two CPUs or more, the fastest one no "
                        "other run's loop holds), none, or a CPU's number")
    p.add_argument("--loop-layout", choices=list(LOOP_LAYOUTS), default=LOOP_LAYOUT,
                   help="apart (default): the simulator alone on the loop's CPU, the "
                        "controller with the other nodes; together: the simulator and the "
                        "controller on it")
    p.add_argument("--cpu-latency", type=_microseconds, metavar="US",
                   help="while the run goes, keep every idle CPU able to wake within US "
                        "microseconds (Linux's /dev/cpu_dma_latency, as real-time loops "
                        "do; needs root); 0: idle CPUs poll instead of halting, which costs "
                        "each its whole time (default: the system's idle states)")
    p.add_argument("--foxglove", type=int, metavar="PORT", help="also serve the live topics "
                   "to Foxglove's app on this port of 127.0.0.1 (a Foxglove WebSocket server)")
    g = p.add_argument_group("the plant (the controller and the gait manager never read it)")
    g.add_argument("--engine", choices=[e.value for e in Engine], default=Engine.RIGID,
                   help="what integrates the plant: rigid (default), mujoco, mujoco-pinned")
    g.add_argument("--plant-params", metavar="FILE", help="the plant's own robot: a robot.yaml "
                   "overlay (any of g, L1, L2, W, L3, m1, m2, m3 and limits: mu)")
    g.add_argument("--model-error", nargs="+", default=[], metavar="NAME=REL",
                   help="scale plant parameters by 1 + REL, e.g. m3=+0.10")
    g.add_argument("--delay-ticks", type=int, default=0, metavar="N",
                   help="the plant applies the torque command of N ticks ago")
    g.add_argument("--saturate", action="store_true", help="clip each torque to the limit")
    g.add_argument("--noise", nargs=2, type=float, default=(0.0, 0.0), metavar=("ANGLE", "RATE"),
                   help="sigma of the measurement noise the controller and the gait manager "
                        "see [rad, rad/s]")
    g.add_argument("--noise-seed", type=int, default=0, help="seed of the measurement noise")
    g.add_argument("--gains", choices=GAINS, default="own", help="an engine's own gains from "
                   "the library (own, default, where it holds them) or the design model's")
    g.add_argument("--free-running", action="store_true", help="the simulator runs on the "
                   "wall clock and holds the latest torque (deadline misses counted)")
    g.add_argument("--controller-delay", type=float, default=0.0, metavar="S",
                   help="the controller holds every answer back S seconds")
    g.add_argument("--controller-jitter", type=float, default=0.0, metavar="S",
                   help="and up to S seconds more, uniform and seeded")
    g.add_argument("--compensate-delay", type=int, default=0, metavar="N",
                   help="the controller predicts the state each command acts on, N ticks "
                        "ahead on its design model, across the impact (delay compensation; "
                        "0: none)")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="biped-ros", description="Run and talk to the biped "
                                 "system without the ROS command line.")
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("launch", help="start the nodes and the recorder (and run a scenario)")
    _launch_options(p)
    p.set_defaults(func=cmd_launch)
    p = sub.add_parser("scenario", help="run a scenario against nodes started elsewhere "
                       "(the compose file), on this shell's ROS_DOMAIN_ID")
    p.add_argument("scenario", help="scenario YAML")
    p.add_argument("--out", required=True, help="folder for run.json")
    p.add_argument("--library", help="gait library the scenario is checked against")
    p.add_argument("--no-record", action="store_true", help="no recorder runs: do not wait "
                   "for one")
    p.add_argument("--timeout", type=float, default=120.0, help="wait this long at most for "
                   "the nodes [s]")
    p.set_defaults(func=cmd_scenario)
    p = sub.add_parser("transition", help="request a transition to GAIT")
    p.add_argument("gait", help="the gait to walk to (through the library's transitions)")
    p.add_argument("--no-transition-controller", action="store_true",
                   help="switch without the transition controller (a baseline)")
    p.add_argument("--baseline", choices=("direct", "naive"), default="direct",
                   help="the baseline without the transition controller")
    p.set_defaults(func=cmd_transition)
    p = sub.add_parser("status", help="the latest GaitStatus and SimStatus")
    p.add_argument("--timeout", type=float, default=5.0, help="wait this long at most [s]")
    p.set_defaults(func=cmd_status)
    p = sub.add_parser("gaits", help="the gaits the manager holds, by step length")
    p.set_defaults(func=cmd_gaits)
    p = sub.add_parser("policy", help="set the gain policy (adaptive, K1..K4, none)")
    p.add_argument("policy", help="adaptive, K1..K4 or none")
    p.set_defaults(func=cmd_policy)
    p = sub.add_parser("replay", help="republish a log's messages")
    p.add_argument("log", help="a run's run.mcap")
    p.add_argument("--rate", type=float, default=1.0, help="0: as fast as possible")
    p.add_argument("--wait", type=float, default=0.0,
                   help="wait up to this long [s] for subscribers first")
    p.set_defaults(func=cmd_replay)
    from biped_core.bench import GROUPS
    p = sub.add_parser("bench", help="all benchmarks (core and ROS) as one JSON object")
    p.add_argument("--params", help="robot parameter file")
    p.add_argument("--library", help="gait library file")
    p.add_argument("--only", nargs="+", metavar="GROUP",
                   help=f"benchmark groups to run, of: {', '.join(GROUPS)}, ros")
    p.add_argument("--json", action="store_true", help="(the output is always JSON)")
    p.set_defaults(func=cmd_bench)
    return ap


def main(argv=None) -> int:
    def work():                 # the parser too: building it imports (a stop may come then)
        args = parse_args(build_parser(), argv)
        _imports()
        return args.func(args)
    return exit_status("biped-ros", work)


if __name__ == "__main__":
    sys.exit(main())
