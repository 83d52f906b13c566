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

The gains of ``TickObserver`` are fixed, not the noise's: measured (README, Beyond the
design model), gains 0.01 and 1 settle gait 1 under noise on the angles alone at sigma up to
3e-5 rad, but with noise on both angles and rates no pair tried settles it, and small gains
on both make the estimate run away. ``KalmanObserver`` computes its gain each tick from the
noise instead (an extended Kalman filter on the same prediction): with the covariance P of
the estimate, the sensor's R = diag(sigma_angle^2, sigma_rate^2) and a process noise Q (the
model error the user allows for, per tick),

    P~_k = A_k P_{k-1} A_k^T + Q,   K_k = P~_k (P~_k + R)^-1,
    x^_k = x~_k + K_k (y_k - x~_k),  P_k = (I - K_k) P~_k (I - K_k)^T + K_k R K_k^T,

A_k = I + J dt + (J dt)^2 / 2 the tick's transition from the Jacobian J of eq. (2) at the
last estimate (Pinocchio's derivatives of its ABA), and across an impact P+ = D P- D^T + Q
with D the Jacobian of the impact map (eqs. 3-7, central differences). Its gain couples angles
and rates (the dynamics tell the one from the other); with Q = 0 it trusts the design model
entirely once it has seen enough ticks, which is right only on the design model.

Neither is for MuJoCo's contact, whose step starts at its touchdown, not at the design
model's x^+ (the engines rigid and mujoco-pinned have the rigid impact).
"""
from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp

from . import finite_diff
from .errors import InputError
from .model import NQ, NX, BipedModel, actuation
from .rigid import DesignLoop
from .sensing import NoiseSpec
from .settings import StepSettings

IMPACT_STEP = 1e-7      # [rad, rad/s] the central differences of the impact map's Jacobian
EXACT_SIGMA = 1e-9      # [rad, rad/s] the sigma a noiseless measurement is taken to have


def _pair(values, what: str, valid, expected: str) -> tuple[float, float]:
    """Two floats each ``valid``, or InputError naming ``what`` and what was ``expected``."""
    try:
        pair = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise InputError(f"{what}: {expected}, got {values!r}") from None
    if len(pair) != 2 or not all(math.isfinite(v) and valid(v) for v in pair):
        raise InputError(f"{what}: {expected}, got {values!r}")
    return pair


def process_noise(sigmas, what: str = "--kalman") -> tuple[float, float]:
    """(sigma on the angles [rad], on the rates [rad/s]) per tick, each finite and >= 0, or
    InputError naming ``what``."""
    return _pair(sigmas, what, lambda v: v >= 0.0, "two process noise sigmas >= 0")


def observer_gains(gains, what: str = "--observer") -> tuple[float, float]:
    """(gain on the angles, gain on the rates), each in (0, 1], or InputError naming ``what``."""
    return _pair(gains, what, lambda v: 0.0 < v <= 1.0, "two gains in (0, 1]")


class TickObserver:
    """The estimate of the plant's state from the controller's measurements and commands."""

    def __init__(self, model: BipedModel, gain_angle: float, gain_rate: float):
        gains = observer_gains((gain_angle, gain_rate), "observer gains")
        self.model = model
        self.alpha = np.concatenate((np.full(NQ, gains[0]), np.full(NQ, gains[1])))
        self._x: np.ndarray | None = None        # the estimate, or the next step's x+ predicted
        self._loop = DesignLoop(model)            # the design model's, one tick at a time

    def restart(self) -> None:
        """A new walk: no estimate yet (its first measurement is its first estimate)."""
        self._x = None

    def _fresh(self, y: np.ndarray) -> np.ndarray:
        """An estimate that starts from the measurement ``y`` itself."""
        self._x = np.array(y, dtype=float)
        return self._x

    def _correct(self, predicted: np.ndarray, y: np.ndarray) -> np.ndarray:
        return predicted + self.alpha * (y - predicted)

    def _propagate(self, x: np.ndarray, u: np.ndarray, duration: float,
                   settings: StepSettings) -> None:
        """What the prediction over ``duration`` from ``x`` under ``u`` does to the estimate's
        uncertainty (``KalmanObserver``; fixed gains keep none)."""

    def _through_impact(self, x_minus: np.ndarray) -> None:
        """What the impact map at ``x_minus`` does to the estimate's uncertainty."""

    def step_start(self, y: np.ndarray) -> np.ndarray:
        """The estimate at a step's first tick from its measurement ``y``."""
        if self._x is None:
            return self._fresh(y)
        self._x = self._correct(self._x, y)
        return self._x

    def tick(self, y: np.ndarray, u: np.ndarray, step: int, stance: int,
             settings: StepSettings) -> np.ndarray:
        """The estimate at the next tick of step ``step``, after the command ``u`` was held
        over the last one, from its measurement ``y``. Where the design model would end the
        step within that tick (the plant did not), the measurement itself."""
        plant, last = self._loop.plant(settings), self._x
        plant.begin(last, step, stance)
        if plant.tick(u).record is not None:
            return self._fresh(y)
        self._propagate(last, u, plant.dt, settings)
        self._x = self._correct(plant.x, y)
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
            self._propagate(self._x, u, duration, settings)
        x_minus = self._correct(predicted, y)
        self._through_impact(x_minus)
        self._x = self.model.impact(x_minus).x_plus
        return x_minus


class KalmanObserver(TickObserver):
    """The prediction of ``TickObserver`` with the gain of an extended Kalman filter: from
    the sensor's noise (``noise``) and a process noise of sigmas ``process`` per tick (angles
    [rad], rates [rad/s]; 0: the design model is the plant)."""

    def __init__(self, model: BipedModel, noise: NoiseSpec, process=(0.0, 0.0)):
        super().__init__(model, 1.0, 1.0)
        q = process_noise(process, "Kalman process noise")
        # A noiseless component at sigma EXACT_SIGMA, far below any noise studied: with a
        # zero R there and a covariance that shrinks, P + R loses its rank (measured: with
        # the rates exact, a pseudo-inverse then dropped them, and most walks fell).
        sigma = np.maximum([noise.angle, noise.rate], EXACT_SIGMA)
        self.R = np.diag(np.repeat(sigma ** 2, NQ))
        self.Q = np.diag(np.repeat([q[0] ** 2, q[1] ** 2], NQ))
        self.P: np.ndarray | None = None
        self._I = np.eye(NX)
        self._J = np.zeros((NX, NX))
        self._J[:NQ, NQ:] = np.eye(NQ)

    def restart(self) -> None:
        super().restart()
        self.P = None

    def _fresh(self, y: np.ndarray) -> np.ndarray:
        self.P = self.R.copy()
        return super()._fresh(y)

    def _correct(self, predicted: np.ndarray, y: np.ndarray) -> np.ndarray:
        gain = np.linalg.solve(self.P + self.R, self.P).T     # P (P + R)^-1, both symmetric
        rest = self._I - gain
        self.P = rest @ self.P @ rest.T + gain @ self.R @ gain.T
        return predicted + gain @ (y - predicted)

    def _propagate(self, x: np.ndarray, u: np.ndarray, duration: float,
                   settings: StepSettings) -> None:
        ss, data = self.model.ss, self.model.ss_data
        ddq_dq, ddq_dv, _ = pin.computeABADerivatives(ss, data, x[:NQ], x[NQ:], actuation(u))
        J = self._J
        J[NQ:, :NQ], J[NQ:, NQ:] = ddq_dq, ddq_dv
        Jh = J * duration
        A = self._I + Jh + 0.5 * Jh @ Jh
        self.P = A @ self.P @ A.T + self.Q * (duration * settings.control_rate)

    def _through_impact(self, x_minus: np.ndarray) -> None:
        # The impact map contracts some directions strongly (the singular values of D at
        # gait 1's x* go down to 2e-3): D P D^T alone makes the filter all but sure of the
        # predicted x+ there, so the model error allowed for per tick is allowed for the
        # impact too (measured: with torso mass +3 % and Q of sigmas 1, 1, the first x+
        # estimate was 0.47 off the measurement, and the walk fell).
        D = finite_diff.jacobian(lambda xs: [self.model.impact_map(x) for x in xs], x_minus,
                                 IMPACT_STEP)
        self.P = D @ self.P @ D.T + self.Q
