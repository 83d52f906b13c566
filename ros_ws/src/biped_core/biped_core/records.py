"""What one integrated step leaves behind: ``StepRecord``, with its physical margins."""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Callable

import numpy as np

from . import constraints as C
from .control import Output
from .model import NQ, NU, BipedModel, ImpactResult
from .modes import StepEnd

IMPACT = StepEnd.IMPACT
THETA_STOP = StepEnd.THETA_STOP


@dataclass
class StepRecord:
    """One step from x^+ to x^- (or to a fall), sampled on a grid.

    ``u[i]`` is the torque acting from ``x[i]`` on (the held torque in the sampled mode),
    ``grf[i]`` the stance-foot contact force there. ``impact`` is the impact that ends the
    step (None if the step did not reach the ground).
    """

    x_plus: np.ndarray
    x_minus: np.ndarray
    duration: float
    impacted: bool
    fall: str | None
    t: np.ndarray                   # record grid [s]
    x: np.ndarray                   # (N, 16) states on the grid
    u: np.ndarray                   # (N, 6) torques [N m]
    grf: np.ndarray                 # (N, 3) stance-foot contact force [N]
    z_sw: np.ndarray                # (N,) swing-foot height [m]
    rhs_evals: int
    output: Output | None = None
    impact: ImpactResult | None = None
    torque_integral: float = float("nan")     # int ||u||^2 dt over the step [N^2 m^2 s]
    saturated_ticks: int = 0                  # ticks whose torque the actuators clipped
    # What an engine measures of the step itself, by constraint name (MuJoCo's contact forces,
    # slip and yaw, the lift-off of the impact it resolved at the step's start); these
    # replace the values computed from the states.
    measured: dict[str, float] = field(default_factory=dict)
    info: dict = field(default_factory=dict)  # an engine's own report of the step (plants)

    @cached_property
    def values(self) -> dict[str, float]:
        """The value of each physical constraint over the step (``constraints``)."""
        lift = self.impact.liftoff_velocity if self.impact is not None else None
        values = C.step_values(self.t, self.x, self.u, self.grf, self.z_sw, lift)
        values.update(self.measured)
        return values

    def margins(self, limits: C.PhysicalLimits) -> dict[str, C.Margin]:
        return {m.constraint: m for m in C.margins(self.values, limits)}

    def violations(self, limits: C.PhysicalLimits) -> list[C.Margin]:
        """The physical constraints this step breaks (``constraints``)."""
        return C.violations(self.values, limits)

    @property
    def effort(self) -> float:
        """int ||u||^2 dt over the step [N^2 m^2 s]: the integrated cost state (continuous
        mode) or, for the torques held over each tick (sampled), their exact sum."""
        if np.isfinite(self.torque_integral):
            return self.torque_integral
        return float(np.sum(np.sum(self.u[:-1] ** 2, axis=1) * np.diff(self.t)))

    @property
    def peak_torque_per_joint(self) -> np.ndarray:
        return np.max(np.abs(self.u), axis=0) if len(self.u) else np.zeros(NU)

    @property
    def peak_torque(self) -> float:
        return self.values[C.TORQUE]

    @property
    def min_normal_force(self) -> float:
        return self.values[C.NORMAL_FORCE]

    @property
    def max_friction_ratio(self) -> float:
        return self.values[C.FRICTION]

    @property
    def min_theta_dot(self) -> float:
        return self.values[C.THETA_DOT]

    @property
    def min_swing_height(self) -> float:
        """NaN for a step with no sample strictly inside it."""
        return self.values.get(C.SWING_FOOT, float("nan"))

    @property
    def swing_clearance(self) -> float:
        """Largest swing-foot height over the step [m] (a design target, not a limit)."""
        return float(np.max(self.z_sw))


def build_record(model: BipedModel, x_plus: np.ndarray, ts, xs, reason: str | None,
                 output: Output | None, rhs_evals: int = 0, us=None, grf=None,
                 load: Callable | None = None, loads=None, z_sw=None) -> StepRecord:
    """A StepRecord from the states on a grid.

    ``reason`` is "impact", "theta_stop" or why the step fell. The torques are ``us`` (the
    sampled mode: the torque held from each state) or, in the continuous mode, the closed
    loop's (u, ddq) at each state: ``load(x)``, or ``loads[i]`` where the caller already has
    them; the contact forces are ``grf`` where the caller already has them, else computed
    from the dynamics; the swing-foot heights ``z_sw`` (an engine's own), else the model's.
    """
    impacted = reason == IMPACT
    fall = None if impacted or reason == THETA_STOP else reason
    t = np.asarray(ts, dtype=float)
    X = np.asarray(xs, dtype=float)
    n = len(X)
    if us is not None and len(us) != n:
        raise ValueError(f"{len(us)} torques for {n} states")
    U = np.empty((n, NU))
    F = np.empty((n, 3))
    known = 0 if grf is None else len(grf)
    if known:
        F[:known] = grf
    for i, xi in enumerate(X):
        if us is None:
            known_load = loads[i] if loads is not None and i < len(loads) else None
            U[i], ddq = known_load if known_load is not None else load(xi)
        else:
            U[i] = us[i]
            if i < known:
                continue
            ddq = model.forward_dynamics(xi[:NQ], xi[NQ:], U[i])
        F[i] = model.ground_reaction(xi[:NQ], xi[NQ:], ddq)
    zsw = np.asarray(z_sw, dtype=float) if z_sw is not None else \
        np.array([model.swing_foot(xi[:NQ])[2] for xi in X])
    return StepRecord(x_plus=np.asarray(x_plus, dtype=float), x_minus=X[-1].copy(),
                      duration=float(t[-1]), impacted=impacted, fall=fall, t=t, x=X, u=U,
                      grf=F, z_sw=zsw, rhs_evals=rhs_evals, output=output)
