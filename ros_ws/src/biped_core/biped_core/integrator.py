"""The core's integrators: scipy's explicit Runge-Kutta methods with compiled stages.

The closed loop of eq. (11)/(22) is integrated with DOP853, the plant of eq. (2) over one
control tick with RK45; both are scipy's methods, with the stage arithmetic compiled.

Every continuous step of the core (Poincare maps, their Jacobians, gait and transition
design) integrates the closed loop with DOP853 (Dormand-Prince 8(5,3), Hairer's method) at
tolerances <= 1e-9: about 45 Runge-Kutta steps of 12 stages per walking step. In scipy's
``DOP853`` each stage costs a dozen small numpy operations around the right-hand side, and
the right-hand side itself three Python calls: together three times Pinocchio's own work.

``ClosedLoopDOP853`` is scipy's ``DOP853`` with its Runge-Kutta step replaced by one that
makes, per stage, the two Pinocchio calls (D and H of eq. 1) and one compiled call,
``closed_loop_stage``, which evaluates the closed loop into the stage, forms the next
stage's state from scipy's own tableau, and at the last stage computes scipy's error norm.
Everything else is scipy's: the coefficients, the first step, the step-size control (the
loop of ``_step_impl`` below is scipy's ``RungeKutta._step_impl`` with that one call
changed), the dense output and its three extra stages. The steps taken and the states they
reach are therefore scipy's, to rounding (a test compares the two step by step).

On a plant that is not the design model (model error, ``plants``) the closed loop is the
controller's torque of eq. (11), computed from the design model's D and H, acting on the
plant's own dynamics: per stage ``controller_torque`` (compiled) gives u, Pinocchio's ABA on
the plant's model the accelerations, and ``plant_field_stage`` the stage.

``plant_stage`` does the same for the zero-order-hold plant: one RK45 (Dormand-Prince
5(4)) step of scipy's tableau over a control tick, with Pinocchio's ABA between the stages
(``rigid.Plant``).
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin
from numba import njit
from scipy.integrate import DOP853, RK45
from scipy.integrate._ivp import dop853_coefficients as dop
from scipy.integrate._ivp.rk import MAX_FACTOR, MIN_FACTOR, SAFETY

from .control import SINGULAR, Controller, Output, controller_torque, field_into
from .model import NQ, BipedModel, joint_torque

N_STAGES = dop.N_STAGES
# Row s (1..11) combines stages 0..s-1 into stage s's state; row 12 (the weights B) gives
# the step's solution, where the last stage (FSAL) is evaluated.
TABLEAU = np.vstack([dop.A[:N_STAGES, :N_STAGES], dop.B[None, :]])
E3 = np.ascontiguousarray(dop.E3)
E5 = np.ascontiguousarray(dop.E5)
RK45_STAGES = RK45.n_stages
# Rows 1..5: the stages (A, padded to six columns); row 6: the weights B of the solution.
RK45_TABLEAU = np.vstack([np.hstack([RK45.A, np.zeros((RK45_STAGES, 1))]), RK45.B[None, :]])
RK45_E = np.ascontiguousarray(RK45.E)


@njit(cache=True)
def next_stage_state(K, s, row, y, h, ys):
    """ys = y + h sum_{j <= s} row[j] K[j]: the state of the stage after stage s (row: its
    line of the tableau), as scipy's rk_step forms it."""
    for i in range(ys.shape[0]):
        acc = 0.0
        for j in range(s + 1):
            acc += K[j, i] * row[j]
        ys[i] = y[i] + acc * h


@njit(cache=True)
def closed_loop_stage(s, K, ys, y, h, D, H, coef, shape, kp, kd, cost, rtol, atol):
    """Stage s of a DOP853 step from y with step h, the closed loop at the state ``ys``
    (D and H of eq. 1 there) written into K[s] (not for s = 0, K[0] = f(y) is known).

    For s < 12, ``ys`` is then overwritten with stage s+1's state y + h sum_j a_{s+1,j}
    K[j] and 0.0 returned; at s = 12, ``ys`` is the step's solution and the result is
    scipy's error norm of the step (< 1: accepted). -1.0: the decoupling matrix was
    singular at ``ys``."""
    if s > 0 and not field_into(K[s], ys, D, H, coef, shape, kp, kd, cost):
        return -1.0
    return dop853_tail(s, K, ys, y, h, rtol, atol)


@njit(cache=True)
def dop853_tail(s, K, ys, y, h, rtol, atol):
    """With K[s] known: for s < 12 stage s+1's state into ``ys`` (0.0 returned); at s = 12
    scipy's error norm of the step (``ys`` is then the step's solution)."""
    n = ys.shape[0]
    if s < N_STAGES:
        next_stage_state(K, s, TABLEAU[s + 1], y, h, ys)
        return 0.0
    e5 = e3 = 0.0
    for i in range(n):
        scale = atol + max(abs(y[i]), abs(ys[i])) * rtol
        a5 = 0.0
        a3 = 0.0
        for j in range(N_STAGES + 1):
            a5 += K[j, i] * E5[j]
            a3 += K[j, i] * E3[j]
        e5 += (a5 / scale) ** 2
        e3 += (a3 / scale) ** 2
    if e5 == 0.0 and e3 == 0.0:
        return 0.0
    return abs(h) * e5 / np.sqrt((e5 + 0.01 * e3) * n)


@njit(cache=True)
def plant_field_stage(s, K, ys, y, h, ddq, tau, cost, rtol, atol):
    """Stage s of a DOP853 step on a plant other than the design model: K[s] = (dq, the
    plant's ddq under tau, and ||u||^2 with ``cost``); then as ``dop853_tail``."""
    if s > 0:
        for i in range(NQ):
            K[s, i] = ys[NQ + i]
            K[s, NQ + i] = ddq[i]
        if cost:
            uu = 0.0
            for j in range(2, NQ):
                uu += tau[j] * tau[j]
            K[s, 2 * NQ] = uu
    return dop853_tail(s, K, ys, y, h, rtol, atol)


@njit(cache=True)
def plant_stage(s, K, ys, y, h, ddq, rtol, atol):
    """Stage s of scipy's RK45 step from y with step h on the plant x' = (dq, ddq): K[s] =
    (dq of ``ys``, ``ddq``, Pinocchio's ABA at ``ys``), not for s = 0 (K[0] is known).
    For s < 6, ``ys`` then becomes the next stage's state and 0.0 is returned; at s = 6,
    ``ys`` is the step's solution and the result scipy's error norm of the step."""
    n = ys.shape[0]
    nq = n // 2
    if s > 0:
        for i in range(nq):
            K[s, i] = ys[nq + i]
            K[s, nq + i] = ddq[i]
    if s < RK45_STAGES:
        next_stage_state(K, s, RK45_TABLEAU[s + 1], y, h, ys)
        return 0.0
    acc = 0.0
    for i in range(n):
        e = 0.0
        for j in range(RK45_STAGES + 1):
            e += K[j, i] * RK45_E[j]
        e = e * h / (atol + max(abs(y[i]), abs(ys[i])) * rtol)
        acc += e * e
    return np.sqrt(acc / n)


class ClosedLoopDOP853(DOP853):
    """scipy's DOP853 on the closed loop of eq. (11) of ``controller`` with ``output`` (with
    ``cost``, the state has a 17th entry, the running cost of eq. 10). ``fun`` is the same
    closed loop as a Python callable: scipy's first step and dense output evaluate it.

    ``plant``: the plant's own model, when it is not the controller's (model error): the
    controller's torque then acts on the plant's dynamics.

    ``fused_evals`` counts the right-hand sides evaluated in the compiled stages;
    ``load_at_y()`` gives (u, ddq) at the current state when the last stage computed them."""

    def __init__(self, fun, y0, t_bound, rtol, atol, controller: Controller, output: Output,
                 cost: bool = False, plant: BipedModel | None = None):
        self._fresh = False

        def python_fun(t, y):
            self._fresh = False         # D, H may be Pinocchio's buffers: now elsewhere
            return fun(t, y)
        super().__init__(python_fun, 0.0, y0, t_bound, rtol=rtol, atol=atol)
        self._ys = np.empty(self.n)
        self._q, self._dq = self._ys[:NQ], self._ys[NQ:2 * NQ]
        self._dynamics = controller.model.dynamics_terms
        self._args = (output.coefficients, output.shape, controller.kp, controller.kd,
                      bool(cost), float(self.rtol), float(self.atol))
        self._D, self._H = np.zeros((NQ, NQ)), np.zeros(NQ)     # until the first stage
        self.fused_evals = 0
        self._plant = plant
        if plant is not None:
            self._tau, self._scratch = np.zeros(NQ), np.empty(2 * NQ)
            self._ctrl_args = (output.coefficients, output.shape, controller.kp, controller.kd)
            self._rk_step = self._plant_rk_step

    def load_at_y(self):
        """(u, ddq) at ``self.y`` if the last right-hand side was evaluated there (the step's
        last stage is its end point), else None."""
        if not self._fresh:
            return None
        ddq = self.f[NQ:2 * NQ]
        if self._plant is not None:
            return self._tau[2:].copy(), ddq.copy()
        return joint_torque(self._D, self._H, ddq), ddq

    def _plant_rk_step(self, t, y, h):
        """One DOP853 step of the controller's torque on the plant's own dynamics."""
        K, ys, q, dq, dynamics = self.K, self._ys, self._q, self._dq, self._dynamics
        tau, scratch, args = self._tau, self._scratch, self._ctrl_args
        ss, data = self._plant.ss, self._plant.ss_data
        cost, rtol, atol = self._args[4:7]
        K[0] = self.f
        plant_field_stage(0, K, ys, y, h, scratch, tau, cost, rtol, atol)
        for s in range(1, N_STAGES + 1):
            D, H = dynamics(q, dq)
            if not controller_torque(tau, scratch, ys[:2 * NQ], D, H, *args):
                self.fused_evals += s
                self._fresh = False
                raise np.linalg.LinAlgError(SINGULAR)
            err = plant_field_stage(s, K, ys, y, h, pin.aba(ss, data, q, dq, tau), tau, cost,
                                    rtol, atol)
        self.fused_evals += N_STAGES
        self._fresh = True
        return ys.copy(), K[N_STAGES].copy(), err

    def _rk_step(self, t, y, h):
        """One DOP853 step: (y_new, f_new, error norm)."""
        K, ys, q, dq, dynamics = self.K, self._ys, self._q, self._dq, self._dynamics
        args = self._args
        K[0] = self.f
        D, H = self._D, self._H
        err = closed_loop_stage(0, K, ys, y, h, D, H, *args)      # D, H unused at s = 0
        for s in range(1, N_STAGES + 1):
            D, H = dynamics(q, dq)
            err = closed_loop_stage(s, K, ys, y, h, D, H, *args)
            if err < 0.0:
                self.fused_evals += s
                self._fresh = False
                raise np.linalg.LinAlgError(SINGULAR)
        self.fused_evals += N_STAGES
        self._D, self._H, self._fresh = D, H, True
        return ys.copy(), K[N_STAGES].copy(), err

    def _step_impl(self):
        # scipy's RungeKutta._step_impl (scipy 1.17), with rk_step and the error norm fused
        # into _rk_step.
        t = self.t
        y = self.y
        max_step = self.max_step
        min_step = 10 * np.abs(np.nextafter(t, self.direction * np.inf) - t)
        if self.h_abs > max_step:
            h_abs = max_step
        elif self.h_abs < min_step:
            h_abs = min_step
        else:
            h_abs = self.h_abs
        step_accepted = False
        step_rejected = False
        while not step_accepted:
            if h_abs < min_step:
                return False, self.TOO_SMALL_STEP
            h = h_abs * self.direction
            t_new = t + h
            if self.direction * (t_new - self.t_bound) > 0:
                t_new = self.t_bound
            h = t_new - t
            h_abs = np.abs(h)
            y_new, f_new, error_norm = self._rk_step(t, y, h)
            if error_norm < 1:
                if error_norm == 0:
                    factor = MAX_FACTOR
                else:
                    factor = min(MAX_FACTOR, SAFETY * error_norm ** self.error_exponent)
                if step_rejected:
                    factor = min(1, factor)
                h_abs *= factor
                step_accepted = True
            else:
                h_abs *= max(MIN_FACTOR, SAFETY * error_norm ** self.error_exponent)
                step_rejected = True
        self.h_previous = h
        self.y_old = y
        self.t = t_new
        self.y = y_new
        self.h_abs = h_abs
        self.f = f_new
        return True, None


def compile_kernels() -> None:
    """Compile the core's kernels into numba's disk cache (``make setup`` does): the closed
    loop's (``control.compile_kernels``) and ``closed_loop_stage`` for both state sizes."""
    from . import control
    control.compile_kernels()
    for n, cost in ((2 * NQ, False), (2 * NQ + 1, True)):
        K = np.zeros((N_STAGES + 1, n))
        ys = np.zeros(n)
        ys[8] = -1.0
        closed_loop_stage(1, K, ys, ys.copy(), 1e-3, np.eye(NQ), np.zeros(NQ),
                          np.zeros((5, 6)), np.array([0.0, 1.0, 0.0, 1.0, 1.0]), 1.0, 1.0,
                          cost, 1e-9, 1e-9)
        plant_field_stage(1, K, ys, ys.copy(), 1e-3, np.zeros(NQ), np.zeros(NQ), cost, 1e-9,
                          1e-9)
    K = np.zeros((RK45_STAGES + 1, 2 * NQ))
    plant_stage(1, K, np.zeros(2 * NQ), np.zeros(2 * NQ), 1e-3, np.zeros(NQ), 1e-9, 1e-9)
