"""What each ``biped`` subcommand does: read its inputs, call the core, print the result
(``text`` for people, one JSON object with ``--json``). The parser and the exit statuses are
``cli``'s."""
from __future__ import annotations

import json
import sys

from . import analysis, experiments, text
from .errors import BipedError, ComputationError
from .library import load_library, output_path, save_library
from .params import load_params
from .paths import LIBRARY_SPEC_FILE, read_yaml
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
                args.saturate, args.noise, args.noise_seed, args.gains, args.free_running,
                args.compensate_delay, args.observer, args.kalman)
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
    if not 1e-3 <= args.tolerance_factor <= 1e3:
        raise BipedError(f"--tolerance-factor must lie in [0.001, 1000], got "
                         f"{args.tolerance_factor}")
    lib = build_library(params, spec, progress=progress(args),
                        transitions=not args.no_transitions, tol_factor=args.tolerance_factor)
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
    orbits, missing = {}, {}
    if engine != Engine.RIGID:
        from .orbit_search import engine_orbits
        from .plants import PlantSpec
        orbits, missing = engine_orbits(params, PlantSpec(engine), lib, names, progress(args))
    reports = []
    for name in names:
        if engine != Engine.RIGID and name not in orbits:
            continue
        report = analysis.gains_report(params, lib, name, args.dlqr, engine, progress(args),
                                       orbits.get(name))
        entry = report.pop("entry", None)
        if out is not None:
            lib.gaits[name].engines[str(engine)] = entry
            save_library(lib, out)
            report["library"] = str(out)
        reports.append(report)
    data = reports[0] if len(reports) == 1 and not missing else \
        {"gaits": reports, "missing": missing}
    emit(data, args.json, text.gains if "missing" not in data else
         lambda d: "\n\n".join(text.gains(r) for r in d["gaits"]))
    stale = [n for n in missing if str(engine) in lib.gaits[n].engines]
    if out is not None and stale:          # computed from other settings: not this engine's
        for n in stale:
            del lib.gaits[n].engines[str(engine)]
        save_library(lib, out)
        say(f"removed the earlier {engine} orbits of {', '.join(stale)} from {out}")
    if missing:
        raise ComputationError(f"no {engine} orbit of " + "; ".join(
            f"{n} ({why})" for n, why in missing.items()))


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


def parse_args(parser, argv):
    """``parser.parse_args(argv)``; its own exits (``--help``, a usage error) flush stdout
    first, so that a reader gone away (``| head``) ends them quietly too."""
    try:
        return parser.parse_args(argv)
    except SystemExit:
        try:
            sys.stdout.flush()
        except BrokenPipeError:
            stdout_closed()
        raise


def exit_status(prog: str, work) -> int:
    """Run ``work()`` (returning a status, or None for 0) and turn how it ends into the exit
    status of ``prog`` with at most one line on stderr: bad input 2, a goal not reached 1,
    interrupted (Ctrl-C, SIGTERM, SIGHUP) 130, a closed pipe quiet, an internal error 1
    (``BIPED_DEBUG=1`` re-raises it for its traceback), a file error during the work 1 with
    the file's name."""
    try:
        code = work()
        sys.stdout.flush()
        return code or 0
    except BrokenPipeError:                     # the reader went away (| head): quietly
        stdout_closed()
        return 0
    except OSError as exc:
        if exc.filename is None:
            return internal_error(prog, exc)
        # Inputs and output folders are checked before the work begins: a file error now
        # is the machine's (a run folder deleted under a launch, a full disk).
        say(f"{prog}: failed: {exc.filename}: {exc.strerror or exc}")
        return 1
    except ComputationError as exc:             # valid input, a goal not reached
        say(f"{prog}: failed: {exc}")
        return 1
    except BipedError as exc:
        say(f"{prog}: error: {exc}")
        return 2
    except KeyboardInterrupt:                   # Ctrl-C, SIGTERM or SIGHUP (processes.run)
        say(f"{prog}: interrupted")
        return 130
    except Exception as exc:            # noqa: BLE001 - one line; BIPED_DEBUG=1 for more
        return internal_error(prog, exc)


def internal_error(prog: str, exc: Exception) -> int:
    """One line for an error no check foresaw, status 1; ``BIPED_DEBUG=1`` re-raises it for
    its traceback."""
    import os
    if os.environ.get("BIPED_DEBUG"):
        raise exc
    say(f"{prog}: internal error: {type(exc).__name__}: {exc} (BIPED_DEBUG=1 shows the "
        f"traceback)")
    return 1
