"""A per-tick state observer on the controller's sensor path (not in the paper, which
measures the state exactly): what the controller and the supervisor use instead of a noisy
measurement (``sensing``).

Each tick the observer predicts the state on the design model, one tick of the
zero-order-hold loop (eq. 2 under the torque it sent) from its last estimate, and moves the
prediction by a fixed fraction of the measurement's departure from it:

    x^_k = x~_k + alpha (y_k - x~_k),   x~_k = Phi(x^_{k-1}, u_{k-1}),

``alpha`` being ``gain_angle`` on q1..q8 and ``gain_rate`` on dq1..dq8 (1: the measurement
itself). A step's x^- is predicted to the measured impact time (the plant's, not where the
design model's own event would fall: that moved with the estimate and left x^- ten times
further off than the raw measurement) and corrected alike; the next step starts from the
impact map (eqs. 3-7) of that estimate. On the design model without noise the estimate is
the state.

The gains are fixed, not the noise's: measured (README, Beyond the design model), gains
0.01 and 1 settle gait 1 under noise on the angles alone at sigma up to 3e-5 rad, but with
noise on both angles and rates no pair tried settles it, and small gains on both make the
estimate run away. Not on MuJoCo's contact, whose step starts at its touchdown, not at the
design model's x^+ (the engines rigid and mujoco-pinned have the rigid impact).
"""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

from .errors import InputError
from .model import NQ, BipedModel
from .rigid import Plant
from .settings import StepSettings


def observer_gains(gains, what: str = "--observer") -> tuple[float, float]:
    """(gain on the angles, gain on the rates), each in (0, 1], or InputError naming ``what``."""
    try:
        values = tuple(float(g) for g in gains)
    except (TypeError, ValueError):
        raise InputError(f"{what}: two gains in (0, 1], got {gains!r}") from None
    if len(values) != 2 or not all(math.isfinite(g) and 0.0 < g <= 1.0 for g in values):
        raise InputError(f"{what}: two gains in (0, 1], got {gains!r}")
    return values


class TickObserver:
    """The estimate of the plant's state from the controller's measurements and commands."""

    def __init__(self, model: BipedModel, gain_angle: float, gain_rate: float):
        gains = observer_gains((gain_angle, gain_rate), "observer gains")
        self.model = model
        self.alpha = np.concatenate((np.full(NQ, gains[0]), np.full(NQ, gains[1])))
        self._x: np.ndarray | None = None        # the estimate, or the next step's x+ predicted
        self._plant: Plant | None = None          # the design model's loop, one tick at a time
        self._settings: StepSettings | None = None   # ... configured for these

    def restart(self) -> None:
        """A new walk: no estimate yet (its first measurement is its first estimate)."""
        self._x = None

    def _correct(self, predicted: np.ndarray, y: np.ndarray) -> np.ndarray:
        return predicted + self.alpha * (y - predicted)

    def step_start(self, y: np.ndarray) -> np.ndarray:
        """The estimate at a step's first tick from its measurement ``y``."""
        self._x = np.array(y, dtype=float) if self._x is None else self._correct(self._x, y)
        return self._x

    def tick(self, y: np.ndarray, u: np.ndarray, step: int, stance: int,
             settings: StepSettings) -> np.ndarray:
        """The estimate at the next tick of step ``step``, after the command ``u`` was held
        over the last one, from its measurement ``y``. Where the design model would end the
        step within that tick (the plant did not), the measurement itself."""
        if self._plant is None:
            self._plant = Plant(self.model, settings, None)
        elif settings is not self._settings:
            self._plant.configure(settings)
        self._settings = settings
        self._plant.begin(self._x, step, stance)
        if self._plant.tick(u).record is not None:
            self._x = np.array(y, dtype=float)
        else:
            self._x = self._correct(self._plant.x, y)
        return self._x

    def pre_impact(self, y: np.ndarray, u: np.ndarray, duration: float,
                   settings: StepSettings) -> np.ndarray:
        """The estimate of x^- from its measurement ``y``, ``duration`` after the last tick
        under ``u``; the next step's first estimate is predicted by the impact map of it."""
        predicted = self._x
        if duration > 0.0:
            u = np.asarray(u, dtype=float)

            def rhs(_t, x):                       # eq. (2) under the held torque
                return np.concatenate((x[NQ:], self.model.forward_dynamics(x[:NQ], x[NQ:], u)))
            predicted = solve_ivp(rhs, (0.0, duration), self._x, method="RK45",
                                  rtol=settings.rtol, atol=settings.atol).y[:, -1]
        x_minus = self._correct(predicted, y)
        self._x = self.model.impact(x_minus).x_plus
        return x_minus
