"""``biped study misses``: which deadline misses of the free-running loop move the walk, and
by how much.

A gait (gait 1, the demo's destination, by default) walks on the free-running loop's
drives offline (``actuators.Actuators`` with ``free_running`` 0: each tick's torque is the
answer to the previous tick's state, and no tick misses at random), from its reference; by
the step missed in (``MISS_STEP`` by default) it has settled on the orbit of that one-tick
delay (its change below ``NOMINAL_TOL``, or the study stops and says so). Then one tick of
that step misses (the drives hold the command before, ``Actuators.forced_misses``): each
tick of the step in turn, one walk each, ``AFTER`` steps on. A walk reports how far the
miss moved x^- from step to step (the largest change over the steps from the miss on), the
measure the gait manager and the report judge a free-running walk by
(``feedback.settle_tol``, over ``feedback.settle_steps`` steps), and whether every step
stayed physically valid. The table bins the ticks by how long before the
step's impact each begins.
"""
from __future__ import annotations

import numpy as np

from .errors import BipedError, InputError
from .experiments import orbit_carry, walk_setup
from .library import GaitLibrary
from .modes import SimMode
from .parallel import pmap
from .params import Params
from .plants import conditions
from .scheduler import check_policy
from .walking import walk

GAIT = "gait1"          # the demo's destination
POLICY = "adaptive"     # the demo's policy
MISS_STEP = 12          # the step whose ticks miss in turn: gait 1's orbit settled by then
AFTER = 3               # steps walked after it
MAX_MISS_STEP = 200
NOMINAL_TOL = 1e-9      # the change of x^- without a miss, from that step on, must be below
                        # this (gait 1: 8e-12), well under what a single miss does (>= 1e-7)
FIRST_TICK = 2          # the first tick with an older command to hold (``forced_misses``)
BINS_MS = (1.0, 2.0, 9.0, 20.0, 50.0, 70.0, 100.0)   # edges [ms before the impact]


def miss_walk(task) -> dict:
    """``gait`` under ``policy`` on the free-running drives, the tick ``tick`` of step
    ``step`` missed (None: none): each step's x^-, its change from step to step (step k's
    at k - 1, ``WalkResult.changes``), its validity."""
    params, lib, gait, policy, step, tick = task
    cond = conditions(params, free_running=0.0)
    sim, settings, sup = walk_setup(params, lib, gait, policy, SimMode.SAMPLED, 1e-9, None,
                                    cond)
    if tick is not None:
        sim.plant(settings).actuators.forced_misses = frozenset({(step, tick)})
    res = walk(sim, sup, sup.reference(gait), step + AFTER, settings,
               carry=orbit_carry(lib, cond, gait, settings))
    xs = np.array([s.x_minus for s in res.steps])
    return {"x_minus": xs, "changes": np.asarray(res.changes()),
            "duration": res.steps[step - 1].duration if len(xs) >= step else None,
            "valid": res.fell is None and res.verdict(sim.spec.limits(params)).valid,
            "fell": res.fell}


def run(params: Params, lib: GaitLibrary, ticks: list[int] | None = None, gait: str = GAIT,
        policy: str = POLICY, step: int = MISS_STEP) -> dict:
    """The nominal walk and one walk per tick of step ``step`` missed (``ticks``: only these
    ticks of the step). InputError for an unknown gait or policy, or a step out of range;
    BipedError if the walk without a miss is not valid or has not settled by that step."""
    lib.gait(gait)
    check_policy(policy, list(lib.gait(gait).gains))
    if not (isinstance(step, int) and 2 <= step <= MAX_MISS_STEP):
        raise InputError(f"--step: a step in [2, {MAX_MISS_STEP}], got {step!r}")
    dt = 1.0 / params.control.control_rate
    nominal = miss_walk((params, lib, gait, policy, step, None))
    if nominal["duration"] is None or not nominal["valid"]:
        raise BipedError(f"{gait} did not walk {step + AFTER} valid steps on the "
                         f"free-running drives")
    settled = float(nominal["changes"][step - 1:].max())
    if settled >= NOMINAL_TOL:
        raise BipedError(f"{gait} has not settled by step {step} on the free-running drives "
                         f"(its change of x^- is {settled:.1e} there, not below "
                         f"{NOMINAL_TOL:g}): name a later --step")
    duration = nominal["duration"]
    n_ticks = int(np.floor(duration / dt)) + 1      # the last one holds the impact
    ticks = list(range(FIRST_TICK, n_ticks)) if ticks is None else list(ticks)
    walks = pmap(miss_walk, [(params, lib, gait, policy, step, j) for j in ticks],
                 desc="one miss per tick")
    rows = []
    for j, w in zip(ticks, walks):
        reached = w["duration"] is not None          # the walk reached the missed step's end
        dev = float(np.linalg.norm(w["x_minus"][step - 1] -
                                   nominal["x_minus"][step - 1])) if reached else None
        rows.append({"tick": j, "ms_before_impact": 1e3 * (duration - j * dt),
                     "change": float(w["changes"][step - 1:].max()) if reached else None,
                     "moved_x_minus": dev, "valid": w["valid"], "fell": w["fell"]})
    return {"gait": gait, "policy": policy, "miss_step": step, "after": AFTER,
            "step_ticks": n_ticks, "step_duration": duration,
            "settle_tol": params.feedback.settle_tol,
            "settle_steps": params.feedback.settle_steps,
            "nominal_change": settled, "rows": rows}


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
