"""``biped-ros launch``: what a launch's options make of the system, the run, and how it ends.

The options become the nodes' parameters (``node_parameters``): the simulator gets the plant
(its engine, its own robot, a torque delay, saturation, lockstep or free-running), the
controller its sensor path (measurement noise) and an artificial compute delay, the gait
manager whose orbits and gains it walks with and how it judges convergence, the recorder
its log. Everything is checked before any process starts (bad input: status 2, and no run
folder is left). The exit status (``outcome``) is the README's table: 0 a scenario that
ended with STEP_LIMIT, every step physically valid and every scripted call answered as it
expected; 1 a run that went wrong; 2 bad input; 130 interrupted.
"""
from __future__ import annotations

import os
from datetime import datetime
from pathlib import Path

import yaml

from biped_bringup import topics as T
from biped_bringup.tools.scenario import Scenario, load_scenario
from biped_core.errors import BipedError, InputError
from biped_core.processes import say


def requested_domain(domain_id: int | None) -> int | None:
    """The domain asked for: --domain-id, else this shell's ROS_DOMAIN_ID, else None."""
    if domain_id is not None:
        return domain_id
    env = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if not env:
        return None
    try:
        return int(env)
    except ValueError:
        raise InputError(f"ROS_DOMAIN_ID={env!r} is not an integer") from None


def check_inputs(args):
    """Every input of a launch, read and checked before anything starts: (scenario, the
    parameter and library files for the nodes, the plant's conditions)."""
    from biped_bringup.tools.system import check_loop_cpu
    from biped_core.library import load_library
    from biped_core.params import load_params
    from biped_core.plants import conditions
    scenario = load_scenario(args.scenario) if args.scenario else None
    params = load_params(args.params)
    library = load_library(args.library)
    (scenario or Scenario()).check(library, args.scenario or "scenario")
    cond = conditions(params, args.engine, args.plant_params, args.model_error,
                      args.delay_ticks, args.saturate, args.noise, args.noise_seed, args.gains,
                      compensate_delay=args.compensate_delay)
    if cond.plant.engine != "rigid":
        params.require_mujoco()
        if args.gains == "own":
            missing = [n for n, who in library.gains_source(
                cond.plant.engine, params.control.control_rate).items() if who == "rigid"]
            if (scenario or Scenario()).gait in missing:
                say(f"biped-ros: the library holds no {cond.plant.engine} orbit of "
                    f"{(scenario or Scenario()).gait}: it walks with the design model's gains")
    if args.foxglove is not None:
        from biped_bringup.log.live import check_port
        if args.no_record:
            raise InputError("--foxglove serves what the recorder records: it cannot be used "
                             "with --no-record")
        check_port(args.foxglove)
    for name in ("controller_delay", "controller_jitter"):
        if not 0.0 <= getattr(args, name) <= 1.0:
            raise InputError(f"--{name.replace('_', '-')} must lie in [0, 1] s")
    check_loop_cpu(args.loop_cpu)
    return scenario, params, cond


def node_parameters(args, scenario: Scenario | None, cond, out: Path) -> dict[str, dict]:
    """The parameters of each node for this launch (beyond their config files)."""
    sc = scenario or Scenario()
    files = {}
    if args.params:
        files["params_file"] = str(Path(args.params).resolve())
    if args.library:
        files["library_file"] = str(Path(args.library).resolve())
    spec, noise = cond.plant, cond.noise
    plant_file = ""
    if spec.values:                         # the plant's own robot, written into the run
        plant_file = str((out / "plant.yaml").resolve())
        own = dict(spec.values)
        doc = {"robot": {k: v for k, v in own.items() if k != "mu"}}
        if "mu" in own:
            doc["limits"] = {"mu": own["mu"]}
        Path(plant_file).write_text("# The plant of this run (biped-ros launch)\n" +
                                    yaml.safe_dump({k: v for k, v in doc.items() if v}))
    orbit = str(spec.engine) if spec.engine != "rigid" and cond.gains == "own" else "rigid"
    sensor = {"noise_angle": noise.angle, "noise_rate": noise.rate, "noise_seed": noise.seed}
    return {
        T.SIM_NODE: {"autostart": False, "gait": sc.gait,
                     "lockstep": not (sc.free_running or args.free_running),
                     "max_steps": sc.steps if scenario else 0,
                     "breakpoints": sc.breakpoints or [0],
                     "stats_file": str((out / "sim_stats.json").resolve()),
                     "engine": str(spec.engine), "plant_params": plant_file,
                     "torque_delay_ticks": spec.delay_ticks, "saturate_torque": spec.saturate,
                     **files},
        T.MANAGER_NODE: {"gain_policy": sc.policy, "orbit": orbit,
                         "convergence": "reference" if cond.known_orbit else "step-to-step",
                         "settle": bool(sc.free_running or args.free_running),
                         **sensor, **files},
        T.CONTROLLER_NODE: {**{k: v for k, v in files.items() if k == "params_file"},
                            **sensor, "artificial_delay": args.controller_delay,
                            "artificial_jitter": args.controller_jitter,
                            "compensate_delay": cond.compensate_delay,
                            "stats_file": str((out / "controller_stats.json").resolve())},
        T.RECORDER_NODE: {"foxglove_port": args.foxglove or 0},
    }


def run_folder(out: str | None) -> tuple[Path, bool]:
    """The run's folder (checked for writing) and whether it existed before."""
    from biped_core.paths import output_dir
    path = Path(out or Path("runs") / datetime.now().strftime("%Y%m%d-%H%M%S"))
    existed = path.exists()
    return output_dir(path, "run folder"), existed


def outcome(result: dict | None, failure: str | None, interrupted: bool, scenario,
            violations: list[str]) -> tuple[int, str | None]:
    """The exit status of a launch, and its one line (None for a clean 0)."""
    if failure is not None:
        return 1, f"the run failed: {failure}"
    if result is not None:
        if result["status"] != "STEP_LIMIT":
            return 1, f"the run failed: {result['status']}: {result['reason']}"
        if not result["physically_valid"]:
            return 1, (f"the run broke a physical limit ({len(result['violations'])} "
                       f"violation(s)), first: {result['violations'][0]}")
        odd = [c for c in result["calls"] if not c.get("as_expected", True)]
        if odd:
            c = odd[0]
            got = "accepted" if c["response"].get("accepted", c["response"].get("success")) \
                else "REJECTED"
            return 1, (f"the scenario did not run as written: after step {c['after_step']}, "
                       f"{c['call']} {c['args']} was {got}: {c['response'].get('message', '')}")
    if interrupted and scenario is not None:
        return 130, "interrupted before the scenario ended"
    if violations:
        return 1, (f"the walk broke a physical limit ({len(violations)} violation(s)), "
                   f"first: {violations[0]}")
    return 0, None


def explain_failure(error: BipedError, out: Path, existed: bool):
    """A launch refused before its nodes ran leaves no run folder of its own."""
    try:
        if not existed and not any(out.iterdir()):
            out.rmdir()
    except OSError:
        pass
    raise error


def run(args) -> int:
    """A whole launch: check, start, run (a scenario, or a walk until a signal), stop,
    check the log, report; its exit status."""
    import rclpy

    from biped_bringup.nodeutil import init_rclpy
    from biped_bringup.tools.client import Client, run_scenario
    from biped_bringup.tools.domains import check_domain, claim
    from biped_bringup.tools.system import System, loop_placement, loop_priority, pin_loop
    from biped_core.mcaplog import empty_log
    from biped_core.processes import LatencyRequest
    scenario, _, cond = check_inputs(args)
    requested = requested_domain(args.domain_id)
    if requested is not None:
        check_domain(requested)                         # before any folder is made
    out, existed = run_folder(args.out)
    try:
        lock = claim(requested)
        overrides = node_parameters(args, scenario, cond, out)
    except BipedError as exc:
        explain_failure(exc, out, existed)
    lockstep = overrides[T.SIM_NODE]["lockstep"]
    cpu, cpu_lock = pin_loop(args.loop_cpu, lockstep)
    domain = lock.domain
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    say(f"biped-ros: ROS_DOMAIN_ID={domain}, localhost discovery; output in {out}/", err=False)
    if args.foxglove is not None:
        from biped_bringup.log.live import HOST
        say(f"biped-ros: live view for Foxglove's app: Open connection → Foxglove WebSocket → "
            f"ws://{HOST}:{args.foxglove}", err=False)
    if args.domain_id is None and not os.environ.get("BIPED_QUIET_DOMAIN"):
        say(f"biped-ros: to talk to this run from another shell: export ROS_DOMAIN_ID={domain}",
            err=False)
    placement = loop_placement(args.loop_cpu, cpu, lockstep, args.loop_layout)
    latency = None if args.cpu_latency is None else LatencyRequest(args.cpu_latency)
    for line in (placement, latency and latency.describe()):
        if line:
            say(f"biped-ros: {line}", err=False)
    system = System(out, domain, overrides, record=not args.no_record,
                    rt_priority=loop_priority(args.rt_priority, lockstep), loop_cpu=cpu,
                    loop_layout=args.loop_layout)
    init_rclpy()
    client = Client("biped_launcher")
    result, failure, interrupted = None, None, False
    try:
        system.start()
        client.wait_ready(system)
        refused = system.make_realtime()
        if refused:
            say(f"biped-ros: real-time scheduling is not permitted here (SCHED_FIFO needs root, "
                f"CAP_SYS_NICE or an rtprio limit, ulimit -r): {', '.join(refused)} run at "
                f"normal priority", err=False)
        say("biped-ros: all nodes ready", err=False)
        if scenario is None:
            failure = walk_until_stopped(client, system, Scenario().gait)
        else:
            (out / "scenario.yaml").write_text(Path(args.scenario).read_text())
            result = run_scenario(client, system, scenario, say=lambda m: say(m, err=False))
            say(f"biped-ros: {result['status']} after {result['steps']} steps "
                f"({result['sim_seconds']:.2f} s simulated in {result['wall_seconds']:.2f} s)"
                + (f": {result['reason']}" if result["reason"] else ""), err=False)
    except KeyboardInterrupt:
        interrupted = True
        say("biped-ros: stopping the nodes", err=False)
    except BipedError as exc:
        failure = str(exc)
    finally:
        client.destroy_node()
        rclpy.try_shutdown()
        unclean = system.stop()
        for claimed in (lock, cpu_lock, latency):
            if claimed is not None:
                claimed.release()
    for name, code in unclean.items():
        if failure is None or name not in failure:
            failure = failure or system.death(name, code)
            if name not in failure:
                say(f"biped-ros: {system.death(name, code, ' at the stop')}")
    if system.record and not system.log_path.is_file():
        if interrupted and failure is None:      # stopped while the recorder was starting
            say(f"biped-ros: interrupted before the recorder had written {system.log_path}")
            return 130
        failure = failure or f"the recorder wrote no log {system.log_path}"
    if interrupted and failure is None and system.record and empty_log(system.log_path):
        say(f"biped-ros: interrupted before anything was recorded: {system.log_path} holds no "
            f"message")
        return 130
    if args.report and system.record and system.log_path.is_file():
        failure = report(system.log_path, out, failure, args.params)
    elif system.record and system.log_path.is_file() and failure is None:
        failure = log_damage(system.log_path)
    code, line = outcome(result, failure, interrupted, scenario,
                         [m.reason for m in client.violations])
    if interrupted and system.record and system.log_path.is_file() and not args.report:
        say(f"biped-ros: log {system.log_path}", err=False)
    if line:
        say(f"biped-ros: {line}")
    return code


def attach(args) -> int:
    """``biped-ros scenario``: a scenario run against nodes started elsewhere (the compose
    file's containers) on this shell's domain, its simulator started with the scenario's
    ``breakpoints`` and ``max_steps``; run.json in ``--out``; the exit status of a launch."""
    import rclpy

    from biped_bringup.nodeutil import init_rclpy
    from biped_bringup.tools.client import Client, Remote, run_scenario
    from biped_core.library import load_library
    scenario = load_scenario(args.scenario)
    scenario.check(load_library(args.library), args.scenario)
    out, _ = run_folder(args.out)
    init_rclpy()
    client = Client("biped_scenario")
    remote = Remote(out, record=not args.no_record)
    try:
        client.wait_ready(remote, args.timeout)
        say("biped-ros: all nodes ready", err=False)
        result = run_scenario(client, remote, scenario, say=lambda m: say(m, err=False))
    finally:
        client.destroy_node()
        rclpy.try_shutdown()
    say(f"biped-ros: {result['status']} after {result['steps']} steps"
        + (f": {result['reason']}" if result["reason"] else ""), err=False)
    code, line = outcome(result, None, False, scenario, [])
    if line:
        say(f"biped-ros: {line}")
    return code


def walk_until_stopped(client, system, gait: str) -> str | None:
    """Walk ``gait`` until a signal (KeyboardInterrupt); returns why the run failed if it
    did first: a node that died, or a run that ended by itself (a fall, a fault, a lockstep
    timeout, another run's traffic). Each broken physical constraint is printed."""
    from biped_bringup.tools.system import STATUS_NAMES
    from biped_interfaces.srv import ResetSimulation
    r = client.call("reset", ResetSimulation.Request(gait=gait), timeout=30.0)
    if not r.success:
        return f"reset refused: {r.message}"
    say(f"biped-ros: walking {gait} ({r.message}); Ctrl-C to stop", err=False)
    seen = 0
    while True:
        client.spin(0.2)
        for m in list(client.violations)[seen:]:
            if m.run_id == r.run_id:
                say(f"biped-ros: {m.reason}")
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
    from biped_core.mcaplog import read_log
    try:
        log = read_log(log_path, decode=False, topics=())    # read through, nothing kept
    except BipedError as exc:
        return str(exc)
    return None if log.complete else f"the log {log_path} is damaged: {log.damage}"


def report(log_path: Path, out: Path, failure: str | None,
           params: str | None = None) -> str | None:
    """Build the run's report from its log; a damaged log is a failure of its own."""
    from biped_core.params import load_params
    from biped_core.report import (
        build_report,
        format_table,
        free_running,
        outcome_line,
        plant_line,
    )
    try:
        summary = build_report(log_path, out / "report", load_params(params))
    except BipedError as exc:
        return failure or f"no report: {exc}"
    say(format_table(summary["steps_table"], free_running(summary.get("plant"))), err=False)
    say(f"biped-ros: report: {plant_line(summary['plant'])}", err=False)
    say(f"biped-ros: report: {outcome_line(summary)}", err=False)
    say(f"biped-ros: log {log_path}, report {out / 'report'}/", err=False)
    if not summary["complete"] and failure is None:
        return f"the log {log_path} is damaged: {summary['damage']}"
    return failure
