"""``biped study model-error``: how far the plant may differ from the model before the
controller stops converging, for gait 1 from the paper's perturbation and for the demo's
transition gait 2 -> gait 1, under K1, K4 and the adaptive policy.

Each axis of ``AXES`` is swept on its own (``model_error``): the torso mass, both leg
masses, both leg lengths (relative errors), the measurement noise on the angles and on the
rates (sigma), and the torque delay (ticks). Gait 1 is walked from the seeded 0.03 rad/s
starts of ``model_error.sweep``; the transition from gait 2's reference, the request after
step 3, as one walk per point (one per seed of ``NOISE_SEEDS`` under noise). Convergence is
the step-to-step change below the tolerance (the settle tolerance under noise) with every
step physically valid by the plant's verdict. Each (walk, policy, axis) reports the range
around the design model over which every walk converges, and what failed just beyond it.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from . import experiments
from .library import GaitLibrary
from .model_error import SENSOR_AXES, point_conditions, sweep, walk_mode
from .parallel import pmap
from .params import Params
from .plants import Conditions

AXES = (("m3", tuple(np.round(np.linspace(-0.1, 0.1, 21), 6))),
        ("leg_mass", tuple(np.round(np.linspace(-0.1, 0.1, 21), 6))),
        ("leg_length", tuple(np.round(np.linspace(-0.03, 0.03, 13), 6))),
        ("noise_angle", (0.0, 3e-6, 1e-5, 2e-5, 3e-5, 1e-4)),
        ("noise_rate", (0.0, 3e-5, 1e-4, 2e-4, 3e-4, 1e-3)),
        ("delay", (0, 1, 2, 3, 4, 5, 6, 8, 10, 12)))
POLICIES = ("K1", "K4", "adaptive")
NOISE_SEEDS = 4
TRANSITION = ("gait2", "gait1", 3, 37)      # source, target, steps before and after


def transition_task(task) -> dict:
    """One transition walk under one point's conditions: converged (every step valid), its
    steps, its fall, its first violation."""
    params, lib, policy, cond, mode = task
    source, target, before, after = TRANSITION
    s, _ = experiments.transition_experiment(params, lib, source, target, steps_before=before,
                                             steps_after=after, mode=mode, policy=policy,
                                             record_dt=None, cond=cond)
    v = s["first_violation"]
    violation = f"step {v['step']}: {v['constraint']}" if v else None
    return {"converged": s["steps_to_converge"] is not None, "steps": s["steps_to_converge"],
            "fell": s["fell"], "violation": violation}


def _transition_sweep(params, lib: GaitLibrary, name: str, values) -> dict:
    tasks, owners = [], []
    for i, v in enumerate(values):
        cond = point_conditions(params, Conditions(), {name: v})
        mode = walk_mode(cond, None)
        seeds = range(NOISE_SEEDS) if cond.noise.active else range(1)
        for policy in POLICIES:
            for k in seeds:
                c = replace(cond, noise=replace(cond.noise, seed=k)) if cond.noise.active \
                    else cond
                tasks.append((params, lib, policy, c, mode))
                owners.append((policy, i))
    results = pmap(transition_task, tasks, desc=f"transition, {name}")
    by_policy = {}
    for p in POLICIES:
        cells = []
        for i, v in enumerate(values):
            mine = [r for r, o in zip(results, owners) if o == (p, i)]
            ok = sum(r["converged"] for r in mine)
            fail = next((r["fell"] or r["violation"] or "not converged" for r in mine
                         if not r["converged"]), None)
            cells.append({"point": {name: v}, "fraction_converged": ok / len(mine),
                          "samples": len(mine), "first_failure": fail})
        by_policy[p] = cells
    return {"names": [name], "values": [list(values)], "policies": list(POLICIES),
            "by_policy": by_policy}


def tolerated(cells: list[dict], values) -> dict:
    """The widest run of points around the design model (value 0) where every walk
    converged, and the first failure just beyond each end."""
    values = list(values)
    ok = [c["fraction_converged"] == 1.0 for c in cells]
    i0 = values.index(0) if 0 in values else int(np.argmin(np.abs(values)))
    if not ok[i0]:
        return {"low": None, "high": None, "below": cells[i0].get("first_failure"),
                "above": cells[i0].get("first_failure")}
    lo = hi = i0
    while lo > 0 and ok[lo - 1]:
        lo -= 1
    while hi < len(values) - 1 and ok[hi + 1]:
        hi += 1

    def beyond(i):
        if not 0 <= i < len(values):
            return None
        c = cells[i]
        return c.get("first_failure") or "not converged"
    return {"low": values[lo], "high": values[hi], "below": beyond(lo - 1),
            "above": beyond(hi + 1), "lowest_tried": values[0], "highest_tried": values[-1]}


def run(params: Params, lib: GaitLibrary) -> dict:
    """Every axis of ``AXES`` for both walks: the sweeps and, per policy, what is tolerated."""
    out: dict = {"axes": {n: list(v) for n, v in AXES}, "policies": list(POLICIES),
                 "walks": {}}
    walks = {"gait1": lambda n, v: sweep(params, lib, "gait1", list(POLICIES), [(n, list(v))]),
             "transition gait2 -> gait1": lambda n, v: _transition_sweep(params, lib, n, v)}
    for walk, fn in walks.items():
        sweeps = {n: fn(n, v) for n, v in AXES}
        out["walks"][walk] = {
            "sweeps": sweeps,
            "tolerated": {p: {n: tolerated(sweeps[n]["by_policy"][p], v) for n, v in AXES}
                          for p in POLICIES}}
    return out


def _range(t: dict, name: str) -> str:
    if t["low"] is None:
        return f"none ({t['below']})"
    if name in SENSOR_AXES or name == "delay":
        unit = "" if name == "delay" else (" rad" if name == "noise_angle" else " rad/s")
        return f"up to {t['high']:g}{unit}" + (f"; at the next: {t['above']}" if t["above"]
                                                else " (all tried)")
    span = f"{100 * t['low']:+.1f} % … {100 * t['high']:+.1f} %"
    ends = [f"below: {t['below']}" if t["below"] else "", f"above: {t['above']}"
            if t["above"] else ""]
    ends = "; ".join(e for e in ends if e)
    return span + (f" ({ends})" if ends else " (all tried)")


def markdown(study: dict) -> str:
    """One table per walk: the tolerated range of each axis per policy, and what failed
    beyond it."""
    names = [n for n, _ in AXES]
    lines = []
    for walk, w in study["walks"].items():
        lines += [f"**{walk}**", "", "| policy | " + " | ".join(names) + " |",
                  "|---|" + "---|" * len(names)]
        for p in study["policies"]:
            lines.append(f"| {p} | " + " | ".join(_range(w["tolerated"][p][n], n)
                                                  for n in names) + " |")
        lines.append("")
    return "\n".join(lines)


def plot(study: dict, path) -> None:
    """The fraction converging over each axis (columns), per walk and policy (rows)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    walks = list(study["walks"])
    fig, axes = plt.subplots(1, len(AXES), figsize=(3.0 * len(AXES), 1.0 + 0.45 * 3 *
                                                    len(walks)), squeeze=False)
    rows = [(w, p) for w in walks for p in study["policies"]]
    for ax, (name, values) in zip(axes[0], AXES):
        grid = np.array([[c["fraction_converged"] for c in
                          study["walks"][w]["sweeps"][name]["by_policy"][p]] for w, p in rows])
        im = ax.imshow(grid, vmin=0, vmax=1, cmap="viridis", aspect="auto")
        ax.set_xticks(range(len(values)), [f"{v:+.3g}" if name not in SENSOR_AXES else
                                           f"{v:.0e}" for v in values], rotation=70,
                      fontsize=7)
        ax.set_yticks(range(len(rows)), [f"{'gait1' if w == 'gait1' else 'transition'} {p}"
                                         for w, p in rows] if name == AXES[0][0] else [])
        ax.set_title(name, fontsize=9)
    fig.colorbar(im, ax=list(axes[0]), label="fraction converging, every step valid")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
