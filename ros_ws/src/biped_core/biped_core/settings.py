"""How one step is integrated: ``StepSettings``, built from the parameter file.

The integration tolerances are properties of the numerical method, defined here; the
control rate and the fall limits are properties of the robot and its controller, read from
the parameter file (``StepSettings.from_params``) and nowhere typed again.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

from .errors import InputError
from .modes import SimMode, choice

ANALYSIS_TOL = 1e-10       # rtol = atol of the continuous mode by default
STRICT_TOL = 1e-12         # for fixed points and Jacobians
EVENT_XTOL = 1e-15         # Brent tolerance on time; |dz/dt| < 1 m/s gives |z_sw| < 1e-12


@dataclass(frozen=True)
class StepSettings:
    """How one step is integrated, and when it counts as a fall."""

    control_rate: float                 # zero-order-hold rate of the sampled mode [Hz]
    t_max: float                        # a fall if no impact by then [s]
    hip_height_min: float               # a fall below this stance-hip height [m]
    mode: SimMode = SimMode.CONTINUOUS
    rtol: float = ANALYSIS_TOL
    atol: float = ANALYSIS_TOL
    record_dt: float | None = None      # also record on this uniform grid (continuous mode)
    # Record the grid and the step's two ends only, not the solver's own steps: then every
    # extremum over the step (peak torque, least normal force, clearance) is a function of
    # the initial state alone, not of where the tolerance put the steps (the designs).
    grid_only: bool = False
    theta_stop: float | None = None     # end the step when theta reaches this (no impact)
    impact: bool = True                 # False: ignore the ground (virtual continuation)
    cost: bool = False                  # also integrate int ||u||^2 dt (continuous mode)
    max_steps: int = 20000              # solver steps before the step counts as failed

    def __post_init__(self):
        object.__setattr__(self, "mode", choice(SimMode, self.mode, "simulation mode"))
        if not (0 < self.rtol <= 1e-6 and 0 < self.atol <= 1e-6):
            raise InputError("integration tolerances must lie in (0, 1e-6]")
        if not self.control_rate > 0:
            raise InputError("control_rate must be positive")
        if not self.t_max > 0:
            raise InputError("the step time limit must be positive")

    @classmethod
    def from_params(cls, params, nominal_step_time: float, **overrides) -> "StepSettings":
        """Settings with the control rate and the fall limits of a parameter file; a step
        falls if it has not impacted within ``limits.step_time_factor`` times
        ``nominal_step_time`` (the duration of the gait's own step)."""
        if not nominal_step_time > 0:
            raise InputError(f"the nominal step time must be positive, got {nominal_step_time!r}")
        base = dict(control_rate=params.control.control_rate,
                    t_max=params.limits.step_time_factor * nominal_step_time,
                    hip_height_min=params.limits.hip_height_min)
        base.update(overrides)
        return cls(**base)

    def strict(self) -> "StepSettings":
        """The continuous mode at tolerance 1e-12 with these limits: fixed points, Jacobians."""
        return replace(self, mode=SimMode.CONTINUOUS, rtol=STRICT_TOL, atol=STRICT_TOL,
                       record_dt=None, grid_only=False, theta_stop=None, impact=True,
                       cost=False)
