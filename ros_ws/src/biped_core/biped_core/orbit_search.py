"""The search for an engine's orbits (``engine_gains``): the starts Newton needs and the
gaits' orbits one after another.

A start comes from the engine's walk without feedback where it settles
(``settle_without_feedback``), else by continuation from a neighbour's orbit in step length
(``continue_from``); a gait reached by neither gets the orbit its walk under the design
model's K1 settles on, with the offset of the virtual constraints that walk holds
(``settle_with_feedback``). Each start is then refined by Newton and linearized
(``engine_orbit``).
"""
from __future__ import annotations

import time

import numpy as np

from .control import event_output
from .dlqr import dlqr_gains
from .engine_gains import (
    STEP_BETA,
    STEP_X,
    TOL,
    EngineOrbit,
    engine_jacobians,
    engine_settings,
    made_with,
    newton,
    on_x,
)
from .errors import ComputationError
from .library import Gait
from .model import NU, NX
from .parallel import simulator
from .plants import PlantSpec
from .settings import StepSettings

WARM_STEPS = 60         # steps walked without feedback before Newton, at most
WARM_CHANGE = 1e-2      # ... until the step-to-step change is below this


def settle_without_feedback(params, spec: PlantSpec, gait: Gait, settings: StepSettings,
                            say) -> np.ndarray:
    """A seed for Newton near the engine's orbit: the engine walks the gait's own output
    (beta = 0) from the design model's post-impact state x+ = Delta(x*), the output built at
    each touchdown only (not again where the impact resolved: so built, gait 1's walk
    without feedback settles on MuJoCo's contact), until its step-to-step change falls below
    ``WARM_CHANGE``; returns its last x^-. (Newton from x* itself, 0.3 away from MuJoCo's
    orbit, leaves the map's domain.)"""
    sim = simulator(params, spec)
    plant = sim.plant(settings)
    plant.begin(gait.x_plus)
    out = lambda x: event_output(x, gait.x_star, np.zeros(NU))   # noqa: E731
    prev = gait.x_star
    for k in range(1, WARM_STEPS + 1):
        rec, _ = sim.walk_step(plant.x, out, settings, rebuild=False)
        if not rec.impacted:
            raise ComputationError(f"{gait.name} on {spec.engine} without feedback fell at "
                                   f"step {k} ({rec.fall}): no start for Newton")
        change = float(np.linalg.norm(rec.x_minus - prev))
        prev = rec.x_minus
        if change < WARM_CHANGE:
            say(f"{gait.name} on {spec.engine}: walked {k} steps without feedback, "
                f"step-to-step change {change:.2e}")
            return np.concatenate([prev, plant.touchdown_carry])
    raise ComputationError(f"{gait.name} on {spec.engine} without feedback did not settle in "
                           f"{WARM_STEPS} steps (last change {change:.2e}): no start for Newton")


CONTINUATION_STEPS = 4      # steps of the homotopy from a neighbour's orbit, at first
MIN_HOMOTOPY_STEP = 1 / 64


def continue_from(params, spec: PlantSpec, gait: Gait, via: Gait, z_via: np.ndarray,
                  settings: StepSettings, say) -> np.ndarray:
    """The engine's orbit of ``gait`` by continuation from ``via``'s (``z_via``, an orbit
    without offset): Newton tracks the fixed point while the virtual constraints' desired
    final state moves from via's x* to gait's, in steps halved where Newton fails."""
    z, lam, step = np.array(z_via, float), 0.0, 1.0 / CONTINUATION_STEPS
    while lam < 1.0:
        nxt = min(1.0, lam + step)
        xd = (1.0 - nxt) * via.x_star + nxt * gait.x_star
        try:
            z, res, it = newton(params, spec, xd, z, settings, tol=1e-8 if nxt < 1 else TOL)
        except ComputationError:
            step /= 2
            if step < MIN_HOMOTOPY_STEP:
                exc = ComputationError(f"no {spec.engine} orbit of {gait.name} by continuation "
                                       f"from {via.name}: Newton fails at {lam:.3f} of the way "
                                       f"with a step of {2 * step:.3f}")
                exc.furthest = (lam, z)             # how far it came, and the orbit there
                raise exc from None
            continue
        lam = nxt
        say(f"{gait.name} on {spec.engine}: from {via.name}'s orbit, {lam:.3f} of the way "
            f"({it} Newton iterations, residual {res:.1e})")
    return z


def engine_orbit(params, spec: PlantSpec, gait: Gait, x0: np.ndarray | None = None,
                 via: tuple[Gait, np.ndarray] | None = None, progress=None,
                 beta: np.ndarray | None = None, found_by: str = "") -> EngineOrbit:
    """The engine's fixed point for ``gait`` by Newton from ``x0`` (a z, with the orbit's
    offset ``beta``; default: where the engine's walk without feedback settles; or by
    continuation from ``via`` = (a gait, its engine orbit's z)), then A, F and K1..K4
    there. ``found_by`` says how the start was found, for the library."""
    say = progress or (lambda msg: None)
    t0 = time.perf_counter()
    settings = engine_settings(params, gait)
    xd = gait.x_star
    beta = np.zeros(NU) if beta is None else np.asarray(beta, float)
    if x0 is None and via is not None:
        x0 = continue_from(params, spec, gait, via[0], via[1], settings, say)
        found_by = found_by or f"continuation from {via[0].name}"
    elif x0 is None:
        x0 = settle_without_feedback(params, spec, gait, settings, say)
        found_by = found_by or "walk without feedback"
    try:
        z, residual, it = newton(params, spec, xd, np.array(x0, float), settings,
                                 say=lambda m: say(f"{gait.name} on {spec.engine}: {m}"),
                                 beta=beta)
    except ComputationError as exc:
        raise ComputationError(f"the {spec.engine} orbit of {gait.name} did not converge: "
                               f"{exc}") from None
    full = engine_jacobians(params, spec, z, xd, settings, beta=beta)
    finer = engine_jacobians(params, spec, z, xd, settings, STEP_X / 10, STEP_BETA / 10,
                             beta=beta)
    check = float(np.abs(full.A - finer.A).max() / np.abs(full.A).max())
    gains = dlqr_gains(on_x(full), params.feedback)
    return EngineOrbit(str(spec.engine), z, beta, residual, it, full, gains,
                       time.perf_counter() - t0, check, found_by)


SETTLE_STEPS = 80           # steps the walk under the design model's K1 may take to settle
SETTLE_CHANGE = 1e-10       # ... until its step-to-step change is below this


def settle_with_feedback(params, spec: PlantSpec, gait: Gait, settings: StepSettings,
                         start: np.ndarray, say) -> tuple[np.ndarray, np.ndarray]:
    """(z, beta): the orbit the engine's walk settles on under the design model's K1 about
    ``start`` (a z: the nearest orbit a continuation reached), where the gait has no orbit
    of its own (beta = 0) that a walk without feedback or a continuation reaches: the walk's
    steady state is a fixed point of the map at its own constant beta = -K1 (x_ss - x_ref),
    the orbit's offset."""
    sim = simulator(params, spec)
    limits = spec.limits(params)
    plant = sim.plant(settings)
    K1 = gait.gains["K1"]
    ref = np.asarray(start[:NX], float)
    sim.start(ref, settings, start[NX:] if len(start) > NX else None)
    prev, beta = ref, np.zeros(NU)
    for k in range(1, SETTLE_STEPS + 1):
        rec, _ = sim.walk_step(plant.x, lambda x, b=beta: event_output(x, gait.x_star, b),
                               settings)
        if not rec.impacted or rec.violations(limits):
            why = rec.fall or "; ".join(m.message(k) for m in rec.violations(limits))
            raise ComputationError(f"{gait.name} on {spec.engine} under K1 did not walk "
                                   f"validly (step {k}: {why}): no start for Newton")
        change = float(np.linalg.norm(rec.x_minus - prev))
        prev, beta = rec.x_minus, -K1 @ (rec.x_minus - ref)
        if change < SETTLE_CHANGE:
            say(f"{gait.name} on {spec.engine}: settled under K1 in {k} steps, offset "
                f"|beta| = {np.linalg.norm(beta):.2e}")
            return np.concatenate([prev, plant.touchdown_carry]), beta
    raise ComputationError(f"{gait.name} on {spec.engine} under K1 did not settle in "
                           f"{SETTLE_STEPS} steps (last change {change:.2e}): no start for "
                           f"Newton")


def stored_orbits(params, spec: PlantSpec, lib, exclude=()) -> dict[str, np.ndarray]:
    """The library's own orbits on this engine (z: x* and the carry), of the gaits not in
    ``exclude``, where they are current (``made_with``) and have no offset: starts for a
    continuation to a gait named alone (``biped gains --engine mujoco --gait L17``)."""
    out, stamp = {}, made_with(params, spec.engine)
    for name in lib.names():
        e = lib.gait(name).engine_entry(spec.engine, params.control.control_rate)
        offset = e.get("beta_offset") if e else None
        if name in exclude or not e or e.get("made_with") != stamp or \
                (offset is not None and np.any(offset)):
            continue
        out[name] = np.concatenate([e["fixed_point"], e["carry"]])
    return out


def engine_orbits(params, spec: PlantSpec, lib, names: list[str], progress=None
                  ) -> tuple[dict[str, EngineOrbit], dict[str, str]]:
    """The engine's orbits of the gaits ``names``, from scratch: each gait's walk without
    feedback gives a seed where it settles (``settle_without_feedback``), Newton from it
    the orbit where it converges; the other gaits come by continuation from a neighbour in
    step length, from its orbit (found here, or the library's own where it is current:
    ``stored_orbits``), or else from its seed, until no more are found. Returns
    (orbits, why each missing one is missing). A gait still without an orbit gets the one
    its walk under the design model's K1 settles on, with its offset
    (``settle_with_feedback``)."""
    say = progress or (lambda msg: None)
    found: dict[str, EngineOrbit] = {}
    seeds = stored_orbits(params, spec, lib, exclude=names)
    why: dict[str, str] = {}
    order = lib.names()                     # in step length: who neighbours whom
    targets = [n for n in order if n in names]
    for name in targets:
        g = lib.gait(name)
        try:
            seeds[name] = settle_without_feedback(params, spec, g, engine_settings(params, g),
                                                  say)
            found[name] = engine_orbit(params, spec, g, x0=seeds[name], progress=say,
                                       found_by="walk without feedback")
        except ComputationError as exc:
            why[name] = str(exc)
    tried: set[tuple[str, str, bool]] = set()
    furthest: dict[str, tuple[float, np.ndarray]] = {}      # the nearest orbit continued to
    progressed = True
    while progressed and any(n not in found for n in targets):
        progressed = False
        for name in [n for n in targets if n not in found]:
            i = order.index(name)
            for near in (order[j] for j in (i - 1, i + 1) if 0 <= j < len(order)):
                start = found[near].z_star if near in found and not np.any(found[near].beta) \
                    else seeds.get(near)
                key = (name, near, near in found)
                if start is None or key in tried:
                    continue
                tried.add(key)
                try:
                    found[name] = engine_orbit(params, spec, lib.gait(name),
                                               via=(lib.gait(near), start), progress=say)
                    why.pop(name, None)
                    progressed = True
                    break
                except ComputationError as exc:
                    why[name] = str(exc)
                    part = getattr(exc, "furthest", None)
                    if part is not None and part[0] > furthest.get(name, (0.0, None))[0]:
                        furthest[name] = part
    for name in [n for n in targets if n not in found]:      # an orbit with an offset
        g = lib.gait(name)
        try:
            if name not in furthest:
                raise ComputationError("no continuation came near it")
            z, beta = settle_with_feedback(params, spec, g, engine_settings(params, g),
                                           furthest[name][1], say)
            found[name] = engine_orbit(params, spec, g, x0=z, beta=beta, progress=say,
                                       found_by="the walk under the design model's K1")
        except ComputationError as exc:
            why[name] = f"{why.get(name, '')}; {exc}".lstrip("; ")
    return found, {n: why[n] for n in targets if n not in found}
