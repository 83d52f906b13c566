"""Periodic gaits: characterizing a fixed point as a library entry, and (section 2.2,
eq. 10) designing new gaits by constrained optimization over the final state x^-.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .control import event_output
from .gains import closed_loop_eigenvalues, dlqr_gains
from .hybrid import Simulator, StepRecord, StepSettings
from .library import Gait, eigen_pairs
from .model import NU, ImpactResult
from .params import Params
from .poincare import Linearization, closed_loop_fixed_point, jacobians, strict_settings


@dataclass(frozen=True)
class GaitCheck:
    """One nominal step of a gait and the impact that ends it."""

    step: StepRecord
    impact: ImpactResult

    @property
    def step_length(self) -> float:
        return float(self.impact.swing_foot[0])

    @property
    def step_width(self) -> float:
        return float(abs(self.impact.swing_foot[1]))


def nominal_step(sim: Simulator, x_star: np.ndarray, settings: StepSettings | None = None,
                 record_dt: float = 1e-3) -> GaitCheck:
    """The gait's step from Delta(x*) under its own h_d, recorded every ``record_dt``."""
    base = settings or StepSettings()
    st = StepSettings(mode=base.mode, rtol=base.rtol, atol=base.atol,
                      control_rate=base.control_rate, t_max=base.t_max,
                      hip_height_min=base.hip_height_min, record_dt=record_dt)
    x_plus = sim.model.delta(x_star)
    rec = sim.simulate_step(x_plus, event_output(x_plus, x_star, np.zeros(NU)), st)
    return GaitCheck(rec, sim.model.impact(rec.x_minus))


def characterize(params: Params, name: str, source: str, x_star: np.ndarray, residual: float,
                 published: dict | None = None, design: dict | None = None,
                 workers: int | None = None) -> tuple[Gait, Linearization]:
    """A library entry for the periodic gait x*: geometry, eigenvalues, DLQR gains K1..K4."""
    sim = Simulator.from_params(params)
    chk = nominal_step(sim, x_star, strict_settings())
    lin = jacobians(params, x_star, workers=workers)
    gains = dlqr_gains(lin, params.feedback)
    closed = {n: eigen_pairs(closed_loop_eigenvalues(lin, K), 3) for n, K in gains.items()}
    rate = params.control.control_rate
    sampled = closed_loop_fixed_point(params, x_star, StepSettings(mode="sampled",
                                                                   control_rate=rate),
                                      workers=workers)
    gait = Gait(
        name=name, source=source, x_star=x_star, x_plus=sim.model.delta(x_star),
        residual=residual, step_length=chk.step_length, step_width=chk.step_width,
        step_duration=chk.step.duration, speed=chk.step_length / chk.step.duration,
        published=published or {}, eigenvalues_open_loop=eigen_pairs(lin.eigenvalues, 3),
        gains=gains, closed_loop_eigenvalues=closed, design=design or {},
        sampled={"control_rate": rate, "x_star": sampled.x_star, "residual": sampled.residual,
                 "distance_to_x_star": float(np.linalg.norm(sampled.x_star - x_star))})
    return gait, lin


def build_library(params: Params, spec: dict, workers: int | None = None, progress=None,
                  transitions: bool = True):
    """Build the gait library from a spec (published gaits, designed gaits, transitions).

    Published gaits: the fixed point is found by Newton from the printed x^-. Transition
    parameters xi are designed for every listed ordered pair (``transition.design_xi``).
    """
    from .library import GaitLibrary, TransitionParams
    from .poincare import periodic_gait
    from .transition import design_xi

    say = progress or (lambda msg: None)
    gaits = {}
    for name, pub in (spec.get("published") or {}).items():
        say(f"gait {name}: Newton solve from the published x^-")
        x_pub = np.asarray(pub["x_minus"], dtype=float)
        fp = periodic_gait(params, x_pub, workers=workers)
        say(f"gait {name}: residual {fp.residual:.2e} after {fp.iterations} iterations; gains")
        gaits[name], _ = characterize(params, name, "published", fp.x_star, fp.residual,
                                      published=dict(pub), workers=workers)
    lib = GaitLibrary(gaits, {}, notes=spec.get("notes", ""))
    if transitions:
        for pair in spec.get("transitions") or []:
            src, dst = pair
            say(f"transition {src} -> {dst}: optimizing xi")
            res = design_xi(params, lib.gait(src), lib.gait(dst))
            lib.transitions[(src, dst)] = TransitionParams(src, dst, res.xi, res.summary())
    return lib
