"""What each ``biped`` subcommand does: read its inputs, call the core, print the result
(``text`` for people, one JSON object with ``--json``). The parser and the exit statuses are
``cli``'s."""
from __future__ import annotations

import json
import sys
from pathlib import Path

from . import analysis, experiments, robustness, text
from .errors import BipedError, ComputationError
from .library import load_library, output_path, save_library
from .params import load_params
from .paths import LIBRARY_SPEC_FILE, output_dir, read_yaml
from .processes import say
from .serialize import plain

MAX_STEPS = 10000          # steps one command walks at most (about an hour of walking)
MAX_SAMPLES = 10000        # starts per size of a robustness map at most


def emit(data: dict, as_json: bool, formatter=text.generic) -> None:
    """The result: one JSON object, or its text for people."""
    print(json.dumps(plain(data), indent=2) if as_json else formatter(data))


def progress(args):
    """The progress lines of a long command (stderr), or None with --quiet."""
    return None if getattr(args, "quiet", False) else say


def load(args):
    return load_params(args.params), load_library(args.library)


def count(value: int | None, what: str, high: int, allow_none: bool = False) -> None:
    """A count given on the command line lies in [1, high], or BipedError says so."""
    if value is None and allow_none:
        return
    if value is None or not 1 <= value <= high:
        raise BipedError(f"{what} must be an integer in [1, {high}], got {value}")


def sizes(values) -> tuple[float, ...]:
    """Perturbation sizes [rad/s]: each in (0, MAX_PERTURBATION]."""
    if any(not 0 < s <= experiments.MAX_PERTURBATION for s in values):
        raise BipedError(f"every --sizes value must lie in (0, "
                         f"{experiments.MAX_PERTURBATION:g}] rad/s")
    return tuple(values)


def conditions(args, params):
    """The plant, noise and gains the options name (``plants.conditions``), and the mode
    they walk in: the sampled mode for what acts at the control rate."""
    from .model_error import walk_mode
    from .plants import conditions as make
    cond = make(params, args.engine, args.plant_params, args.model_error, args.delay_ticks,
                args.saturate, args.noise, args.noise_seed, args.gains)
    return cond, walk_mode(cond, args.mode)


# ---- gaits and libraries -------------------------------------------------------------------
def gait_list(args) -> None:
    _, lib = load(args)
    emit(analysis.gait_list(lib), args.json, text.gait_list)


def gait_check(args) -> None:
    params, lib = load(args)
    emit(analysis.gait_check(params, lib, args.gait), args.json, text.gait_check)


def design_counts(args) -> None:
    count(args.maxiter, "--maxiter", MAX_STEPS)
    count(args.restarts + 1, "--restarts + 1", 100)
    count(args.transition_maxiter, "--transition-maxiter", MAX_STEPS)
    if args.box_scale is not None and not 0 < args.box_scale <= 10:
        raise BipedError("--box-scale must lie in (0, 10]")


def gait_design(args) -> None:
    from .library_add import add_gait
    params, lib = load(args)
    design_counts(args)
    out = output_path(args.out, args.library)
    if args.name in lib.gaits:
        if not args.replace:
            raise BipedError(f"the library already has a gait {args.name!r} (use --replace)")
        lib.remove_gait(args.name)
    added = add_gait(params, lib, args.name, args.step_length, args.speed, args.starts,
                     args.torque_bound, maxiter=args.maxiter, restarts=args.restarts,
                     box_scale=args.box_scale, transition_maxiter=args.transition_maxiter,
                     say=progress(args))
    save_library(lib, out)
    emit({"library": str(out), **added.summary(), "x_star": added.gait.x_star.tolist(),
          "eigenvalues_open_loop": added.gait.eigenvalues_open_loop,
          "constraint_margins": added.gait.design["margins"],
          "seconds": added.gait.design["seconds"]}, args.json, text.added_gait)


def library_add(args) -> None:
    from .library_add import add_gait, load_add_spec
    params, lib = load(args)
    design_counts(args)
    rows = load_add_spec(args.spec)
    for r in rows:
        if r["name"] in lib.gaits:
            raise BipedError(f"the library already has a gait {r['name']!r}")
    out = output_path(args.out, args.library)
    added = []
    for r in rows:
        added.append(add_gait(params, lib, r["name"], r["step_length"], r["speed"],
                              r["starts"], maxiter=args.maxiter, restarts=args.restarts,
                              box_scale=args.box_scale,
                              transition_maxiter=args.transition_maxiter, say=progress(args)))
        save_library(lib, out)           # each gait is kept as soon as it is built
    emit({"library": str(out), "added": [a.summary() for a in added]}, args.json,
         lambda d: "\n".join(text.added_gait({**a, "library": d["library"]})
                             for a in d["added"]))


def library_build(args) -> None:
    from .library_build import build_library
    params = load_params(args.params)
    spec = read_yaml(args.spec or LIBRARY_SPEC_FILE, "library spec")
    out = output_path(args.out, None)
    lib = build_library(params, spec, progress=progress(args),
                        transitions=not args.no_transitions)
    save_library(lib, out)
    emit({"library": str(out), "gaits": lib.names(),
          "transitions": [f"{a}->{b}" for a, b in lib.transitions]}, args.json,
         lambda d: f"built {len(d['gaits'])} gaits and {len(d['transitions'])} transitions "
                   f"into {d['library']}")


def gains(args) -> None:
    from .modes import Engine
    params, lib = load(args)
    names = lib.names() if args.gait == "all" else [lib.gait(args.gait).name]
    engine = Engine(args.engine)
    out = output_path(args.out, args.library) if args.save else None
    if engine == Engine.RIGID and args.save:
        raise BipedError("--save stores an engine's own orbit and gains; the design model's "
                         "are the library's (biped library build)")
    reports = []
    for name in names:
        report = analysis.gains_report(params, lib, name, args.dlqr, engine, progress(args))
        if out is not None:
            lib.gaits[name].engines[str(engine)] = report.pop("entry")
            save_library(lib, out)
            report["library"] = str(out)
        reports.append(report)
    data = reports[0] if len(reports) == 1 else {"gaits": reports}
    emit(data, args.json, text.gains if len(reports) == 1 else
         lambda d: "\n\n".join(text.gains(r) for r in d["gaits"]))


# ---- walks ---------------------------------------------------------------------------------
def parse_state(value: str | None):
    """A full 16-value state given on the command line as a JSON list or comma-separated."""
    if value is None:
        return None
    try:
        vals = json.loads(value) if value.strip().startswith("[") else \
            [float(v) for v in value.split(",")]
    except ValueError:
        raise BipedError(f"--state: expected 16 comma-separated numbers, got {value!r}") \
            from None
    from .model import as_state
    return as_state(vals, "--state")


def simulate(args) -> None:
    params, lib = load(args)
    count(args.steps, "--steps", MAX_STEPS)
    cond, mode = conditions(args, params)
    data, _ = experiments.perturbation_experiment(
        params, lib, args.gait, args.perturb_velocity, args.policy, args.steps,
        perturb_all=args.perturb_all, mode=mode, x0=parse_state(args.state),
        stop_on_violation=args.stop_on_violation, cond=cond)
    emit(data, args.json, text.simulate)


def demo(args) -> None:
    params, lib = load(args)
    count(args.steps, "--steps", MAX_STEPS)
    for name in args.gaits:
        data, _ = experiments.perturbation_experiment(params, lib, name, args.perturb_velocity,
                                                      args.policy, args.steps, mode=args.mode)
        print(f"\n{name}: {args.steps} steps, policy {args.policy}, {args.mode} mode, "
              f"{args.perturb_velocity} rad/s on dq3..dq8")
        print(text.simulate(data))


def transition_design(args) -> None:
    from .library import TransitionParams
    from .transition import design_xi
    params, lib = load(args)
    out = output_path(args.out, args.library) if args.save else None
    res = design_xi(params, lib.gait(args.source), lib.gait(args.target), maxiter=args.maxiter,
                    torque_bound=float("inf") if args.no_torque_bound else None)
    if out is not None:
        lib.set_transition(TransitionParams(args.source, args.target, res.xi, res.summary()))
        save_library(lib, out)
    emit({"from": args.source, "to": args.target, "xi": res.xi.tolist(), **res.summary(),
          **({"library": str(out)} if out is not None else {})}, args.json,
         text.transition_design)
    if not res.feasible:
        kept = f"; saved to {out} marked INFEASIBLE: it is never walked, plans route around " \
               f"it" if out is not None else ""
        raise ComputationError(f"no feasible xi for {args.source} -> {args.target}: "
                               f"{'; '.join(res.why_infeasible())}{kept}")


def transition_simulate(args) -> None:
    params, lib = load(args)
    count(args.steps, "--steps", MAX_STEPS, allow_none=True)
    cond, mode = conditions(args, params)
    data, _ = experiments.transition_experiment(params, lib, args.source, args.target,
                                                baseline=args.baseline, mode=mode,
                                                steps_after=args.steps,
                                                stop_on_violation=args.stop_on_violation,
                                                cond=cond)
    emit(data, args.json, text.transition)


# ---- studies -------------------------------------------------------------------------------
def reproduce(args) -> None:
    from .reproduce import find_block, replace_block
    from .reproduce import reproduce as run
    params, lib = load(args)
    if args.readme:
        find_block(Path(args.readme), "reproduction")         # before the work, not after
    out = output_dir(args.out)
    run(params, lib, out, progress=say)
    table = (out / "reproduction.md").read_text()
    print(table)
    if args.readme:
        replace_block(Path(args.readme), "reproduction", table)
        print(f"updated the reproduction table of {args.readme}")
    print(f"figures and tables in {out}/")


def report(args) -> None:
    from .report import build_report, outcome_line
    params = load_params(args.params)
    out = output_dir(args.out, "report folder")
    summary = build_report(args.log, out, params)
    if args.json:
        print(json.dumps(plain({k: v for k, v in summary.items() if k != "steps_table"}),
                         indent=2))
    else:
        from .report import format_table
        print(format_table(summary["steps_table"]))
        print(f"report in {args.out}/")
        print(outcome_line(summary))
    if not summary["complete"]:
        raise BipedError(f"the log {args.log} is damaged: {summary['damage']}; the report "
                         f"covers the {sum(summary['message_counts'].values())} messages "
                         f"before it")


def tradeoff(args) -> None:
    from . import tradeoff as T
    params, lib = load(args)
    lib.gait(args.gait)
    count(args.samples + 1, "--samples + 1", MAX_SAMPLES)
    if args.epsilons is not None and any(not e > 0 for e in args.epsilons):
        raise BipedError("every --epsilons value must be positive")
    cond, mode = conditions(args, params)
    out = output_dir(args.out, "trade-off folder") if args.out else None
    data = T.tradeoff(params, lib, args.gait, sizes(args.sizes), args.samples, args.seed,
                      args.dlqr, epsilons=args.epsilons, cond=cond, mode=mode)
    if out is not None:
        (out / "tradeoff.json").write_text(json.dumps(plain(data), indent=2))
        T.plot_tradeoff(data, out / "tradeoff.png")
        data["plot"] = str(out / "tradeoff.png")
    emit(data, args.json, text.tradeoff)


def robustness_cmd(args) -> None:
    from . import model_error as ME
    from .scheduler import check_policy
    params, lib = load(args)
    sweep = bool(args.model_error_sweep)
    if args.samples is None:
        args.samples = ME.SWEEP_SAMPLES if sweep else 24
    if args.steps is None:
        args.steps = ME.SWEEP_STEPS if sweep else 30
    count(args.samples, "--samples", MAX_SAMPLES)
    count(args.steps, "--steps", MAX_STEPS)
    gaits = lib.names() if args.gait == "all" else [lib.gait(args.gait).name]
    for gait in gaits:
        for policy in args.policy:
            check_policy(policy, list(lib.gait(gait).gains))
    cond, mode = conditions(args, params)
    if sweep:
        return model_error_sweep(args, params, lib, gaits, cond)
    out = output_dir(args.out, "robustness folder") if args.out else None
    maps = robustness.robustness_maps(params, lib, gaits, args.policy,
                                      sizes(args.sizes or robustness.ROBUSTNESS_SIZES),
                                      args.samples, args.seed, args.steps,
                                      args.all_velocities, mode, cond)
    data = {"gait": args.gait, "gaits": gaits, "seed": args.seed, "maps": maps,
            **experiments.conditions_summary(params, lib, cond, mode, gaits[0])}
    if out is not None:
        tol = params.feedback.convergence_tol
        name = "atlas" if args.gait == "all" else "robustness"
        (out / f"{name}.json").write_text(json.dumps(plain(data), indent=2))
        plot = robustness.plot_atlas if args.gait == "all" else robustness.plot_robustness
        plot(maps, out / f"{name}.png", tol)
        data["plot"] = str(out / f"{name}.png")
    emit(data, args.json, text.robustness)


def model_error_sweep(args, params, lib, gaits, cond) -> None:
    from . import model_error as ME
    if len(gaits) != 1:
        raise BipedError("--model-error-sweep maps one gait; name it with --gait")
    axes = ME.parse_axes(args.model_error_sweep)
    out = output_dir(args.out, "robustness folder") if args.out else None
    data = ME.sweep(params, lib, gaits[0], args.policy, axes, cond,
                    sizes(args.sizes or ME.SWEEP_SIZES), args.samples, args.seed, args.steps,
                    args.mode)
    if out is not None:
        (out / "model_error.json").write_text(json.dumps(plain(data), indent=2))
        ME.plot_sweep(data, out / "model_error.png")
        data["plot"] = str(out / "model_error.png")
    emit(data, args.json, text.sweep)


def bench(args) -> None:
    from . import bench as B
    params, lib = load(args)
    result = B.run(params, lib, args.only)
    print(json.dumps(plain(result), indent=2))
    B.check(result)


def stdout_closed() -> None:
    """The reader of stdout went away (``| head``): end quietly, as a filter does."""
    import os
    try:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    except OSError:
        pass
