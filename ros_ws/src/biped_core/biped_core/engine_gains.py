"""An engine's own orbit and gains: the fixed point of its sampled step map and the DLQR
gains of section 3.2 on its own Jacobians.

The design model's gains belong to the design model's step-to-step map. Another engine
(``plants``: MuJoCo's soft contact above all) walks the same virtual constraints on a
periodic orbit of its own, with its own linearization, and needs its own x*, A, F and
K1..K4. They come from the same machinery as the design model's (``poincare``, ``dlqr``),
given the engine's map:

    P_e(z, beta): start the engine at the pre-impact state z = (x^-, c) (its impact starts
    the next step: ``plant.TickPlant.reset``), walk one step of the gait's event-based
    output (eq. 12, h_e from the step's first state, h_s with beta) at the control rate,
    and return the next z.

Here c is the engine's carry: what its state holds at a touchdown beyond the model's x^-
(MuJoCo's free robot: the velocity and the spin of the old stance foot, which the model
pins). From x^- alone a reset would start every step with that foot at rest, and a walk
that continues from an orbit of such resets leaves it by 4.0e-3 (gait 1) to 2e-2 (gait 2)
in its second step: its stance foot spins at about 0.01 rad/s at each touchdown. With the
carry, a step from a reset repeats the walk's step to 1e-11. The controller sees x^- only:
the gains act on x (the x-rows and columns of A and F), and the closed-loop eigenvalues are
those of the whole map in z under that feedback.

A fixed-point search needs only such single steps from chosen states, so it works where the
uncontrolled walk falls (``orbit_search`` finds the starts). The map is evaluated at the
touchdown located inside MuJoCo's substep (``mujoco_contact``), so it is continuous in z
where the contacts do not change; where a contact comes or goes within a step (a foot that
leaves the ground for a substep) it jumps, and Newton cannot cross it. The Jacobians are
checked against differences ten times smaller (``EngineOrbit.jacobian_check``). The gains
act on the reachable directions of [A F] (``dlqr.reduced_basis``), as the design model's do.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from . import finite_diff
from .control import event_output
from .dlqr import closed_loop_eigenvalues, reduced_basis
from .errors import ComputationError
from .library import Gait, eigen_pairs
from .model import NU, NX
from .modes import SimMode
from .parallel import pmap, simulator
from .params import Params
from .plants import PlantSpec
from .poincare import Linearization, MapUndefined
from .settings import StepSettings

STEP_X = 1e-5           # central-difference step of A [rad, rad/s]
STEP_BETA = 1e-5        # of F [rad]
TOL = 1e-10             # Newton's residual ||P_e(x) - x||
# The version of the engines' step maps: raised whenever a change of the code changes them
# (2: MuJoCo's output rebuilt at the first tick after the old stance foot lifts off).
# 3: the map's state holds the engine's carry; the MuJoCo frames' cdof recomputed at every
# substep.
MAP_VERSION = 3


def made_with(params: Params, engine) -> str:
    """What an engine's orbit was computed from: the robot, the control law, MuJoCo's
    settings and the map's version, as a short hash. A library entry whose hash differs from
    the parameter file's is stale (``GaitLibrary.stale_engine_entries``)."""
    text = repr((params.robot, params.control, params.mujoco, str(engine), MAP_VERSION))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def engine_settings(params, gait: Gait) -> StepSettings:
    """The sampled-loop settings of an engine's map for ``gait`` (its step time limit)."""
    return StepSettings.from_params(params, gait.step_duration, mode=SimMode.SAMPLED)


def engine_step(params, spec: PlantSpec, x_desired: np.ndarray, z: np.ndarray,
                beta: np.ndarray, settings: StepSettings) -> np.ndarray:
    """P_e(z, beta): one step of the gait whose desired final state is ``x_desired``, from
    z = (x^-, the engine's carry) to the next z."""
    sim = simulator(params, spec)
    plant = sim.plant(settings)
    x_plus = sim.start(z[:NX], settings, z[NX:] if len(z) > NX else None).x_plus
    rec, _ = sim.walk_step(x_plus, lambda x: event_output(x, x_desired, beta), settings)
    if not rec.impacted:
        raise MapUndefined(f"the engine's step does not reach the ground: {rec.fall}")
    return np.concatenate([rec.x_minus, plant.touchdown_carry])


def _step_task(task) -> np.ndarray:
    return engine_step(*task)


def engine_maps(params, spec, x_desired, points, settings) -> list[np.ndarray]:
    """P_e at many (x^-, beta) points, in parallel (``parallel.pmap``)."""
    return pmap(_step_task, [(params, spec, x_desired, x, b, settings) for x, b in points])


def engine_jacobians(params, spec, x_star, x_desired, settings, step_x: float = STEP_X,
                     step_beta: float = STEP_BETA, beta=None) -> Linearization:
    """A = dP_e/dz and F = dP_e/dbeta at ``x_star`` (a z) and ``beta`` (default 0), by
    central differences in one sweep."""
    b0 = np.zeros(NU) if beta is None else np.asarray(beta, float)
    xs = finite_diff.points(x_star, step_x)
    bs = finite_diff.points(b0, step_beta)
    out = engine_maps(params, spec, x_desired, [(x, b0) for x in xs] +
                      [(x_star, b) for b in bs], settings)
    return Linearization(finite_diff.quotients(out[:len(xs)], step_x),
                         finite_diff.quotients(out[len(xs):], step_beta), np.array(x_star))


@dataclass
class EngineOrbit:
    """An engine's periodic orbit of a gait's virtual constraints, and its gains."""

    engine: str
    z_star: np.ndarray              # (x*, the carry there)
    beta: np.ndarray                # the offset of the virtual constraints on it (0: none)
    residual: float
    iterations: int
    full: Linearization             # of the map in z
    gains: dict[str, np.ndarray]    # on x
    seconds: float
    jacobian_check: float           # max |A(h) - A(h/10)| / max |A|
    found_by: str = ""              # how Newton's start was found

    @property
    def x_star(self) -> np.ndarray:
        return self.z_star[:NX]

    @property
    def lin(self) -> Linearization:
        """The linearization in x (what the controller sees): the gains are designed on it."""
        return on_x(self.full)

    def closed_loop(self, K: np.ndarray) -> np.ndarray:
        """Eigenvalues of the whole map in z under beta = -K dx."""
        pad = np.hstack([K, np.zeros((NU, len(self.z_star) - NX))])
        return closed_loop_eigenvalues(self.full, pad)

    def entry(self, params, gait: Gait) -> dict:
        """The library's record of it (``Gait.engines[engine]``)."""
        closed = {n: eigen_pairs(self.closed_loop(K), 3) for n, K in self.gains.items()}
        return {"control_rate": params.control.control_rate, "made_with":
                made_with(params, self.engine), "fixed_point": self.x_star,
                "carry": self.z_star[NX:], "beta_offset": self.beta, "found_by": self.found_by,
                "residual": self.residual,
                "newton_iterations": self.iterations,
                "distance_to_x_star": float(np.linalg.norm(self.x_star - gait.x_star)),
                "eigenvalues_open_loop": eigen_pairs(self.full.eigenvalues, 3),
                "reachable_directions": int(reduced_basis(self.lin).shape[1]),
                "gains": self.gains, "closed_loop_eigenvalues": closed,
                "jacobian_step_check": self.jacobian_check, "seconds": self.seconds}


def on_x(full: Linearization) -> Linearization:
    """The x-rows and x-columns of a linearization in z."""
    return Linearization(full.A[:NX, :NX], full.F[:NX], full.x_star[:NX])


def newton(params, spec: PlantSpec, x_desired: np.ndarray, x: np.ndarray,
           settings: StepSettings, tol: float = TOL, max_iter: int = 12,
           say=None, beta=None) -> tuple[np.ndarray, float, int]:
    """(z, residual, iterations): Newton on P_e(z; x_desired, beta) = z from ``x`` (a z;
    beta: the orbit's offset, default 0), each step halved until the residual falls
    (MuJoCo's map is far from linear at the scale of a first step, and a full step can
    leave its domain). ComputationError if it does not converge or cannot start."""
    zero = np.zeros(NU) if beta is None else np.asarray(beta, float)

    def residual(z):
        return engine_step(params, spec, x_desired, z, zero, settings) - z
    try:
        r = residual(x)
    except MapUndefined as exc:
        raise ComputationError(f"Newton cannot start: {exc}") from None
    history = [float(np.linalg.norm(r))]
    while history[-1] >= tol:
        if len(history) > max_iter:
            raise ComputationError(f"residual history {history}")
        A = engine_jacobians(params, spec, x, x_desired, settings, beta=zero).A
        step = np.linalg.solve(A - np.eye(len(x)), r)
        for _ in range(LINE_SEARCH):
            try:
                r_new = residual(x - step)
            except MapUndefined:
                step = step / 2
                continue
            if np.linalg.norm(r_new) < history[-1]:
                break
            step = step / 2
        else:
            raise ComputationError(f"no step of Newton lowers the residual "
                                   f"{history[-1]:.3e} (history {history})")
        x, r = x - step, r_new
        history.append(float(np.linalg.norm(r)))
        if say:
            say(f"Newton iteration {len(history) - 1}: |P(x) - x| = {history[-1]:.3e}")
    return x, history[-1], len(history) - 1


LINE_SEARCH = 8             # halvings of a Newton step at most
