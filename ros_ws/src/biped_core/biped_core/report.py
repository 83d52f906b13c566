"""``biped report LOG.mcap --out DIR``: a run's report, rebuilt from its MCAP log alone.

Writes ``summary.json``, ``steps.md`` (the per-step table), ``phase_portraits.png``,
``torques.png`` and ``convergence.png``.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .analysis import jsonable
from .mcaplog import Log, read_log

MODES = {0: "event", 1: "transition", 2: "nominal"}
STATUS = {0: "IDLE", 1: "RUNNING", 2: "FALLEN", 3: "CONSTRAINT_VIOLATED", 4: "LOCKSTEP_TIMEOUT",
          5: "STEP_LIMIT", 6: "PAUSED"}


def _stamp(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def _last_run(log: Log) -> list:
    """Impact events of the last reset in the log (step 0 starts a run)."""
    impacts = [m.msg for m in log.topic("/biped/impact")]
    starts = [i for i, m in enumerate(impacts) if m.step_index == 0]
    return impacts[starts[-1]:] if starts else impacts


def step_table(log: Log) -> list[dict]:
    """One row per step: gait, mode, gain index, ||dx|| after it, peak torque, margins."""
    impacts = _last_run(log)
    t_start = _stamp(impacts[0]) if impacts else 0.0
    commands = {}
    for m in log.topic("/biped/step_command"):
        if _stamp(m.msg) >= t_start:
            commands[m.msg.step_index] = m.msg
    rows = []
    for ev in impacts:
        k = ev.step_index
        if k == 0:
            continue
        cmd, nxt = commands.get(k), commands.get(k + 1)
        rows.append({
            "step": k, "gait": cmd.gait if cmd else ev.gait,
            "mode": MODES.get(cmd.mode if cmd else ev.mode, "?"),
            "gain_index": int(cmd.gain_index) if cmd else None,
            "error_norm": float(nxt.error_norm) if nxt else None,
            "error_gait": nxt.gait if nxt else None,
            "peak_torque": float(ev.peak_torque), "min_normal_force": float(ev.min_normal_force),
            "max_friction_ratio": float(ev.max_friction_ratio),
            "step_length": float(ev.step_length), "step_duration": float(ev.step_duration),
            "time": _stamp(ev), "pre_impact_state": list(ev.pre_impact_state),
        })
    return rows


def format_table(rows: list[dict]) -> str:
    lines = ["| step | gait | mode | gain index | ‖δx‖ after the step (to gait) | "
             "peak torque [N m] |", "|---:|---|---|---:|---:|---:|"]
    for r in rows:
        err = (f"{r['error_norm']:.3e} ({r['error_gait']})" if r["error_norm"] is not None
               else "-")
        lines.append(f"| {r['step']} | {r['gait']} | {r['mode']} | {r['gain_index']} | {err} | "
                     f"{r['peak_torque']:.3f} |")
    return "\n".join(lines)


def _figures(log: Log, rows: list[dict], out: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    impacts = _last_run(log)
    t0 = _stamp(impacts[0]) if impacts else 0.0
    states = [m.msg for m in log.topic("/biped/state") if _stamp(m.msg) >= t0]
    torques = [m.msg for m in log.topic("/biped/torque_command") if _stamp(m.msg) >= t0]
    if states:
        X = np.array([list(s.q) + list(s.dq) for s in states])
        steps = np.array([s.step_index for s in states])
        fig, axes = plt.subplots(2, 2, figsize=(10, 8))
        for ax, i in zip(axes.flat, range(4, 8)):
            for k in np.unique(steps):
                sel = steps == k
                ax.plot(X[sel, i], X[sel, 8 + i], lw=0.8, color=plt.cm.viridis(k / steps.max()))
            ax.plot(X[0, i], X[0, 8 + i], "o", mfc="none", color="k", ms=8)
            ax.set_xlabel(f"q{i + 1} [rad]")
            ax.set_ylabel(f"dq{i + 1}/dt [rad/s]")
            ax.grid(alpha=0.3)
        fig.suptitle("Phase portraits (colour: step; circle: initial state)")
        fig.tight_layout()
        fig.savefig(out / "phase_portraits.png", dpi=110)
        plt.close(fig)
    if torques:
        t = np.array([_stamp(c) for c in torques]) - t0
        U = np.array([list(c.effort) for c in torques])
        fig, axes = plt.subplots(6, 1, figsize=(10, 11), sharex=True)
        for j, ax in enumerate(axes):
            ax.plot(t, U[:, j], lw=0.7)
            ax.set_ylabel(f"u{j + 3} [N m]")
            ax.grid(alpha=0.3)
            for r in rows:
                if r["mode"] != "event":
                    ax.axvline(r["time"] - t0, color="r", lw=0.6, alpha=0.5)
        axes[-1].set_xlabel("simulation time [s]")
        fig.suptitle("Torques (red lines: end of a transition step)")
        fig.tight_layout()
        fig.savefig(out / "torques.png", dpi=110)
        plt.close(fig)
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


def build_report(log_path: str | Path, out: str | Path, tol: float = 2e-6) -> dict:
    log = read_log(log_path)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = step_table(log)
    statuses = [m.msg for m in log.topic("/biped/status")]
    trans = [r["step"] for r in rows if r["mode"] == "transition"]
    first = trans[0] if trans else None
    conv = None
    if first is not None:
        conv = next((r["step"] for r in rows if r["step"] >= first and r["error_norm"] is not None
                     and r["error_norm"] < tol), None)
    summary = {
        "log": str(log_path), "complete": log.complete, "message_counts": log.counts(),
        "steps": len(rows), "transition_steps": trans,
        "converged_at_step": conv, "convergence_tol": tol,
        "peak_torque": max((r["peak_torque"] for r in rows), default=None),
        "min_normal_force": min((r["min_normal_force"] for r in rows), default=None),
        "max_friction_ratio": max((r["max_friction_ratio"] for r in rows), default=None),
        "final_status": STATUS.get(statuses[-1].status) if statuses else None,
        "final_reason": statuses[-1].reason if statuses else None,
        "violations": [s.reason for s in statuses if s.status == 3],
        "falls": [s.reason for s in statuses if s.status == 2],
        "steps_table": rows,
    }
    (out / "summary.json").write_text(json.dumps(jsonable(summary), indent=2))
    (out / "steps.md").write_text(format_table(rows) + "\n")
    _figures(log, rows, out)
    return summary
