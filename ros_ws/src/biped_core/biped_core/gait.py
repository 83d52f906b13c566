"""One periodic gait's own step, and the zero-dynamics values that tell gaits apart.

Shared by the gait design (eq. 10), the transition design (eqs. 25-26) and the analyses.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .control import event_output
from .hybrid import Simulator
from .model import NQ, NU, ImpactResult, theta_dot
from .records import StepRecord
from .settings import StepSettings


def zero_dynamics_values(x: np.ndarray) -> np.ndarray:
    """[q2, theta_dot, dq2]: the quantities of the final-state constraint, eq. (26).

    Eq. (26) prints theta(t_f) in the middle slot; theta(t_f) = (theta_f)_1 by the
    definition of t_f, so the constraint would be void there. We read it as theta_dot.
    """
    return np.array([x[1], theta_dot(x[NQ:]), x[NQ + 1]])


@dataclass(frozen=True)
class GaitCheck:
    """One nominal step of a gait and the impact that ends it."""

    step: StepRecord
    impact: ImpactResult

    @property
    def step_length(self) -> float:
        return self.impact.step_length

    @property
    def step_width(self) -> float:
        return self.impact.step_width


def nominal_step(sim: Simulator, x_star: np.ndarray, settings: StepSettings,
                 record_dt: float = 1e-3) -> GaitCheck:
    """The gait's step from Delta(x*) under its own h_d (eq. 8), recorded every
    ``record_dt``. Raises RuntimeError if the step does not reach the ground."""
    x_plus = sim.model.impact_map(x_star)
    rec = sim.simulate_step(x_plus, event_output(x_plus, x_star, np.zeros(NU)),
                            replace(settings, record_dt=record_dt))
    if rec.impact is None:
        raise RuntimeError(f"the gait's own step does not reach the ground: {rec.fall}")
    return GaitCheck(rec, rec.impact)
