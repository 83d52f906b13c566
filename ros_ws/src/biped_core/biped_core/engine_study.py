"""``biped study engines``: how far the controller's verdicts survive an engine it was not
designed on.

Two walks, each on four plants side by side: gait 1 from the paper's 0.03 rad/s perturbation
(section 4) and the demo's transition gait 2 -> gait 1, on

* ``rigid``: the design model (Pinocchio, the rigid impact map);
* ``mujoco-pinned``: MuJoCo's dynamics on the model's own tree, the rigid impact map;
* ``mujoco, rigid gains``: MuJoCo's soft contact, with the gains of the design model's map;
* ``mujoco, own gains``: MuJoCo's soft contact, with the gains of its own step map
  (``engine_gains``; the rigid ones where the library holds none for a gait).

All walks are sampled at the control rate (the only loop MuJoCo runs). Each row reports the
steps walked, the step-to-step change of x- at the end, the distance of the engine's orbit
from the design model's, the steps to converge (to the design model's orbit on the rigid
engine; elsewhere the step-to-step change, to the tolerance named), the peak torque, the
lowest normal force, the highest friction ratio, the largest slip and yaw of the stance foot
in a step, and the verdict. A walk that falls or breaks a physical limit has no steps to
converge.
"""
from __future__ import annotations

import math

import numpy as np

from . import experiments
from .library import GaitLibrary
from .modes import Engine, SimMode
from .params import Params
from .plants import Conditions, PlantSpec

PLANTS = (("rigid", Engine.RIGID, "own"), ("mujoco-pinned", Engine.MUJOCO_PINNED, "own"),
          ("mujoco, rigid gains", Engine.MUJOCO, "rigid"),
          ("mujoco, own gains", Engine.MUJOCO, "own"))
PERTURBATION = ("gait1", 0.03, "adaptive", 30)        # gait, rad/s, policy, steps
TRANSITION = ("gait2", "gait1", 3, 20)                 # source, target, steps before, after


def _largest(values) -> float:
    vals = [v for v in values or () if v is not None and math.isfinite(v)]
    return max(vals) if vals else math.nan


def _verdict(s: dict) -> str:
    if s["fell"]:
        return f"fell in step {s['steps_walked']}"
    v = s["first_violation"]
    if v:
        return f"broke {v['constraint']} at step {v['step']}"
    return "converged" if s["steps_to_converge"] is not None else "walked, not converged"


def row(s: dict, lib: GaitLibrary, gait: str, engine: Engine, rate: float) -> dict:
    """One row of the study from a walk's summary (``experiments``)."""
    own = lib.references(SimMode.SAMPLED, rate, engine)[gait]
    rigid = lib.references(SimMode.SAMPLED, rate, Engine.RIGID)[gait]
    return {"steps_walked": s["steps_walked"], "final_step_change": s["final_step_change"],
            "orbit_offset": float(np.linalg.norm(own - rigid)),
            "distance_to_own_orbit": s["orbit_distance"],
            "steps_to_converge": s["steps_to_converge"], "convergence": s["convergence"],
            "convergence_tol": s["convergence_tol"],
            "peak_torque": max(s["peak_torque_per_step"], default=math.nan),
            "min_normal_force": s["min_normal_force"],
            "max_friction_ratio": s["max_friction_ratio"],
            "max_slip_per_step": _largest(s.get("stance_slip_per_step")),
            "max_yaw_per_step": _largest(s.get("stance_yaw_per_step")),
            "gains_of": s.get("gains_of", "rigid"), "fell": s["fell"],
            "physically_valid": s["physically_valid"], "verdict": _verdict(s)}


def orbits(params: Params, lib: GaitLibrary, engine: Engine = Engine.MUJOCO) -> dict:
    """The engine's orbits the library holds, gait by gait (None where it holds none): the
    distance to the design model's x*, the carry, the spectral radius of each gain's closed
    loop and without feedback, and how far the Jacobians agree with finer differences."""
    out = {}
    for name in lib.names():
        e = lib.gait(name).engine_entry(engine, params.control.control_rate)
        if e is None:
            out[name] = None
            continue
        radius = {k: abs(complex(*v[0])) for k, v in e["closed_loop_eigenvalues"].items()}
        radius["none"] = abs(complex(*e["eigenvalues_open_loop"][0]))
        out[name] = {"distance_to_x_star": e["distance_to_x_star"], "carry": e["carry"],
                     "spectral_radius": radius, "jacobian_step_check":
                     e["jacobian_step_check"], "found_by": e.get("found_by", "")}
    return out


def run(params: Params, lib: GaitLibrary, progress=None) -> dict:
    """Both walks on every plant of ``PLANTS``: {walk: {plant: row}}, and the engine's
    orbits (``orbits``)."""
    rate = params.control.control_rate
    gait, velocity, policy, steps = PERTURBATION
    source, target, before, after = TRANSITION
    out: dict[str, dict] = {f"{gait}, {velocity:g} rad/s, {policy}": {},
                            f"transition {source} -> {target}": {}}
    (walk1, walk2) = out
    for label, engine, gains in PLANTS:
        cond = Conditions(PlantSpec(engine=engine), gains=gains, step_to_step=True)
        if progress:
            progress(f"{walk1} on {label}")
        s, _ = experiments.perturbation_experiment(params, lib, gait, velocity, policy, steps,
                                                   mode=SimMode.SAMPLED, cond=cond)
        out[walk1][label] = row(s, lib, gait, engine, rate)
        if progress:
            progress(f"{walk2} on {label}")
        s, _ = experiments.transition_experiment(params, lib, source, target,
                                                 steps_before=before, steps_after=after,
                                                 mode=SimMode.SAMPLED, policy=policy,
                                                 cond=cond)
        out[walk2][label] = row(s, lib, target, engine, rate)
    out["mujoco orbits"] = orbits(params, lib)
    return out


def _f(v, fmt: str) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)


def markdown(study: dict) -> str:
    """The study as one Markdown table per walk (the README's engines block)."""
    head = ("| plant | steps walked | step change at the end | orbit offset from rigid | "
            "steps to converge (step change < tol) | peak torque [N m] | min normal force "
            "[N] | max friction ratio | max slip per step [m] | max yaw per step [rad] | "
            "verdict |")
    lines = []
    for walk, rows in study.items():
        if walk == "mujoco orbits":
            continue
        lines += [f"**{walk}**", "", head, "|" + "---|" * 11]
        for label, r in rows.items():
            conv = f"{r['steps_to_converge']} ({r['convergence_tol']:g})" \
                if r["steps_to_converge"] is not None else f"- ({r['convergence_tol']:g})"
            lines.append(
                f"| {label} | {r['steps_walked']} | {_f(r['final_step_change'], '.1e')} | "
                f"{_f(r['orbit_offset'], '.3f')} | {conv} | {_f(r['peak_torque'], '.2f')} | "
                f"{_f(r['min_normal_force'], '.1f')} | {_f(r['max_friction_ratio'], '.3f')} | "
                f"{_f(r['max_slip_per_step'], '.1e')} | {_f(r['max_yaw_per_step'], '.1e')} | "
                f"{r['verdict']} |")
        lines.append("")
    lines += ["**the library's mujoco orbits**", "",
              "| gait | distance to x* | carry (v_x, v_y, v_z [m/s], spin [rad/s]) | "
              "spectral radius K1 / K2 / K3 / K4 / none | Jacobians vs finer steps | found by |",
              "|---|---|---|---|---|---|"]
    for gait, o in study["mujoco orbits"].items():
        if o is None:
            lines.append(f"| {gait} | none | - | - | - | - |")
            continue
        r = o["spectral_radius"]
        lines.append(f"| {gait} | {o['distance_to_x_star']:.3f} | "
                     f"{', '.join(f'{v:+.1e}' for v in o['carry'])} | "
                     f"{' / '.join(f'{r[k]:.2f}' for k in ('K1', 'K2', 'K3', 'K4', 'none'))} | "
                     f"{o['jacobian_step_check']:.0e} | {o['found_by']} |")
    return "\n".join(lines) + "\n"
