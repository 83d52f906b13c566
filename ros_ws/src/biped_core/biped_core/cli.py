"""The ``biped`` command: offline design, analysis, reproduction, reports and benchmarks.

Every subcommand prints a human-readable summary, or one JSON object with ``--json``.
Bad input (an unknown gait, a malformed file, a NaN) ends with one line on stderr and
exit status 2, never a traceback.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from . import analysis, experiments, robustness
from .errors import BipedError, ComputationError
from .library import load_library, save_library
from .modes import SimMode
from .params import load_params
from .paths import output_dir, output_file, paper_experiment
from .processes import say
from .serialize import plain
from .tradeoff import DEFAULT_SIZES as DEFAULT_TRADEOFF_SIZES


def _emit(data: dict, as_json: bool, text=None) -> None:
    if as_json:
        print(json.dumps(plain(data), indent=2))
    elif text is not None:
        print(text(data))
    else:
        for k, v in plain(data).items():
            print(f"{k}: {v}")


def _design_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", help="library file to write (default: the --library file, or "
                                 "gait_library.yaml here; never the shipped library)")
    p.add_argument("--maxiter", type=int, default=80, help="SLSQP iterations per start")
    p.add_argument("--restarts", type=int, default=2, help="SLSQP restarts per start")
    p.add_argument("--box-scale", type=float, help="search box around the start, as a "
                                                   "fraction of the default one")
    p.add_argument("--transition-maxiter", type=int, default=300,
                   help="evaluations per phase of each transition design")


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--params", help="robot parameter file (default: the shipped robot.yaml)")
    p.add_argument("--library", help="gait library file (default: the shipped library)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    _sweep_options(p)


def _sweep_options(p: argparse.ArgumentParser) -> None:
    """Where the sweeps of a command run, and whether they show progress."""
    p.add_argument("--cluster", default="local",
                   help="local (a process pool, the default), dask-local:N (a Dask "
                        "LocalCluster of N workers) or tcp://HOST:PORT (a Dask scheduler)")
    if not any("--quiet" in a.option_strings for a in p._actions):
        p.add_argument("--quiet", action="store_true", help="no progress display")


def _load(args):
    return load_params(args.params), load_library(args.library)


MAX_STEPS = 10000          # steps one command walks at most (about an hour of walking)
MAX_SAMPLES = 10000        # starts per size of a robustness map at most


def _count(value: int | None, what: str, high: int, allow_none: bool = False) -> None:
    """A count given on the command line lies in [1, high], or BipedError says so."""
    if value is None and allow_none:
        return
    if value is None or not 1 <= value <= high:
        raise BipedError(f"{what} must be an integer in [1, {high}], got {value}")


def _verdict_line(d: dict) -> str:
    """One line on the physical validity of a walk summary."""
    if d["physically_valid"]:
        return "physically valid: every step met every physical constraint"
    f = d["first_violation"]
    n = sum(1 for v in d["violations_per_step"] if v)
    first = d["violations_per_step"][f["step"] - 1][0]
    return f"NOT physically valid: {n} step(s) broke a physical constraint, first {first}"


def cmd_gait_list(args) -> None:
    _, lib = _load(args)
    data = analysis.gait_list(lib)

    def text(d):
        rows = [f"{'name':10s} {'source':10s} {'L [m]':>7s} {'T [s]':>7s} {'v [m/s]':>8s}"]
        rows += [f"{g['name']:10s} {g['source']:10s} {g['step_length']:7.4f} "
                 f"{g['step_duration']:7.4f} {g['speed']:8.4f}" for g in d["gaits"]]
        return "\n".join(rows)
    _emit(data, args.json, text)


def cmd_gait_check(args) -> None:
    params, lib = _load(args)
    _emit(analysis.gait_check(params, lib, args.gait), args.json)


def _library_out(args) -> Path:
    """Where a command that changes a library writes it: ``--out``; else the ``--library``
    file, unless that is the package's shipped data; else ``gait_library.yaml`` here (never
    over an existing file that was not read). Checked before the work starts."""
    from .paths import in_package_data
    if args.out:
        p = Path(args.out)
    elif args.library and not in_package_data(args.library):
        p = Path(args.library)
    else:
        p = Path.cwd() / "gait_library.yaml"
        if p.exists():
            raise BipedError(f"{p} exists and was not read: pass --library {p.name} to add "
                             f"to it, or --out to name another file")
    return output_file(p, "library file")


def _say(args):
    return (lambda m: print(m, file=sys.stderr)) if not getattr(args, "quiet", False) else None


def _design_counts(args) -> None:
    _count(args.maxiter, "--maxiter", MAX_STEPS)
    _count(args.restarts + 1, "--restarts + 1", 100)
    _count(args.transition_maxiter, "--transition-maxiter", MAX_STEPS)
    if args.box_scale is not None and not 0 < args.box_scale <= 10:
        raise BipedError("--box-scale must lie in (0, 10]")


def cmd_gait_design(args) -> None:
    from .library_add import add_gait
    params, lib = _load(args)
    _design_counts(args)
    out = _library_out(args)
    if args.name in lib.gaits:
        if not args.replace:
            raise BipedError(f"the library already has a gait {args.name!r} (use --replace)")
        lib.gaits.pop(args.name)
        lib.transitions = {k: v for k, v in lib.transitions.items() if args.name not in k}
    added = add_gait(params, lib, args.name, args.step_length, args.speed, args.starts,
                     args.torque_bound, maxiter=args.maxiter, restarts=args.restarts,
                     box_scale=args.box_scale, transition_maxiter=args.transition_maxiter,
                     say=_say(args))
    save_library(lib, out)
    _emit({"library": str(out), **added.summary(),
           "x_star": added.gait.x_star.tolist(),
           "eigenvalues_open_loop": added.gait.eigenvalues_open_loop,
           "constraint_margins": added.gait.design["margins"],
           "seconds": added.gait.design["seconds"]}, args.json, _added_text)


def _added_text(d: dict) -> str:
    rows = [f"gait {d['name']}: L = {d['step_length']:.4f} m, T = {d['step_duration']:.4f} s, "
            f"v = {d['speed']:.4f} m/s, J = {d['cost']:.2f}; neighbours {d['neighbours']}"]
    for n, g in d["zero_dynamics_gap"].items():
        rows.append(f"  zero dynamics vs {n}: |dq2| {g['q2']:.4f}, |dtheta_dot| "
                    f"{g['theta_dot']:.4f}, |ddq2| {g['dq2']:.4f}"
                    f"{'' if g['within_band'] else '  (outside the band of the library spec)'}")
    for t in d["transitions"]:
        rows.append(f"  {t['from']} -> {t['to']}: " + ("feasible" if t["feasible"] else
                    "INFEASIBLE (never walked): " + "; ".join(t["why"])))
    rows.append(f"written to {d['library']}" + ("" if d["connected"] else
                "; NOT connected: no feasible one-step transition leads to it and back"))
    return "\n".join(rows)


def cmd_library_add(args) -> None:
    from .library_add import add_gait, load_add_spec
    params, lib = _load(args)
    _design_counts(args)
    rows = load_add_spec(args.spec)
    for r in rows:
        if r["name"] in lib.gaits:
            raise BipedError(f"the library already has a gait {r['name']!r}")
    out = _library_out(args)
    added = []
    for r in rows:
        added.append(add_gait(params, lib, r["name"], r["step_length"], r["speed"],
                              r["starts"], maxiter=args.maxiter, restarts=args.restarts,
                              box_scale=args.box_scale,
                              transition_maxiter=args.transition_maxiter, say=_say(args)))
        save_library(lib, out)           # each gait is kept as soon as it is built
    data = {"library": str(out), "added": [a.summary() for a in added]}
    _emit(data, args.json, lambda d: "\n".join(
        _added_text({**a, "library": d["library"]}) for a in d["added"]))


def cmd_library_build(args) -> None:
    from .library_build import build_library
    from .paths import LIBRARY_SPEC_FILE, read_yaml
    params = load_params(args.params)
    spec = read_yaml(args.spec or LIBRARY_SPEC_FILE, "library spec")
    out = _library_out(args)
    say = (lambda m: print(m, file=sys.stderr)) if not args.quiet else None
    lib = build_library(params, spec, progress=say, transitions=not args.no_transitions)
    save_library(lib, out)
    _emit({"library": str(out), "gaits": lib.names(),
           "transitions": [f"{a}->{b}" for a, b in lib.transitions]}, args.json)


def cmd_gains(args) -> None:
    params, lib = _load(args)
    data = analysis.gains_report(params, lib, args.gait, args.dlqr)

    def text(d):
        rows = [f"gait {d['gait']}, {d['dlqr']} DLQR: three largest eigenvalues of A - F K"]
        for n, ev in d["eigenvalues"].items():
            rows.append(f"  {n:5s} " + "  ".join(f"{re:+.4f}{im:+.4f}j" for re, im in ev)
                        + f"   |lambda|max = {d['spectral_radius'][n]:.4f}")
        return "\n".join(rows)
    _emit(data, args.json, text)


def _parse_state(text: str | None):
    """A full 16-value state given on the command line as a JSON list or comma-separated."""
    if text is None:
        return None
    try:
        vals = json.loads(text) if text.strip().startswith("[") else \
            [float(v) for v in text.split(",")]
    except ValueError:
        raise BipedError(f"--state: expected 16 comma-separated numbers, got {text!r}") from None
    from .model import as_state
    return as_state(vals, "--state")


def cmd_simulate(args) -> None:
    params, lib = _load(args)
    _count(args.steps, "--steps", MAX_STEPS)
    data, _ = experiments.perturbation_experiment(
        params, lib, args.gait, args.perturb_velocity, args.policy, args.steps,
        perturb_all=args.perturb_all, mode=args.mode, x0=_parse_state(args.state),
        stop_on_violation=args.stop_on_violation)

    def text(d):
        rows = [f"{'step':>4s} {'n_k':>3s} {'|beta|':>9s} {'|dx|':>10s} {'peak u':>7s}"]
        for k, (n, b, e, u) in enumerate(zip(d["gain_index_per_step"], d["beta_norm_per_step"],
                                             d["error_per_step"], d["peak_torque_per_step"]), 1):
            rows.append(f"{k:4d} {n:3d} {b:9.2e} {e:10.3e} {u:7.3f}")
        rows.append(f"steps to converge: {d['steps_to_converge']}; fell: {d['fell']}")
        rows.append(_verdict_line(d))
        return "\n".join(rows)
    _emit(data, args.json, text)


def cmd_demo(args) -> None:
    params, lib = _load(args)
    _count(args.steps, "--steps", MAX_STEPS)
    for name in args.gaits:
        data, _ = experiments.perturbation_experiment(params, lib, name, args.perturb_velocity,
                                                      args.policy, args.steps, mode=args.mode)
        print(f"\n{name}: {args.steps} steps, policy {args.policy}, {args.mode} mode, "
              f"{args.perturb_velocity} rad/s on dq3..dq8")
        print(f"{'step':>4s} {'gait':>6s} {'n_k':>3s} {'|dx|':>10s} {'peak u [N m]':>12s} "
              f"{'min Fn [N]':>10s}")
        for k in range(data["steps_walked"]):
            print(f"{k + 1:4d} {data['gait_per_step'][k]:>6s} {data['gain_index_per_step'][k]:3d} "
                  f"{data['error_per_step'][k]:10.3e} {data['peak_torque_per_step'][k]:12.3f}")
        print(f"converged (|dx| < {params.feedback.convergence_tol:g}) at step "
              f"{data['steps_to_converge']}; fell: {data['fell']}")
        print(_verdict_line(data))


def cmd_bench(args) -> None:
    from . import bench
    params, lib = _load(args)
    result = bench.run(params, lib, args.only)
    print(json.dumps(plain(result), indent=2))
    bench.check(result)


def cmd_transition_design(args) -> None:
    from .library import TransitionParams
    from .transition import design_xi
    params, lib = _load(args)
    out = _library_out(args) if args.save else None
    res = design_xi(params, lib.gait(args.source), lib.gait(args.target), maxiter=args.maxiter,
                    torque_bound=float("inf") if args.no_torque_bound else None)
    if out is not None:
        lib.transitions[(args.source, args.target)] = TransitionParams(
            args.source, args.target, res.xi, res.summary())
        save_library(lib, out)
        if not res.feasible:
            print(f"biped: saved {args.source} -> {args.target} to {out} marked INFEASIBLE "
                  f"({'; '.join(res.why_infeasible())}): it is never walked, plans route "
                  f"around it", file=sys.stderr)
    _emit({"from": args.source, "to": args.target, "xi": res.xi.tolist(), **res.summary(),
           **({"library": str(out)} if out is not None else {})}, args.json)


def cmd_transition_simulate(args) -> None:
    params, lib = _load(args)
    _count(args.steps, "--steps", MAX_STEPS, allow_none=True)
    data, _ = experiments.transition_experiment(params, lib, args.source, args.target,
                                                baseline=args.baseline, mode=args.mode,
                                                steps_after=args.steps,
                                                stop_on_violation=args.stop_on_violation)
    _emit(data, args.json)


def cmd_reproduce(args) -> None:
    from .reproduce import find_block, replace_block, reproduce
    params, lib = _load(args)
    if args.readme:
        find_block(Path(args.readme), "reproduction")         # before the work, not after
    out = output_dir(args.out)
    reproduce(params, lib, out, progress=lambda m: print(m, file=sys.stderr))
    table = (out / "reproduction.md").read_text()
    print(table)
    if args.readme:
        replace_block(Path(args.readme), "reproduction", table)
        print(f"updated the reproduction table of {args.readme}")
    print(f"figures and tables in {out}/")


def cmd_report(args) -> None:
    from .paths import output_dir
    from .report import build_report, format_table
    params = load_params(args.params)
    out = output_dir(args.out, "report folder")
    summary = build_report(args.log, out, params)
    if args.json:
        print(json.dumps(plain({k: v for k, v in summary.items()
                                            if k != "steps_table"}), indent=2))
    else:
        print(format_table(summary["steps_table"]))
        print(f"report in {args.out}/")
    if not summary["complete"]:
        raise BipedError(f"the log {args.log} is damaged: {summary['damage']}; the report "
                         f"covers the {sum(summary['message_counts'].values())} messages "
                         f"before it")


def cmd_tradeoff(args) -> None:
    from . import tradeoff
    params, lib = _load(args)
    lib.gait(args.gait)
    _count(args.samples + 1, "--samples + 1", MAX_SAMPLES)
    if any(not 0 < s <= experiments.MAX_PERTURBATION for s in args.sizes):
        raise BipedError(f"every --sizes value must lie in (0, "
                         f"{experiments.MAX_PERTURBATION:g}] rad/s")
    if args.epsilons is not None and any(not e > 0 for e in args.epsilons):
        raise BipedError("every --epsilons value must be positive")
    out = output_dir(args.out, "trade-off folder") if args.out else None
    data = tradeoff.tradeoff(params, lib, args.gait, tuple(args.sizes), args.samples,
                             args.seed, args.dlqr, epsilons=args.epsilons)
    if out is not None:
        (out / "tradeoff.json").write_text(json.dumps(plain(data), indent=2))
        tradeoff.plot_tradeoff(data, out / "tradeoff.png")
        data["plot"] = str(out / "tradeoff.png")

    def text(d):
        rows = [f"{d['gait']}, {d['dlqr']} DLQR, first {d['window_steps']} steps; nominal "
                f"walking effort {d['nominal_effort']:.2f} N^2 m^2 s",
                f"{'policy':>9s} {'size':>6s} {'dir':>9s} {'steps':>5s} {'excess':>9s} "
                f"{'peak u':>7s} {'peak dev':>8s} valid"]
        for r in d["results"]:
            pol = r["policy"] + (f" e={r['epsilon']:g}" if "epsilon" in r else "")
            steps = "-" if r["steps_to_converge"] is None else str(r["steps_to_converge"])
            exc = "-" if r["excess_effort"] is None else f"{r['excess_effort']:9.4f}"
            rows.append(f"{pol:>9s} {r['size']:6.3f} {r['direction']:>9s} {steps:>5s} "
                        f"{exc:>9s} {r['peak_torque']:7.2f} {r['peak_deviation']:8.3f} "
                        f"{'yes' if r['physically_valid'] else 'NO'}")
        return "\n".join(rows)
    _emit(data, args.json, text)


def cmd_robustness(args) -> None:
    params, lib = _load(args)
    _count(args.samples, "--samples", MAX_SAMPLES)
    _count(args.steps, "--steps", MAX_STEPS)
    if any(not 0 < s <= experiments.MAX_PERTURBATION for s in args.sizes):
        raise BipedError(f"every --sizes value must lie in (0, "
                         f"{experiments.MAX_PERTURBATION:g}] rad/s")
    from .scheduler import check_policy
    gaits = sorted(lib.gaits, key=lambda n: lib.gaits[n].step_length) \
        if args.gait == "all" else [lib.gait(args.gait).name]
    for gait in gaits:
        for policy in args.policy:
            check_policy(policy, list(lib.gait(gait).gains))
    out = output_dir(args.out, "robustness folder") if args.out else None
    maps = robustness.robustness_maps(params, lib, gaits, args.policy, tuple(args.sizes),
                                      args.samples, args.seed, args.steps, args.all_velocities)
    data = {"gait": args.gait, "gaits": gaits, "seed": args.seed, "maps": maps}
    if out is not None:
        tol = params.feedback.convergence_tol
        if args.gait == "all":
            (out / "atlas.json").write_text(json.dumps(plain(data), indent=2))
            robustness.plot_atlas(maps, out / "atlas.png", tol)
            data["plot"] = str(out / "atlas.png")
        else:
            (out / "robustness.json").write_text(json.dumps(plain(data), indent=2))
            robustness.plot_robustness(maps, out / "robustness.png", tol)
            data["plot"] = str(out / "robustness.png")

    def text(d):
        rows = []
        for m in d["maps"]:
            rows.append(f"{m['gait']}, {m['policy']}: size [rad/s] -> fraction converging")
            rows += [f"  {p['size']:6.3f}  {p['fraction_converged']:.2f}  ({p['converged']}/"
                     f"{p['samples']}; falls {p['falls']}, constraint violations "
                     f"{p['constraint_violations']})" for p in m["per_size"]]
        return "\n".join(rows)
    _emit(data, args.json, text)


def build_parser() -> argparse.ArgumentParser:
    ex = paper_experiment()          # the defaults of the paper's section-4 experiment
    ap = argparse.ArgumentParser(prog="biped", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True)

    gait = sub.add_parser("gait", help="inspect gaits").add_subparsers(dest="gait_cmd",
                                                                       required=True)
    p = gait.add_parser("list", help="the gaits of the library")
    _common(p)
    p.set_defaults(func=cmd_gait_list)
    p = gait.add_parser("design", help="design a periodic gait (eq. 10) next to its "
                                       "neighbours, with the transitions to and from them")
    _common(p)
    p.add_argument("--step-length", type=float, required=True, help="[m]")
    p.add_argument("--speed", type=float, help="[m/s] (optional)")
    p.add_argument("--torque-bound", type=float, help="|u| bound [N m] (default: limits.torque)")
    p.add_argument("--name", required=True)
    p.add_argument("--starts", nargs="+", help="library gaits to start from (default: the "
                                               "neighbours in step length, nearest first)")
    _design_options(p)
    p.add_argument("--replace", action="store_true", help="replace a gait of that name")
    p.set_defaults(func=cmd_gait_design)
    p = gait.add_parser("check", help="the model checks of docs/model.md for one gait")
    _common(p)
    p.add_argument("--gait", required=True)
    p.set_defaults(func=cmd_gait_check)

    lib = sub.add_parser("library", help="build the gait library").add_subparsers(
        dest="lib_cmd", required=True)
    p = lib.add_parser("build", help="fixed points, gains and transitions from the spec")
    p.add_argument("--params")
    p.add_argument("--library", help=argparse.SUPPRESS)
    p.add_argument("--spec", help="library spec (default: the shipped gait_library_spec.yaml)")
    p.add_argument("--out", help="library file to write (default: gait_library.yaml here; "
                                 "the shipped one only when named)")
    p.add_argument("--no-transitions", action="store_true")
    p.add_argument("--json", action="store_true")
    _sweep_options(p)
    p.set_defaults(func=cmd_library_build)
    p = lib.add_parser("add", help="design several gaits from a spec file into a library")
    _common(p)
    p.add_argument("spec", help="YAML: gaits: [{name, step_length, speed?, starts?}, ...]")
    _design_options(p)
    p.set_defaults(func=cmd_library_add)

    p = sub.add_parser("gains", help="DLQR gains and closed-loop eigenvalues (Table 2)")
    _common(p)
    p.add_argument("--gait", required=True)
    p.add_argument("--dlqr", choices=("reduced", "full"), default="reduced",
                   help="reduced: the DARE on the range of [A F] (default); full: the "
                        "16-state DARE as the paper prints it")
    p.set_defaults(func=cmd_gains)

    p = sub.add_parser("simulate", help="walk from a velocity perturbation (section 4)")
    _common(p)
    p.add_argument("--gait", required=True)
    p.add_argument("--perturb-velocity", type=float, default=ex["perturbation"],
                   help="[rad/s] on dq3..dq8 (default: the paper's section-4 experiment)")
    p.add_argument("--perturb-all", action="store_true",
                   help="also perturb dq1, dq2 (leaves this model's basin of attraction)")
    p.add_argument("--policy", default="adaptive",
                   help="adaptive, K1..K4 or none (default adaptive)")
    p.add_argument("--steps", type=int, default=ex["steps"])
    p.add_argument("--mode", choices=list(SimMode), default=SimMode.CONTINUOUS)
    p.add_argument("--state", help="start from this pre-impact state instead (16 numbers)")
    p.add_argument("--stop-on-violation", action="store_true",
                   help="end the walk at the first step that breaks a physical constraint")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("demo", help="offline demo: walk each gait and print a per-step table")
    _common(p)
    p.add_argument("--gaits", nargs="+", default=["gait1", "gait2"])
    p.add_argument("--steps", type=int, default=10)
    p.add_argument("--policy", default="adaptive")
    p.add_argument("--perturb-velocity", type=float, default=ex["perturbation"],
                   help="[rad/s] on dq3..dq8 (default: the paper's section-4 experiment)")
    p.add_argument("--mode", choices=list(SimMode), default=SimMode.SAMPLED)
    p.set_defaults(func=cmd_demo)
    tr = sub.add_parser("transition", help="the transition controller").add_subparsers(
        dest="tr_cmd", required=True)
    p = tr.add_parser("design", help="optimize xi (eqs. 25-26)")
    _common(p)
    p.add_argument("--from", dest="source", required=True)
    p.add_argument("--to", dest="target", required=True)
    p.add_argument("--no-torque-bound", action="store_true",
                   help="drop the torque-envelope constraint (the paper's problem as printed)")
    p.add_argument("--save", action="store_true",
                   help="store xi in a library file (--out, or the --library file, or "
                        "gait_library.yaml here; an infeasible xi is stored marked so)")
    p.add_argument("--out", help="library file to write with --save")
    p.add_argument("--maxiter", type=int, default=300, help="evaluations per design phase")
    p.set_defaults(func=cmd_transition_design)
    p = tr.add_parser("simulate", help="walk a transition (or a baseline)")
    _common(p)
    p.add_argument("--from", dest="source", required=True)
    p.add_argument("--to", dest="target", required=True)
    p.add_argument("--baseline", choices=("direct", "naive"))
    p.add_argument("--steps", type=int, help="steps after the request (default: 20 per hop)")
    p.add_argument("--mode", choices=list(SimMode), default=SimMode.CONTINUOUS)
    p.add_argument("--stop-on-violation", action="store_true",
                   help="end the walk at the first step that breaks a physical constraint")
    p.set_defaults(func=cmd_transition_simulate)

    p = sub.add_parser("reproduce", help="the paper's tables and figures next to ours")
    _common(p)
    p.add_argument("--out", required=True)
    p.add_argument("--readme", help="also write the table into this README's reproduction block")
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser("report", help="a run's report from its MCAP log alone")
    p.add_argument("log")
    p.add_argument("--params", help="the run's parameter file (default: the shipped robot.yaml)")
    p.add_argument("--out", required=True)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("robustness", help="estimate the basin of attraction of a gait (or "
                                          "of every gait: --gait all, the atlas)")
    _common(p)
    p.add_argument("--gait", required=True, help="a gait of the library, or all")
    p.add_argument("--policy", nargs="+", default=["adaptive"],
                   help="one or more of adaptive, K1..K4, none (one curve each)")
    p.add_argument("--sizes", type=float, nargs="+", default=list(robustness.ROBUSTNESS_SIZES),
                   help="perturbation sizes [rad/s]")
    p.add_argument("--samples", type=int, default=24, help="random directions per size")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--steps", type=int, default=30)
    p.add_argument("--all-velocities", action="store_true", help="perturb dq1..dq8")
    p.add_argument("--out", help="folder for robustness.json and robustness.png (with "
                                 "--gait all: atlas.json and atlas.png)")
    p.set_defaults(func=cmd_robustness)

    p = sub.add_parser("tradeoff", help="convergence speed against control effort (Fig. 4)")
    _common(p)
    p.add_argument("--gait", required=True)
    p.add_argument("--sizes", type=float, nargs="+", default=list(DEFAULT_TRADEOFF_SIZES),
                   help="perturbations [rad/s] added to each of dq3..dq8")
    p.add_argument("--samples", type=int, default=0,
                   help="seeded random directions of the same norm, per size")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--dlqr", choices=("reduced", "full"), default="reduced")
    p.add_argument("--epsilons", type=float, nargs="+",
                   help="walk the adaptive policy once per value of Algorithm 1's epsilon")
    p.add_argument("--out", help="folder for tradeoff.json and tradeoff.png")
    p.set_defaults(func=cmd_tradeoff)

    p = sub.add_parser("bench", help="benchmarks, printed as JSON")
    p.add_argument("--params")
    p.add_argument("--library")
    p.add_argument("--only", nargs="+", help="benchmark groups to run")
    p.set_defaults(func=cmd_bench)
    return ap


def main(argv: list[str] | None = None) -> int:
    from .parallel import cluster, parse_cluster, set_quiet
    args = build_parser().parse_args(argv)
    try:
        spec = getattr(args, "cluster", "local")
        parse_cluster(spec)                      # a bad --cluster is refused before any work
        set_quiet(getattr(args, "quiet", False))
        with cluster(spec):
            args.func(args)
    except ComputationError as exc:             # valid input, a goal not reached
        say(f"biped: failed: {exc}")
        return 1
    except BipedError as exc:
        say(f"biped: error: {exc}")
        return 2
    except KeyboardInterrupt:                   # Ctrl-C, SIGTERM or SIGHUP (processes.run)
        say("biped: interrupted")
        return 130
    except Exception as exc:            # noqa: BLE001 - one line; BIPED_DEBUG=1 for more
        if os.environ.get("BIPED_DEBUG"):
            raise
        print(f"biped: internal error: {type(exc).__name__}: {exc} (BIPED_DEBUG=1 shows the "
              f"traceback)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
