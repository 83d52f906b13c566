"""An engine's own orbit and gains: the fixed point of its sampled step map and the DLQR
gains of section 3.2 on its own Jacobians.

The design model's gains belong to the design model's step-to-step map. Another engine
(``plants``: MuJoCo's soft contact above all) walks the same virtual constraints on a
periodic orbit of its own, with its own linearization, and needs its own x*, A, F and
K1..K4. They come from the same machinery as the design model's (``poincare``, ``dlqr``),
given the engine's map:

    P_e(x^-, beta): start the engine at the pre-impact state x^- (its impact starts the
    next step: ``plant.TickPlant.reset``), walk one step of the gait's event-based output
    (eq. 12, h_e from the step's first state, h_s with beta) at the control rate, and
    return the next x^-.

A fixed-point search needs only such single steps from chosen states, so it works where the
uncontrolled walk falls. The map is evaluated at the touchdown located inside MuJoCo's
substep (``mujoco_contact``), so it is smooth in x^-: central differences with steps 1e-4,
1e-5 and 1e-6 give the same Jacobians (``jacobian_steps_agree`` measures it). The gains
act on the reachable directions of [A F] (``dlqr.reduced_basis``), as the design model's do.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from . import finite_diff
from .control import event_output
from .dlqr import closed_loop_eigenvalues, dlqr_gains, reduced_basis
from .errors import ComputationError
from .library import Gait, eigen_pairs
from .model import NU, NX
from .modes import SimMode
from .parallel import pmap, simulator
from .plants import PlantSpec
from .poincare import Linearization, MapUndefined
from .settings import StepSettings

STEP_X = 1e-5           # central-difference step of A [rad, rad/s]
STEP_BETA = 1e-5        # of F [rad]
TOL = 1e-10             # Newton's residual ||P_e(x) - x||


def engine_settings(params, gait: Gait) -> StepSettings:
    """The sampled-loop settings of an engine's map for ``gait`` (its step time limit)."""
    return StepSettings.from_params(params, gait.step_duration, mode=SimMode.SAMPLED)


def engine_step(params, spec: PlantSpec, x_desired: np.ndarray, x_minus: np.ndarray,
                beta: np.ndarray, settings: StepSettings) -> np.ndarray:
    """P_e(x^-, beta): one step of the gait whose desired final state is ``x_desired``."""
    sim = simulator(params, spec)
    x_plus = sim.start(x_minus, settings).x_plus
    rec, _ = sim.walk_step(x_plus, lambda x: event_output(x, x_desired, beta), settings)
    if not rec.impacted:
        raise MapUndefined(f"the engine's step does not reach the ground: {rec.fall}")
    return rec.x_minus


def _step_task(task) -> np.ndarray:
    return engine_step(*task)


def engine_maps(params, spec, x_desired, points, settings) -> list[np.ndarray]:
    """P_e at many (x^-, beta) points, in parallel (``parallel.pmap``)."""
    return pmap(_step_task, [(params, spec, x_desired, x, b, settings) for x, b in points])


def engine_jacobians(params, spec, x_star, x_desired, settings, step_x: float = STEP_X,
                     step_beta: float = STEP_BETA) -> Linearization:
    """A = dP_e/dx and F = dP_e/dbeta at ``x_star``, by central differences in one sweep."""
    zero = np.zeros(NU)
    xs = finite_diff.points(x_star, step_x)
    bs = finite_diff.points(zero, step_beta)
    out = engine_maps(params, spec, x_desired, [(x, zero) for x in xs] +
                      [(x_star, b) for b in bs], settings)
    return Linearization(finite_diff.quotients(out[:len(xs)], step_x),
                         finite_diff.quotients(out[len(xs):], step_beta), np.array(x_star))


@dataclass
class EngineOrbit:
    """An engine's periodic orbit of a gait's virtual constraints, and its gains."""

    engine: str
    x_star: np.ndarray
    residual: float
    iterations: int
    lin: Linearization
    gains: dict[str, np.ndarray]
    seconds: float
    jacobian_check: float           # max |A(h) - A(h/10)| / max |A|

    def entry(self, params, gait: Gait) -> dict:
        """The library's record of it (``Gait.engines[engine]``)."""
        closed = {n: eigen_pairs(closed_loop_eigenvalues(self.lin, K), 3)
                  for n, K in self.gains.items()}
        return {"control_rate": params.control.control_rate, "fixed_point": self.x_star,
                "residual": self.residual, "newton_iterations": self.iterations,
                "distance_to_x_star": float(np.linalg.norm(self.x_star - gait.x_star)),
                "eigenvalues_open_loop": eigen_pairs(self.lin.eigenvalues, 3),
                "reachable_directions": int(reduced_basis(self.lin).shape[1]),
                "gains": self.gains, "closed_loop_eigenvalues": closed,
                "jacobian_step_check": self.jacobian_check, "seconds": self.seconds}


WARM_STEPS = 60         # steps walked without feedback before Newton, at most
WARM_CHANGE = 1e-2      # ... until the step-to-step change is below this


def settle_without_feedback(params, spec: PlantSpec, gait: Gait, settings: StepSettings,
                            say) -> np.ndarray:
    """A start for Newton near the engine's orbit: the engine walks the gait's own output
    (beta = 0) from the design model's post-impact state x+ = Delta(x*) until its
    step-to-step change falls below ``WARM_CHANGE``; returns its last x^-. (Newton from x*
    itself, 0.2 away from MuJoCo's orbit, leaves the map's domain.)"""
    sim = simulator(params, spec)
    plant = sim.plant(settings)
    plant.begin(gait.x_plus)
    out = lambda x: event_output(x, gait.x_star, np.zeros(NU))   # noqa: E731
    prev = gait.x_star
    for k in range(1, WARM_STEPS + 1):
        rec, _ = sim.walk_step(plant.x, out, settings)
        if not rec.impacted:
            raise ComputationError(f"{gait.name} on {spec.engine} without feedback fell at "
                                   f"step {k} ({rec.fall}): no start for Newton")
        change = float(np.linalg.norm(rec.x_minus - prev))
        prev = rec.x_minus
        if change < WARM_CHANGE:
            say(f"{gait.name} on {spec.engine}: walked {k} steps without feedback, "
                f"step-to-step change {change:.2e}")
            return prev
    raise ComputationError(f"{gait.name} on {spec.engine} without feedback did not settle in "
                           f"{WARM_STEPS} steps (last change {change:.2e}): no start for Newton")


def engine_orbit(params, spec: PlantSpec, gait: Gait, x0: np.ndarray | None = None,
                 max_iter: int = 12, progress=None) -> EngineOrbit:
    """The engine's fixed point for ``gait`` by Newton from ``x0`` (default: where the
    engine's walk without feedback settles), then A, F and K1..K4 there."""
    say = progress or (lambda msg: None)
    t0 = time.perf_counter()
    settings = engine_settings(params, gait)
    xd = gait.x_star
    zero = np.zeros(NU)
    x = np.array(x0, float) if x0 is not None else \
        settle_without_feedback(params, spec, gait, settings, say)
    r = engine_step(params, spec, xd, x, zero, settings) - x
    history = [float(np.linalg.norm(r))]
    say(f"{gait.name} on {spec.engine}: |P(x) - x| = {history[-1]:.3e} at the start")
    it = 0
    while history[-1] >= TOL:
        it += 1
        if it > max_iter:
            raise ComputationError(f"the {spec.engine} orbit of {gait.name} did not converge: "
                                   f"residual history {history}")
        A = engine_jacobians(params, spec, x, xd, settings).A
        x = x - np.linalg.solve(A - np.eye(NX), r)
        r = engine_step(params, spec, xd, x, zero, settings) - x
        history.append(float(np.linalg.norm(r)))
        say(f"{gait.name} on {spec.engine}: Newton iteration {it}, |P(x) - x| = "
            f"{history[-1]:.3e}")
    lin = engine_jacobians(params, spec, x, xd, settings)
    finer = engine_jacobians(params, spec, x, xd, settings, STEP_X / 10, STEP_BETA / 10)
    check = float(np.abs(lin.A - finer.A).max() / np.abs(lin.A).max())
    gains = dlqr_gains(lin, params.feedback)
    return EngineOrbit(str(spec.engine), x, history[-1], it, lin, gains,
                       time.perf_counter() - t0, check)
