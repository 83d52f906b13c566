"""``biped reproduce --out DIR``: the paper's numerical results next to ours.

Writes ``reproduction.md`` and ``reproduction.json`` (Table 2, the convergence step counts
of section 4, the transition rows of Figs. 5-6) and the figures ``fig3_phase_portraits.png``,
``fig4_torques.png``, ``fig5_transition_phase_portraits.png`` and
``fig6_transition_torques.png``.
"""
from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from . import analysis, experiments, tradeoff
from .dlqr import READINGS
from .errors import ConfigError
from .library import GaitLibrary, TransitionParams
from .model import NQ
from .paths import PAPER_RESULTS_FILE, read_yaml
from .serialize import plain
from .transition import design_xi
from .walking import WalkResult

FIG4_POLICIES = ("K1", "K4", "adaptive")
JOINTS = ["q3 stance knee", "q4 stance hip pitch", "q5 stance hip roll", "q6 swing hip roll",
          "q7 swing hip pitch", "q8 swing knee"]


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _trajectory(result: WalkResult, steps: int | None = None):
    """Concatenated time, states and torques of the first ``steps`` steps."""
    t, X, U, t0 = [], [], [], 0.0
    for rec in result.steps[:steps]:
        t.append(t0 + rec.t)
        X.append(rec.x)
        U.append(rec.u)
        t0 += rec.duration
    return np.concatenate(t), np.vstack(X), np.vstack(U)


def phase_portraits(runs: dict[str, WalkResult], path: Path, title: str,
                    steps: int | None = None) -> None:
    """q_i against dq_i for i = 5..8, one curve per run, the initial point as a circle."""
    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(10, 8))
    for ax, i in zip(axes.flat, range(4, 8)):
        for label, res in runs.items():
            _, X, _ = _trajectory(res, steps)
            line, = ax.plot(X[:, i], X[:, NQ + i], lw=0.9, label=label)
            ax.plot(X[0, i], X[0, NQ + i], "o", mfc="none", color=line.get_color(), ms=8)
        ax.set_xlabel(f"q{i + 1} [rad]")
        ax.set_ylabel(f"dq{i + 1}/dt [rad/s]")
        ax.grid(alpha=0.3)
    axes[0, 0].legend()
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def torque_plot(runs: dict[str, WalkResult], path: Path, title: str, steps: int,
                first: int = 0) -> None:
    plt = _plt()
    fig, axes = plt.subplots(3, 2, figsize=(11, 9), sharex=True)
    for label, res in runs.items():
        sub = WalkResult(res.steps[first:first + steps], res.plans[first:first + steps], res.x0,
                         res.fell)
        t, _, U = _trajectory(sub)
        for j, ax in enumerate(axes.T.flat):
            ax.plot(t, U[:, j], lw=0.9, label=label)
    for j, ax in enumerate(axes.T.flat):
        ax.set_ylabel(f"u [N m]\n{JOINTS[j]}")
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    axes[0, 0].legend()
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _fmt_eigs(pairs) -> str:
    return ", ".join(f"{re:+.4f}" if abs(im) < 5e-5 else f"{re:+.4f}{im:+.4f}j"
                     for re, im in pairs)


def reproduce(params, lib: GaitLibrary, out: Path, progress=None) -> dict:
    say = progress or (lambda m: None)
    out.mkdir(parents=True, exist_ok=True)
    paper = read_yaml(PAPER_RESULTS_FILE, "paper results")
    result: dict = {"paper": paper}

    say("Table 2: gains and closed-loop eigenvalues of gait 1")
    gains = analysis.gains_report(params, lib, "gait1")
    result["table2"] = {n: {"paper": paper["table2"].get(n), "ours": gains["eigenvalues"][n],
                            "spectral_radius": gains["spectral_radius"][n]}
                        for n in gains["eigenvalues"]}

    ex = paper["experiment"]
    say(f"Section 4: {ex['perturbation']} rad/s on dq3..dq8, {ex['steps']} steps per policy")
    runs, conv = {}, {}
    for pol in ("K1", "K2", "K3", "K4", "adaptive", "none"):
        summ, res = experiments.perturbation_experiment(params, lib, ex["gait"],
                                                        ex["perturbation"], pol, ex["steps"],
                                                        record_dt=1e-3)
        runs[pol] = res
        conv[pol] = {"paper": paper["steps_to_converge"].get(pol), "ours":
                     summ["steps_to_converge"], "peak_torque_first5": summ["peak_torque_first5"],
                     "fell": summ["fell"], "gain_index_per_step":
                     summ["gain_index_per_step"][:12], **validity(summ)}
    result["steps_to_converge"] = conv
    phase_portraits({k: runs[k] for k in ("K1", "K4", "adaptive")},
                    out / "fig3_phase_portraits.png",
                    f"Fig. 3: gait 1 from {ex['perturbation']} rad/s on dq3..dq8 "
                    f"(circle: initial state)")
    torque_plot({k: runs[k] for k in ("K1", "K4", "adaptive")}, out / "fig4_torques.png",
                "Fig. 4: torques over the first five steps", steps=ex["torque_steps"])

    say("Fig. 4: effort against convergence, both readings of the DLQR")
    result["fig4"] = {}
    for reading in READINGS:
        to = tradeoff.tradeoff(params, lib, ex["gait"], sizes=(ex["perturbation"],),
                               reading=reading, policies=FIG4_POLICIES)
        result["fig4"][reading] = tradeoff.paper_rows(to, ex["perturbation"], FIG4_POLICIES)

    say("Section 4: transition gait 2 -> gait 1")
    trans = {}
    truns = {}
    variants = {"transition controller": None, "direct switch": "direct", "naive switch": "naive"}
    for label, base in variants.items():
        summ, res = experiments.transition_experiment(params, lib, "gait2", "gait1",
                                                      baseline=base, record_dt=1e-3)
        trans[label] = summ
        truns[label] = res
    say("transition without the torque bound (eqs. 25-26 alone)")
    free = design_xi(params, lib.gait("gait2"), lib.gait("gait1"), torque_bound=np.inf)
    lib_free = replace(lib, transitions={**lib.transitions, ("gait2", "gait1"): TransitionParams(
        "gait2", "gait1", free.xi, free.summary())})
    summ, res = experiments.transition_experiment(params, lib_free, "gait2", "gait1",
                                                  record_dt=1e-3)
    trans["transition controller, no torque bound"] = summ
    truns["transition controller, no torque bound"] = res
    k0 = trans["transition controller"]["request_after_step"]
    result["transition"] = {
        label: {"steps_to_converge": s["steps_to_converge"], "peak_torque": s["peak_torque"],
                "peak_torque_per_joint": s["peak_torque_per_joint"], "fell": s["fell"],
                "min_normal_force": s["min_normal_force"],
                "max_friction_ratio": s["max_friction_ratio"], **validity(s)}
        for label, s in trans.items()}
    result["transition_xi"] = {"ours": lib.transitions[("gait2", "gait1")].xi.tolist(),
                               "ours_no_torque_bound": free.xi.tolist(),
                               "paper": paper["transition"]["xi"]}
    result["nominal_peak_torque"] = trans["transition controller"]["peak_torque_before_request"]
    phase_portraits({k: truns[k] for k in ("transition controller", "direct switch")},
                    out / "fig5_transition_phase_portraits.png",
                    "Fig. 5: gait 2 -> gait 1 (circle: state at the request)",
                    steps=None)
    torque_plot(truns, out / "fig6_transition_torques.png",
                "Fig. 6: torques from the transition step on (gait 2 -> gait 1)", steps=6,
                first=k0)
    (out / "reproduction.json").write_text(json.dumps(plain(result), indent=2))
    (out / "reproduction.md").write_text(markdown(result))
    return result


def validity(summary: dict) -> dict:
    """The physical verdict of a walk summary, as the reproduction records it."""
    first = summary["first_violation"]
    return {"physically_valid": summary["physically_valid"],
            "first_violation": summary["violations_per_step"][first["step"] - 1][0]
            if first else None}


def _verdicts(runs: dict) -> str:
    """'valid: a; b. Not valid: c (reason)' for run label -> recorded verdict."""
    ok = [k for k, v in runs.items() if v["physically_valid"]]
    bad = [f"{k} ({v['first_violation'] or 'fell: ' + str(v.get('fell'))})"
           for k, v in runs.items() if not v["physically_valid"]]
    return "valid: " + "; ".join(ok) + (f". Not valid: {'; '.join(bad)}" if bad else "")


def markdown(r: dict) -> str:
    p = r["paper"]
    rows = ["| quantity | paper | ours |", "|---|---|---|"]
    for n, v in r["table2"].items():
        rows.append(f"| Table 2, {n}: three largest eigenvalues | "
                    f"{', '.join(f'{e:+.4f}' for e in v['paper'])} | {_fmt_eigs(v['ours'])} |")
    for n in ("K1", "K4", "adaptive", "K2", "K3", "none"):
        v = r["steps_to_converge"][n]
        ours = v["ours"] if v["ours"] else f"none in {p['experiment']['steps']}" + (
            " (fell)" if v["fell"] else "")
        rows.append(f"| steps to converge (2e-6), {n} | {v['paper'] if v['paper'] else '-'} | "
                    f"{ours} |")
    rows.append(f"| section 4 experiment: physically valid walks | - | "
                f"{_verdicts(r['steps_to_converge'])} |")
    for reading, f4 in r["fig4"].items():
        def trio(key, fmt):
            return " / ".join(fmt.format(f4[k][key]) for k in FIG4_POLICIES)
        head = f"Fig. 4, {reading} DLQR, first 5 steps, K1 / K4 / adaptive"
        rows.append(f"| {head}: peak deviation from the nominal torque [N m] | K4 obviously "
                    f"larger than K1; adaptive nearly the same as K1 | "
                    f"{trio('peak_deviation', '{:.2f}')} |")
        rows.append(f"| {head}: excess effort over nominal walking [N² m² s] | - | "
                    f"{trio('excess_effort', '{:+.3f}')} |")
        rows.append(f"| {head}: peak torque [N m] | - | {trio('peak_torque', '{:.2f}')} |")
        paper_steps = " / ".join(str(p["steps_to_converge"][k]) for k in FIG4_POLICIES)
        rows.append(f"| {head}: steps to converge | {paper_steps} | "
                    f"{trio('steps_to_converge', '{}')} |")
    t = r["transition"]
    tc = t["transition controller"]
    rows.append(f"| steps to transit, gait 2 -> gait 1 (from the request) | "
                f"{p['transition']['steps']} | {tc['steps_to_converge']} |")
    w = p["transition"]["peak_torque_with"]
    wo = p["transition"]["peak_torque_without"]
    for label in ("direct switch", "naive switch"):
        b = t[label]
        red = 100.0 * (1.0 - tc["peak_torque"] / b["peak_torque"])
        rows.append(f"| peak torque with / without transition controller [N m], vs {label} | "
                    f"{w} / {wo} (-{p['transition']['reduction_percent']} %) | "
                    f"{tc['peak_torque']:.2f} / {b['peak_torque']:.2f} ({-red:+.0f} %) |")
    nb = t["transition controller, no torque bound"]
    rows.append(f"| peak torque, transition controller of eqs. (25)-(26) without a torque bound "
                f"[N m] | {w} | {nb['peak_torque']:.2f} |")
    rows.append(f"| nominal peak torque of gait 2 [N m] | - | {r['nominal_peak_torque']:.2f} |")
    for label, b in t.items():
        rows.append(f"| {label}: max friction ratio / min normal force [N] | - | "
                    f"{b['max_friction_ratio']:.3f} / {b['min_normal_force']:.1f} |")
    xi = r["transition_xi"]
    def vec(v):
        return ", ".join(f"{a:+.4f}" for a in v)
    rows.append(f"| transitions: physically valid walks | - | {_verdicts(t)} |")
    rows.append(f"| xi, gait 2 -> gait 1 (shipped, with the torque envelope) | "
                f"{vec(xi['paper'])} | {vec(xi['ours'])} |")
    rows.append(f"| xi, gait 2 -> gait 1, no torque bound (the paper's problem) | "
                f"{vec(xi['paper'])} | {vec(xi['ours_no_torque_bound'])} |")
    return "\n".join(rows) + "\n"


def find_block(path: Path, name: str) -> tuple[str, int, int]:
    """The text of ``path`` and the span between ``<!-- name:begin -->`` and
    ``<!-- name:end -->``; ConfigError if the file cannot be read or has no such block."""
    try:
        doc = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read {path}: {getattr(exc, 'strerror', None) or exc}") \
            from None
    begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
    i, j = doc.find(begin), doc.find(end)
    if i < 0 or j < i:
        raise ConfigError(f"{path} has no {begin} ... {end} block to write the table into")
    return doc, i + len(begin), j


def replace_block(path: Path, name: str, text: str) -> None:
    """Replace what lies between ``<!-- name:begin -->`` and ``<!-- name:end -->``."""
    doc, i, j = find_block(path, name)
    path.write_text(doc[:i] + "\n" + text.strip() + "\n" + doc[j:])
