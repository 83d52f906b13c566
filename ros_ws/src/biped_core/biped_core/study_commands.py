"""What the study subcommands of ``biped`` do: the paper's reproduction, a run's report, the
basin of attraction and the maps over model error, Fig. 4's trade-off."""
from __future__ import annotations

import json
from pathlib import Path

from . import experiments, robustness, text
from .commands import MAX_SAMPLES, MAX_STEPS, conditions, count, emit, load, sizes
from .errors import BipedError
from .params import load_params
from .paths import output_dir
from .processes import say
from .serialize import plain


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


def study(args) -> None:
    """``biped study engines|model-error|misses``: a study's tables (Markdown and JSON), its
    figure, and with ``--readme`` its block of the README."""
    from . import engine_study, miss_study, model_error_study
    from .reproduce import find_block, replace_block
    name = args.study
    params, lib = load(args)
    if args.readme:
        find_block(Path(args.readme), name)                    # before the work, not after
    out = output_dir(args.out)
    if name == "engines":
        data = engine_study.run(params, lib, progress=None if args.quiet else say)
        table = engine_study.markdown(data)
    elif name == "misses":
        chosen = {"gait": args.gait, "policy": args.policy, "step": args.step}
        data = miss_study.run(params, lib, **{k: v for k, v in chosen.items() if v is not None})
        table = miss_study.markdown(data)
        miss_study.plot(data, out / f"{name}.png")
    else:
        data = model_error_study.run(params, lib)
        table = model_error_study.markdown(data)
        model_error_study.plot(data, out / f"{name}.png")
    (out / f"{name}.json").write_text(json.dumps(plain(data), indent=2))
    (out / f"{name}.md").write_text(table)
    print(json.dumps(plain(data), indent=2) if args.json else table)
    if args.readme:
        replace_block(Path(args.readme), name, table)
        say(f"updated the {name} block of {args.readme}")
    say(f"the study in {out}/")


def report(args) -> None:
    from .report import build_report, outcome_line, plant_line
    params = load_params(args.params)
    out = output_dir(args.out, "report folder")
    summary = build_report(args.log, out, params)
    if args.json:
        print(json.dumps(plain({k: v for k, v in summary.items() if k != "steps_table"}),
                         indent=2))
    else:
        from .report import format_table, free_running
        print(format_table(summary["steps_table"], free_running(summary.get("plant"))))
        print(f"report in {args.out}/")
        print(plant_line(summary["plant"]))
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
