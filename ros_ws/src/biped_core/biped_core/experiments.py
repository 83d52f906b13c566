"""The walking experiments of section 4: a perturbed start under a gain policy, and a gait
transition (with the transition controller or a baseline). Each returns plain data with
the physical verdict of the walk (``constraints``): a walk that breaks a physical
constraint is never reported as converged.
"""
from __future__ import annotations

import math

import numpy as np

from . import constraints as C
from .delay_compensation import DelayPredictor
from .errors import InputError
from .estimation import KalmanObserver, TickObserver
from .hybrid import Simulator
from .library import GaitLibrary
from .model import NQ, NU, NX
from .modes import Convergence, SimMode, StepMode
from .plants import Conditions
from .settings import StepSettings
from .supervisor import GaitSupervisor
from .walking import WalkResult, judged_converged_at, walk

# The largest velocity perturbation a walk starts from [rad/s]: far outside every basin of
# attraction measured here (about 1 rad/s), and still small enough for the integration.
MAX_PERTURBATION = 10.0


def perturbed_state(x_ref: np.ndarray, velocity: float, perturb_all: bool = False) -> np.ndarray:
    """x_ref with ``velocity`` [rad/s] added to dq3..dq8 (or to every dq with perturb_all)."""
    if not math.isfinite(velocity):
        raise InputError("the perturbation must be a finite number")
    if abs(velocity) > MAX_PERTURBATION:
        raise InputError(f"the perturbation must lie within +-{MAX_PERTURBATION:g} rad/s, "
                         f"got {velocity:g}")
    x0 = np.array(x_ref, dtype=float)
    x0[NQ + (0 if perturb_all else 2):NX] += velocity
    return x0


def walk_summary(result: WalkResult, sup: GaitSupervisor, params, first: int = 5,
                 limits: C.PhysicalLimits | None = None) -> dict:
    """Per-step errors, gains, torques and the physical verdict of a walk (``limits``: the
    plant's; by default the parameter file's), and its steps to converge (eq. 18).

    ``steps_to_converge`` is the first step within the convergence tolerance (to the
    reference on the design model; the step-to-step change on a plant with an orbit of its
    own, ``GaitSupervisor``), and null when the walk fell or any of its steps broke a
    physical constraint. ``orbit_distance`` is the last state's distance to the reference
    (the design model's orbit), ``final_step_change`` its change over the last step."""
    errs = result.errors(sup.reference)
    changes = result.changes()
    verdict = result.verdict(limits or C.PhysicalLimits.from_params(params))
    conv = result.converged_at(sup)
    steps = result.steps
    head = steps[:first]
    per_joint = np.max([s.peak_torque_per_joint for s in head], axis=0) if head else np.zeros(NU)
    return {
        "steps_walked": len(steps),
        "steps_to_converge": conv if verdict.valid and result.fell is None else None,
        "error_per_step": errs,
        "gain_index_per_step": [p.gain_index for p in result.plans],
        "beta_norm_per_step": [float(np.linalg.norm(p.amplitude))
                               if p.mode == StepMode.EVENT else 0.0 for p in result.plans],
        "mode_per_step": [p.mode for p in result.plans],
        "gait_per_step": [p.gait for p in result.plans],
        "peak_torque_per_step": [s.peak_torque for s in steps],
        f"peak_torque_first{first}": float(np.max(per_joint)),
        f"peak_torque_per_joint_first{first}": per_joint.tolist(),
        "min_normal_force": min((s.min_normal_force for s in steps), default=float("nan")),
        "max_friction_ratio": max((s.max_friction_ratio for s in steps), default=float("nan")),
        "convergence": str(sup.convergence), "convergence_tol": sup.convergence_tol,
        "step_change_per_step": changes,
        "final_step_change": changes[-1] if changes else float("nan"),
        "orbit_distance": errs[-1] if errs else float("nan"),
        "saturated_ticks_per_step": [s.saturated_ticks for s in steps],
        **_engine_fields(steps),
        "fell": result.fell,
        **verdict.summary(),
    }


def _engine_fields(steps) -> dict:
    """What an engine measured of each step beyond the model (MuJoCo's contact): slip, yaw,
    the impact's duration; nothing for the design model's engine."""
    if not any(s.info for s in steps):
        return {}
    return {"stance_slip_per_step": [s.info.get("stance_slip") for s in steps],
            "stance_yaw_per_step": [s.info.get("stance_yaw") for s in steps],
            "impact_duration_per_step": [s.info.get("impact_duration") for s in steps]}


def walk_setup(params, lib: GaitLibrary, gait: str, policy: str, mode: SimMode, tol: float,
               record_dt: float | None, cond: Conditions | None = None):
    """A simulator, step settings and a supervisor for walking ``gait`` in ``mode`` under
    the conditions ``cond`` (the plant, the measurement noise, the engine's gains)."""
    cond = cond or Conditions()
    g = lib.gait(gait)
    sim = Simulator.from_params(params, cond.plant, cond.noise.sensor())
    if cond.compensate_delay:
        sim.predictor = DelayPredictor(sim.controller.model, cond.compensate_delay)
    if cond.observer is not None:
        sim.observer = TickObserver(sim.controller.model, *cond.observer)
    elif cond.kalman is not None:
        sim.observer = KalmanObserver(sim.controller.model, cond.noise, cond.kalman)
    settings = StepSettings.from_params(params, g.step_duration, mode=mode, rtol=tol, atol=tol,
                                        record_dt=record_dt)
    engine, rate = cond.plant.engine, settings.control_rate
    walked = lib.for_engine(engine, rate) if cond.gains == "own" else lib
    known = cond.known_orbit
    sup = GaitSupervisor.from_params(params, walked, gait, policy,
                                     lib.references(settings.mode, rate, engine),
                                     convergence=Convergence.REFERENCE if known
                                     else Convergence.STEP, noisy=cond.stochastic)
    return sim, settings, sup


def orbit_carry(lib: GaitLibrary, cond: Conditions | None, gait: str,
                settings: StepSettings) -> np.ndarray | None:
    """What a walk that starts on ``gait``'s reference holds beyond x (the trailing foot's
    motion at touchdown): its engine orbit's (``Gait.engine_carry``) in the sampled mode
    where the library holds one, else None (the engine's default: that foot pinned). On
    MuJoCo's contact, gait 2's orbit started without it lies 0.19 from it after one step."""
    if settings.mode != SimMode.SAMPLED:
        return None
    return lib.gait(gait).engine_carry((cond or Conditions()).plant.engine,
                                       settings.control_rate)


def conditions_summary(params, lib: GaitLibrary, cond: Conditions | None, mode,
                       gait: str) -> dict:
    """The plant, noise and gains of a walk, for its JSON summary (nothing on the design
    model measured exactly: the summary stays what it always was)."""
    if cond is None or cond.nominal:
        return {}
    rate = params.control.control_rate
    gains = lib.gains_source(cond.plant.engine, rate)[gait] if cond.gains == "own" else "rigid"
    return {"plant": cond.describe(params), "gains_of": gains}


def perturbation_experiment(params, lib: GaitLibrary, name: str, velocity: float,
                            policy: str, steps: int, perturb_all: bool = False,
                            mode: SimMode = SimMode.CONTINUOUS, record_dt: float | None = None,
                            tol: float = 1e-9, x0: np.ndarray | None = None,
                            stop_on_violation: bool = False,
                            cond: Conditions | None = None) -> tuple[dict, WalkResult]:
    """Section 4: start at x_ref + perturbation (with the engine orbit's carry, where the
    reference is one: ``orbit_carry``), or at x0 (the engine's default carry), walk
    ``steps`` steps."""
    sim, settings, sup = walk_setup(params, lib, name, policy, mode, tol, record_dt, cond)
    carry = orbit_carry(lib, cond, name, settings) if x0 is None else None
    x0 = perturbed_state(sup.reference(name), velocity, perturb_all) if x0 is None else x0
    limits = sim.spec.limits(params)
    result = walk(sim, sup, x0, steps, settings,
                  stop_on_violation=limits if stop_on_violation else None, carry=carry)
    summary = walk_summary(result, sup, params, limits=limits)
    summary.update({"gait": name, "policy": policy, "perturb_velocity": velocity,
                    "perturb_all": perturb_all, "mode": mode,
                    "initial_error": float(np.linalg.norm(x0 - sup.reference(name))),
                    **conditions_summary(params, lib, cond, mode, name)})
    return summary, result


def transition_experiment(params, lib: GaitLibrary, source: str, target: str,
                          baseline: str | None = None, steps_before: int = 3,
                          steps_after: int | None = None, mode: SimMode = SimMode.CONTINUOUS,
                          record_dt: float | None = 2e-3, tol: float = 1e-9,
                          policy: str = "adaptive", window: int = 5,
                          stop_on_violation: bool = False,
                          cond: Conditions | None = None) -> tuple[dict, WalkResult]:
    """Section 4: walk the source gait (from its fixed point), request the transition after
    ``steps_before`` steps, and walk on. ``baseline``: None (the transition controller,
    through the library's fewest feasible one-step transitions if ``target`` is no
    neighbour), ``direct`` or ``naive``. ``steps_after`` defaults to 20 per hop. The torque
    window is the steps from the request to the last gait switch and the ``window`` steps
    after it."""
    lib.gait(target)
    sim, settings, sup = walk_setup(params, lib, source, policy, mode, tol, record_dt, cond)
    if target == source:
        raise InputError(f"{source!r} is already the gait walked; name another target")
    if baseline is None:
        path = sup.plan_path(target)
        if not path:
            raise InputError(sup.why_no_path(target))
    else:
        path = [source, target]
    steps_after = 20 * (len(path) - 1) if steps_after is None else steps_after
    limits = sim.spec.limits(params)
    result = walk(sim, sup, sup.reference(source), steps_before + steps_after, settings,
                  requests={steps_before: (target, baseline is None, baseline or "direct")},
                  stop_on_violation=limits if stop_on_violation else None,
                  carry=orbit_carry(lib, cond, source, settings))
    tgt_ref = sup.reference(target)
    k0 = steps_before                               # the request comes after step k0
    after, plans_after = result.steps[k0:], result.plans[k0:]
    errs = [float(np.linalg.norm(s.x_minus - tgt_ref)) for s in after]
    summary = walk_summary(result, sup, params, limits=limits)
    settle = errs if sup.convergence == Convergence.REFERENCE else result.changes()[k0:]
    conv = judged_converged_at(sup, settle)
    switches = [i for i, pl in enumerate(plans_after)
                if pl.gait != (plans_after[i - 1].gait if i else source)]
    win = after[:(switches[-1] if switches else 0) + 1 + window]
    per_joint = np.max([s.peak_torque_per_joint for s in win], axis=0) if win else np.zeros(NU)
    summary.update({
        "source": source, "target": target, "baseline": baseline or "transition_controller",
        "path": path, "switch_steps": [k0 + 1 + i for i in switches],
        "request_after_step": k0, "transition_step": sup.first_transition_step,
        "steps_to_converge": conv if summary["physically_valid"] and result.fell is None
        else None,
        "error_per_step_after_request": errs,
        "peak_torque": float(np.max(per_joint)), "peak_torque_per_joint": per_joint.tolist(),
        "peak_torque_before_request": max((s.peak_torque for s in result.steps[:k0]),
                                          default=float("nan")),
        "window_steps": len(win),
        "min_normal_force": min((s.min_normal_force for s in after), default=float("nan")),
        "max_friction_ratio": max((s.max_friction_ratio for s in after), default=float("nan")),
        "min_swing_height": min((s.min_swing_height for s in after), default=float("nan")),
        "min_liftoff_velocity": min((s.impact.liftoff_velocity for s in after if s.impact),
                                    default=float("nan")),
        "mu": limits.mu,
        **conditions_summary(params, lib, cond, mode, target),
    })
    return summary, result
