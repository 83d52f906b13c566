"""The transition controller of section 3.3: one step from gait 2 to a neighbourhood of
gait 1 under y_T = q_a - (h_T(theta) + h_m(theta, xi)) (eqs. 22-24), with xi from the
optimization of eqs. (25)-(26) under the physical constraints (``constraints``).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import minimize

from . import constraints as C
from . import finite_diff
from .control import transition_output
from .errors import ComputationError
from .gait import nominal_step, zero_dynamics_values
from .hybrid import Simulator
from .library import Gait
from .model import NQ, NU, theta
from .records import StepRecord
from .settings import StepSettings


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

    step: StepRecord            # x^+ to the impact (its ``impact`` ends it)
    x_tf: np.ndarray            # state at t_f
    final_state_error: float    # left-hand side of (26)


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
    return TransitionStep(step, x_tf, err)


@dataclass
class TransitionDesign:
    xi: np.ndarray
    cost: float
    final_state_error: float
    delta: float                        # the delta of eq. (26)
    margins: dict[str, C.Margin]        # the physical constraints of the transition step
    feasible: bool
    optimizer: str
    evaluations: int
    seconds: float
    torque_bound: float = float("inf")  # the torque envelope the design kept (inf: u_max only)
    converged: bool = False             # the design ended on SLSQP's convergence test
    message: str = ""                   # the optimizer's last word
    iterations: int = 0

    @property
    def peak_torque(self) -> float:
        return self.margins[C.TORQUE].value if C.TORQUE in self.margins else float("nan")

    def why_infeasible(self) -> list[str]:
        """What the design misses, one line each (empty when feasible)."""
        out = [] if self.final_state_error < self.delta else [
            f"final-state error (26) {self.final_state_error:.3g} >= delta = {self.delta:g}"]
        if not self.margins:
            out.append("the transition step does not reach the ground")
        out += [m.message() for m in self.margins.values() if not m.met]
        return out

    def summary(self) -> dict:
        return {"cost": self.cost, "final_state_error": self.final_state_error,
                "delta": self.delta,
                **C.keyed({k: m.value for k, m in self.margins.items()}),
                "peak_torque": self.peak_torque, "torque_bound": self.torque_bound,
                "feasible": self.feasible, "why_infeasible": self.why_infeasible(),
                "optimizer": self.optimizer, "evaluations": self.evaluations,
                "converged": self.converged,
                "optimizer_message": self.message, "iterations": self.iterations,
                "seconds": self.seconds}


# The optimizer meets (26) and the torque bound with 0.1 % to spare, so that they still hold
# in the verdict: the final re-simulation rounds differently, and it samples the torque
# every 1 ms where the design samples every 2 ms (a design held to the bound itself ended
# at 9.0170 N m there and 9.0183 at 1 ms, outside the envelope of 9.0170). Both constraints
# are active at the optimum.
DESIGN_MARGIN = 0.999
DESIGN_TOL = 1e-10
DESIGN_RECORD_DT = 2e-3     # the design's sample grid [s]
DESIGN_MAXITER = 200        # SLSQP's iterations (1-33 in the shipped library, 80 at most seen)
# Central differences at integration tolerance 1e-10: the integration's noise (about
# DESIGN_TOL / h) and the truncation (h^2 times the third derivative) are both near 1e-7.
FD_STEP = 5e-4
FTOL = 1e-10                # SLSQP's test on xi'xi [rad^2] (xi'xi is 0.01-1 here)
N_MARGINS = 2 + len(C.MODEL_CONSTRAINTS)    # (26), an impact at all, the physical constraints


def step_limits(params, torque_bound: float) -> C.PhysicalLimits:
    """The physical limits of a transition step: mu, and the torque envelope within u_max."""
    lim = C.PhysicalLimits.from_params(params)
    return replace(lim, torque=min(lim.torque, torque_bound))


def transition_margins(ts: TransitionStep, limits: C.PhysicalLimits, delta: float,
                       margin: float = 1.0, torque: bool = True) -> np.ndarray:
    """Constraint values, each > 0 when met: eq. (26) (with ``delta`` scaled by ``margin``), the
    slack of each physical constraint of the step but the torque, an impact at all, and
    the torque's slack (left out with ``torque=False``: a design phase that minimizes it)."""
    n = N_MARGINS - (not torque)
    if not ts.step.impacted:
        return -np.ones(n)
    slack = {m.constraint: m.slack() for m in C.margins(ts.step.values, limits)}
    peak = slack.pop(C.TORQUE)
    return np.array([margin * delta - ts.final_state_error, *slack.values(), 1.0,
                     *([peak] if torque else [])])


def torque_envelope(params, sim: Simulator, *gaits: Gait) -> float:
    """The torque bound of a transition: ``transition.torque_envelope`` times the largest
    nominal peak |u| of the gaits it connects, so that the actuators never see much more
    during a transition than during steady walking on either gait."""
    peaks = [nominal_step(sim, g.x_star, StepSettings.from_params(params, g.step_duration)
                          ).step.peak_torque for g in gaits]
    return params.transition_torque_envelope * max(peaks)


def torque_samples(step: StepRecord, limit: float, n: int) -> np.ndarray:
    """limit - |u_i(t_k)| at each sample of the step and each joint (> 0 where it holds),
    padded to ``n`` samples with the last (the impact's): the torque constraint of eqs.
    (25)-(26) as smooth inequalities, one per sample. Their minimum (the bound less the
    peak, one value) has a kink wherever the peak passes from one sample or joint to
    another. Padding with the impact's row keeps each inequality continuous as the step
    grows by a sample."""
    u = np.abs(np.asarray(step.u, dtype=float))
    if len(u) > n:
        raise ComputationError(f"a transition step of {len(u)} samples (at most {n})")
    u = np.vstack([u, np.repeat(u[-1:], n - len(u), axis=0)])
    return (limit - u).ravel()


def design_xi(params, source: Gait, target: Gait, rtol: float = DESIGN_TOL,
              maxiter: int = DESIGN_MAXITER, torque_bound: float | None = None
              ) -> TransitionDesign:
    """Minimize xi'xi (eq. 25) subject to (26) and the physical constraints.

    Physical constraints along the transition step (``constraints``): normal force > 0,
    friction ratio <= mu, swing foot above the ground, lift-off after the impact,
    theta_dot > 0, and |u_i(t)| <= the torque bound (default: ``torque_envelope``; pass
    inf for the paper's problem, which keeps only the actuators' u_max).

    Optimizer: scipy's SLSQP from xi = 0, with central-difference gradients (``FD_STEP``).
    The torque bound is one smooth inequality per sample and joint (``torque_samples``),
    since it is the one that is active at the optimum (eq. 26 is the other); the step is
    recorded on a fixed time grid only (``StepSettings.grid_only``), so that every value
    is a function of xi alone and not of where the integrator put its steps. Both together
    make the design end on SLSQP's convergence test at the same xi when the last digits
    of the arithmetic change (``biped library build --tolerance-factor``).
    """
    delta = params.transition_delta
    sim = Simulator.from_params(params)
    t_start = time.perf_counter()
    if torque_bound is None:
        torque_bound = torque_envelope(params, sim, source, target)
    limits = step_limits(params, torque_bound)
    design_limits = step_limits(params, torque_bound * DESIGN_MARGIN)
    settings = StepSettings.from_params(params, source.step_duration, rtol=rtol, atol=rtol,
                                        record_dt=DESIGN_RECORD_DT, grid_only=True)
    n_samples = int(np.ceil(settings.t_max / DESIGN_RECORD_DT)) + 2
    n_con = N_MARGINS - 1 + n_samples * NU
    cache: dict[bytes, np.ndarray] = {}
    count = [0]

    def constraints(xi: np.ndarray) -> np.ndarray:
        """Every inequality of the design (> 0 when met): (26), the other physical
        constraints, an impact at all, then the torque at each sample."""
        key = np.asarray(xi, dtype=float).tobytes()
        if key not in cache:
            count[0] += 1
            try:
                ts = transition_step(sim, source, target, np.asarray(xi, float), settings)
            except (RuntimeError, np.linalg.LinAlgError):
                ts = None
            if ts is None or not ts.step.impacted:
                cache[key] = -np.ones(n_con)
            else:
                cache[key] = np.concatenate([
                    transition_margins(ts, design_limits, delta, DESIGN_MARGIN, torque=False),
                    torque_samples(ts.step, design_limits.torque, n_samples)])
        return cache[key]

    def jacobian(xi: np.ndarray) -> np.ndarray:
        return finite_diff.jacobian(lambda pts: [constraints(p) for p in pts],
                                    np.asarray(xi, dtype=float), FD_STEP)

    res = minimize(lambda xi: float(xi @ xi), np.zeros(NU), jac=lambda xi: 2.0 * xi,
                   method="SLSQP", constraints=[{"type": "ineq", "fun": constraints,
                                                 "jac": jacobian}],
                   options={"maxiter": maxiter, "ftol": FTOL})
    xi = np.asarray(res.x, dtype=float)
    seconds = time.perf_counter() - t_start
    final = transition_step(sim, source, target, xi, replace(settings, record_dt=1e-3,
                                                             grid_only=False))
    m = transition_margins(final, limits, delta)
    return TransitionDesign(
        xi=xi, cost=float(xi @ xi), final_state_error=final.final_state_error, delta=delta,
        margins=final.step.margins(limits) if final.step.impacted else {},
        feasible=bool(np.all(m > 0)),
        optimizer="scipy.optimize.minimize(method='SLSQP'), central differences",
        evaluations=count[0], seconds=seconds, torque_bound=float(torque_bound),
        converged=res.status == 0, message=str(res.message), iterations=int(res.nit))
