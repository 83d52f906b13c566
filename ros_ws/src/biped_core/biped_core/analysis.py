"""Analyses behind the ``biped`` commands; each returns plain data (JSON-ready dicts).

The commands are thin wrappers; tests and the reproduction script call these directly.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from .errors import InputError
from .gait_design import nominal_step
from .gains import closed_loop_eigenvalues, dlqr_gains
from .hybrid import Simulator, settings_from_params
from .library import GaitLibrary, eigen_pairs
from .model import NQ, NU, NX
from .params import Params
from .poincare import jacobians, poincare_map, strict_settings
from .supervisor import GaitSupervisor, WalkResult, walk


def jsonable(value):
    """numpy and NaN -> plain JSON values (NaN and inf become null)."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def gait_list(lib: GaitLibrary) -> dict:
    return {"gaits": [{"name": g.name, "step_length": g.step_length, "speed": g.speed,
                       "step_duration": g.step_duration, "source": g.source}
                      for g in lib.gaits.values()]}


def gait_check(params: Params, lib: GaitLibrary, name: str, workers: int | None = None) -> dict:
    """The checks of MODEL.md for one gait, recomputed from the library's x* (and the
    published x^- when there is one)."""
    gait = lib.gait(name)
    sim = Simulator.from_params(params)
    strict = strict_settings(settings_from_params(params, gait.step_duration))
    chk = nominal_step(sim, gait.x_star, strict)
    out = {"gait": name, "source": gait.source}
    x_pub = gait.published.get("x_minus")
    if x_pub is not None:
        x_pub = np.asarray(x_pub, dtype=float)
        out["z_sw_published"] = float(sim.model.swing_foot(x_pub[:NQ])[2])
        out["x_sw_published"] = float(sim.model.swing_foot(x_pub[:NQ])[0])
        out["residual_published"] = float(np.linalg.norm(
            poincare_map(sim, x_pub, x_pub, np.zeros(NU), strict) - x_pub))
    else:
        out["z_sw_published"] = None
        out["residual_published"] = None
    out["residual_fixed_point"] = float(np.linalg.norm(
        poincare_map(sim, gait.x_star, gait.x_star, np.zeros(NU), strict) - gait.x_star))
    lin = jacobians(params, gait.x_star, workers=workers)
    st = chk.step
    out.update({
        "step_length": chk.step_length, "step_width": chk.step_width,
        "step_duration": st.duration, "speed": chk.step_length / st.duration,
        "eigenvalues_open_loop": eigen_pairs(lin.eigenvalues, 3),
        "impact_impulse": chk.impact.impulse.tolist(),
        "kinetic_energy_ratio": chk.impact.kinetic_energy_ratio,
        "liftoff_velocity": chk.impact.liftoff_velocity,
        "min_normal_force": st.min_normal_force, "max_friction_ratio": st.max_friction_ratio,
        "peak_torque": st.peak_torque, "swing_clearance": st.swing_clearance,
        "min_interior_swing_height": st.min_interior_swing_height,
        "mu": params.limits.mu,
    })
    return out


def gains_report(params: Params, lib: GaitLibrary, name: str, workers: int | None = None) -> dict:
    """K1..K4 recomputed at the gait's fixed point, and the closed-loop eigenvalues of
    A - F K_m for each (and for no feedback): the analogue of Table 2."""
    gait = lib.gait(name)
    lin = jacobians(params, gait.x_star, workers=workers)
    gains = dlqr_gains(lin, params.feedback)
    eig = {n: eigen_pairs(closed_loop_eigenvalues(lin, K), 3) for n, K in gains.items()}
    eig["none"] = eigen_pairs(closed_loop_eigenvalues(lin, None), 3)
    radius = {n: float(np.max(np.abs(closed_loop_eigenvalues(lin, K)))) for n, K in gains.items()}
    radius["none"] = float(np.max(np.abs(lin.eigenvalues)))
    return {"gait": name, "gains": {n: K.tolist() for n, K in gains.items()},
            "weights": [{"name": w.name, "Q": w.Q, "R": w.R} for w in params.feedback.dlqr],
            "eigenvalues": eig, "spectral_radius": radius,
            "open_loop_eigenvalues_all": eigen_pairs(lin.eigenvalues)}


def perturbed_state(x_star: np.ndarray, velocity: float, perturb_all: bool = False) -> np.ndarray:
    """x* with ``velocity`` [rad/s] added to dq3..dq8 (or to every dq with perturb_all)."""
    if not math.isfinite(velocity):
        raise InputError("the perturbation must be a finite number")
    x0 = np.array(x_star, dtype=float)
    x0[NQ + (0 if perturb_all else 2):NX] += velocity
    return x0


def walk_summary(result: WalkResult, x_star_of, convergence_tol: float, first: int = 5) -> dict:
    """Per-step errors, gains, torques and margins of a walk, as in the paper's experiments."""
    errs = result.errors(x_star_of)
    conv = next((i + 1 for i, e in enumerate(errs) if e < convergence_tol), None)
    steps = result.steps
    head = steps[:first]
    per_joint = np.max([s.peak_torque_per_joint for s in head], axis=0) if head else np.zeros(NU)
    return {
        "steps_walked": len(steps),
        "steps_to_converge": conv,
        "error_per_step": errs,
        "gain_index_per_step": [p.gain_index for p in result.plans],
        "beta_norm_per_step": [float(np.linalg.norm(p.amplitude)) if p.mode == "event" else 0.0
                               for p in result.plans],
        "mode_per_step": [p.mode for p in result.plans],
        "gait_per_step": [p.gait for p in result.plans],
        "peak_torque_per_step": [s.peak_torque for s in steps],
        f"peak_torque_first{first}": float(np.max(per_joint)),
        f"peak_torque_per_joint_first{first}": per_joint.tolist(),
        "min_normal_force": min((s.min_normal_force for s in steps), default=float("nan")),
        "max_friction_ratio": max((s.max_friction_ratio for s in steps), default=float("nan")),
        "fell": result.fell,
    }


def walk_setup(params: Params, lib: GaitLibrary, gait: str, policy: str, mode: str,
               tol: float, record_dt: float | None):
    """A simulator, step settings and a supervisor for walking ``gait`` in ``mode``."""
    g = lib.gait(gait)
    sim = Simulator.from_params(params)
    settings = settings_from_params(params, g.step_duration, mode=mode, rtol=tol, atol=tol,
                                    record_dt=record_dt)
    sup = GaitSupervisor(lib, gait, policy, params.feedback.algorithm_epsilon,
                         params.feedback.convergence_tol,
                         fixed_points=lib.reference_points(mode, settings.control_rate))
    return sim, settings, sup


def perturbation_experiment(params: Params, lib: GaitLibrary, name: str, velocity: float,
                            policy: str, steps: int, perturb_all: bool = False,
                            mode: str = "continuous", record_dt: float | None = None,
                            tol: float = 1e-9, x0: np.ndarray | None = None
                            ) -> tuple[dict, WalkResult]:
    """Section 4: start at x* + perturbation (or at x0), walk ``steps`` steps under a policy."""
    sim, settings, sup = walk_setup(params, lib, name, policy, mode, tol, record_dt)
    x0 = perturbed_state(sup.x_star(name), velocity, perturb_all) if x0 is None else x0
    result = walk(sim, sup, x0, steps, settings)
    summary = walk_summary(result, sup.x_star, params.feedback.convergence_tol)
    summary.update({"gait": name, "policy": policy, "perturb_velocity": velocity,
                    "perturb_all": perturb_all, "mode": mode,
                    "initial_error": float(np.linalg.norm(x0 - sup.x_star(name)))})
    return summary, result


def sampled_vs_continuous(params: Params, lib: GaitLibrary, name: str) -> dict:
    """One nominal step in both modes: the largest differences along the step."""
    gait = lib.gait(name)
    sim = Simulator.from_params(params)
    base = settings_from_params(params, gait.step_duration)
    dt = 1.0 / params.control.control_rate
    cont = nominal_step(sim, gait.x_star, base, record_dt=dt).step
    samp = nominal_step(sim, gait.x_star, replace(base, mode="sampled")).step
    grid = np.round(cont.t / dt)
    on_tick = np.isclose(cont.t / dt, grid, rtol=0, atol=1e-9)
    ticks = {int(k): i for i, k in zip(np.nonzero(on_tick)[0], grid[on_tick])}
    dq_pos, dq_vel = 0.0, 0.0
    for j, t in enumerate(samp.t[:-1]):
        i = ticks.get(int(round(t / dt)))
        if i is not None:
            d = np.abs(samp.x[j] - cont.x[i])
            dq_pos, dq_vel = max(dq_pos, float(d[:NQ].max())), max(dq_vel, float(d[NQ:].max()))
    return {"gait": name, "control_rate": params.control.control_rate,
            "max_position_difference": dq_pos, "max_velocity_difference": dq_vel,
            "final_state_difference": float(np.linalg.norm(samp.x_minus - cont.x_minus)),
            "duration_difference": abs(samp.duration - cont.duration)}


def transition_experiment(params: Params, lib: GaitLibrary, source: str, target: str,
                          baseline: str | None = None, steps_before: int = 3,
                          steps_after: int | None = None, mode: str = "continuous",
                          record_dt: float | None = 2e-3, tol: float = 1e-9,
                          policy: str = "adaptive", window: int = 5
                          ) -> tuple[dict, WalkResult]:
    """Section 4: walk the source gait (from its fixed point), request the transition after
    ``steps_before`` steps, and walk on. ``baseline``: None (the transition controller,
    through the library's fewest one-step transitions if ``target`` is no neighbour),
    ``direct`` or ``naive``. ``steps_after`` defaults to 20 per hop. The torque window is
    the steps from the request to the last gait switch and the ``window`` steps after it."""
    lib.gait(target)
    sim, settings, sup = walk_setup(params, lib, source, policy, mode, tol, record_dt)
    path = sup.plan_path(target) if baseline is None else [source, target]
    if target == source or not path:
        raise InputError(f"no transition from {source!r} to {target!r} in the library")
    steps_after = 20 * (len(path) - 1) if steps_after is None else steps_after
    result = walk(sim, sup, sup.x_star(source), steps_before + steps_after, settings,
                  requests={steps_before: (target, baseline is None, baseline or "direct")})
    tgt_star = sup.x_star(target)
    k0 = steps_before                               # the request comes after step k0
    after, plans_after = result.steps[k0:], result.plans[k0:]
    errs = [float(np.linalg.norm(s.x_minus - tgt_star)) for s in after]
    conv = next((i + 1 for i, e in enumerate(errs) if e < params.feedback.convergence_tol), None)
    switches = [i for i, pl in enumerate(plans_after)
                if pl.gait != (plans_after[i - 1].gait if i else source)]
    win = after[:(switches[-1] if switches else 0) + 1 + window]
    per_joint = np.max([s.peak_torque_per_joint for s in win], axis=0) if win else np.zeros(NU)
    summary = walk_summary(result, sup.x_star, params.feedback.convergence_tol)
    summary.update({
        "source": source, "target": target, "baseline": baseline or "transition_controller",
        "path": path, "switch_steps": [k0 + 1 + i for i in switches],
        "request_after_step": k0, "transition_step": sup.first_transition_step,
        "steps_to_converge": conv, "error_per_step_after_request": errs,
        "peak_torque": float(np.max(per_joint)), "peak_torque_per_joint": per_joint.tolist(),
        "peak_torque_before_request": max((s.peak_torque for s in result.steps[:k0]),
                                          default=float("nan")),
        "window_steps": len(win),
        "min_normal_force": min((s.min_normal_force for s in after), default=float("nan")),
        "max_friction_ratio": max((s.max_friction_ratio for s in after), default=float("nan")),
        "min_interior_swing_height": min((s.min_interior_swing_height for s in after),
                                         default=float("nan")),
        "min_liftoff_velocity": min((s.impact.liftoff_velocity for s in after if s.impact),
                                    default=float("nan")),
        "mu": params.limits.mu,
    })
    return summary, result


_ROBUST: dict = {}


def _robust_init(params: Params, lib: GaitLibrary, gait: str, policy: str, steps: int) -> None:
    _ROBUST.update(params=params, lib=lib, gait=gait, policy=policy, steps=steps)


def _robust_task(x0: np.ndarray) -> tuple[bool, int | None, str | None, str | None]:
    """(converged, steps to converge, fall, first physical-constraint violation) of one start."""
    p = _ROBUST["params"]
    sim, settings, sup = walk_setup(p, _ROBUST["lib"], _ROBUST["gait"], _ROBUST["policy"],
                                    "continuous", 1e-9, None)
    res = walk(sim, sup, x0, _ROBUST["steps"], settings, stop_when_converged=True)
    errs = res.errors(sup.x_star)
    conv = next((i + 1 for i, e in enumerate(errs) if e < p.feedback.convergence_tol), None)
    violation = next((f"step {k}: {v[0]}" for k, rec in enumerate(res.steps, 1)
                      if (v := rec.constraint_violations(p.limits.mu))), None)
    return conv is not None and res.fell is None and violation is None, conv, res.fell, violation


ROBUSTNESS_SIZES = (0.05, 0.1, 0.2, 0.3, 0.5, 0.8)     # perturbation sizes [rad/s]


def robustness_map(params: Params, lib: GaitLibrary, gait: str, policy: str = "adaptive",
                   sizes=ROBUSTNESS_SIZES, samples: int = 24, seed: int = 1,
                   steps: int = 30, all_velocities: bool = False,
                   workers: int | None = None) -> dict:
    """Estimate the basin of attraction: for each size s, ``samples`` random directions d
    (seeded) in the velocity space of dq3..dq8 (or of all dq), start at x* + s d (|d| = 1),
    walk up to ``steps`` steps, and count the starts that converge (2e-6) without falling
    and without breaking a physical constraint on any step (``StepRecord.
    constraint_violations``: a walk through the floor or on a lifting foot is no walk)."""
    import multiprocessing as mp
    import os
    from concurrent.futures import ProcessPoolExecutor
    g = lib.gait(gait)
    rng = np.random.default_rng(seed)
    dim = 8 if all_velocities else 6
    tasks, owners = [], []
    for s in sizes:
        for _ in range(samples):
            d = rng.normal(size=dim)
            x0 = g.x_star.copy()
            x0[NX - dim:] += s * d / np.linalg.norm(d)
            tasks.append(x0)
            owners.append(s)
    workers = workers or os.cpu_count() or 1
    with ProcessPoolExecutor(workers, mp_context=mp.get_context("fork"), initializer=_robust_init,
                             initargs=(params, lib, gait, policy, steps)) as pool:
        results = list(pool.map(_robust_task, tasks, chunksize=4))
    per_size = []
    for s in sizes:
        rs = [r for r, o in zip(results, owners) if o == s]
        ok = [r for r in rs if r[0]]
        per_size.append({"size": s, "fraction_converged": len(ok) / len(rs),
                         "converged": len(ok), "samples": len(rs),
                         "falls": sum(1 for r in rs if r[2]),
                         "constraint_violations": sum(1 for r in rs if r[3] and not r[2]),
                         "median_steps_to_converge": float(np.median([r[1] for r in ok]))
                         if ok else None})
    return {"gait": gait, "policy": policy, "seed": seed, "steps": steps,
            "perturbed": "dq1..dq8" if all_velocities else "dq3..dq8",
            "sizes": list(sizes), "fraction_converged": [p["fraction_converged"] for p in per_size],
            "per_size": per_size}


def plot_robustness(maps: list[dict], path) -> None:
    """Fraction of converging starts against the perturbation size, one curve per map."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for m in maps:
        ax.plot(m["sizes"], m["fraction_converged"], "o-",
                label=f"{m['gait']}, {m['policy']}")
    ax.set_xlabel(f"velocity perturbation |d(dq)| on {maps[0]['perturbed']} [rad/s]")
    ax.set_ylabel("fraction converging to 2e-6")
    ax.set_ylim(-0.05, 1.05)
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title("Basin of attraction (random directions, seeded)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
