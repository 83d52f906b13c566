"""The ``biped`` command: offline design, analysis, reproduction, reports and benchmarks.

Every subcommand prints a human-readable summary that ends with one verdict line, or one
JSON object with ``--json``. Exit status: 0 done; 1 a computation on valid input that did
not reach its goal (``biped: failed: ...``); 2 bad input (``biped: error: ...``); 130
interrupted. A reader that closes the pipe ends the command quietly (status 0). Never a
traceback (``BIPED_DEBUG=1`` shows one for an internal error).
"""
from __future__ import annotations

import argparse
import sys

from . import commands as C
from . import study_commands as S
from .modes import Engine, SimMode
from .parallel import cluster, parse_cluster, set_quiet
from .paths import paper_experiment
from .processes import say
from .transition import DESIGN_MAXITER as TRANSITION_MAXITER


def _common(p: argparse.ArgumentParser, library: bool = True) -> None:
    p.add_argument("--params", help="robot parameter file (default: the shipped robot.yaml)")
    if library:
        p.add_argument("--library", help="gait library file (default: the shipped library)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--cluster", default="local",
                   help="where sweeps run: local (a process pool, the default), dask-local:N "
                        "(a Dask LocalCluster of N workers) or tcp://HOST:PORT (a Dask "
                        "scheduler)")
    p.add_argument("--quiet", action="store_true", help="no progress display")


def _plant(p: argparse.ArgumentParser) -> None:
    """The options of a walk's plant: what the controller does not know."""
    from .plants import GAINS
    g = p.add_argument_group("the plant (the controller, its gains and its gait keep the "
                             "design model)")
    g.add_argument("--engine", choices=[e.value for e in Engine], default=Engine.RIGID,
                   help="what integrates the plant: rigid (the design model, the default), "
                        "mujoco (MuJoCo's soft contact), mujoco-pinned (MuJoCo's dynamics on "
                        "the model's tree)")
    g.add_argument("--plant-params", metavar="FILE",
                   help="the plant's own robot: a robot.yaml overlay setting any of g, L1, L2, "
                        "W, L3, m1, m2, m3 (robot:) and mu (limits:)")
    g.add_argument("--model-error", nargs="+", default=[], metavar="NAME=REL",
                   help="scale plant parameters by 1 + REL, e.g. m3=+0.10 L1=-0.05")
    g.add_argument("--delay-ticks", type=int, default=0, metavar="N",
                   help="the plant applies the torque command of N ticks ago (sampled mode)")
    g.add_argument("--compensate-delay", type=int, default=0, metavar="N",
                   help="the controller predicts the state each command acts on, N ticks "
                        "ahead on its design model, across the impact (delay compensation, "
                        "sampled mode; 0: none)")
    g.add_argument("--observer", nargs=2, type=float, metavar=("GAIN_ANGLE", "GAIN_RATE"),
                   help="the controller and the supervisor use a per-tick state observer's "
                        "estimate (a prediction on the design model, corrected by these "
                        "fractions of the measurement's departure from it, each in (0, 1]) "
                        "instead of the noisy measurement (engines rigid and mujoco-pinned, "
                        "sampled mode)")
    g.add_argument("--kalman", nargs=2, type=float, metavar=("Q_ANGLE", "Q_RATE"),
                   help="as --observer, with the gain of an extended Kalman filter from the "
                        "--noise sigmas and a process noise of these sigmas per tick [rad, "
                        "rad/s] (the model error allowed for; 0 0: the design model is the "
                        "plant)")
    g.add_argument("--free-running", type=float, metavar="P",
                   help="the free-running ROS loop's drives: each step's first command acts "
                        "at once, then each tick's torque is the previous tick's command, or "
                        "with probability P (a deadline miss, seeded by --noise-seed) the one "
                        "before (sampled mode)")
    g.add_argument("--saturate", action="store_true",
                   help="the actuators clip each torque to limits.torque, counted per step "
                        "(sampled mode)")
    g.add_argument("--noise", nargs=2, type=float, default=(0.0, 0.0),
                   metavar=("ANGLE", "RATE"),
                   help="sigma of the measurement noise on q [rad] and dq [rad/s] of what the "
                        "controller and the supervisor see (sampled mode)")
    g.add_argument("--noise-seed", type=int, default=0,
                   help="seed of the measurement noise (and of --free-running's misses)")
    g.add_argument("--gains", choices=GAINS, default="own",
                   help="an engine's own gains from the library (own, the default, where it "
                        "holds them) or the design model's (rigid)")
    g.add_argument("--mode", choices=[m.value for m in SimMode],
                   help="continuous or sampled (1 kHz zero-order hold); default: continuous, "
                        "sampled for what acts at the control rate (MuJoCo, delay, "
                        "saturation, noise)")


def _design(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", help="library file to write (default: the --library file, or "
                                 "gait_library.yaml here; never the shipped library)")
    p.add_argument("--maxiter", type=int, default=80, help="SLSQP iterations per start")
    p.add_argument("--restarts", type=int, default=2, help="SLSQP restarts per start")
    p.add_argument("--box-scale", type=float, help="search box around the start, as a "
                                                   "fraction of the default one")
    p.add_argument("--transition-maxiter", type=int, default=TRANSITION_MAXITER,
                   help="SLSQP iterations of each transition design")


def _sub(parent, name: str, func, help: str, **common) -> argparse.ArgumentParser:
    p = parent.add_parser(name, help=help, description=help)
    _common(p, **common)
    p.set_defaults(func=func)
    return p


def build_parser() -> argparse.ArgumentParser:
    ex = paper_experiment()          # the defaults of the paper's section-4 experiment
    ap = argparse.ArgumentParser(prog="biped", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True)

    gait = sub.add_parser("gait", help="inspect and design gaits").add_subparsers(
        dest="gait_cmd", required=True)
    _sub(gait, "list", C.gait_list, "the gaits of the library, by step length")
    p = _sub(gait, "design", C.gait_design, "design a periodic gait (eq. 10) next to its "
             "neighbours, with the transitions to and from them")
    p.add_argument("--step-length", type=float, required=True, help="[m]")
    p.add_argument("--speed", type=float, help="[m/s] (optional)")
    p.add_argument("--torque-bound", type=float, help="|u| bound [N m] (default: limits.torque)")
    p.add_argument("--name", required=True, help="the new gait's name")
    p.add_argument("--starts", nargs="+", help="library gaits to start from (default: the "
                                               "neighbours in step length, nearest first)")
    _design(p)
    p.add_argument("--replace", action="store_true", help="replace a gait of that name")
    p = _sub(gait, "check", C.gait_check, "the model checks of docs/model.md for one gait")
    p.add_argument("--gait", required=True, help="a gait of the library")

    lib = sub.add_parser("library", help="build and extend gait libraries").add_subparsers(
        dest="lib_cmd", required=True)
    p = _sub(lib, "build", C.library_build, "fixed points, gains and transitions from the "
             "spec", library=False)
    p.add_argument("--spec", help="library spec (default: the shipped gait_library_spec.yaml)")
    p.add_argument("--out", help="library file to write (default: gait_library.yaml here; "
                                 "the shipped one only when named)")
    p.add_argument("--no-transitions", action="store_true", help="design no transitions")
    p.add_argument("--tolerance-factor", type=float, default=1.0,
                   help="scale every design evaluation's integration tolerance (0.1: ten "
                        "times tighter; a check that the designs do not depend on the last "
                        "digits)")
    p = _sub(lib, "add", C.library_add, "design several gaits from a spec file into a library")
    p.add_argument("spec", help="YAML: gaits: [{name, step_length, speed?, starts?}, ...]")
    _design(p)

    p = _sub(sub, "gains", C.gains, "DLQR gains and closed-loop eigenvalues (Table 2), of the "
             "design model or of an engine's own step map")
    p.add_argument("--gait", required=True, help="a gait of the library, or all")
    p.add_argument("--dlqr", choices=("reduced", "full"), default="reduced",
                   help="reduced: the DARE on the range of [A F] (default); full: the "
                        "16-state DARE as the paper prints it")
    p.add_argument("--engine", choices=[e.value for e in Engine], default=Engine.RIGID,
                   help="whose step map: rigid (the design model's), or an engine's own orbit "
                        "and Jacobians (Newton on single steps)")
    p.add_argument("--save", action="store_true", help="store the engine's orbit and gains "
                   "in a library file (--out, or the --library file, or gait_library.yaml)")
    p.add_argument("--out", help="library file to write with --save")

    p = _sub(sub, "simulate", C.simulate, "walk from a velocity perturbation (section 4)")
    p.add_argument("--gait", required=True, help="a gait of the library")
    p.add_argument("--perturb-velocity", type=float, default=ex["perturbation"],
                   help="[rad/s] on dq3..dq8 (default: the paper's section-4 experiment)")
    p.add_argument("--perturb-all", action="store_true",
                   help="also perturb dq1, dq2 (leaves this model's basin of attraction)")
    p.add_argument("--policy", default="adaptive",
                   help="adaptive, K1..K4 or none (default adaptive)")
    p.add_argument("--steps", type=int, default=ex["steps"], help="steps to walk")
    p.add_argument("--state", help="start from this pre-impact state instead (16 numbers)")
    p.add_argument("--stop-on-violation", action="store_true",
                   help="end the walk at the first step that breaks a physical constraint")
    _plant(p)

    p = _sub(sub, "demo", C.demo, "offline demo: walk each gait and print a per-step table")
    p.add_argument("--gaits", nargs="+", default=["gait1", "gait2"], help="gaits to walk")
    p.add_argument("--steps", type=int, default=10, help="steps per gait")
    p.add_argument("--policy", default="adaptive", help="adaptive, K1..K4 or none")
    p.add_argument("--perturb-velocity", type=float, default=ex["perturbation"],
                   help="[rad/s] on dq3..dq8 (default: the paper's section-4 experiment)")
    p.add_argument("--mode", choices=[m.value for m in SimMode], default=SimMode.SAMPLED,
                   help="continuous or sampled (default)")

    tr = sub.add_parser("transition", help="the transition controller").add_subparsers(
        dest="tr_cmd", required=True)
    p = _sub(tr, "design", C.transition_design, "optimize xi (eqs. 25-26)")
    p.add_argument("--from", dest="source", required=True, help="the gait it starts from")
    p.add_argument("--to", dest="target", required=True, help="the gait it leads to")
    p.add_argument("--no-torque-bound", action="store_true",
                   help="drop the torque-envelope constraint (the paper's problem as printed)")
    p.add_argument("--save", action="store_true",
                   help="store xi in a library file (--out, or the --library file, or "
                        "gait_library.yaml here; an infeasible xi is stored marked so)")
    p.add_argument("--out", help="library file to write with --save")
    p.add_argument("--maxiter", type=int, default=TRANSITION_MAXITER,
                   help="SLSQP iterations of the design")
    p = _sub(tr, "simulate", C.transition_simulate, "walk a transition (or a baseline)")
    p.add_argument("--from", dest="source", required=True, help="the gait it starts from")
    p.add_argument("--to", dest="target", required=True, help="the gait it leads to")
    p.add_argument("--baseline", choices=("direct", "naive"),
                   help="a switch without the transition controller instead")
    p.add_argument("--steps", type=int, help="steps after the request (default: 20 per hop)")
    p.add_argument("--stop-on-violation", action="store_true",
                   help="end the walk at the first step that breaks a physical constraint")
    _plant(p)

    p = _sub(sub, "reproduce", S.reproduce, "the paper's tables and figures next to ours")
    p.add_argument("--out", required=True, help="folder for the tables and figures")
    p.add_argument("--readme", help="also write the table into this README's reproduction block")

    st = sub.add_parser("study", help="the studies of the README beyond the paper's")\
        .add_subparsers(dest="study", required=True)
    p = _sub(st, "engines", S.study, "gait 1's experiment and the demo's transition on the "
             "rigid engine and on MuJoCo, side by side")
    p.add_argument("--out", required=True, help="folder for engines.md and engines.json")
    p.add_argument("--readme", help="also write the table into this README's engines block")
    p = _sub(st, "model-error", S.study, "the model error, noise and delay that gait 1's "
             "experiment and the demo's transition tolerate, per policy")
    p.add_argument("--out", required=True, help="folder for model-error.md, .json and .png")
    p.add_argument("--readme", help="also write the table into this README's model-error "
                                    "block")
    p = _sub(st, "misses", S.study, "one deadline miss of the free-running loop at each tick "
             "of a step of a settled walk (gait 1's by default): how far it moves the walk")
    p.add_argument("--gait", help="the gait walked (default: gait 1, the demo's destination)")
    p.add_argument("--policy", help="its gain policy (default: adaptive, the demo's)")
    p.add_argument("--step", type=int, help="the step whose ticks miss in turn, once the walk "
                                            "has settled (default: the README's, 12)")
    p.add_argument("--out", required=True, help="folder for misses.md, .json and .png")
    p.add_argument("--readme", help="also write the table into this README's misses block")

    p = _sub(sub, "report", S.report, "a run's report from its MCAP log alone", library=False)
    p.add_argument("log", help="the run's run.mcap")
    p.add_argument("--out", required=True, help="folder for the report")

    p = _sub(sub, "robustness", S.robustness_cmd, "the basin of attraction of a gait (or of "
             "every gait: --gait all, the atlas), or a map over model error")
    p.add_argument("--gait", required=True, help="a gait of the library, or all")
    p.add_argument("--policy", nargs="+", default=["adaptive"],
                   help="one or more of adaptive, K1..K4, none (one curve each)")
    p.add_argument("--sizes", type=float, nargs="+",
                   help="perturbation sizes [rad/s] (default: 0.05 0.1 0.2 0.3 0.5 0.8; with "
                        "--model-error-sweep the paper's 0.03)")
    p.add_argument("--samples", type=int, help="random directions per size (default 24; "
                                               "with --model-error-sweep 8)")
    p.add_argument("--seed", type=int, default=1, help="seed of the random directions")
    p.add_argument("--steps", type=int, help="steps per walk at most (default 30; with "
                                             "--model-error-sweep 40)")
    p.add_argument("--all-velocities", action="store_true", help="perturb dq1..dq8")
    p.add_argument("--model-error-sweep", nargs="+", metavar="NAME=RANGE",
                   help="map over one plant deviation (NAME A:B:N or NAME=A:B:N, or "
                        "NAME=v1,v2,...) or a grid of two: NAME is any of g L1 L2 W L3 m1 m2 "
                        "m3 mu leg_mass leg_length (relative errors), noise_angle noise_rate "
                        "(sigma) or delay (ticks)")
    p.add_argument("--out", help="folder for robustness.json and .png (--gait all: atlas.*; "
                                 "--model-error-sweep: model_error.*)")
    _plant(p)

    p = _sub(sub, "tradeoff", S.tradeoff, "convergence speed against control effort (Fig. 4)")
    p.add_argument("--gait", required=True, help="a gait of the library")
    from .tradeoff import DEFAULT_SIZES
    p.add_argument("--sizes", type=float, nargs="+", default=list(DEFAULT_SIZES),
                   help="perturbations [rad/s] added to each of dq3..dq8")
    p.add_argument("--samples", type=int, default=0,
                   help="seeded random directions of the same norm, per size")
    p.add_argument("--seed", type=int, default=1, help="seed of the random directions")
    p.add_argument("--dlqr", choices=("reduced", "full"), default="reduced",
                   help="the DLQR reading of the gains")
    p.add_argument("--epsilons", type=float, nargs="+",
                   help="walk the adaptive policy once per value of Algorithm 1's epsilon")
    p.add_argument("--out", help="folder for tradeoff.json and tradeoff.png")
    _plant(p)

    from .bench import GROUPS
    p = _sub(sub, "bench", C.bench, "benchmarks, printed as one JSON object (always: --json "
             "changes nothing)")
    p.add_argument("--only", nargs="+", metavar="GROUP",
                   help=f"benchmark groups to run, of: {', '.join(GROUPS)}")
    return ap


def sweep_pairs(argv: list[str]) -> list[str]:
    """``--model-error-sweep m3 -0.3:0.3:13`` as ``--model-error-sweep m3=-0.3:0.3:13``: a
    range that starts with a minus would read as an option to argparse."""
    from .model_error import AXES
    out, i = [], 0
    while i < len(argv):
        out.append(argv[i])
        if argv[i] == "--model-error-sweep":
            while i + 2 < len(argv) and argv[i + 1] in AXES:
                out.append(f"{argv[i + 1]}={argv[i + 2]}")
                i += 2
        i += 1
    return out


def main(argv: list[str] | None = None) -> int:
    def work():                 # the parser too: building it imports (a stop may come then)
        args = C.parse_args(build_parser(), sweep_pairs(sys.argv[1:] if argv is None else argv))
        spec = getattr(args, "cluster", "local")
        parse_cluster(spec)                      # a bad --cluster is refused before any work
        set_quiet(getattr(args, "quiet", False))
        with cluster(spec, announce=say):
            args.func(args)
    return C.exit_status("biped", work)


if __name__ == "__main__":
    sys.exit(main())
