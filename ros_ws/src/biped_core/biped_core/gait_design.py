"""Periodic gaits: characterizing a fixed point as a library entry, and (section 2.2,
eq. 10) designing new gaits by constrained optimization over the final state x^-.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .control import event_output
from .gains import closed_loop_eigenvalues, dlqr_gains
from .hybrid import Simulator, StepRecord, StepSettings
from .library import Gait, eigen_pairs
from .model import NQ, NU, ImpactResult, theta_dot
from .errors import BipedError
from .params import Params
from .poincare import Linearization, closed_loop_fixed_point, jacobians, strict_settings
from .transition import zero_dynamics_values


@dataclass(frozen=True)
class GaitCheck:
    """One nominal step of a gait and the impact that ends it."""

    step: StepRecord
    impact: ImpactResult

    @property
    def step_length(self) -> float:
        return float(self.impact.swing_foot[0])

    @property
    def step_width(self) -> float:
        return float(abs(self.impact.swing_foot[1]))


def nominal_step(sim: Simulator, x_star: np.ndarray, settings: StepSettings | None = None,
                 record_dt: float = 1e-3) -> GaitCheck:
    """The gait's step from Delta(x*) under its own h_d, recorded every ``record_dt``."""
    st = replace(settings or StepSettings(), record_dt=record_dt)
    x_plus = sim.model.delta(x_star)
    rec = sim.simulate_step(x_plus, event_output(x_plus, x_star, np.zeros(NU)), st)
    return GaitCheck(rec, sim.model.impact(rec.x_minus))


def characterize(params: Params, name: str, source: str, x_star: np.ndarray, residual: float,
                 published: dict | None = None, design: dict | None = None,
                 workers: int | None = None) -> tuple[Gait, Linearization]:
    """A library entry for the periodic gait x*: geometry, eigenvalues, DLQR gains K1..K4."""
    sim = Simulator.from_params(params)
    chk = nominal_step(sim, x_star, strict_settings())
    lin = jacobians(params, x_star, workers=workers)
    gains = dlqr_gains(lin, params.feedback)
    closed = {n: eigen_pairs(closed_loop_eigenvalues(lin, K), 3) for n, K in gains.items()}
    rate = params.control.control_rate
    sampled = closed_loop_fixed_point(params, x_star, StepSettings(mode="sampled",
                                                                   control_rate=rate),
                                      workers=workers)
    gait = Gait(
        name=name, source=source, x_star=x_star, x_plus=sim.model.delta(x_star),
        residual=residual, step_length=chk.step_length, step_width=chk.step_width,
        step_duration=chk.step.duration, speed=chk.step_length / chk.step.duration,
        published=published or {}, eigenvalues_open_loop=eigen_pairs(lin.eigenvalues, 3),
        gains=gains, closed_loop_eigenvalues=closed, design=design or {},
        sampled={"control_rate": rate, "x_star": sampled.x_star, "residual": sampled.residual,
                 "distance_to_x_star": float(np.linalg.norm(sampled.x_star - x_star))})
    return gait, lin


def build_library(params: Params, spec: dict, workers: int | None = None, progress=None,
                  transitions: bool = True):
    """Build the gait library from a spec: published gaits (fixed point by Newton from the
    printed x^-), designed gaits (``design_gait`` from a named start, in the listed order,
    so each can start from the one before), and the transition parameters xi for the
    listed ordered pairs, or for every pair of gaits adjacent in step length
    (``transitions: neighbours``)."""
    from .library import GaitLibrary, TransitionParams
    from .poincare import periodic_gait
    from .transition import design_xi

    say = progress or (lambda msg: None)
    gaits = {}
    for name, pub in (spec.get("published") or {}).items():
        say(f"gait {name}: Newton solve from the published x^-")
        x_pub = np.asarray(pub["x_minus"], dtype=float)
        fp = periodic_gait(params, x_pub, workers=workers)
        say(f"gait {name}: residual {fp.residual:.2e} after {fp.iterations} iterations; gains")
        gaits[name], _ = characterize(params, name, "published", fp.x_star, fp.residual,
                                      published=dict(pub), workers=workers)
    for entry in spec.get("designed") or []:
        name, length = str(entry["name"]), float(entry["step_length"])
        starts = [gaits[s].x_star for s in entry.get("starts", []) if s in gaits]
        if not starts:
            raise BipedError(f"designed gait {name}: none of its starts {entry.get('starts')} "
                             f"is built yet")
        say(f"gait {name}: designing L = {length} m from {entry.get('starts')}")
        gspec = GaitSpec.from_params(params, length, entry.get("speed"))
        if spec.get("zero_dynamics_within"):
            gspec = gspec.near_gait(starts[0], spec["zero_dynamics_within"])
        gaits[name] = design_library_gait(params, name, gspec, starts, entry.get("starts"),
                                          workers, say, box_scale=float(entry.get(
                                              "box_scale", spec.get("design_box_scale", 1.0))))
    lib = GaitLibrary(gaits, {}, notes=spec.get("notes", ""))
    if not transitions:
        return lib
    pairs = spec.get("transitions") or []
    if pairs == "neighbours":
        order = sorted(gaits, key=lambda n: gaits[n].step_length)
        pairs = [p for a, b in zip(order, order[1:]) for p in ((a, b), (b, a))]
    for src, dst in pairs:
        say(f"transition {src} -> {dst}: optimizing xi")
        res = design_xi(params, lib.gait(src), lib.gait(dst))
        if not res.feasible:
            say(f"transition {src} -> {dst}: infeasible within the torque envelope; "
                f"designing without the torque bound")
            res = design_xi(params, lib.gait(src), lib.gait(dst), torque_bound=np.inf)
        if res.feasible:
            lib.transitions[(src, dst)] = TransitionParams(src, dst, res.xi, res.summary())
        else:
            say(f"transition {src} -> {dst}: no feasible xi; left out of the library")
    return lib


def design_library_gait(params: Params, name: str, spec: "GaitSpec", starts, start_names,
                        workers=None, say=None, box_scale: float = 1.0) -> Gait:
    """Design a gait and characterize it as a library entry."""
    res = design_gait(params, spec, starts, workers=workers, progress=say, box_scale=box_scale)
    if not res.feasible:
        raise BipedError(f"gait {name}: no feasible design for L = {spec.step_length} m "
                         f"({res.message})")
    design = {"step_length_target": spec.step_length, "speed_target": spec.speed,
              "cost": res.cost, "margins": {k: float(v) for k, v in res.margins.items()},
              "starts": list(start_names or []), "best_start": res.start,
              "iterations": res.iterations, "evaluations": res.evaluations,
              "box_scale": box_scale,
              "seconds": res.seconds, "optimizer": "scipy.optimize.minimize(method='SLSQP')"}
    gait, _ = characterize(params, name, "designed", res.x_star, res.residual, design=design,
                           workers=workers)
    return gait


# ---- periodic-gait design, eq. (10) -----------------------------------------------------------
DESIGN_TOL = 1e-12          # integration tolerance of the design evaluations
FD_STEP = 1e-6              # forward-difference step of the gradients [rad, rad/s]
# SLSQP's box around each start: the map is very sensitive to some directions of x^-
# (singular values of A up to ~300), and unbounded first steps leave the basin of walking.
BOX = np.array([0.03] * 8 + [0.3] * 8)
# The optimizer keeps this much inside each inequality, so that the final Newton polish
# (which moves x^- by ~1e-8) cannot push an active constraint across its bound.
SLACK = 1e-4


@dataclass(frozen=True)
class GaitSpec:
    """What a designed gait must satisfy."""

    step_length: float                  # [m]
    speed: float | None = None          # [m/s], optional
    torque_bound: float = 60.0          # |u_i| <= this along the step [N m]
    mu: float = 0.7
    swing_clearance: float = 0.01
    min_normal_force: float = 5.0
    min_theta_dot: float = 0.1
    min_liftoff_velocity: float = 0.01
    # Optional: keep the zero-dynamics values [q2, theta_dot, dq2] of x^- within the box
    # ``near_tol`` (per component) of ``near`` (a neighbour's), so that a one-step transition
    # can reach it: the roll q2 is the value a transition step corrects least.
    near: tuple[float, ...] | None = None
    near_tol: tuple[float, ...] = (0.0, 0.0, 0.0)

    @classmethod
    def from_params(cls, params: Params, step_length: float, speed: float | None = None,
                    torque_bound: float | None = None) -> "GaitSpec":
        d = params.design
        return cls(step_length, speed, params.limits.torque if torque_bound is None
                   else torque_bound, params.limits.mu, d.swing_clearance, d.min_normal_force,
                   d.min_theta_dot, d.min_liftoff_velocity)

    def near_gait(self, x_minus: np.ndarray, tol) -> "GaitSpec":
        """This spec with the zero dynamics of x^- kept within ``tol`` of ``x_minus``'s."""
        return replace(self, near=tuple(zero_dynamics_values(x_minus)),
                       near_tol=tuple(float(t) for t in np.broadcast_to(tol, 3)))


CONSTRAINT_NAMES = ("normal force", "friction cone", "swing foot above ground",
                    "swing-foot clearance", "theta_dot", "lift-off", "torque bound",
                    "near the neighbour")


@dataclass(frozen=True)
class GaitEvaluation:
    cost: float                 # J = (1/L) int ||u||^2 dt  [N^2 m s]
    eq: np.ndarray              # periodicity (3), on S (1), step length (1), [speed (1)]
    ineq: np.ndarray            # >= 0 when met, in the order of CONSTRAINT_NAMES
    impacted: bool


def evaluate_gait(sim: Simulator, z: np.ndarray, spec: GaitSpec,
                  rtol: float = DESIGN_TOL) -> GaitEvaluation:
    """Cost and constraints of the gait whose desired final state is ``z``.

    Periodicity of the hybrid zero dynamics: with h_d built from Delta(z) and z, the output
    is zero along the step, so the step returns to z exactly when it ends with z's q2,
    theta_dot and dq2: the impact state and z both lie on S, so equal q2 means equal theta
    there, and then q_a and dq_a follow from h_d. These three residuals (instead of all
    sixteen components, thirteen of which are then equal by construction or redundant
    with z on S) keep the constraint Jacobian of full rank.
    """
    st = StepSettings(rtol=rtol, atol=rtol, t_max=1.0, record_dt=2e-3, cost=True,
                      max_steps=2000)
    foot = sim.model.swing_foot(z[:NQ])
    try:
        chk = nominal_step(sim, z, st, record_dt=2e-3)
    except Exception:           # noqa: BLE001 - any failure of the step is infeasible
        chk = None
    n_eq = 6 if spec.speed is not None else 5
    if chk is None or not chk.step.impacted:
        return GaitEvaluation(1e6, np.full(n_eq, 1.0), -np.ones(len(CONSTRAINT_NAMES)), False)
    near = 1.0 if spec.near is None else 1.0 - float(np.max(
        np.abs(zero_dynamics_values(z) - np.asarray(spec.near)) / np.asarray(spec.near_tol)))
    rec, imp = chk.step, chk.impact
    xm = rec.x_minus
    eq = [xm[1] - z[1], theta_dot(xm[NQ:]) - theta_dot(z[NQ:]), xm[NQ + 1] - z[NQ + 1],
          foot[2], foot[0] - spec.step_length]
    if spec.speed is not None:
        eq.append(spec.step_length / rec.duration - spec.speed)
    ineq = np.array([
        rec.min_normal_force - spec.min_normal_force,
        spec.mu - rec.max_friction_ratio,
        rec.min_interior_swing_height,
        rec.swing_clearance - spec.swing_clearance,
        rec.min_theta_dot - spec.min_theta_dot,
        imp.liftoff_velocity - spec.min_liftoff_velocity,
        spec.torque_bound - rec.peak_torque,
        near,
    ])
    return GaitEvaluation(rec.torque_integral / spec.step_length, np.asarray(eq), ineq, True)


_DESIGN_WORKER: dict = {}


def _design_init(params: Params) -> None:
    _DESIGN_WORKER["sim"] = Simulator.from_params(params)


def _design_task(task) -> tuple[float, np.ndarray, np.ndarray]:
    z, spec = task
    e = evaluate_gait(_DESIGN_WORKER["sim"], z, spec)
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


def design_gait(params: Params, spec: GaitSpec, starts: list[np.ndarray],
                workers: int | None = None, maxiter: int = 80, progress=None,
                box_scale: float = 1.0, restarts: int = 2) -> DesignResult:
    """Minimize J = (1/L_step) int ||u||^2 dt (eq. 10) over the final state x^-.

    Constraints: periodicity of the hybrid zero dynamics, x^- on S, the step length (and
    the speed if given), normal force, friction cone, swing foot above the ground and a
    clearance, theta_dot > 0, lift-off after the impact, torque bound.

    Optimizer: scipy's SLSQP (sequential quadratic programming), from each start in turn;
    the criterion has many local minima, so the best feasible result wins. The gradients
    are forward differences at integration tolerance 1e-12 (``FD_STEP`` = 1e-6, so they
    carry about six digits), evaluated in parallel over the machine's cores; the cost is
    integrated as an ODE state, so it is smooth in x^-. The result is then polished by the
    Newton solve of ``periodic_gait`` to a fixed-point residual below 1e-9.

    The search stays in a box around each start (``BOX`` times ``box_scale``). A library
    builds its gaits by continuation in step length with a smaller box, so that neighbours
    stay close enough for one-step transitions between them.
    """
    import multiprocessing as mp
    import os
    import time
    from concurrent.futures import ProcessPoolExecutor

    from scipy.optimize import minimize

    from .poincare import periodic_gait
    say = progress or (lambda msg: None)
    t0 = time.perf_counter()
    workers = workers or os.cpu_count() or 1
    sim = Simulator.from_params(params)

    def step_length_residual(x: np.ndarray) -> np.ndarray:
        """Zeroed together with the periodicity by the final Newton polish."""
        return np.array([sim.model.swing_foot(x[:NQ])[0] - spec.step_length])
    ctx = mp.get_context("fork")
    count = [0]
    best: DesignResult | None = None
    with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_design_init,
                             initargs=(params,)) as pool:
        cache: dict[bytes, tuple] = {}

        def values(z):
            key = np.asarray(z, float).tobytes()
            if key not in cache:
                count[0] += 1
                cache[key] = pool.submit(_design_task, (np.asarray(z, float), spec)).result()
            return cache[key]

        jac_cache: dict[bytes, tuple] = {}

        def jacobian(z):
            key = np.asarray(z, float).tobytes()
            if key not in jac_cache:
                z = np.asarray(z, float)
                f0 = values(z)
                pts = [z + FD_STEP * np.eye(len(z))[i] for i in range(len(z))]
                res = list(pool.map(_design_task, [(p, spec) for p in pts]))
                count[0] += len(pts)
                jac_cache[key] = tuple(
                    np.column_stack([(np.atleast_1d(r[k]) - np.atleast_1d(f0[k])) / FD_STEP
                                     for r in res]) for k in range(3))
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
                               options={"maxiter": maxiter, "ftol": 1e-7}, callback=report)
                try:
                    fp = periodic_gait(params, np.asarray(res.x, float), workers=workers,
                                       extra=step_length_residual)
                except Exception as exc:        # noqa: BLE001 - a start that does not polish
                    say(f"start {i + 1}: polishing failed ({exc})")
                    break
                c, e, g = values(fp.x_star)
                feasible = bool(np.all(g > 0) and np.max(np.abs(e[4:])) < 1e-6)
                say(f"start {i + 1}, attempt {attempt + 1}: J = {c:.4f}, residual "
                    f"{fp.residual:.1e}, {'feasible' if feasible else 'INFEASIBLE'} "
                    f"({res.message})")
                cand = DesignResult(fp.x_star, c, fp.residual, dict(zip(CONSTRAINT_NAMES, g)),
                                    e, i, res.nit, count[0], 0.0, feasible, str(res.message))
                if best is None or (cand.feasible, -cand.cost) > (best.feasible, -best.cost):
                    best = cand
                if feasible:
                    break
                # SLSQP stalls now and then with a poor quasi-Newton model: restart it from
                # the polished point (a fresh model, the same box).
                z0 = fp.x_star
    if best is None:
        raise BipedError(f"gait design for L = {spec.step_length} m failed from every start")
    best.seconds = time.perf_counter() - t0
    best.evaluations = count[0]
    return best
