"""Building the gait library: a fixed point characterized as a library entry (geometry,
eigenvalues, K1..K4, the sampled loop's fixed point), designed gaits, and the transitions
between neighbours in step length.
"""
from __future__ import annotations

import numpy as np

from .dlqr import closed_loop_eigenvalues, dlqr_gains
from .errors import BipedError, ComputationError
from .gait import nominal_step
from .gait_design import DESIGN_TOL as GAIT_DESIGN_TOL
from .gait_design import GaitSpec, design_gait
from .hybrid import Simulator
from .library import Gait, GaitLibrary, TransitionParams, eigen_pairs
from .modes import SimMode
from .parallel import pmap
from .params import number_field
from .poincare import Linearization, closed_loop_fixed_point, jacobians, periodic_gait
from .settings import StepSettings
from .transition import DESIGN_MAXITER as TRANSITION_MAXITER
from .transition import DESIGN_TOL as XI_DESIGN_TOL
from .transition import design_xi


def characterize(params, name: str, source: str, x_star: np.ndarray, residual: float,
                 step_time: float, published: dict | None = None,
                 design: dict | None = None) -> tuple[Gait, Linearization]:
    """A library entry for the periodic gait x*: geometry, eigenvalues, DLQR gains K1..K4,
    and the fixed point of the sampled (zero-order hold) loop at the control rate.
    ``step_time`` is a nominal step duration for the fall time limit (the gait's own, or
    that of the gait it was designed from)."""
    sim = Simulator.from_params(params)
    settings = StepSettings.from_params(params, step_time)
    chk = nominal_step(sim, x_star, settings.strict())
    lin = jacobians(params, x_star, settings)
    gains = dlqr_gains(lin, params.feedback)
    closed = {n: eigen_pairs(closed_loop_eigenvalues(lin, K), 3) for n, K in gains.items()}
    sampled = closed_loop_fixed_point(params, x_star, StepSettings.from_params(
        params, chk.step.duration, mode=SimMode.SAMPLED))
    gait = Gait(
        name=name, source=source, x_star=x_star, x_plus=sim.model.impact_map(x_star),
        residual=residual, step_length=chk.step_length, step_width=chk.step_width,
        step_duration=chk.step.duration, speed=chk.step_length / chk.step.duration,
        published=published or {}, eigenvalues_open_loop=eigen_pairs(lin.eigenvalues, 3),
        gains=gains, closed_loop_eigenvalues=closed, design=design or {},
        sampled={"control_rate": params.control.control_rate, "fixed_point": sampled.x,
                 "residual": sampled.residual,
                 "distance_to_x_star": float(np.linalg.norm(sampled.x - x_star))})
    return gait, lin


def design_library_gait(params, name: str, spec: GaitSpec, starts, start_names,
                        say=None, box_scale: float = 1.0, maxiter: int = 80,
                        restarts: int = 2) -> Gait:
    """Design a gait and characterize it as a library entry."""
    res = design_gait(params, spec, starts, progress=say, box_scale=box_scale, maxiter=maxiter,
                      restarts=restarts)
    if not res.feasible:
        raise ComputationError(f"gait {name}: no feasible design for L = {spec.step_length} m "
                         f"({res.message})")
    design = {"step_length_target": spec.step_length, "speed_target": spec.speed,
              "cost": res.cost, "margins": {k: float(v) for k, v in res.margins.items()},
              "starts": list(start_names or []), "best_start": res.start,
              "iterations": res.iterations, "evaluations": res.evaluations,
              "converged": res.converged, "optimizer_message": res.message,
              "box_scale": box_scale,
              "seconds": res.seconds, "optimizer": "scipy.optimize.minimize(method='SLSQP')"}
    gait, _ = characterize(params, name, "designed", res.x_star, res.residual, spec.step_time,
                           design=design)
    return gait


def design_transition(params, lib: GaitLibrary, src: str, dst: str, say,
                      maxiter: int = TRANSITION_MAXITER,
                      tol_factor: float = 1.0) -> TransitionParams:
    """xi for src -> dst: within the torque envelope, or else within u_max only. The
    result is kept with its verdict (``info["feasible"]`` and the reasons if not).
    ``tol_factor`` scales the integration tolerance of the design's evaluations."""
    say(f"transition {src} -> {dst}: optimizing xi")
    rtol = XI_DESIGN_TOL * tol_factor
    res = design_xi(params, lib.gait(src), lib.gait(dst), maxiter=maxiter, rtol=rtol)
    if not res.feasible:
        say(f"transition {src} -> {dst}: infeasible within the torque envelope; "
            f"designing without the torque bound")
        res = design_xi(params, lib.gait(src), lib.gait(dst), torque_bound=np.inf,
                        maxiter=maxiter, rtol=rtol)
    if not res.feasible:
        say(f"transition {src} -> {dst}: no feasible xi: {'; '.join(res.why_infeasible())}")
    return TransitionParams(src, dst, res.xi, res.summary())


def transition_task(task) -> TransitionParams:
    """One transition's design, as a task of a parallel map: (params, lib, src, dst,
    maxiter, tol_factor). The transitions of a library are independent of each other."""
    params, lib, src, dst, maxiter, tol_factor = task
    return design_transition(params, lib, src, dst, lambda m: None, maxiter=maxiter,
                             tol_factor=tol_factor)


def build_library(params, spec: dict, progress=None, transitions: bool = True,
                  tol_factor: float = 1.0) -> GaitLibrary:
    """Build the gait library from a spec: published gaits (fixed point by Newton from the
    printed x^-), designed gaits (``design_gait`` from a named start, in the listed order,
    so each can start from the one before), and the transition parameters xi for the
    listed ordered pairs, or for every pair of gaits adjacent in step length
    (``transitions: neighbours``). A transition with no feasible xi is kept, marked
    infeasible, and never walked (the planner routes around it). ``tol_factor`` scales
    the integration tolerances of every design evaluation (0.1: ten times tighter), which
    moves the last digits of every number the designs see: a check that the library does
    not depend on them."""
    say = progress or (lambda msg: None)
    gaits: dict[str, Gait] = {}
    for name, pub in (spec.get("published") or {}).items():
        say(f"gait {name}: Newton solve from the published x^-")
        x_pub = np.asarray(pub["x_minus"], dtype=float)
        step_time = number_field(spec, "nominal_step_time", "library spec")
        fp = periodic_gait(params, x_pub, StepSettings.from_params(params, step_time))
        say(f"gait {name}: residual {fp.residual:.2e} after {fp.iterations} iterations; gains")
        gaits[name], _ = characterize(params, name, "published", fp.x, fp.residual, step_time,
                                      published=dict(pub))
    for entry in spec.get("designed") or []:
        name, length = str(entry["name"]), float(entry["step_length"])
        start_gaits = [gaits[s] for s in entry.get("starts", []) if s in gaits]
        if not start_gaits:
            raise BipedError(f"designed gait {name}: none of its starts {entry.get('starts')} "
                             f"is built yet")
        say(f"gait {name}: designing L = {length} m from {entry.get('starts')}")
        gspec = GaitSpec.from_params(params, length, start_gaits[0].step_duration,
                                     entry.get("speed"), tol=GAIT_DESIGN_TOL * tol_factor)
        if spec.get("zero_dynamics_within"):
            gspec = gspec.near_gait(start_gaits[0].x_star, spec["zero_dynamics_within"])
        gaits[name] = design_library_gait(
            params, name, gspec, [g.x_star for g in start_gaits], entry.get("starts"), say,
            box_scale=float(entry.get("box_scale", spec.get("design_box_scale", 1.0))))
    lib = GaitLibrary(gaits, {}, notes=spec.get("notes", ""))
    if not transitions:
        return lib
    pairs = spec.get("transitions") or []
    if pairs == "neighbours":
        pairs = lib.neighbour_pairs()
    say(f"transitions: designing {len(pairs)} in parallel")
    designed = pmap(transition_task, [(params, lib, src, dst, TRANSITION_MAXITER, tol_factor)
                                      for src, dst in pairs], desc="transitions")
    for (src, dst), tr in zip(pairs, designed):
        lib.transitions[(src, dst)] = tr
    return lib


SMALL_SPEC_GAITS = ("gait1", "L17", "L18")


def small_spec(spec: dict) -> dict:
    """Three gaits of ``spec`` (the shipped one's: gait 1 and the two designed after it,
    L17 and L18) with the transitions gait1 -> L17 and L17 -> L18: a build of about a
    minute, for the rebuild test and ``make bench``'s ``library_build_small_s``."""
    published, designed = spec.get("published") or {}, spec.get("designed") or []
    first, *rest = SMALL_SPEC_GAITS
    return {**{k: v for k, v in spec.items() if k not in ("published", "designed",
                                                           "transitions")},
            "published": {first: published[first]},
            "designed": [e for e in designed if e["name"] in rest],
            "transitions": [[a, b] for a, b in zip(SMALL_SPEC_GAITS, SMALL_SPEC_GAITS[1:])]}
