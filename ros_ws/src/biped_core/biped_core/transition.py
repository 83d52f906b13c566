"""The transition controller of section 3.3: one step from gait 2 to a neighbourhood of
gait 1 under y_T = q_a - (h_T(theta) + h_m(theta, xi)) (eqs. 22-24), with xi from the
optimization of eqs. (25)-(26) under physical constraints.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import NonlinearConstraint, minimize

from .control import transition_output
from .hybrid import Simulator, StepRecord, StepSettings
from .library import Gait
from .model import NQ, NU, theta, theta_dot
from .params import Params


def zero_dynamics_values(x: np.ndarray) -> np.ndarray:
    """[q2, theta_dot, dq2]: the quantities of the final-state constraint (26).

    Eq. (26) prints theta(t_f) in the middle slot; theta(t_f) = (theta_f)_1 by the
    definition of t_f, so the constraint would be void there. We read it as theta_dot.
    """
    return np.array([x[1], theta_dot(x[NQ:]), x[NQ + 1]])


def _concat(a: StepRecord, b: StepRecord) -> StepRecord:
    """Join a step integrated in two pieces (b starts where a ended)."""
    return replace(b, x_plus=a.x_plus, duration=a.duration + b.duration,
                   t=np.concatenate([a.t, a.duration + b.t[1:]]),
                   x=np.vstack([a.x, b.x[1:]]), u=np.vstack([a.u, b.u[1:]]),
                   grf=np.vstack([a.grf, b.grf[1:]]), z_sw=np.concatenate([a.z_sw, b.z_sw[1:]]),
                   rhs_evals=a.rhs_evals + b.rhs_evals)


@dataclass(frozen=True)
class TransitionStep:
    """The transition step and the state at theta = (theta_f)_1 (the t_f of eq. 26)."""

    step: StepRecord            # x^+ to the impact
    x_tf: np.ndarray            # state at t_f
    final_state_error: float    # left-hand side of (26)
    liftoff_velocity: float     # after the impact that ends the step [m/s]


def transition_step(sim: Simulator, source: Gait, target: Gait, xi: np.ndarray,
                    settings: StepSettings, x_plus: np.ndarray | None = None) -> TransitionStep:
    """Walk the transition step from x^+ (default: the source gait's nominal x^+)."""
    x_plus = source.x_plus if x_plus is None else x_plus
    out = transition_output(source.x_plus, target.x_star, xi)
    theta_f = theta(target.x_star[:NQ])
    first = sim.simulate_step(x_plus, out, replace(settings, theta_stop=theta_f))
    if first.impacted or first.fall:
        # Impact (or a fall) before theta_f: t_f lies on the virtual continuation.
        step = first
        virt = sim.simulate_step(first.x_minus, out, replace(settings, theta_stop=theta_f,
                                                             impact=False))
        x_tf = virt.x_minus
    else:
        x_tf = first.x_minus
        step = _concat(first, sim.simulate_step(x_tf, out, settings))
    err = float(np.linalg.norm(zero_dynamics_values(x_tf) - zero_dynamics_values(target.x_star)))
    lift = sim.model.impact(step.x_minus).liftoff_velocity if step.impacted else float("nan")
    return TransitionStep(step, x_tf, err, lift)


@dataclass
class TransitionDesign:
    xi: np.ndarray
    cost: float
    final_state_error: float
    min_normal_force: float
    max_friction_ratio: float
    min_swing_height: float
    min_theta_dot: float
    liftoff_velocity: float
    feasible: bool
    optimizer: str
    evaluations: int
    seconds: float
    peak_torque: float = float("nan")
    torque_bound: float = float("inf")

    def summary(self) -> dict:
        return {"cost": self.cost, "final_state_error": self.final_state_error,
                "min_normal_force": self.min_normal_force,
                "max_friction_ratio": self.max_friction_ratio,
                "min_swing_height": self.min_swing_height,
                "min_theta_dot": self.min_theta_dot, "liftoff_velocity": self.liftoff_velocity,
                "peak_torque": self.peak_torque, "torque_bound": self.torque_bound,
                "feasible": self.feasible, "optimizer": self.optimizer,
                "evaluations": self.evaluations, "seconds": self.seconds}


# The optimizer meets (26) with 0.1 % to spare, so the strict inequality holds after the
# rounding of the final re-simulation (the constraint is active at the optimum).
DESIGN_MARGIN = 0.999
DESIGN_TOL = 1e-10


def transition_margins(ts: TransitionStep, mu: float, delta: float,
                       torque_bound: float | None = None, margin: float = 1.0) -> np.ndarray:
    """Constraint values, each >= 0 when met: (26) (with ``delta`` scaled by ``margin``),
    normal force, friction cone, swing foot above ground, theta_dot > 0, lift-off, an
    impact at all, and the torque bound if given."""
    st = ts.step
    if not st.impacted:
        return -np.ones(7 + (torque_bound is not None))
    extra = [] if torque_bound is None else [torque_bound - st.peak_torque]
    return np.array([
        margin * delta - ts.final_state_error,
        st.min_normal_force,
        mu - st.max_friction_ratio,
        st.min_interior_swing_height,
        st.min_theta_dot,
        ts.liftoff_velocity,
        1.0,
        *extra,
    ])


def torque_envelope(params: Params, sim: Simulator, *gaits: Gait) -> float:
    """The torque bound of a transition: ``transition.torque_envelope`` times the largest
    nominal peak |u| of the gaits it connects, so that the actuators never see much more
    during a transition than during steady walking on either gait."""
    from .gait_design import nominal_step
    peaks = [nominal_step(sim, g.x_star, StepSettings(t_max=3 * g.step_duration)).step.peak_torque
             for g in gaits]
    return params.transition_torque_envelope * max(peaks)


def design_xi(params: Params, source: Gait, target: Gait, mu: float | None = None,
              delta: float | None = None, rtol: float = DESIGN_TOL,
              maxiter: int = 300, torque_bound: float | None = None) -> TransitionDesign:
    """Minimize xi'xi (eq. 25) subject to (26) and the physical constraints.

    Physical constraints along the transition step: normal force > 0, friction ratio
    <= mu, swing foot above the ground until the impact, theta_dot > 0, lift-off after the
    impact, and |u_i(t)| <= ``torque_bound`` (default: ``torque_envelope``; pass inf for
    the paper's problem without a torque bound).

    Optimizer: scipy's COBYQA, a derivative-free, model-based trust-region method for
    nonlinear constraints (Ragonneau & Zhang). Like the paper's pattern search it needs no
    gradients (the constraints are extrema over the step, only piecewise smooth, and every
    evaluation is a numerical integration), but it builds quadratic models and needs far
    fewer evaluations. It runs in two deterministic phases: (1) from xi = 0, minimize the
    peak torque under the other constraints, which finds a point inside the torque bound
    if there is one; (2) from there, minimize xi'xi under all the constraints.
    """
    mu = params.limits.mu if mu is None else mu
    delta = params.transition_delta if delta is None else delta
    sim = Simulator.from_params(params)
    t_start = time.perf_counter()
    if torque_bound is None:
        torque_bound = torque_envelope(params, sim, source, target)
    bounded = np.isfinite(torque_bound)
    settings = StepSettings(rtol=rtol, atol=rtol, t_max=params.limits.step_time_factor
                            * source.step_duration, hip_height_min=params.limits.hip_height_min,
                            record_dt=2e-3)
    n_margins = 7 + bounded
    cache: dict[bytes, tuple[float, np.ndarray]] = {}
    count = [0]

    def evaluate(xi: np.ndarray) -> tuple[float, np.ndarray]:
        key = np.asarray(xi, dtype=float).tobytes()
        if key not in cache:
            count[0] += 1
            try:
                ts = transition_step(sim, source, target, np.asarray(xi, float), settings)
                cache[key] = (ts.step.peak_torque if ts.step.impacted else np.inf,
                              transition_margins(ts, mu, delta,
                                                 torque_bound if bounded else None,
                                                 DESIGN_MARGIN))
            except (RuntimeError, np.linalg.LinAlgError):
                cache[key] = (np.inf, -np.ones(n_margins))
        return cache[key]

    options = {"maxfev": maxiter, "initial_tr_radius": 0.05, "final_tr_radius": 1e-5}
    xi0 = np.zeros(NU)
    phases = 1
    if bounded:
        # Phase 1: least peak torque under (26) and the other physical constraints.
        others = NonlinearConstraint(lambda xi: evaluate(xi)[1][:-1], 0.0, np.inf)
        res1 = minimize(lambda xi: min(evaluate(xi)[0], 1e3), xi0, method="COBYQA",
                        constraints=[others], options=options)
        xi0 = np.asarray(res1.x, dtype=float)
        phases = 2
    res = minimize(lambda xi: float(xi @ xi), xi0, method="COBYQA",
                   constraints=[NonlinearConstraint(lambda xi: evaluate(xi)[1], 0.0, np.inf)],
                   options=options)
    xi = np.asarray(res.x, dtype=float)
    if bounded and not np.all(evaluate(xi)[1] > 0) and np.all(evaluate(xi0)[1] > 0):
        xi = xi0                    # phase 2 ended outside: keep the feasible phase-1 point
    seconds = time.perf_counter() - t_start
    final = transition_step(sim, source, target, xi, replace(settings, record_dt=1e-3))
    m = transition_margins(final, mu, delta, torque_bound if bounded else None)
    st = final.step
    return TransitionDesign(
        xi=xi, cost=float(xi @ xi), final_state_error=final.final_state_error,
        min_normal_force=st.min_normal_force, max_friction_ratio=st.max_friction_ratio,
        min_swing_height=st.min_interior_swing_height,
        min_theta_dot=st.min_theta_dot,
        liftoff_velocity=final.liftoff_velocity, feasible=bool(np.all(m > 0)),
        optimizer=f"scipy.optimize.minimize(method='COBYQA'), {phases} phase(s)",
        evaluations=count[0], seconds=seconds, peak_torque=st.peak_torque,
        torque_bound=float(torque_bound))
