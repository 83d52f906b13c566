"""How much the plant may differ from the model: maps over model error, noise and delay.

A sweep walks a gait from its reference plus the usual seeded velocity perturbations
(``robustness.directions``) under each policy, at each point of one axis or of a grid of
two, and counts the starts that converge with every step physically valid (by the plant's
own verdict). Convergence is the step-to-step change at every point, the design model's
included: a wrong plant converges to an orbit of its own, or to none, and the sweep judges
all points alike; each converged start's distance to the gait's reference is reported.
Every walk is one task of the one parallel map.

Axes (``AXES``): a relative error of any plant parameter (g, L1, L2, W, L3, m1, m2, m3, mu),
of both leg masses (``leg_mass``: m1 and m2) or both leg lengths (``leg_length``: L1 and
L2); the measurement noise sigma of the angles (``noise_angle``, rad) or the rates
(``noise_rate``, rad/s); the torque delay in ticks (``delay``).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from .errors import InputError
from .library import GaitLibrary
from .model import NX
from .modes import SimMode
from .parallel import pmap
from .params import PLANT_KEYS, plant_value
from .plants import Conditions, walks_sampled
from .robustness import directions, start_task, tally

GROUPS = {"leg_mass": ("m1", "m2"), "leg_length": ("L1", "L2")}
SENSOR_AXES = ("noise_angle", "noise_rate")
AXES = (*PLANT_KEYS, *GROUPS, *SENSOR_AXES, "delay")
MAX_POINTS = 200            # points per axis at most
SWEEP_SIZES = (0.03,)       # [rad/s] the paper's perturbation (section 4)
SWEEP_SAMPLES = 8           # seeded directions per size
SWEEP_STEPS = 40            # a wrong plant converges slowly: 34 steps at 1 % leg length


def parse_range(text: str, name: str) -> list[float]:
    """``A:B:N`` (N points from A to B) or ``v1,v2,...``; InputError otherwise."""
    try:
        if ":" in text:
            a, b, n = text.split(":")
            n = int(n)
            if not 1 <= n <= MAX_POINTS:
                raise ValueError
            vals = np.linspace(float(a), float(b), n).tolist()
        else:
            vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise InputError(f"sweep of {name}: {text!r} is not A:B:N (N in 1..{MAX_POINTS}) or a "
                         f"comma-separated list of numbers") from None
    if not all(np.isfinite(vals)):
        raise InputError(f"sweep of {name}: every value must be finite")
    if name == "delay" and any(v < 0 or v != int(v) for v in vals):
        raise InputError("sweep of delay: ticks are integers >= 0")
    if name in SENSOR_AXES and any(v < 0 for v in vals):
        raise InputError(f"sweep of {name}: a sigma is >= 0")
    if name not in SENSOR_AXES and name != "delay" and any(not -1 < v < 10 for v in vals):
        raise InputError(f"sweep of {name}: a relative error must lie in (-1, 10)")
    return vals


def parse_axes(items: list[str]) -> list[tuple[str, list[float]]]:
    """``[NAME=RANGE]`` or ``[NAME=RANGE, NAME=RANGE]`` (a grid) as (name, values) axes."""
    if len(items) not in (1, 2) or not all("=" in item for item in items):
        raise InputError("--model-error-sweep takes NAME=RANGE (RANGE: A:B:N or v1,v2,...), "
                         "or two of them for a grid")
    axes = []
    for item in items:
        name, rng = item.split("=", 1)
        if name not in AXES:
            raise InputError(f"--model-error-sweep: unknown axis {name!r}; expected one of "
                             f"{', '.join(AXES)}")
        axes.append((name, parse_range(rng, name)))
    if len(axes) == 2 and axes[0][0] == axes[1][0]:
        raise InputError("--model-error-sweep: the two axes must differ")
    return axes


def point_conditions(params, base: Conditions, point: dict[str, float]) -> Conditions:
    """``base`` with the deviations of one sweep point (what else ``base`` holds, its gains,
    its delay compensation and its observer, kept)."""
    spec, noise = base.plant, base.noise
    values = dict(spec.values)
    for name, v in point.items():
        if name == "delay":
            spec = replace(spec, delay_ticks=int(round(v)))
        elif name in SENSOR_AXES:
            noise = replace(noise, **{name.split("_")[1]: float(v)})
        else:
            for key in GROUPS.get(name, (name,)):
                values[key] = values.get(key, plant_value(params, key)) * (1.0 + v)
    kept = tuple((k, float(values[k])) for k in PLANT_KEYS if k in values
                 and float(values[k]) != plant_value(params, k))
    spec = replace(spec, values=kept)
    return replace(base, plant=spec, noise=noise, step_to_step=True)


def walk_mode(cond: Conditions, mode: SimMode | None) -> SimMode:
    """The mode a condition needs: sampled for what acts at the control rate."""
    sampled = walks_sampled(cond.plant, cond.noise.active) or bool(cond.compensate_delay) or \
        cond.estimated
    return SimMode(mode) if mode is not None else (SimMode.SAMPLED if sampled
                                                   else SimMode.CONTINUOUS)


def sweep(params, lib: GaitLibrary, gait: str, policies: list[str],
          axes: list[tuple[str, list[float]]], base: Conditions | None = None,
          sizes=SWEEP_SIZES, samples: int = SWEEP_SAMPLES, seed: int = 1,
          steps: int = SWEEP_STEPS, mode: SimMode | None = None) -> dict:
    """The fraction of starts that converge with every step valid, per policy and point."""
    base = base or Conditions()
    g = lib.gait(gait)
    sub = GaitLibrary({gait: g}, {}, path=lib.path)
    grid = [{axes[0][0]: a} for a in axes[0][1]] if len(axes) == 1 else \
        [{axes[0][0]: a, axes[1][0]: b} for a in axes[0][1] for b in axes[1][1]]
    starts = directions(seed, sizes, samples, 6)
    tasks, owners = [], []
    for i, point in enumerate(grid):
        cond = point_conditions(params, base, point)
        m = walk_mode(cond, mode)
        ref = lib.references(m, params.control.control_rate, cond.plant.engine)[gait]
        for policy in policies:
            for k, (s, d) in enumerate(starts):
                x0 = ref.copy()
                x0[NX - 6:] += s * d
                c = replace(cond, noise=replace(cond.noise, seed=cond.noise.seed + k)) \
                    if cond.noise.active else cond
                tasks.append((params, sub, gait, policy, steps, x0, m, c))
                owners.append((policy, i))
    results = pmap(start_task, tasks, desc="model-error sweep")
    by_policy = {p: [{"point": point, **tally([r for r, o in zip(results, owners)
                                               if o == (p, i)])}
                     for i, point in enumerate(grid)] for p in policies}
    return {"gait": gait, "names": [a[0] for a in axes], "values": [a[1] for a in axes],
            "points": grid, "policies": list(policies), "by_policy": by_policy,
            "sizes": list(sizes), "samples": samples, "seed": seed, "steps": steps,
            "base": base.describe(params)}


def plot_sweep(data: dict, path) -> None:
    """A heat map of the fraction converging: policies against the axis (one axis), or one
    panel per policy over the two axes (a grid)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    names, values, policies = data["names"], data["values"], data["policies"]
    frac = {p: np.array([c["fraction_converged"] for c in data["by_policy"][p]])
            for p in policies}
    label = "fraction converging, every step valid"
    if len(names) == 1:
        fig, ax = plt.subplots(figsize=(1.5 + 0.6 * len(values[0]), 1.2 + 0.5 * len(policies)))
        grid = np.array([frac[p] for p in policies])
        im = ax.imshow(grid, vmin=0, vmax=1, cmap="viridis", aspect="auto")
        ax.set_xticks(range(len(values[0])), [f"{v:+.3g}" for v in values[0]], rotation=45)
        ax.set_yticks(range(len(policies)), policies)
        ax.set_xlabel(names[0])
        axes = [ax]
    else:
        fig, axes = plt.subplots(1, len(policies), squeeze=False,
                                 figsize=(1.5 + 3.2 * len(policies), 3.4))
        axes = list(axes[0])
        for ax, p in zip(axes, policies):
            im = ax.imshow(frac[p].reshape(len(values[0]), len(values[1])), vmin=0, vmax=1,
                           cmap="viridis", aspect="auto", origin="lower")
            ax.set_xticks(range(len(values[1])), [f"{v:+.3g}" for v in values[1]], rotation=45)
            ax.set_yticks(range(len(values[0])), [f"{v:+.3g}" for v in values[0]])
            ax.set_xlabel(names[1])
            ax.set_ylabel(names[0])
            ax.set_title(p)
    fig.colorbar(im, ax=axes, label=label)
    fig.suptitle(f"{data['gait']}: {label}")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
