"""Analyses behind the ``biped gait`` and ``biped gains`` commands; each returns plain data.

The commands are thin wrappers; tests and the reproduction call these directly.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from . import constraints as C
from .dlqr import REDUCED, closed_loop_eigenvalues, dlqr_gains
from .gait import nominal_step
from .hybrid import Simulator
from .library import GaitLibrary, eigen_pairs
from .model import NQ, NU
from .modes import SimMode
from .poincare import jacobians, poincare_map
from .settings import StepSettings


def gait_list(lib: GaitLibrary) -> dict:
    """The gaits, by step length."""
    return {"gaits": [{"name": g.name, "step_length": g.step_length, "speed": g.speed,
                       "step_duration": g.step_duration, "source": g.source}
                      for g in (lib.gaits[n] for n in lib.names())]}


def gait_check(params, lib: GaitLibrary, name: str) -> dict:
    """The checks of docs/model.md for one gait, recomputed from the library's x* (and
    the published x^- when there is one), with the physical verdict of its own step."""
    gait = lib.gait(name)
    sim = Simulator.from_params(params)
    settings = StepSettings.from_params(params, gait.step_duration)
    strict = settings.strict()
    chk = nominal_step(sim, gait.x_star, strict)
    out = {"gait": name, "source": gait.source}
    x_pub = gait.published.get("x_minus")
    if x_pub is not None:
        x_pub = np.asarray(x_pub, dtype=float)
        foot = sim.model.swing_foot(x_pub[:NQ])
        out["z_sw_published"], out["x_sw_published"] = float(foot[2]), float(foot[0])
        out["residual_published"] = float(np.linalg.norm(
            poincare_map(sim, x_pub, x_pub, np.zeros(NU), strict) - x_pub))
    else:
        out["z_sw_published"] = out["x_sw_published"] = None
        out["residual_published"] = None
    out["residual_fixed_point"] = float(np.linalg.norm(
        poincare_map(sim, gait.x_star, gait.x_star, np.zeros(NU), strict) - gait.x_star))
    lin = jacobians(params, gait.x_star, settings)
    st = chk.step
    limits = C.PhysicalLimits.from_params(params)
    out.update({
        "step_length": chk.step_length, "step_width": chk.step_width,
        "step_duration": st.duration, "speed": chk.step_length / st.duration,
        "eigenvalues_open_loop": eigen_pairs(lin.eigenvalues, 3),
        "impact_impulse": chk.impact.impulse.tolist(),
        "kinetic_energy_ratio": chk.impact.kinetic_energy_ratio,
        **C.keyed(st.values), "swing_clearance": st.swing_clearance,
        "mu": params.limits.mu, "torque_limit": params.limits.torque,
        "violations": [m.message() for m in st.violations(limits)],
        "physically_valid": not st.violations(limits),
    })
    return out


def gains_report(params, lib: GaitLibrary, name: str, reading: str = REDUCED,
                 engine: str = "rigid", progress=None, orbit=None) -> dict:
    """K1..K4 recomputed at the gait's fixed point (in the DLQR ``reading``), and the
    closed-loop eigenvalues of A - F K_m for each (and for no feedback): Table 2. With an
    ``engine`` other than the design model's, its own orbit, Jacobians and gains
    (``engine_gains``): the report then carries ``orbit`` and the library ``entry``."""
    gait = lib.gait(name)
    extra = {}
    if engine == "rigid":
        lin = jacobians(params, gait.x_star,
                        StepSettings.from_params(params, gait.step_duration))
    else:
        if orbit is None:
            from .orbit_search import engine_orbit
            from .plants import PlantSpec
            orbit = engine_orbit(params, PlantSpec(engine), gait, progress=progress)
        lin = orbit.lin
        entry = orbit.entry(params, gait)
        extra = {"orbit": {k: v for k, v in entry.items() if k not in ("gains",)},
                 "entry": entry}
    gains = dlqr_gains(lin, params.feedback, reading)
    # On an engine with a carry, the eigenvalues of its whole map (the gains act on x).
    closed = orbit.closed_loop if orbit is not None else \
        (lambda K: closed_loop_eigenvalues(lin, K))
    open_loop = orbit.full.eigenvalues if orbit is not None else lin.eigenvalues
    eig = {n: eigen_pairs(closed(K), 3) for n, K in gains.items()}
    eig["none"] = eigen_pairs(open_loop, 3)
    radius = {n: float(np.max(np.abs(closed(K)))) for n, K in gains.items()}
    radius["none"] = float(np.max(np.abs(open_loop)))
    return {"gait": name, "dlqr": reading, "engine": str(engine),
            "gains": {n: K.tolist() for n, K in gains.items()},
            "gain_norms": {n: float(np.linalg.norm(K)) for n, K in gains.items()},
            "weights": [{"name": w.name, "Q": w.Q, "R": w.R} for w in params.feedback.dlqr],
            "eigenvalues": eig, "spectral_radius": radius,
            "open_loop_eigenvalues_all": eigen_pairs(open_loop), **extra}


def sampled_vs_continuous(params, lib: GaitLibrary, name: str) -> dict:
    """One nominal step in both modes: the largest differences along the step."""
    gait = lib.gait(name)
    sim = Simulator.from_params(params)
    base = StepSettings.from_params(params, gait.step_duration)
    dt = 1.0 / params.control.control_rate
    cont = nominal_step(sim, gait.x_star, base, record_dt=dt).step
    samp = nominal_step(sim, gait.x_star, replace(base, mode=SimMode.SAMPLED)).step
    grid = np.round(cont.t / dt)
    on_tick = np.isclose(cont.t / dt, grid, rtol=0, atol=1e-9)
    ticks = {int(k): i for i, k in zip(np.nonzero(on_tick)[0], grid[on_tick])}
    dq_pos, dq_vel = 0.0, 0.0
    for j, t in enumerate(samp.t[:-1]):
        i = ticks.get(int(round(t / dt)))
        if i is not None:
            d = np.abs(samp.x[j] - cont.x[i])
            dq_pos, dq_vel = max(dq_pos, float(d[:NQ].max())), max(dq_vel, float(d[NQ:].max()))
    return {"gait": name, "control_rate": params.control.control_rate,
            "max_position_difference": dq_pos, "max_velocity_difference": dq_vel,
            "final_state_difference": float(np.linalg.norm(samp.x_minus - cont.x_minus)),
            "duration_difference": abs(samp.duration - cont.duration)}
