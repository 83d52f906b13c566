"""``biped study misses``: which deadline misses of the free-running loop move the walk, and
by how much.

Gait 1 walks on the free-running loop's drives offline (``actuators.Actuators`` with
``free_running`` 0: each tick's torque is the answer to the previous tick's state, and no
tick misses at random), from its reference; by step ``MISS_STEP`` it has settled on the
orbit of that one-tick delay. Then one tick of that step misses (the drives hold the
command before, ``Actuators.forced_misses``): each tick of the step in turn, one walk each,
``AFTER`` steps on. A walk reports how far the miss moved x^- from step to step (the largest
change over the steps from the miss on), the measure the gait manager and the report judge
a free-running walk by (``feedback.settle_tol``, over ``feedback.settle_steps`` steps), and
whether every step stayed physically valid. The table bins the ticks by how long before the
step's impact each begins.
"""
from __future__ import annotations

import numpy as np

from .errors import BipedError
from .experiments import orbit_carry, walk_setup
from .library import GaitLibrary
from .modes import SimMode
from .parallel import pmap
from .params import Params
from .plants import conditions
from .walking import walk

GAIT = "gait1"          # the demo's destination
POLICY = "adaptive"     # the demo's policy
MISS_STEP = 12          # the step whose ticks miss in turn: the orbit settled by then (1e-11)
AFTER = 3               # steps walked after it
FIRST_TICK = 2          # the first tick with an older command to hold (``forced_misses``)
BINS_MS = (1.0, 2.0, 9.0, 20.0, 50.0, 70.0, 100.0)   # edges [ms before the impact]


def miss_walk(task) -> dict:
    """Gait 1 on the free-running drives, the tick ``task[2]`` of step ``MISS_STEP`` missed
    (None: none): each step's x^-, its change from step to step, its validity."""
    params, lib, tick = task
    cond = conditions(params, free_running=0.0)
    sim, settings, sup = walk_setup(params, lib, GAIT, POLICY, SimMode.SAMPLED, 1e-9, None,
                                    cond)
    if tick is not None:
        sim.plant(settings).actuators.forced_misses = frozenset({(MISS_STEP, tick)})
    res = walk(sim, sup, sup.reference(GAIT), MISS_STEP + AFTER, settings,
               carry=orbit_carry(lib, cond, GAIT, settings))
    limits = sim.spec.limits(params)
    xs = np.array([s.x_minus for s in res.steps])
    return {"x_minus": xs, "changes": np.linalg.norm(np.diff(xs, axis=0), axis=1),
            "duration": res.steps[MISS_STEP - 1].duration if len(xs) >= MISS_STEP else None,
            "valid": res.fell is None and not any(s.violations(limits) for s in res.steps),
            "fell": res.fell}


def run(params: Params, lib: GaitLibrary, ticks: list[int] | None = None) -> dict:
    """The nominal walk and one walk per tick of step ``MISS_STEP`` missed (``ticks``: only
    these ticks of the step)."""
    dt = 1.0 / params.control.control_rate
    nominal = miss_walk((params, lib, None))
    if nominal["duration"] is None or not nominal["valid"]:
        raise BipedError(f"{GAIT} did not walk {MISS_STEP + AFTER} valid steps on the "
                         f"free-running drives")
    duration = nominal["duration"]
    n_ticks = int(np.floor(duration / dt)) + 1      # the last one holds the impact
    ticks = list(range(FIRST_TICK, n_ticks)) if ticks is None else list(ticks)
    walks = pmap(miss_walk, [(params, lib, j) for j in ticks], desc="one miss per tick")
    rows = []
    for j, w in zip(ticks, walks):
        reached = w["duration"] is not None          # the walk reached the missed step's end
        dev = float(np.linalg.norm(w["x_minus"][MISS_STEP - 1] -
                                   nominal["x_minus"][MISS_STEP - 1])) if reached else None
        rows.append({"tick": j, "ms_before_impact": 1e3 * (duration - j * dt),
                     "change": float(w["changes"][MISS_STEP - 2:].max()) if reached else None,
                     "moved_x_minus": dev, "valid": w["valid"], "fell": w["fell"]})
    return {"gait": GAIT, "policy": POLICY, "miss_step": MISS_STEP, "after": AFTER,
            "step_ticks": n_ticks, "step_duration": duration,
            "settle_tol": params.feedback.settle_tol,
            "settle_steps": params.feedback.settle_steps,
            "nominal_change": float(nominal["changes"][MISS_STEP - 2:].max()), "rows": rows}


def bins(study: dict) -> list[dict]:
    """The missed ticks grouped by how long before the impact each begins: per group the
    ticks, the median and largest change, and how many moved x^- beyond the settle
    tolerance."""
    edges = (0.0,) + BINS_MS + (np.inf,)
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        rows = [r for r in study["rows"] if lo <= r["ms_before_impact"] < hi]
        ch = [r["change"] if r["change"] is not None else np.inf for r in rows]
        if rows:
            out.append({"from_ms": lo, "to_ms": hi, "ticks": len(rows),
                        "median_change": float(np.median(ch)), "max_change": float(max(ch)),
                        "beyond_tol": sum(c >= study["settle_tol"] for c in ch),
                        "invalid": sum(not r["valid"] for r in rows)})
    return out


def markdown(study: dict) -> str:
    """The table of ``bins``, and a line on the whole step."""
    tol = study["settle_tol"]
    lines = ["| the missed tick begins before the impact [ms] | ticks | change of x⁻ from "
             "step to step: median | largest | ticks at or beyond the settle tolerance "
             f"({tol:g}) | ticks with a step not valid |", "|---|---|---|---|---|---|"]
    for b in bins(study):
        span = f"{b['from_ms']:g} – {b['to_ms']:g}" if np.isfinite(b["to_ms"]) else \
            f"{b['from_ms']:g} or more"
        lines.append(f"| {span} | {b['ticks']} | {b['median_change']:.1e} | "
                     f"{b['max_change']:.1e} | {b['beyond_tol']} | {b['invalid']} |")
    rows = study["rows"]
    beyond = sum(r["change"] is None or r["change"] >= tol for r in rows)
    half = sum(r["change"] is None or r["change"] >= tol / 2 for r in rows)
    lines += ["", f"{study['gait']} ({study['policy']}), one tick of step "
              f"{study['miss_step']} missed ({study['step_ticks']} ticks, "
              f"{1e3 * study['step_duration']:.1f} ms), {study['after']} steps walked after "
              f"it; without a miss the change stays below {study['nominal_change']:.0e}. "
              f"{beyond} of the {len(rows)} ticks missed alone move x⁻ by the settle "
              f"tolerance or more, {half} by half of it or more."]
    return "\n".join(lines)


def plot(study: dict, path) -> None:
    """The change of x^- a single miss makes, over when in the step it comes."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rows = [r for r in study["rows"] if r["change"] is not None]
    fig, ax = plt.subplots(figsize=(7.0, 3.2))
    ax.semilogy([r["ms_before_impact"] for r in rows], [r["change"] for r in rows], ".",
                ms=3, label="one tick missed")
    ax.axhline(study["settle_tol"], color="k", lw=0.8, ls="--", label="settle tolerance")
    ax.invert_xaxis()
    ax.set_xlabel("the missed tick begins this long before the impact [ms]")
    ax.set_ylabel("largest change of x⁻ from step to step")
    ax.set_title(f"{study['gait']}: one deadline miss in step {study['miss_step']}",
                 fontsize=9)
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
