"""Periodic-gait design (section 2.2, eq. 10): a gait by constrained optimization over its
final state x^-, under the physical constraints (``constraints``) with the design margins
of the parameter file (``design``).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import minimize

from . import constraints as C
from . import finite_diff
from .errors import ComputationError
from .gait import nominal_step, zero_dynamics_values
from .hybrid import Simulator
from .model import NQ, theta_dot
from .parallel import pmap, simulator
from .poincare import periodic_gait
from .settings import StepSettings

DESIGN_TOL = 1e-12          # integration tolerance of the design evaluations
DESIGN_RECORD_DT = 2e-3     # record grid of a design evaluation [s]
DESIGN_MAX_SOLVER_STEPS = 2000
# The gradients are central differences with step FD_STEP [rad, rad/s]: their error is the
# truncation (h^2/6 times the third derivative) plus the integration's noise, about
# DESIGN_TOL / h; both are near 1e-8 at h = DESIGN_TOL^(1/3). Forward differences at
# h = 1e-6 carried about six digits: a gait designed again with ten times tighter
# integration moved by up to 7e-4 in x^- (L19), against 3e-9 with these.
FD_STEP = 1e-4
# SLSQP's box around each start: the map is very sensitive to some directions of x^-
# (singular values of A up to ~300), and unbounded first steps leave the basin of walking.
BOX = np.array([0.03] * 8 + [0.3] * 8)
# The optimizer keeps this much inside each inequality, so that the final Newton polish
# (which moves x^- by ~1e-8) cannot push an active constraint across its bound.
SLACK = 1e-4
FTOL = 1e-7                 # SLSQP's convergence test on the cost (scaled to about one)


@dataclass(frozen=True)
class GaitSpec:
    """What a designed gait must satisfy; built from the parameter file (``from_params``)."""

    step_length: float                  # [m]
    speed: float | None                 # [m/s], optional
    limits: C.PhysicalLimits            # mu, and the torque bound of the design
    margins: object                     # the parameter file's ``design`` margins
    step_time: float                    # nominal step duration of the fall time limit [s]
    settings: StepSettings              # how a candidate's step is integrated
    # Optional: keep the zero-dynamics values [q2, theta_dot, dq2] of x^- within the box
    # ``near_tol`` (per component) of ``near`` (a neighbour's), so that a one-step transition
    # can reach it: the roll q2 is the value a transition step corrects least.
    near: tuple[float, ...] | None = None
    near_tol: tuple[float, ...] = (0.0, 0.0, 0.0)

    @classmethod
    def from_params(cls, params, step_length: float, step_time: float,
                    speed: float | None = None, torque_bound: float | None = None,
                    tol: float = DESIGN_TOL) -> "GaitSpec":
        """``step_time``: a nominal step duration (of the gait designed from), which sets
        the time limit of a candidate step; ``tol``: the integration tolerance of a
        candidate's step."""
        lim = C.PhysicalLimits.from_params(params)
        if torque_bound is not None:
            lim = replace(lim, torque=min(lim.torque, torque_bound))
        st = StepSettings.from_params(params, step_time, rtol=tol, atol=tol,
                                      record_dt=DESIGN_RECORD_DT, grid_only=True, cost=True,
                                      max_steps=DESIGN_MAX_SOLVER_STEPS)
        return cls(step_length, speed, lim, params.design, step_time, st)

    def near_gait(self, x_minus: np.ndarray, tol) -> "GaitSpec":
        """This spec with the zero dynamics of x^- kept within ``tol`` of ``x_minus``'s."""
        return replace(self, near=tuple(zero_dynamics_values(x_minus)),
                       near_tol=tuple(float(t) for t in np.broadcast_to(tol, 3)))


CONSTRAINT_NAMES = ("normal force", "friction cone", "swing foot above ground",
                    "swing-foot clearance", "theta_dot", "lift-off", "torque bound",
                    "near the neighbour")
N_NEAR = 6                  # the near-the-neighbour box: each of three values, both sides


@dataclass(frozen=True)
class GaitEvaluation:
    cost: float                 # J = (1/L) int ||u||^2 dt  [N^2 m s]
    eq: np.ndarray              # periodicity (3), on S (1), step length (1), [speed (1)]
    ineq: np.ndarray            # >= 0 when met: CONSTRAINT_NAMES but the last, then N_NEAR
    impacted: bool

    @property
    def margins(self) -> dict[str, float]:
        """Each constraint's margin by name (the box: its tightest side)."""
        return margins_by_name(self.ineq)


def margins_by_name(ineq: np.ndarray) -> dict[str, float]:
    n = len(CONSTRAINT_NAMES) - 1
    return {**dict(zip(CONSTRAINT_NAMES[:n], map(float, ineq[:n]))),
            CONSTRAINT_NAMES[n]: float(np.min(ineq[n:]))}


def evaluate_gait(sim: Simulator, z: np.ndarray, spec: GaitSpec) -> GaitEvaluation:
    """Cost J of eq. (10) and constraints of the gait whose desired final state is ``z``.

    Periodicity of the hybrid zero dynamics: with h_d built from Delta(z) and z, the output
    is zero along the step, so the step returns to z exactly when it ends with z's q2,
    theta_dot and dq2: the impact state and z both lie on S, so equal q2 means equal theta
    there, and then q_a and dq_a follow from h_d. These three residuals (instead of all
    sixteen components, thirteen of which are then equal by construction or redundant
    with z on S) keep the constraint Jacobian of full rank.
    """
    foot = sim.model.swing_foot(z[:NQ])
    try:
        chk = nominal_step(sim, z, spec.settings, record_dt=spec.settings.record_dt)
    except Exception:           # noqa: BLE001 - any failure of the step is infeasible
        chk = None
    n_eq = 6 if spec.speed is not None else 5
    if chk is None:
        return GaitEvaluation(1e6, np.full(n_eq, 1.0),
                              -np.ones(len(CONSTRAINT_NAMES) - 1 + N_NEAR), False)
    # The box as six smooth inequalities, one per side of each value: their max (one
    # inequality, as before) has a kink where two sides are tight at once, and SLSQP then
    # wandered there at its iteration limit instead of converging.
    if spec.near is None:
        near = np.ones(N_NEAR)
    else:
        d = (zero_dynamics_values(z) - np.asarray(spec.near)) / np.asarray(spec.near_tol)
        near = np.concatenate([1.0 - d, 1.0 + d])
    rec = chk.step
    xm = rec.x_minus
    eq = [xm[1] - z[1], theta_dot(xm[NQ:]) - theta_dot(z[NQ:]), xm[NQ + 1] - z[NQ + 1],
          foot[2], foot[0] - spec.step_length]
    if spec.speed is not None:
        eq.append(spec.step_length / rec.duration - spec.speed)
    m, d = rec.margins(spec.limits), spec.margins
    ineq = np.array([
        m[C.NORMAL_FORCE].slack(d.min_normal_force),
        m[C.FRICTION].slack(),
        m[C.SWING_FOOT].slack(),
        rec.swing_clearance - d.swing_clearance,
        m[C.THETA_DOT].slack(d.min_theta_dot),
        m[C.LIFTOFF].slack(d.min_liftoff_velocity),
        m[C.TORQUE].slack(),
        *near,
    ])
    return GaitEvaluation(rec.torque_integral / spec.step_length, np.asarray(eq), ineq, True)


def _design_task(task) -> tuple[float, np.ndarray, np.ndarray]:
    params, z, spec = task
    e = evaluate_gait(simulator(params), z, spec)
    return e.cost, e.eq, e.ineq


@dataclass
class DesignResult:
    x_star: np.ndarray
    cost: float
    residual: float
    margins: dict
    eq: np.ndarray
    start: int
    iterations: int
    evaluations: int
    seconds: float
    feasible: bool
    message: str
    converged: bool = False     # SLSQP ended on its convergence test (not a limit)


def design_gait(params, spec: GaitSpec, starts: list[np.ndarray], maxiter: int = 80,
                progress=None, box_scale: float = 1.0, restarts: int = 2) -> DesignResult:
    """Minimize J = (1/L_step) int ||u||^2 dt (eq. 10) over the final state x^-.

    Constraints: periodicity of the hybrid zero dynamics, x^- on S, the step length (and
    the speed if given), normal force, friction cone, swing foot above the ground and a
    clearance, theta_dot > 0, lift-off after the impact, torque bound.

    Optimizer: scipy's SLSQP (sequential quadratic programming), from each start in turn;
    the criterion has many local minima, so the best feasible result wins. The gradients
    are central differences at integration tolerance 1e-12 (``FD_STEP`` = 1e-4: about
    eight digits), evaluated in one parallel sweep each (``parallel.pmap``); the
    cost is integrated as an ODE state, so it is smooth in x^-. The result is then polished
    by the Newton solve of ``periodic_gait`` to a fixed-point residual below 1e-9.

    The search stays in a box around each start (``BOX`` times ``box_scale``). A library
    builds its gaits by continuation in step length with a smaller box, so that neighbours
    stay close enough for one-step transitions between them.
    """
    say = progress or (lambda msg: None)
    t0 = time.perf_counter()
    sim = Simulator.from_params(params)

    def step_length_residual(x: np.ndarray) -> np.ndarray:
        """Zeroed together with the periodicity by the final Newton polish."""
        return np.array([sim.model.swing_foot(x[:NQ])[0] - spec.step_length])
    count = [0]
    best: DesignResult | None = None
    cache: dict[bytes, tuple] = {}
    jac_cache: dict[bytes, tuple] = {}

    def many(zs: list[np.ndarray]) -> list[tuple]:
        count[0] += len(zs)
        return pmap(_design_task, [(params, z, spec) for z in zs])

    def values(z):
        key = np.asarray(z, float).tobytes()
        if key not in cache:
            cache[key] = many([np.asarray(z, float)])[0]
        return cache[key]

    def jacobian(z):
        key = np.asarray(z, float).tobytes()
        if key not in jac_cache:
            z = np.asarray(z, float)
            res = many(finite_diff.points(z, FD_STEP))
            jac_cache[key] = tuple(finite_diff.quotients([r[k] for r in res], FD_STEP)
                                   for k in range(3))
        return jac_cache[key]

    for i, z_start in enumerate(starts):
        z0 = np.asarray(z_start, float)
        for attempt in range(1 + restarts):
            it = [0]
            scale = values(z0)[0] if values(z0)[0] < 1e5 else 100.0

            def report(zk):
                it[0] += 1
                c, e, g = values(zk)
                say(f"start {i + 1}/{len(starts)}, attempt {attempt + 1}, iteration "
                    f"{it[0]}: J = {c:.4f}, |eq| = {np.max(np.abs(e)):.1e}, "
                    f"min margin = {np.min(g):+.3f}, {time.perf_counter() - t0:.0f} s")
            # The cost is scaled to about one at the start so that ftol is relative.
            res = minimize(lambda z: values(z)[0] / scale, z0, method="SLSQP",
                           jac=lambda z: jacobian(z)[0].ravel() / scale,
                           constraints=[{"type": "eq", "fun": lambda z: values(z)[1],
                                         "jac": lambda z: jacobian(z)[1]},
                                        {"type": "ineq",
                                         "fun": lambda z: values(z)[2] - SLACK,
                                         "jac": lambda z: jacobian(z)[2]}],
                           bounds=list(zip(np.asarray(z_start) - box_scale * BOX,
                                           np.asarray(z_start) + box_scale * BOX)),
                           options={"maxiter": maxiter, "ftol": FTOL}, callback=report)
            try:
                fp = periodic_gait(params, np.asarray(res.x, float), spec.settings,
                                   extra=step_length_residual)
            except Exception as exc:        # noqa: BLE001 - a start that does not polish
                say(f"start {i + 1}: polishing failed ({exc})")
                break
            c, e, g = values(fp.x)
            feasible = bool(np.all(g > 0) and np.max(np.abs(e[4:])) < 1e-6)
            say(f"start {i + 1}, attempt {attempt + 1}: J = {c:.4f}, residual "
                f"{fp.residual:.1e}, {'feasible' if feasible else 'INFEASIBLE'} "
                f"({res.message})")
            cand = DesignResult(fp.x, c, fp.residual, margins_by_name(g),
                                e, i, res.nit, count[0], 0.0, feasible, str(res.message),
                                converged=res.status == 0)
            if best is None or (cand.feasible, -cand.cost) > (best.feasible, -best.cost):
                best = cand
            if feasible:
                break
            # SLSQP stalls now and then with a poor quasi-Newton model: restart it from
            # the polished point (a fresh model, the same box).
            z0 = fp.x
    if best is None:
        raise ComputationError(f"gait design for L = {spec.step_length} m failed from every start")
    best.seconds = time.perf_counter() - t0
    best.evaluations = count[0]
    return best
