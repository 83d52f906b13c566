"""The basin of attraction, estimated: seeded random velocity perturbations of growing size,
walked under a gain policy, counted as converged only when no step breaks a physical
constraint (``constraints``): a walk through the floor or on a lifting foot is no walk.

One sweep (``parallel.pmap``) covers every gait, policy and start asked for, so the maps of a
whole library (the atlas) run as one parallel job.
"""
from __future__ import annotations

import numpy as np

from .experiments import orbit_carry, walk_setup
from .library import GaitLibrary
from .model import NX
from .modes import SimMode
from .parallel import pmap
from .walking import walk

ROBUSTNESS_SIZES = (0.05, 0.1, 0.2, 0.3, 0.5, 0.8)     # perturbation sizes [rad/s]
WALK_TOL = 1e-9                                        # integration tolerance of the walks


def directions(seed: int, sizes, samples: int, dim: int) -> list[tuple[float, np.ndarray]]:
    """(size, unit direction) of every start, drawn from one seeded generator, in order."""
    rng = np.random.default_rng(seed)
    out = []
    for s in sizes:
        for _ in range(samples):
            d = rng.normal(size=dim)
            out.append((float(s), d / np.linalg.norm(d)))
    return out


def start_task(task) -> dict:
    """One seeded start, walked: whether it converged with every step valid, its steps to
    converge, its fall, its first violation, and the orbit it ended on (its distance to the
    gait's reference, its last step-to-step change). ``task``: (params, library, gait,
    policy, steps, x0, mode, conditions)."""
    params, lib, gait, policy, steps, x0, mode, cond = task
    sim, settings, sup = walk_setup(params, lib, gait, policy, mode, WALK_TOL, None, cond)
    res = walk(sim, sup, x0, steps, settings, stop_when_converged=True,
               carry=orbit_carry(lib, cond, gait, settings))
    conv = res.converged_at(sup)
    first = res.verdict(sim.spec.limits(params)).first
    violation = first[1].message(first[0]) if first else None
    errs, changes = res.errors(sup.reference), res.changes()
    return {"converged": conv is not None and res.fell is None and violation is None,
            "steps": conv, "fell": res.fell, "violation": violation,
            "orbit_distance": errs[-1] if errs else None,
            "final_step_change": changes[-1] if changes else None}


def tally(results: list[dict]) -> dict:
    """The counts of a set of starts: converged (every step valid), fell, broke a constraint
    without falling, walked every step validly without converging."""
    ok = [r for r in results if r["converged"]]
    falls = sum(1 for r in results if r["fell"])
    broke = sum(1 for r in results if r["violation"] and not r["fell"])
    failures = [r["fell"] or r["violation"] for r in results if r["fell"] or r["violation"]]
    return {"fraction_converged": len(ok) / len(results), "converged": len(ok),
            "samples": len(results), "falls": falls, "constraint_violations": broke,
            "unconverged": len(results) - len(ok) - falls - broke,
            "median_steps_to_converge": float(np.median([r["steps"] for r in ok]))
            if ok else None,
            "median_orbit_distance": float(np.median([r["orbit_distance"] for r in ok]))
            if ok else None,
            "first_violations": [r["violation"] for r in results if r["violation"]][:3],
            "first_failure": failures[0] if failures else None}


def robustness_maps(params, lib: GaitLibrary, gaits: list[str], policies: list[str],
                    sizes=ROBUSTNESS_SIZES, samples: int = 24, seed: int = 1, steps: int = 30,
                    all_velocities: bool = False, mode: SimMode = SimMode.CONTINUOUS,
                    cond=None) -> list[dict]:
    """One map per (gait, policy): for each size s, ``samples`` seeded random directions d
    in the velocity space of dq3..dq8 (or of all dq), start at x* + s d (|d| = 1; x* of the
    mode, and the engine's own where the library holds it, as ``model_error.sweep``), walk up
    to ``steps`` steps, and count the starts that converge (the convergence tolerance of
    the parameter file) without a fall and without breaking a physical constraint."""
    dim = 8 if all_velocities else 6
    starts = directions(seed, sizes, samples, dim)
    tasks, owners = [], []
    engine = cond.plant.engine if cond is not None else "rigid"
    refs = lib.references(mode, params.control.control_rate, engine)
    for gait in gaits:
        g = lib.gait(gait)
        sub = GaitLibrary({gait: g}, {}, path=lib.path)     # what a task needs, no more
        for policy in policies:
            for s, d in starts:
                x0 = refs[gait].copy()      # the walk's reference: the engine's own orbit
                x0[NX - dim:] += s * d
                tasks.append((params, sub, gait, policy, steps, x0, mode, cond))
                owners.append((gait, policy, s))
    results = pmap(start_task, tasks, desc="robustness")
    maps = []
    for gait in gaits:
        for policy in policies:
            per_size = [{"size": s, **tally([r for r, o in zip(results, owners)
                                             if o == (gait, policy, float(s))])}
                        for s in sizes]
            maps.append({"gait": gait, "policy": policy, "seed": seed, "steps": steps,
                         "perturbed": "dq1..dq8" if all_velocities else "dq3..dq8",
                         "sizes": list(sizes),
                         "fraction_converged": [p["fraction_converged"] for p in per_size],
                         "per_size": per_size})
    return maps


def robustness_map(params, lib: GaitLibrary, gait: str, policy: str = "adaptive",
                   sizes=ROBUSTNESS_SIZES, samples: int = 24, seed: int = 1,
                   steps: int = 30, all_velocities: bool = False, mode=SimMode.CONTINUOUS,
                   cond=None) -> dict:
    """The map of one gait under one policy (``robustness_maps``)."""
    return robustness_maps(params, lib, [gait], [policy], sizes, samples, seed, steps,
                           all_velocities, mode, cond)[0]


def plot_robustness(maps: list[dict], path, tol: float) -> None:
    """Fraction of converging starts against the perturbation size, one curve per map."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for m in maps:
        ax.plot(m["sizes"], m["fraction_converged"], "o-",
                label=f"{m['gait']}, {m['policy']}")
    ax.set_xlabel(f"velocity perturbation |d(dq)| on {maps[0]['perturbed']} [rad/s]")
    ax.set_ylabel(f"fraction converging to {tol:g}, every step valid")
    ax.set_ylim(-0.05, 1.05)
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title("Basin of attraction (random directions, seeded)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_atlas(maps: list[dict], path, tol: float) -> None:
    """The atlas: for each policy a heat map of gait (by step length) against perturbation
    size, coloured by the fraction of starts that converge with every step valid."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    policies = list(dict.fromkeys(m["policy"] for m in maps))
    gaits = list(dict.fromkeys(m["gait"] for m in maps))
    sizes = maps[0]["sizes"]
    fig, axes = plt.subplots(1, len(policies), figsize=(1.2 + 0.9 * len(sizes) * len(policies),
                                                        0.45 * len(gaits) + 1.6), squeeze=False)
    for ax, policy in zip(axes[0], policies):
        grid = np.array([[p["fraction_converged"] for p in m["per_size"]]
                         for g in gaits for m in maps if m["gait"] == g and m["policy"] == policy])
        im = ax.imshow(grid, vmin=0.0, vmax=1.0, cmap="viridis", aspect="auto")
        for i in range(grid.shape[0]):
            for j in range(grid.shape[1]):
                ax.text(j, i, f"{grid[i, j]:.2f}", ha="center", va="center", fontsize=7,
                        color="w" if grid[i, j] < 0.6 else "k")
        ax.set_xticks(range(len(sizes)), [f"{s:g}" for s in sizes])
        ax.set_yticks(range(len(gaits)), gaits)
        ax.set_xlabel(f"perturbation on {maps[0]['perturbed']} [rad/s]")
        ax.set_title(policy)
    fig.colorbar(im, ax=axes[0].tolist(), label=f"fraction converging to {tol:g}, every step "
                 f"valid")
    fig.suptitle("Robustness atlas of the gait library (seeded random directions)")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
