"""``biped report LOG.mcap --out DIR``: a run's report, rebuilt from its MCAP log alone.

The report covers the last run of the log (the messages of its ``run_id``) and judges each
step by the physical constraints of ``constraints`` (with the limits of the parameter file),
from the margins the simulator recorded in each ImpactEvent.

Writes ``summary.json``, ``steps.md`` (the per-step table), ``phase_portraits.png``,
``torques.png`` (the physical joints, with the step boundaries), ``convergence.png``,
``footprints.png`` and ``walk.gif`` (``animation``).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from . import constraints as C
from .animation import (
    LoggedWalk,
    Ticks,
    logged_walk,
    physical_torques,
    plot_torques,
    stamp_seconds,
    write_footprints,
    write_walk_gif,
)
from .mcaplog import Log, read_log
from .model import BipedModel
from .modes import Convergence, RunStatus, StepMode
from .plants import PlantSpec
from .serialize import plain
from .walking import converged_at, first_below, step_changes

MODES = {0: "event", 1: "transition", 2: "nominal"}
# What the report reads of a log (the rest, markers, joint states and the clock, is counted
# but not kept; the 1 kHz topics are kept as columns (Ticks): a long run's log need not fit
# in memory).
REPORT_TOPICS = ("/biped/impact", "/biped/step_command", "/biped/state",
                 "/biped/torque_command", "/biped/status", "/biped/plant")


FIGURE_TICKS = 40_000      # states a report's figures draw at most (40 s of a run at 1 kHz)


def last_run(log: Log) -> int | None:
    """The run_id of the last reset in the log (its step-0 impact), or None."""
    starts = [m.msg.run_id for m in log.topic("/biped/impact") if m.msg.step_index == 0]
    return starts[-1] if starts else None


def run_messages(log: Log, topic: str, run: int | None) -> list:
    """The decoded messages of ``topic`` that belong to run ``run``."""
    return [m.msg for m in log.topic(topic) if run is None or m.msg.run_id == run]


def impact_values(ev) -> dict[str, float]:
    """The physical-constraint values of a step, as its ImpactEvent carries them."""
    # MuJoCo resolves an impact during the step it begins, so its step is judged on the
    # lift-off of its start (start_liftoff_velocity), as the simulator judged it; the rigid
    # map's is known at the step's end (liftoff_velocity).
    lift = ev.liftoff_velocity if not math.isnan(ev.liftoff_velocity) \
        else ev.start_liftoff_velocity
    out = {C.NORMAL_FORCE: ev.min_normal_force, C.FRICTION: ev.max_friction_ratio,
           C.SWING_FOOT: ev.min_swing_height, C.THETA_DOT: ev.min_theta_dot,
           C.LIFTOFF: lift, C.TORQUE: ev.peak_torque, C.SLIP: ev.stance_slip,
           C.STANCE_YAW: ev.stance_yaw}
    # NaN: not measured (no swing sample inside the step; slip and yaw on the rigid engines)
    return {k: v for k, v in out.items() if not math.isnan(v)}


def step_table(log: Log, limits: C.PhysicalLimits) -> list[dict]:
    """One row per step of the last run: gait and mode (its StepCommand), gain index, ||dx||
    after it, peak torque, margins, and the physical constraints it broke."""
    run = last_run(log)
    impacts = run_messages(log, "/biped/impact", run)
    commands = {m.step_index: m for m in run_messages(log, "/biped/step_command", run)}
    rows = []
    for ev in impacts:
        k = ev.step_index
        if k == 0:
            continue
        cmd, nxt = commands.get(k), commands.get(k + 1)
        rows.append({
            "step": k, "gait": cmd.gait if cmd else None,
            "mode": MODES.get(cmd.mode, "?") if cmd else None,
            "gain_index": int(cmd.gain_index) if cmd else None,
            "error_norm": float(nxt.error_norm) if nxt else None,
            "error_gait": nxt.gait if nxt else None,
            **C.keyed(impact_values(ev)),
            "step_length": float(ev.step_length), "step_duration": float(ev.step_duration),
            "deadline_misses": int(ev.deadline_misses), "saturated_ticks": int(ev.saturated_ticks),
            "violations": [m.message(k) for m in C.violations(impact_values(ev), limits)],
            "time": stamp_seconds(ev), "pre_impact_state": list(ev.pre_impact_state),
        })
    return rows


def plant_summary(msg) -> dict:
    """What the run's plant was (its PlantInfo): the engine, every value beside the design
    model's, the delay, saturation and lockstep."""
    values = {n: {"plant": p, "design": d} for n, p, d in
              zip(msg.names, msg.plant_values, msg.design_values)}
    return {"engine": msg.engine, "parameters": values,
            "differs": [n for n, v in values.items() if v["plant"] != v["design"]],
            "torque_delay_ticks": int(msg.torque_delay_ticks), "saturate": bool(msg.saturate),
            "lockstep": bool(msg.lockstep), "plant_params": msg.plant_params}


def plant_line(plant: dict | None) -> str:
    """The run's plant in one line."""
    if plant is None:
        return "plant: not in the log (a log of an earlier version)"
    own = [f"{n} {plant['parameters'][n]['plant']:.4g} (design "
           f"{plant['parameters'][n]['design']:.4g})" for n in plant["differs"]]
    extra = ([f"torque delay {plant['torque_delay_ticks']} ticks"]
             if plant["torque_delay_ticks"] else []) + \
        (["saturation"] if plant["saturate"] else []) + \
        ([] if plant["lockstep"] else ["free-running"])
    return "plant: engine " + ", ".join([plant["engine"]] + (own or ["the design model's robot"])
                                        + extra)


def outcome_line(summary: dict) -> str:
    """How the run ended, in one line: its end, a fall, a broken constraint or a fault."""
    status, reason = summary["final_status"], summary["final_reason"]
    if summary["falls"]:
        return f"the run FELL: {summary['falls'][0]}"
    broken = summary["violations"] or summary["violations_reported"]
    if broken:
        return f"the run broke a physical constraint: {broken[0]} (NOT physically valid)"
    if status not in ("STEP_LIMIT", "PAUSED", "RUNNING", None):
        return f"the run ended {status}: {reason}"
    conv = summary["converged_at_step"]
    tail = f"; converged at step {conv}" if conv else ""
    if conv and summary.get("convergence") == "step-to-step":
        tail += f" (settled: step-to-step change below {summary['convergence_tol']:g})"
    end = f"ended {status}" if status else "has no status in the log (stopped early)"
    return f"the run {end} after {summary['steps']} steps, every step physically valid{tail}"


def format_table(rows: list[dict], misses: bool = False) -> str:
    """The per-step table (with ``misses``, the free-running deadline misses of each step)."""
    extra = (" deadline misses |", "---:|") if misses else ("", "")
    lines = ["| step | gait | mode | gain index | ‖δx‖ after the step (to gait) | "
             "peak torque [N m] |" + extra[0] + " physically valid |",
             "|---:|---|---|---:|---:|---:|" + extra[1] + "---|"]
    for r in rows:
        err = (f"{r['error_norm']:.3e} ({r['error_gait']})" if r["error_norm"] is not None
               else "-")
        ok = "yes" if not r["violations"] else "NO: " + "; ".join(
            v.split(": ", 1)[1] for v in r["violations"])
        miss = f" {r['deadline_misses']} |" if misses else ""
        lines.append(f"| {r['step']} | {r['gait']} | {r['mode']} | {r['gain_index']} | {err} | "
                     f"{r['peak_torque']:.3f} |{miss} {ok} |")
    return "\n".join(lines)


def free_running(plant: dict | None) -> bool:
    """Whether a run's plant (its summary's ``plant``) ran free, on the wall clock."""
    return bool(plant) and not plant["lockstep"]


def own_orbit(plant: dict | None) -> bool:
    """Whether a run's rigid plant walks to an orbit of its own, not the library's reference
    (``PlantSpec.known_orbit``: a torque delay, a robot of its own beyond its friction): such
    a run converges by its step-to-step change, as the gait manager judges it. (Another
    engine's reference is its own orbit.)"""
    if not plant or plant["engine"] != "rigid":
        return False
    values = tuple((n, plant["parameters"][n]["plant"]) for n in plant["differs"])
    return not PlantSpec(values=values, delay_ticks=plant["torque_delay_ticks"]).known_orbit


def settled_at(rows: list[dict], first: int, tol: float, min_run: int) -> int | None:
    """The step from which the step-to-step change of x^- stays below ``tol`` to the end of
    the run, counted from the transition step ``first``: convergence in the sense the gait
    manager judges a free-running run by (its ticks are not deterministic, and its orbit,
    that of a one-tick computation delay, is not the reference), and a run on a plant with
    an orbit of its own (``own_orbit``)."""
    xs = [np.asarray(r["pre_impact_state"], dtype=float) for r in rows if r["step"] >= first - 1]
    if len(xs) < 2:
        return None
    return converged_at(step_changes(xs[0], xs[1:]), tol, Convergence.STEP, start=first,
                        min_run=min_run)


def walk_of_run(log: Log, run: int | None, states, params) -> tuple[BipedModel, LoggedWalk]:
    """The robot model and the world placement of ``run``'s walk, as the figures draw it
    (``states``: the run's TickArrays of /biped/state)."""
    commands = {m.step_index: m for m in run_messages(log, "/biped/step_command", run)}
    model = BipedModel(params.robot)
    return model, logged_walk(model, states, run_messages(log, "/biped/impact", run), commands)


def _figures(log: Log, rows: list[dict], out: Path, params, state_ticks: Ticks,
             torque_ticks: Ticks) -> int:
    """The report's figures; returns the number of frames of walk.gif."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    run = last_run(log)
    impacts = run_messages(log, "/biped/impact", run)
    t0 = stamp_seconds(impacts[0]) if impacts else 0.0
    # The figures draw at most FIGURE_TICKS states (every n-th tick of a longer run): a long
    # log's report then needs the memory of a short one's; the torques are drawn at the
    # states kept.
    states, torques = state_ticks.of_run(run, FIGURE_TICKS), torque_ticks.of_run(run)
    if len(states):
        X, steps = states.values, states.steps
        fig, axes = plt.subplots(2, 2, figsize=(10, 8))
        from matplotlib.collections import LineCollection
        ks = np.unique(steps)
        cuts = np.flatnonzero(np.diff(steps)) + 1          # one segment per step
        for ax, i in zip(axes.flat, range(4, 8)):
            lines = LineCollection(np.split(X[:, [i, 8 + i]], cuts), lw=0.8,
                                   colors=plt.cm.viridis(ks / steps.max()))
            ax.add_collection(lines)
            ax.autoscale()
            ax.plot(X[0, i], X[0, 8 + i], "o", mfc="none", color="k", ms=8)
            ax.set_xlabel(f"q{i + 1} [rad]")
            ax.set_ylabel(f"dq{i + 1}/dt [rad/s]")
            ax.grid(alpha=0.3)
        fig.suptitle("Phase portraits (colour: step; circle: initial state)")
        fig.tight_layout()
        fig.savefig(out / "phase_portraits.png", dpi=110)
        plt.close(fig)
    model, walk = walk_of_run(log, run, states, params)
    if len(torques) and len(states):
        t, U = physical_torques(walk, torques, t0)
        plot_torques(walk, t, U, out / "torques.png")
    if len(states):
        write_footprints(walk, out / "footprints.png")
        frames = write_walk_gif(model, walk, out / "walk.gif")
    else:
        frames = 0
    errs = [(r["step"], r["error_norm"]) for r in rows if r["error_norm"]]
    if errs:
        fig, ax = plt.subplots(figsize=(8, 4))
        ax.semilogy(*zip(*errs), "o-")
        ax.set_xlabel("step")
        ax.set_ylabel("||x_k - x*|| (gait aimed at next)")
        ax.grid(alpha=0.3, which="both")
        fig.tight_layout()
        fig.savefig(out / "convergence.png", dpi=110)
        plt.close(fig)
    return frames


def build_report(log_path: str | Path, out: str | Path, params) -> dict:
    """The report of a run from its log; ``params``: the parameter file of the run (its
    convergence tolerance and physical limits)."""
    limits = C.PhysicalLimits.from_params(params)
    states, torques = Ticks.states(), Ticks.torques()
    log = read_log(log_path, topics=REPORT_TOPICS,
                   slim={"/biped/state": states.add, "/biped/torque_command": torques.add})
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = step_table(log, limits)
    statuses = run_messages(log, "/biped/status", last_run(log))
    trans = [r["step"] for r in rows if r["mode"] == StepMode.TRANSITION]
    first = trans[0] if trans else None
    conv = None
    violations = [v for r in rows for v in r["violations"]]
    reported = [s.reason for s in statuses if s.status == RunStatus.CONSTRAINT_VIOLATED]
    valid = not violations and not reported
    plant = run_messages(log, "/biped/plant", last_run(log))
    plant = plant_summary(plant[-1]) if plant else None
    stochastic = free_running(plant)
    settle = stochastic or own_orbit(plant)
    tol, settle_steps = params.feedback.settling(stochastic)
    if first is not None and valid and settle:
        conv = settled_at(rows, first, tol, settle_steps)
    elif first is not None and valid:
        after = [r for r in rows if r["step"] >= first and r["error_norm"] is not None]
        k = first_below([r["error_norm"] for r in after], tol, start=0)
        conv = after[k]["step"] if k is not None else None
    summary = {
        "log": str(log_path), "complete": log.complete, "damage": log.damage,
        "plant": plant, "convergence": "step-to-step" if settle else "reference",
        "message_counts": log.counts(),
        "steps": len(rows), "transition_steps": trans,
        "converged_at_step": conv, "convergence_tol": tol,
        "peak_torque": max((r["peak_torque"] for r in rows), default=None),
        "min_normal_force": min((r["min_normal_force"] for r in rows), default=None),
        "max_friction_ratio": max((r["max_friction_ratio"] for r in rows), default=None),
        "final_status": RunStatus(statuses[-1].status).name if statuses else None,
        "final_reason": statuses[-1].reason if statuses else None,
        "physically_valid": valid, "violations": violations,
        "violations_reported": reported,
        "falls": [s.reason for s in statuses if s.status == RunStatus.FALLEN],
        "faults": [s.reason for s in statuses
                   if s.status in (RunStatus.FAULT, RunStatus.FOREIGN_TRAFFIC)],
        "steps_table": rows,
    }
    (out / "summary.json").write_text(json.dumps(plain(summary), indent=2))
    (out / "steps.md").write_text(format_table(rows, settle) + "\n")
    summary["walk_gif_frames"] = _figures(log, rows, out, params, states, torques)
    (out / "summary.json").write_text(json.dumps(plain(summary), indent=2))
    return summary
