"""Virtual-constraint outputs and the input-output linearizing controller (eqs. 11, 22).

An ``Output`` is y = q_a - h(theta) with h = (cubic Bezier) + amplitude * (quintic bump):

* event-based output, eq. (12): h_e built from the actual initial state and the desired
  final state, plus h_s(theta, beta_k) of eq. (13);
* transition output, eq. (23): h_T from gait 2's initial state to gait 1's final state,
  plus h_m(theta, xi) of eq. (24);
* nominal output, eq. (8): the gait's fixed h_d (beta = 0), used by the naive baseline.

The controller imposes the output dynamics of eq. (11),
    J_y ddq = -Kp/eps^2 y - Kd/eps dy + h''(theta) dtheta^2,     J_y = dy/dq,
on the plant D ddq + H = B u (eq. 1). With B = [0; I] the two unactuated rows of eq. (1)
do not contain u, so these eight equations fix ddq, and u = (D ddq + H)[2:]. That is
exactly u = -(LgLf y)^-1 (Lf^2 y + Kp/eps^2 y + Kd/eps dy) of eq. (11), without forming
D^-1.

The eight equations are solved by their structure: the six output equations give the
actuated accelerations as an affine function of q1's, ddq_a = a + b ddq1 (theta depends
on q1 and q3 only), and the two unactuated rows of eq. (1) then leave a 2 x 2 system in
ddq1 and ddq2. The decoupling matrix LgLf y is singular exactly when that system is, or
when 1 + h3'/2 = 0 (h3 the stance knee's profile).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .bezier import Bezier, Bump, bezier_between, shaping_bump, transition_bump
from .model import NQ, NU, BipedModel
from .modes import StepMode
from .params import ControlParams


@dataclass(frozen=True)
class Output:
    """y = q_a - bezier(theta) - amplitude * bump(theta)."""

    kind: StepMode
    bezier: Bezier
    amplitude: np.ndarray       # beta (eq. 13) or xi (eq. 24), 6 values [rad]
    bump: Bump

    def __post_init__(self):
        # Power coefficients of the Bezier stacked over the bump amplitude: one (3x5)@(5x6)
        # product per evaluation gives h and its two theta-derivatives.
        object.__setattr__(self, "_coef", np.vstack([self.bezier.power_coefficients,
                                                     self.amplitude]))

    @property
    def coefficients(self) -> np.ndarray:
        """(5, 6): the Bezier's power coefficients over the bump amplitude."""
        return self._coef

    def basis_rows(self, th: float) -> tuple[list[float], list[float], list[float]]:
        """d^j/dtheta^j of [1, s, s^2, s^3, bump(theta)], j = 0, 1, 2, as plain floats: h
        and its derivatives are these rows times ``coefficients``."""
        bz = self.bezier
        d1 = 1.0 / (bz.theta_f - bz.theta_ini)
        s = (th - bz.theta_ini) * d1
        d2 = d1 * d1
        p, dp, ddp = self.bump.evaluate(th)
        return ([1.0, s, s * s, s * s * s, p], [0.0, d1, 2.0 * s * d1, 3.0 * s * s * d1, dp],
                [0.0, 0.0, 2.0 * d2, 6.0 * s * d2, ddp])

    def derivatives(self, th: float) -> np.ndarray:
        """(3, 6) array: rows h, dh/dtheta, d2h/dtheta2 at theta."""
        return np.array(self.basis_rows(th)) @ self._coef

    def evaluate(self, th: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """h, dh/dtheta, d2h/dtheta2 at theta."""
        h = self.derivatives(th)
        return h[0], h[1], h[2]


def event_output(x_plus: np.ndarray, x_minus_desired: np.ndarray, beta: np.ndarray) -> Output:
    """Eq. (12): h_e from the actual x^+ to the desired x^-, plus h_s(theta, beta)."""
    bz = bezier_between(x_plus, x_minus_desired)
    return Output(StepMode.EVENT, bz, np.asarray(beta, dtype=float).copy(),
                  shaping_bump(bz.theta_ini, bz.theta_f))


def transition_output(x_plus_from: np.ndarray, x_minus_to: np.ndarray, xi: np.ndarray) -> Output:
    """Eq. (23): h_T from (x^+)_2 to (x^-)_1, plus h_m(theta, xi) of eq. (24)."""
    bz = bezier_between(x_plus_from, x_minus_to)
    return Output(StepMode.TRANSITION, bz, np.asarray(xi, dtype=float).copy(),
                  transition_bump(bz.theta_ini, bz.theta_f))


def nominal_output(x_plus_nominal: np.ndarray, x_minus_nominal: np.ndarray) -> Output:
    """Eq. (8): the gait's own h_d (from its x^+ = Delta(x*) to x*), with no correction."""
    bz = bezier_between(x_plus_nominal, x_minus_nominal)
    return Output(StepMode.NOMINAL, bz, np.zeros(NU), shaping_bump(bz.theta_ini, bz.theta_f))


class Controller:
    """Input-output linearization of eq. (11)/(22) for a given ``Output``."""

    def __init__(self, model: BipedModel, gains: ControlParams):
        self.model = model
        self.kp = gains.Kp / gains.epsilon ** 2
        self.kd = gains.Kd / gains.epsilon

    def acceleration(self, output: Output, x: np.ndarray) -> np.ndarray:
        """ddq of the closed loop at state x.

        The two unactuated rows of eq. (1), D[0:2] ddq = -H[0:2], do not involve u; with the
        six output equations J_y ddq = -kp y - kd dy + h'' dtheta^2 they fix ddq (8 x 8).
        """
        return self._solve(output, x)[0]

    def _solve(self, output: Output, x: np.ndarray):
        """(ddq, D, H) of the closed loop at x. The small algebra runs on Python floats: on
        vectors of six, one numpy call costs more than the arithmetic it does."""
        q, dq = x[:NQ], x[NQ:]
        D, H = self.model.dynamics_terms(q, dq)
        xl = x.tolist()
        th = -xl[0] - 0.5 * xl[2]
        dth = -xl[8] - 0.5 * xl[10]
        b0, b1, b2 = output.basis_rows(th)         # d^j/dtheta^j of [1, s, s^2, s^3, bump]
        kp, kd = self.kp, self.kd
        kdd, dd = kd * dth, dth * dth
        rw = [kp * u + kdd * v + dd * w for u, v, w in zip(b0, b1, b2)]
        # kp h + kd dth h' + dth^2 h'' and h' for the six joints, in one product:
        wh, dh = (np.array((rw, b1)) @ output.coefficients).tolist()
        # ddq_a = h' ddtheta + w with w = h'' dth^2 - kp y - kd dy (y = qa - h,
        # dy = dqa - h' dth), and ddtheta = -ddq1 - ddq3/2: ddq_a = a + b ddq1.
        w = [wh[j] - kp * xl[2 + j] - kd * xl[10 + j] for j in range(NU)]
        den = 1.0 + 0.5 * dh[0]
        if den == 0.0:
            raise np.linalg.LinAlgError("decoupling matrix LgLf y is singular")
        f = 0.5 * w[0] / den
        a = [w[j] - f * dh[j] for j in range(NU)]
        b = [-dh[j] / den for j in range(NU)]
        # The unactuated rows: D[0:2, 0:2] [ddq1, ddq2] + D[0:2, 2:] (a + b ddq1) = -H[0:2].
        (db0, da0), (db1, da1) = (D[:2, 2:] @ np.array((b, a)).T).tolist()
        h0, h1 = H[:2].tolist()
        a00, a01, a10, a11 = (D[:2, :2]).ravel().tolist()
        a00 += db0
        a10 += db1
        r0, r1 = -h0 - da0, -h1 - da1
        det = a00 * a11 - a01 * a10
        if det == 0.0:
            raise np.linalg.LinAlgError("decoupling matrix LgLf y is singular")
        dd1 = (r0 * a11 - a01 * r1) / det
        dd2 = (a00 * r1 - a10 * r0) / det
        return np.array([dd1, dd2] + [a[j] + dd1 * b[j] for j in range(NU)]), D, H

    def closed_loop(self, output: Output, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(u, ddq) of the closed loop at state x; u = (D ddq + H)[2:] (eq. 1, B = [0; I])."""
        ddq, D, H = self._solve(output, x)
        return D[2:] @ ddq + H[2:], ddq

    def torque(self, output: Output, x: np.ndarray) -> np.ndarray:
        """u of eq. (11) (or eq. (22) for a transition output) at state x."""
        return self.closed_loop(output, x)[0]

