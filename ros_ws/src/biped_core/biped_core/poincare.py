"""Poincare analysis on the switching surface: the map P(x, beta) of eq. (14), fixed points,
and the Jacobians A = dP/dx, F = dP/dbeta by central differences, computed in parallel.

P maps a pre-impact state x_{k-1} in S to the next one: x^+ = Delta(x_{k-1}), then one step
under the event-based output of eq. (12) with h_e built from that x^+ and the gait's desired
final state, and h_s(theta, beta) of eq. (13).

A gait is defined by its desired final state x_d; it is periodic when x_d is a fixed point
of its own map, P(x_d; x_d, 0) = x_d, so that the Bezier coefficients of eq. (9) built from
Delta(x_d) and x_d describe the orbit exactly. ``periodic_gait`` finds such an x_d near a
given (e.g. published) state by a Gauss-Newton iteration.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import finite_diff
from .control import event_output
from .errors import BipedError, ComputationError
from .hybrid import Simulator
from .model import NQ, NU, NX
from .parallel import pmap, simulator
from .records import StepRecord
from .settings import StepSettings

JACOBIAN_STEP_X = 1e-4
JACOBIAN_STEP_BETA = 1e-4


class MapUndefined(BipedError):
    """The step from this state does not reach the switching surface (a fall)."""


def poincare_step(sim: Simulator, x_minus: np.ndarray, x_desired: np.ndarray,
                  beta: np.ndarray, settings: StepSettings) -> StepRecord:
    """One application of P (eq. 14) from the pre-impact state ``x_minus``, with its record."""
    x_plus = sim.model.impact_map(x_minus)
    rec = sim.simulate_step(x_plus, event_output(x_plus, x_desired, beta), settings)
    if not rec.impacted:
        raise MapUndefined(f"the step does not reach the switching surface: {rec.fall}")
    return rec


def poincare_map(sim: Simulator, x_minus: np.ndarray, x_desired: np.ndarray,
                 beta: np.ndarray, settings: StepSettings) -> np.ndarray:
    """P(x_{k-1}, beta_k) of eq. (14)."""
    return poincare_step(sim, x_minus, x_desired, beta, settings).x_minus


def _map_task(task) -> np.ndarray:
    params, x_minus, x_desired, beta, settings = task
    return poincare_map(simulator(params), x_minus, x_desired, beta, settings)


def maps(params, points, settings: StepSettings, desc: str | None = None) -> list[np.ndarray]:
    """P at many (x_minus, x_desired, beta) points, in parallel (``parallel.pmap``)."""
    return pmap(_map_task, [(params, x, xd, b, settings) for x, xd, b in points], desc)


@dataclass(frozen=True)
class Linearization:
    """delta x_k = A delta x_{k-1} + F beta_k, the linearization of eq. (14) at x*."""

    A: np.ndarray       # (16, 16)
    F: np.ndarray       # (16, 6)
    x_star: np.ndarray

    @property
    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of A sorted by decreasing magnitude."""
        ev = np.linalg.eigvals(self.A)
        return ev[np.argsort(-np.abs(ev))]


def jacobians(params, x_star: np.ndarray, settings: StepSettings,
              step_x: float = JACOBIAN_STEP_X, step_beta: float = JACOBIAN_STEP_BETA
              ) -> Linearization:
    """A = dP/dx and F = dP/dbeta at the fixed point x*, by central differences: the
    linearization the DLQR of section 3.2 is designed on.

    Step sizes: with the map evaluated at tolerance tau = 1e-12 (``StepSettings.strict``),
    the central-difference error is about h^2 |P'''| / 6 + tau / h, smallest near
    h = (3 tau / |P'''|)^(1/3) ~ 1e-4 for |P'''| ~ 1 (angles in rad, rates in rad/s, beta in
    rad are all of order one), where both terms are ~1e-8, i.e. A and F are good to about
    eight digits. A perturbation of x moves it off S by O(h); P is defined for any state
    near S (the step starts from Delta(x)), so no projection is needed.

    The 2 x (16 + 6) evaluations are independent and run in one parallel sweep.
    """
    strict = settings.strict()
    zero = np.zeros(NU)
    xs = finite_diff.points(x_star, step_x)
    bs = finite_diff.points(zero, step_beta)
    out = maps(params, [(x, x_star, zero) for x in xs] + [(x_star, x_star, b) for b in bs],
               strict)
    A = finite_diff.quotients(out[:len(xs)], step_x)
    F = finite_diff.quotients(out[len(xs):], step_beta)
    return Linearization(A, F, np.array(x_star, dtype=float))


# ---- periodic gaits -------------------------------------------------------------------------
@dataclass(frozen=True)
class FixedPointResult:
    x: np.ndarray           # the fixed point of the map solved for
    residual: float         # ||P(x) - x||
    iterations: int
    history: tuple[float, ...]


def closed_loop_fixed_point(params, x_desired: np.ndarray, settings: StepSettings,
                            x0: np.ndarray | None = None, tol: float = 1e-12,
                            max_iter: int = 10, step: float = 1e-6) -> FixedPointResult:
    """Fixed point of x -> P(x; x_desired, 0) in a given simulation mode, by Newton.

    A gait's x* is a fixed point of its own continuous-time map; the sampled (zero-order
    hold) loop has a nearby fixed point of its own, the state the ROS loop converges to.
    Here the desired final state stays the gait's x*; only the map changes, so I - A is
    regular and plain Newton converges quadratically.
    """
    sim = Simulator.from_params(params)
    zero = np.zeros(NU)
    x = np.array(x_desired if x0 is None else x0, dtype=float)
    r = poincare_map(sim, x, x_desired, zero, settings) - x
    history = [float(np.linalg.norm(r))]
    for it in range(1, max_iter + 1):
        if history[-1] < tol:
            return FixedPointResult(x, history[-1], it - 1, tuple(history))
        A = finite_diff.jacobian(
            lambda pts: maps(params, [(p, x_desired, zero) for p in pts], settings), x, step)
        x = x - np.linalg.solve(A - np.eye(NX), r)
        r = poincare_map(sim, x, x_desired, zero, settings) - x
        history.append(float(np.linalg.norm(r)))
    if history[-1] < 1e3 * tol:
        return FixedPointResult(x, history[-1], max_iter, tuple(history))
    raise ComputationError(f"closed-loop fixed point did not converge: residual history {history}")


def periodicity_residual(sim: Simulator, x: np.ndarray, settings: StepSettings) -> np.ndarray:
    """P(x; x, 0) - x: zero when x is the final state of a periodic gait."""
    return poincare_map(sim, x, x, np.zeros(NU), settings) - x


def periodic_gait(params, x0: np.ndarray, settings: StepSettings, tol: float = 1e-11,
                  max_iter: int = 12, step: float = 1e-6, extra=None) -> FixedPointResult:
    """Newton (Gauss-Newton) solve of P(x; x, 0) = x, x on S, starting from x0.

    The family of periodic gaits near x0 has many dimensions: the joint shape q_a, dq_a of
    x^- is free and only the zero dynamics (q2, theta_dot, dq2) and the surface z_sw = 0
    constrain it. The Jacobian of the residual is therefore rank deficient; each iteration
    takes the minimum-norm correction (truncated-SVD pseudo-inverse), which converges
    quadratically to the periodic gait nearest x0 in that sense. ``extra(x)`` adds
    residuals of its own (e.g. a step length) to be zeroed with the periodicity.
    """
    strict = settings.strict()
    sim = Simulator.from_params(params)
    x = np.asarray(x0, dtype=float).copy()
    zero = np.zeros(NU)

    def geometry(xv: np.ndarray) -> np.ndarray:
        g = [sim.model.swing_foot(xv[:NQ])[2]]
        return np.concatenate([g, extra(xv)]) if extra is not None else np.asarray(g)

    def residual(xv: np.ndarray, p_of_xv: np.ndarray) -> np.ndarray:
        return np.concatenate([p_of_xv - xv, geometry(xv)])

    def residuals(pts: list[np.ndarray]) -> list[np.ndarray]:
        return [residual(p, px) for p, px in
                zip(pts, maps(params, [(p, p, zero) for p in pts], strict))]

    r = residual(x, poincare_map(sim, x, x, zero, strict))
    history = [float(np.linalg.norm(r))]
    for it in range(1, max_iter + 1):
        if history[-1] < tol:
            return FixedPointResult(x, float(np.linalg.norm(r[:NX])), it - 1, tuple(history))
        J = finite_diff.jacobian(residuals, x, step)
        U, s, Vt = np.linalg.svd(J, full_matrices=False)
        keep = s > 1e-6 * s[0]
        x = x - Vt[keep].T @ ((U[:, keep].T @ r) / s[keep])
        r = residual(x, poincare_map(sim, x, x, zero, strict))
        history.append(float(np.linalg.norm(r)))
    raise ComputationError(f"periodic-gait Newton did not converge: residual history {history}")
