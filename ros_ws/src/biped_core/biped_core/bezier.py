"""Virtual-constraint profiles in the phase variable theta.

* the cubic Bezier polynomial h_d(alpha, theta) of eq. (9), with its coefficients
  deduced from an initial and a final state (docs/model.md, check 2);
* the fifth-order "bump" that both the shaping term h_s(theta, beta) of eq. (13) and the
  transition correction h_m(theta, xi) of eq. (24) are made of.

Eq. (9) prints s = (theta - theta_f)/(theta_f - theta_ini); we read it as
s = (theta - theta_ini)/(theta_f - theta_ini), which runs from 0 to 1 over a step and is the
only reading under which alpha_0 and alpha_3 are the initial and final joint positions.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .model import NQ, theta, theta_dot

# Bernstein -> power basis: h(s) = [1, s, s^2, s^3] @ (BERNSTEIN_TO_POWER @ alpha).
BERNSTEIN_TO_POWER = np.array([[1.0, 0.0, 0.0, 0.0],
                               [-3.0, 3.0, 0.0, 0.0],
                               [3.0, -6.0, 3.0, 0.0],
                               [-1.0, 3.0, -3.0, 1.0]])


@dataclass(frozen=True)
class Bezier:
    """h(theta) = sum_k alpha_k C(3,k) s^k (1-s)^(3-k), eq. (9), with
    s = (theta - theta_ini) / (theta_f - theta_ini)."""

    alpha: np.ndarray       # (4, 6): one row per coefficient alpha_0..alpha_3
    theta_ini: float
    theta_f: float

    @property
    def power_coefficients(self) -> np.ndarray:
        """(4, 6) coefficients c_k of h = sum_k c_k s^k."""
        return BERNSTEIN_TO_POWER @ self.alpha

    def basis(self, th: float) -> np.ndarray:
        """(3, 4) rows d^j/dtheta^j [1, s, s^2, s^3], j = 0, 1, 2, at theta."""
        span = self.theta_f - self.theta_ini
        s = (th - self.theta_ini) / span
        return np.array([[1.0, s, s * s, s * s * s],
                         [0.0, 1.0 / span, 2.0 * s / span, 3.0 * s * s / span],
                         [0.0, 0.0, 2.0 / span ** 2, 6.0 * s / span ** 2]])

    def evaluate(self, th: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """h, dh/dtheta and d2h/dtheta2 at theta (extrapolated outside [theta_ini, theta_f])."""
        h = self.basis(th) @ self.power_coefficients
        return h[0], h[1], h[2]


def bezier_between(x_plus: np.ndarray, x_minus: np.ndarray) -> Bezier:
    """Cubic Bezier of eq. (9) from the initial state x^+ to the final state x^- (docs/model.md,
    check 2).

    alpha_0 = qa^+, alpha_1 = qa^+ + (theta_f - theta_ini)/3 * dqa^+/dtheta^+,
    alpha_2 = qa^- - (theta_f - theta_ini)/3 * dqa^-/dtheta^-, alpha_3 = qa^-,
    so that h and dh/dtheta match both states' joint positions and slopes.
    """
    th_i, th_f = theta(x_plus[:NQ]), theta(x_minus[:NQ])
    span = th_f - th_i
    qa_p, qa_m = x_plus[2:NQ], x_minus[2:NQ]
    slope_p = x_plus[NQ + 2:] / theta_dot(x_plus[NQ:])
    slope_m = x_minus[NQ + 2:] / theta_dot(x_minus[NQ:])
    alpha = np.vstack([qa_p, qa_p + span / 3.0 * slope_p, qa_m - span / 3.0 * slope_m, qa_m])
    return Bezier(alpha, th_i, th_f)


@dataclass(frozen=True)
class Bump:
    """A fifth-order polynomial in theta, scaled so that its value at ``theta_peak`` is 1.

    On [theta_start, theta_end] it is p(tau) = c tau^2 (1 - tau)^3 with
    tau = (theta - theta_start)/(theta_end - theta_start): zero value and slope at
    theta_start, zero value, slope and curvature at theta_end. It is continued by zero
    beyond theta_end (C2 there) and by the same polynomial before theta_start.
    """

    theta_start: float
    theta_end: float
    theta_peak: float

    def __post_init__(self):
        span = self.theta_end - self.theta_start
        tm = (self.theta_peak - self.theta_start) / span
        object.__setattr__(self, "_span", span)
        object.__setattr__(self, "_c", 1.0 / (tm * tm * (1.0 - tm) ** 3))

    @property
    def shape(self) -> tuple[float, float, float]:
        """(theta_start, span, scale c): what ``bump_values`` needs."""
        return self.theta_start, self._span, self._c

    def evaluate(self, th: float) -> tuple[float, float, float]:
        return bump_values(th, self.theta_start, self._span, self._c)


@njit(cache=True)
def bump_values(th: float, start: float, span: float, c: float) -> tuple[float, float, float]:
    """p, dp/dtheta and d2p/dtheta2 of the bump p(tau) = c tau^2 (1 - tau)^3 of ``Bump``,
    tau = (theta - start)/span, continued by zero beyond tau = 1. Compiled (numba): the
    closed loop's right-hand side calls it from compiled code."""
    tau = (th - start) / span
    if tau >= 1.0:
        return 0.0, 0.0, 0.0
    r = 1.0 - tau
    p = c * tau * tau * r ** 3
    dp = c * (2.0 * tau * r ** 3 - 3.0 * tau * tau * r * r) / span
    ddp = c * (2.0 * r ** 3 - 12.0 * tau * r * r + 6.0 * tau * tau * r) / span ** 2
    return p, dp, ddp


def shaping_bump(theta_ini: float, theta_f: float) -> Bump:
    """The profile of h_s(theta, beta) = beta * bump(theta), eq. (13).

    Zero value and slope at theta_ini, beta at the mid-step (theta_ini + theta_f)/2, and
    identically zero on [0.1 theta_ini + 0.9 theta_f, theta_f] with position, velocity and
    acceleration continuous at the junction.
    """
    return Bump(theta_ini, 0.1 * theta_ini + 0.9 * theta_f, 0.5 * (theta_ini + theta_f))


def transition_bump(theta_ini_from: float, theta_f_to: float) -> Bump:
    """The profile of h_m(theta, xi) = xi * bump(theta), eq. (24).

    Zero value and slope at (theta_ini)_2, xi at the midpoint, zero value, velocity and
    acceleration at (theta_f)_1.
    """
    return Bump(theta_ini_from, theta_f_to, 0.5 * (theta_ini_from + theta_f_to))

