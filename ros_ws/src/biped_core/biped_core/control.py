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

That algebra, ``closed_loop_field``, is compiled (numba, cached on disk): it is the
inner loop of every step the core integrates, and in Python its few hundred operations on
small vectors cost eight times Pinocchio's D and H. ``NUMBA_DISABLE_JIT=1`` runs the same
function as plain Python (for a debugger).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .bezier import Bezier, Bump, bezier_between, bump_values, shaping_bump, transition_bump
from .model import NQ, NU, BipedModel, joint_torque
from .modes import StepMode
from .params import ControlParams

SINGULAR = "decoupling matrix LgLf y is singular"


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
        coef = np.ascontiguousarray(np.vstack([self.bezier.power_coefficients,
                                               self.amplitude]))
        object.__setattr__(self, "_coef", coef)
        bz = self.bezier
        object.__setattr__(self, "_shape", np.array([bz.theta_ini,
                                                     1.0 / (bz.theta_f - bz.theta_ini),
                                                     *self.bump.shape]))

    @property
    def coefficients(self) -> np.ndarray:
        """(5, 6): the Bezier's power coefficients over the bump amplitude."""
        return self._coef

    @property
    def shape(self) -> np.ndarray:
        """(theta_ini, 1/(theta_f - theta_ini), bump start, bump span, bump scale)."""
        return self._shape

    def basis_rows(self, th: float) -> tuple[tuple[float, ...], ...]:
        """d^j/dtheta^j of [1, s, s^2, s^3, bump(theta)], j = 0, 1, 2: h and its derivatives
        are these rows times ``coefficients``."""
        return basis_rows(th, *self._shape)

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
    """Input-output linearization of eq. (11)/(22) for a given ``Output``. It holds scratch
    buffers (its model's and ``torque``'s): use one per thread or process."""

    def __init__(self, model: BipedModel, gains: ControlParams):
        self.model = model
        self.kp = gains.Kp / gains.epsilon ** 2
        self.kd = gains.Kd / gains.epsilon
        self._tau, self._scratch = np.zeros(NQ), np.empty(2 * NQ)      # ``torque``'s buffers

    def acceleration(self, output: Output, x: np.ndarray) -> np.ndarray:
        """ddq of the closed loop at state x.

        The two unactuated rows of eq. (1), D[0:2] ddq = -H[0:2], do not involve u; with the
        six output equations J_y ddq = -kp y - kd dy + h'' dtheta^2 they fix ddq (8 x 8).
        """
        return self._solve(output, x)[0]

    def field(self, output: Output, x: np.ndarray, cost: bool = False):
        """(dx/dt, D, H) of the closed loop at x; with ``cost``, x has a 17th entry and dx/dt
        ends with ||u||^2 (the running cost of eq. (10)). D and H are Pinocchio's buffers,
        valid until the next call."""
        x = np.ascontiguousarray(x, dtype=float)    # one compiled signature, not several
        D, H = self.model.dynamics_terms(x[:NQ], x[NQ:2 * NQ])
        dx, ok = closed_loop_field(x, D, H, output.coefficients, output.shape, self.kp,
                                   self.kd, cost)
        if not ok:
            raise np.linalg.LinAlgError(SINGULAR)
        return dx, D, H

    def _solve(self, output: Output, x: np.ndarray):
        """(ddq, D, H) of the closed loop at x."""
        dx, D, H = self.field(output, x)
        return dx[NQ:], D, H

    def closed_loop(self, output: Output, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(u, ddq) of the closed loop of eq. (11) (eq. 22 for a transition output) at state x;
        u = (D ddq + H)[2:] (eq. 1, B = [0; I])."""
        ddq, D, H = self._solve(output, x)
        return joint_torque(D, H, ddq), ddq

    def torque(self, output: Output, x: np.ndarray) -> np.ndarray:
        """u of eq. (11) (or eq. (22) for a transition output) at state x: the torque the
        controller commands at a tick. One compiled call on Pinocchio's D and H
        (``controller_torque``), the one the closed loop on a mismatched plant makes too; it
        agrees with ``closed_loop``'s u to rounding. LinAlgError if the decoupling matrix is
        singular; a state that is not finite gives a torque that is not."""
        x = np.ascontiguousarray(x, dtype=float)
        D, H = self.model.dynamics_terms(x[:NQ], x[NQ:2 * NQ])
        if not controller_torque(self._tau, self._scratch, x[:2 * NQ], D, H,
                                 output.coefficients, output.shape, self.kp, self.kd):
            raise np.linalg.LinAlgError(SINGULAR)
        return self._tau[2:].copy()


@njit(cache=True)
def basis_rows(th: float, th_i: float, inv_span: float, b_start: float, b_span: float,
               b_c: float):
    """d^j/dtheta^j of [1, s, s^2, s^3, bump(theta)], j = 0, 1, 2, s = (theta - theta_ini)
    / (theta_f - theta_ini): the basis of h (eqs. 12, 23) and its two derivatives."""
    d1 = inv_span
    s = (th - th_i) * d1
    d2 = d1 * d1
    p, dp, ddp = bump_values(th, b_start, b_span, b_c)
    return ((1.0, s, s * s, s * s * s, p), (0.0, d1, 2.0 * s * d1, 3.0 * s * s * d1, dp),
            (0.0, 0.0, 2.0 * d2, 6.0 * s * d2, ddp))


@njit(cache=True)
def closed_loop_field(x, D, H, coef, shape, kp, kd, cost):
    """dx/dt of the closed loop of eq. (11)/(22) at x (16 entries; 17 with ``cost``, the last
    ||u||^2), given D and H of eq. (1) at x, the output's coefficients and shape and the
    gains; and whether the decoupling matrix was regular (False: dx/dt is not defined)."""
    dx = np.empty(2 * NQ + 1 if cost else 2 * NQ)
    return dx, field_into(dx, x, D, H, coef, shape, kp, kd, cost)


@njit(cache=True)
def controller_torque(tau, scratch, x, D, H, coef, shape, kp, kd):
    """tau = B u with u of eq. (11)/(22) at the state x, from the design model's D and H:
    the torque the controller commands. False if its decoupling matrix is singular."""
    if not field_into(scratch, x, D, H, coef, shape, kp, kd, False):
        return False
    tau[0] = tau[1] = 0.0
    for j in range(NU):                 # u = (D ddq + H)[2:], eq. (1) with B = [0; I]
        u = H[2 + j]
        for k in range(NQ):
            u += D[2 + j, k] * scratch[NQ + k]
        tau[2 + j] = u
    return True


@njit(cache=True)
def field_into(dx, x, D, H, coef, shape, kp, kd, cost):
    """``closed_loop_field`` (eq. 11) written into ``dx``; returns whether LgLf y was regular.

    ddq_a = h' ddtheta + w, w = h'' dth^2 - kp y - kd dy, ddtheta = -ddq1 - ddq3/2, so
    ddq_a = a + b ddq1; the unactuated rows D[0:2] ddq = -H[0:2] then give ddq1, ddq2."""
    n = 2 * NQ
    th = -x[0] - 0.5 * x[2]
    dth = -x[8] - 0.5 * x[10]
    b0, b1, b2 = basis_rows(th, shape[0], shape[1], shape[2], shape[3], shape[4])
    kdd, dd = kd * dth, dth * dth
    rw = np.empty(5)
    for k in range(5):
        rw[k] = kp * b0[k] + kdd * b1[k] + dd * b2[k]
    wh = np.zeros(NU)           # kp h + kd dth h' + dth^2 h''
    dh = np.zeros(NU)           # h'
    for k in range(5):
        for j in range(NU):
            wh[j] += rw[k] * coef[k, j]
            dh[j] += b1[k] * coef[k, j]
    den = 1.0 + 0.5 * dh[0]
    if den == 0.0:
        return False
    f = 0.5 * (wh[0] - kp * x[2] - kd * x[10]) / den
    a = np.empty(NU)
    b = np.empty(NU)
    for j in range(NU):
        a[j] = wh[j] - kp * x[2 + j] - kd * x[10 + j] - f * dh[j]
        b[j] = -dh[j] / den
    db0 = da0 = db1 = da1 = 0.0
    for j in range(NU):
        db0 += D[0, 2 + j] * b[j]
        da0 += D[0, 2 + j] * a[j]
        db1 += D[1, 2 + j] * b[j]
        da1 += D[1, 2 + j] * a[j]
    a00, a01 = D[0, 0] + db0, D[0, 1]
    a10, a11 = D[1, 0] + db1, D[1, 1]
    r0, r1 = -H[0] - da0, -H[1] - da1
    det = a00 * a11 - a01 * a10
    if det == 0.0:
        return False
    dd1 = (r0 * a11 - a01 * r1) / det
    dd2 = (a00 * r1 - a10 * r0) / det
    for i in range(NQ):
        dx[i] = x[NQ + i]
    dx[NQ] = dd1
    dx[NQ + 1] = dd2
    for j in range(NU):
        dx[NQ + 2 + j] = a[j] + dd1 * b[j]
    if cost:
        uu = 0.0
        for j in range(NU):       # u = (D ddq + H)[2:], eq. (1) with B = [0; I]
            u = H[2 + j]
            for k in range(NQ):
                u += D[2 + j, k] * dx[NQ + k]
            uu += u * u
        dx[n] = uu
    return True


def compile_kernels() -> None:
    """Compile the closed loop's kernels into numba's disk cache (``make setup`` does): the
    first compilation takes tens of seconds, a cached load a fraction of one."""
    x = np.zeros(2 * NQ + 1)
    x[8] = -1.0
    for cost in (False, True):
        closed_loop_field(x if cost else x[:2 * NQ].copy(), np.eye(NQ), np.zeros(NQ),
                          np.zeros((5, NU)), np.array([0.0, 1.0, 0.0, 1.0, 1.0]), 1.0, 1.0,
                          cost)
    controller_torque(np.zeros(NQ), np.empty(2 * NQ), x[:2 * NQ].copy(), np.eye(NQ),
                      np.zeros(NQ), np.zeros((5, NU)), np.array([0.0, 1.0, 0.0, 1.0, 1.0]),
                      1.0, 1.0)
    basis_rows(0.5, 0.0, 1.0, 0.0, 1.0, 1.0)
    bump_values(0.5, 0.0, 1.0, 1.0)
