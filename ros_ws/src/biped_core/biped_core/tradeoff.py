"""Convergence speed against control effort (section 4, Fig. 4): the trade-off Algorithm 1
is designed for, measured over perturbation sizes and gain policies.

For each policy and size the section-4 experiment is walked (the size added to each of
dq3..dq8 of the gait's x*; with ``samples``, seeded random directions of the same norm as
well), and the first ``window`` steps (Fig. 4's five) are measured against nominal
walking: the effort int ||u||^2 dt (integrated with the step, to the solver's tolerance),
its excess over nominal walking, the peak torque, and the peak deviation from the gait's
own torque at the same phase, max |u(t) - u_nominal(theta(t))|.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .dlqr import FULL, READINGS, REDUCED, dlqr_gains
from .errors import InputError
from .experiments import perturbed_state, walk_setup
from .gait import nominal_step
from .hybrid import Simulator
from .library import GaitLibrary
from .model import NQ, NX, PHASE_ROW
from .modes import SimMode, StepMode
from .parallel import pmap
from .poincare import jacobians
from .scheduler import ADAPTIVE, NO_FEEDBACK
from .settings import StepSettings
from .walking import walk

DEFAULT_SIZES = (0.005, 0.01, 0.02, 0.03, 0.05, 0.08)    # [rad/s] on each of dq3..dq8
RECORD_DT = 1e-3            # record grid of the measured window [s]
WALK_TOL = 1e-9             # integration tolerance of the walks


@dataclass(frozen=True)
class Nominal:
    """The gait's own step: its torque against the phase, and its effort."""

    theta: np.ndarray       # (N,) increasing over the step
    u: np.ndarray           # (N, 6)
    effort: float           # int ||u||^2 dt over one step [N^2 m^2 s]

    def torque_at(self, theta: np.ndarray) -> np.ndarray:
        """u_nominal at each phase (held at the ends outside the step's range)."""
        return np.column_stack([np.interp(theta, self.theta, self.u[:, j])
                                for j in range(self.u.shape[1])])


def nominal(params, lib: GaitLibrary, gait: str) -> Nominal:
    g = lib.gait(gait)
    st = StepSettings.from_params(params, g.step_duration, rtol=WALK_TOL, atol=WALK_TOL,
                                  cost=True)
    rec = nominal_step(Simulator.from_params(params), g.x_star, st, record_dt=RECORD_DT).step
    return Nominal(rec.x[:, :NQ] @ PHASE_ROW, rec.u.copy(), rec.torque_integral)


def gait_with_gains(params, lib: GaitLibrary, gait: str, reading: str) -> GaitLibrary:
    """A one-gait library whose K1..K4 are those of the DLQR ``reading``: the library's own
    for ``reduced``, recomputed from the 16-state DARE for ``full``."""
    if reading not in READINGS:
        raise InputError(f"unknown DLQR reading {reading!r}; expected one of "
                         f"{', '.join(READINGS)}")
    g = lib.gait(gait)
    if reading == FULL:
        lin = jacobians(params, g.x_star, StepSettings.from_params(params, g.step_duration))
        g = replace(g, gains=dlqr_gains(lin, params.feedback, FULL))
    return GaitLibrary({gait: g}, {}, path=lib.path)


def _walk_task(task) -> dict:
    params, lib, gait, policy, x0, steps, window, nom, mode, cond = task
    sim, settings, sup = walk_setup(params, lib, gait, policy, mode, WALK_TOL, None, cond)
    if mode == SimMode.CONTINUOUS:
        settings = replace(settings, cost=True)
        first = (window, replace(settings, record_dt=RECORD_DT))
    else:
        first = None                                # every tick is recorded
    res = walk(sim, sup, x0, steps, settings, first=first)
    head = res.steps[:window]
    effort = float(sum(r.effort for r in head))
    dev = max((float(np.max(np.abs(r.u - nom.torque_at(r.x[:, :NQ] @ PHASE_ROW))))
               for r in head), default=float("nan"))
    verdict = res.verdict(sim.spec.limits(params))
    conv = res.converged_at(sup)
    return {"steps_to_converge": conv if verdict.valid and res.fell is None else None,
            "effort": effort if len(head) == window else None,
            "excess_effort": effort - window * nom.effort if len(head) == window else None,
            "peak_torque": max((r.peak_torque for r in head), default=float("nan")),
            "peak_deviation": dev,
            "beta_norm_per_step": [float(np.linalg.norm(p.amplitude))
                                   if p.mode == StepMode.EVENT else 0.0 for p in res.plans],
            "gain_index_per_step": [p.gain_index for p in res.plans],
            "physically_valid": verdict.valid, "fell": res.fell,
            "first_violation": verdict.summary()["first_violation"]}


def starts(x_ref: np.ndarray, size: float, samples: int, seed: int) -> list[tuple[str, np.ndarray]]:
    """The paper's direction (``size`` on each of dq3..dq8), then ``samples`` seeded random
    directions of the same norm."""
    out = [("paper", perturbed_state(x_ref, size))]
    rng = np.random.default_rng(seed)
    for k in range(samples):
        d = rng.normal(size=NX - NQ - 2)
        x0 = np.array(x_ref, dtype=float)
        x0[NQ + 2:] += size * np.sqrt(d.size) * d / np.linalg.norm(d)
        out.append((f"random {k + 1}", x0))
    return out


def tradeoff(params, lib: GaitLibrary, gait: str, sizes=DEFAULT_SIZES, samples: int = 0,
             seed: int = 1, reading: str = REDUCED, policies=None, steps: int | None = None,
             window: int | None = None, epsilons=None, cond=None,
             mode: SimMode = SimMode.CONTINUOUS) -> dict:
    """One row per policy, size and start direction: steps to converge, effort, excess
    effort, peak torque, peak deviation, beta per step, physical validity. With
    ``epsilons`` the adaptive policy is walked once per value of Algorithm 1's epsilon
    (its rows say which), the other policies not at all."""
    from .paths import paper_experiment
    ex = paper_experiment()
    steps = ex["steps"] if steps is None else steps
    window = ex["torque_steps"] if window is None else window
    sub = gait_with_gains(params, lib, gait, reading)
    names = list(sub.gait(gait).gains)
    policies = list(policies or [*names, ADAPTIVE, NO_FEEDBACK])
    nom = nominal(params, sub, gait)
    variants = [(p, None) for p in policies] if epsilons is None else \
        [(ADAPTIVE, float(e)) for e in epsilons]
    tasks, keys = [], []
    for size in sizes:
        for label, x0 in starts(sub.gait(gait).x_star, float(size), samples, seed):
            for policy, eps in variants:
                p = params if eps is None else replace(
                    params, feedback=replace(params.feedback, algorithm_epsilon=eps))
                tasks.append((p, sub, gait, policy, x0, steps, window, nom, mode, cond))
                keys.append({"policy": policy, "size": float(size), "direction": label,
                             **({"epsilon": eps} if eps is not None else {})})
    rows = pmap(_walk_task, tasks, desc="tradeoff")
    from .experiments import conditions_summary
    return {"gait": gait, "dlqr": reading, "sizes": [float(s) for s in sizes],
            **conditions_summary(params, lib, cond, mode, gait),
            "samples": samples, "seed": seed, "window_steps": window, "steps": steps,
            "nominal_effort": window * nom.effort,
            "results": [{**k, **r} for k, r in zip(keys, rows)]}


def paper_rows(result: dict, size: float, policies=("K1", "K4", ADAPTIVE)) -> dict:
    """The rows of the paper's direction at ``size``, by policy."""
    return {r["policy"]: r for r in result["results"]
            if r["direction"] == "paper" and abs(r["size"] - size) < 1e-12
            and r["policy"] in policies}


def plot_tradeoff(result: dict, path) -> None:
    """Excess effort and peak deviation against steps to converge: one marker per policy,
    one colour per perturbation size (the paper's direction, filled; random ones, open)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    markers = {"K1": "o", "K2": "s", "K3": "^", "K4": "D", ADAPTIVE: "*", NO_FEEDBACK: "x"}
    sizes = result["sizes"]
    colours = {s: plt.cm.viridis(i / max(1, len(sizes) - 1)) for i, s in enumerate(sizes)}
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
    for ax, key, label in ((axes[0], "excess_effort", "excess effort over nominal walking, "
                            f"first {result['window_steps']} steps [N² m² s]"),
                           (axes[1], "peak_deviation", "peak |u − u_nominal(θ)|, first "
                            f"{result['window_steps']} steps [N m]")):
        for r in result["results"]:
            if r["steps_to_converge"] is None or r[key] is None:
                continue
            paper = r["direction"] == "paper"
            ax.scatter(r["steps_to_converge"], r[key], marker=markers.get(r["policy"], "o"),
                       s=70 if paper else 30, color=colours[r["size"]],
                       facecolors=None if paper else "none", alpha=0.9 if paper else 0.5)
        ax.set_xlabel("steps to converge (only walks that converge, every step valid)")
        ax.set_ylabel(label)
        ax.set_yscale("symlog", linthresh=1e-3 if key == "excess_effort" else 1e-2)
        ax.grid(alpha=0.3, which="both")
    handles = [plt.Line2D([], [], marker=m, ls="", color="k", label=p)
               for p, m in markers.items()]
    handles += [plt.Line2D([], [], marker="o", ls="", color=c, label=f"{s:g} rad/s")
                for s, c in colours.items()]
    axes[1].legend(handles=handles, fontsize=8, ncol=2, loc="best")
    fig.suptitle(f"Convergence against effort, {result['gait']}, {result['dlqr']} DLQR "
                 f"(Fig. 4's trade-off)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
