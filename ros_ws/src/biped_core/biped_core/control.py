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
D^-1 (one 8x8 solve per evaluation).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dgesv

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

    def derivatives(self, th: float) -> np.ndarray:
        """(3, 6) array: rows h, dh/dtheta, d2h/dtheta2 at theta."""
        basis = np.empty((3, 5))
        basis[:, :4] = self.bezier.basis(th)
        basis[:, 4] = self.bump.evaluate(th)
        return basis @ self._coef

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
        # Rows of [D[0:2, :]; J_y]: only the two unactuated rows of D and the columns q1, q3
        # of J_y = [0 I] - dh (dtheta/dq) change from call to call.
        self._m = np.zeros((NQ, NQ))
        self._m[2:, 2:] = np.eye(NU)
        self._rhs = np.zeros(NQ)
        self._e0 = np.eye(NU)[0]
        # kp * q_a + kd * dq_a as one product with the state.
        self._pd = np.hstack([np.zeros((NU, 2)), self.kp * np.eye(NU),
                              np.zeros((NU, 2)), self.kd * np.eye(NU)])

    def acceleration(self, output: Output, x: np.ndarray) -> np.ndarray:
        """ddq of the closed loop at state x.

        The two unactuated rows of eq. (1), D[0:2] ddq = -H[0:2], do not involve u; with the
        six output equations J_y ddq = -kp y - kd dy + h'' dtheta^2 they fix ddq (8 x 8).
        """
        return self._solve(output, x)[0]

    def _solve(self, output: Output, x: np.ndarray):
        dq = x[NQ:]
        th = -x[0] - 0.5 * x[2]
        dth = -dq[0] - 0.5 * dq[2]
        hs = output.derivatives(th)           # rows h, dh/dtheta, d2h/dtheta2
        D, H = self.model.dynamics_terms(x[:NQ], dq)
        m = self._m
        m[:2] = D[:2]
        dh = hs[1]
        m[2:, 0] = dh                          # d theta/dq has -1 at q1 and -1/2 at q3
        m[2:, 2] = self._e0 + 0.5 * dh
        r = self._rhs
        r[0] = -H[0]
        r[1] = -H[1]
        # J_y ddq = -kp y - kd dy + h'' dth^2, with y = qa - h and dy = dqa - h' dth:
        r[2:] = np.array([self.kp, self.kd * dth, dth * dth]) @ hs - self._pd @ x
        _, _, ddq, info = dgesv(m, r)
        if info != 0:
            raise np.linalg.LinAlgError("decoupling matrix LgLf y is singular")
        return ddq, D, H

    def closed_loop(self, output: Output, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(u, ddq) of the closed loop at state x; u = (D ddq + H)[2:] (eq. 1, B = [0; I])."""
        ddq, D, H = self._solve(output, x)
        return D[2:] @ ddq + H[2:], ddq

    def torque(self, output: Output, x: np.ndarray) -> np.ndarray:
        """u of eq. (11) (or eq. (22) for a transition output) at state x."""
        return self.closed_loop(output, x)[0]

