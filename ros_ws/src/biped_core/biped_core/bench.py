"""Benchmarks printed by ``biped bench`` (``make bench``) as one JSON object.

Each number is measured on this machine when the command runs; nothing is cached.
"""
from __future__ import annotations

import os
import platform
import statistics
import time
from typing import Callable

import numpy as np

from .control import event_output
from .errors import ComputationError, InputError
from .hybrid import Simulator
from .library import GaitLibrary
from .model import NQ, NU
from .modes import SimMode
from .paths import paper_experiment
from .settings import StepSettings


def _median_time(fn: Callable[[], object], repeat: int) -> tuple[float, list[float]]:
    (med, times), = _median_times([fn], repeat)
    return med, times


def _median_times(fns: list[Callable[[], object]], repeat: int
                  ) -> list[tuple[float, list[float]]]:
    """(median, times) of each of ``fns``, timed ``repeat`` times in turn (one of each per
    round): a figure and its floor meet the same moments of a shared machine."""
    times: list[list[float]] = [[] for _ in fns]
    for _ in range(repeat):
        for fn, ts in zip(fns, times):
            t0 = time.perf_counter()
            fn()
            ts.append(time.perf_counter() - t0)
    return [(statistics.median(ts), ts) for ts in times]


def bench_step(params, lib: GaitLibrary, gait: str = "gait1", steps: int = 20) -> dict:
    """step_ms: median wall time of one closed-loop step (continuous, tolerance 1e-9), over
    ``steps`` consecutive steps of the gait walked from a small perturbation; rhs_us: median
    cost of one closed-loop right-hand side; rhs_evals_per_step; step_floor_ms: the same
    number of right-hand sides costing only Pinocchio's own work (crba + nonLinearEffects),
    measured here, and step_over_floor, the ratio of the two."""
    from .experiments import perturbed_state
    from .supervisor import GaitSupervisor
    g = lib.gait(gait)
    sim = Simulator.from_params(params)
    settings = StepSettings.from_params(params, g.step_duration, rtol=1e-9, atol=1e-9)
    x0 = perturbed_state(g.x_star, paper_experiment()["perturbation"])
    sup = GaitSupervisor.from_params(params, lib, gait, "adaptive")
    sim.simulate_step(g.x_plus, event_output(g.x_plus, g.x_star, np.zeros(NU)), settings)  # warm
    per_step = []
    evals = []
    x = x0
    x_plus = sim.model.impact_map(x)
    for _ in range(steps):
        plan = sup.plan_step(x)
        out = plan.output(x_plus)
        t0 = time.perf_counter()
        rec = sim.simulate_step(x_plus, out, settings)
        per_step.append(time.perf_counter() - t0)
        evals.append(rec.rhs_evals)
        x = rec.x_minus
        x_plus = sim.model.impact_map(x)
    rhs = sim.closed_loop_rhs(event_output(g.x_plus, g.x_star, np.zeros(NU)))
    xs = g.x_plus

    q, dq = xs[:NQ].copy(), xs[NQ:].copy()

    def many():
        for _ in range(2000):
            rhs(0.0, xs)

    def dynamics():
        for _ in range(2000):
            sim.model.dynamics_terms(q, dq)
    (rhs_med, _), (dyn_med, _) = _median_times([many, dynamics], 7)   # interleaved
    floor_ms = 1e3 * statistics.median(evals) * dyn_med / 2000
    return {"step_ms": 1e3 * statistics.median(per_step),
            "step_floor_ms": floor_ms,
            "step_over_floor": 1e3 * statistics.median(per_step) / floor_ms,
            "rhs_pinocchio_us": 1e6 * dyn_med / 2000,
            "step_ms_min": 1e3 * min(per_step),
            "rhs_us": 1e6 * rhs_med / 2000,
            "rhs_evals_per_step": statistics.median(evals),
            "real_time_factor_continuous": g.step_duration / statistics.median(per_step)}


def bench_sampled(params, lib: GaitLibrary, gait: str = "gait1") -> dict:
    """sampled_step_ms: one step in sampled mode at the control rate (the ROS plant's work)."""
    g = lib.gait(gait)
    sim = Simulator.from_params(params)
    settings = StepSettings.from_params(params, g.step_duration, mode=SimMode.SAMPLED)
    out = event_output(g.x_plus, g.x_star, np.zeros(NU))
    med, _ = _median_time(lambda: sim.simulate_step(g.x_plus, out, settings), 5)
    ticks = g.step_duration * params.control.control_rate
    return {"sampled_step_ms": 1e3 * med, "sampled_tick_us": 1e6 * med / ticks}


def bench_jacobian(params, lib: GaitLibrary, gait: str = "gait1") -> dict:
    """jacobian_s: A and F at the fixed point (44 map evaluations over the cores)."""
    from .poincare import jacobians
    g = lib.gait(gait)
    t0 = time.perf_counter()
    jacobians(params, g.x_star, StepSettings.from_params(params, g.step_duration))
    return {"jacobian_s": time.perf_counter() - t0}


def bench_simulate(params, lib: GaitLibrary, gait: str = "gait1") -> dict:
    """simulate_30_steps_s: the section-4 experiment (adaptive policy, 30 steps)."""
    from .experiments import perturbation_experiment
    ex = paper_experiment()
    med, _ = _median_time(lambda: perturbation_experiment(params, lib, gait, ex["perturbation"],
                                                          "adaptive", ex["steps"]), 3)
    return {"simulate_30_steps_s": med}


def bench_transition(params, lib: GaitLibrary) -> dict:
    """transition_design_s: the xi optimization gait2 -> gait1 from scratch (within the
    torque envelope), with its verdict: a timing of a design that fails says so."""
    from .transition import design_xi
    t0 = time.perf_counter()
    res = design_xi(params, lib.gait("gait2"), lib.gait("gait1"))
    return {"transition_design_s": time.perf_counter() - t0,
            "transition_design_evaluations": res.evaluations,
            "transition_design_feasible": res.feasible,
            "transition_design_peak_torque": res.peak_torque,
            "transition_design_torque_bound": res.torque_bound}


def bench_gait_design(params, lib: GaitLibrary) -> dict:
    """gait_design_s: one gait (L = 0.16 m) designed from the paper's gait-1 start."""
    from .gait_design import GaitSpec, design_gait
    t0 = time.perf_counter()
    g1 = lib.gait("gait1")
    res = design_gait(params, GaitSpec.from_params(params, 0.16, g1.step_duration), [g1.x_star])
    return {"gait_design_s": time.perf_counter() - t0, "gait_design_cost": res.cost,
            "gait_design_evaluations": res.evaluations, "gait_design_feasible": res.feasible}


def bench_tradeoff(params, lib: GaitLibrary) -> dict:
    """tradeoff_s: the default trade-off sweep on gait 1 (6 policies x 6 sizes, in parallel)."""
    from .tradeoff import tradeoff
    t0 = time.perf_counter()
    res = tradeoff(params, lib, "gait1")
    return {"tradeoff_s": time.perf_counter() - t0, "tradeoff_walks": len(res["results"])}


def bench_robustness(params, lib: GaitLibrary) -> dict:
    """robustness_s: the default robustness map of gait 1 (adaptive policy, 6 sizes x 24
    seeded starts, 30 steps at most, in parallel)."""
    from .robustness import robustness_map
    t0 = time.perf_counter()
    m = robustness_map(params, lib, "gait1")
    return {"robustness_s": time.perf_counter() - t0,
            "robustness_walks": sum(p["samples"] for p in m["per_size"])}


def bench_gait_add(params, lib: GaitLibrary) -> dict:
    """gait_add_s: one user gait (L = 0.155 m, default settings) designed into a copy of the
    library with the transitions to and from its neighbours."""
    from .library_add import add_gait
    work = GaitLibrary(dict(lib.gaits), dict(lib.transitions), path=lib.path)
    t0 = time.perf_counter()
    added = add_gait(params, work, "bench155", 0.155)
    s = added.summary()
    return {"gait_add_s": time.perf_counter() - t0, "gait_add_connected": s["connected"],
            "gait_add_transitions_feasible": sum(1 for t in s["transitions"] if t["feasible"])}


def bench_mujoco(params, lib: GaitLibrary, gait: str = "gait1") -> dict:
    """mujoco_tick_us / mujoco_pinned_tick_us: one tick of a sampled step of gait 1 on each
    MuJoCo engine (the plant's work, Python included), beside the rigid engine's tick
    measured in the same run (``*_over_rigid``); mujoco_physics_us: MuJoCo's own mj_step
    calls of one tick alone."""
    import mujoco

    from .plants import PlantSpec
    g = lib.gait(gait)
    settings = StepSettings.from_params(params, g.step_duration, mode=SimMode.SAMPLED)
    ticks = g.step_duration * params.control.control_rate
    out = {}
    rigid = bench_sampled(params, lib, gait)["sampled_tick_us"]
    for engine in ("mujoco", "mujoco-pinned"):
        sim = Simulator.from_params(params, PlantSpec(engine))
        plant = sim.plant(settings)
        start = g.engines.get("mujoco", {}).get("fixed_point", g.x_star) \
            if engine == "mujoco" else g.x_star

        def one_step():
            x_plus = sim.start(start, settings).x_plus
            sim.walk_step(x_plus, lambda x: event_output(x, g.x_star, np.zeros(NU)), settings)
        med, _ = _median_time(one_step, 5)
        key = engine.replace("-", "_")
        out[f"{key}_tick_us"] = 1e6 * med / ticks
        out[f"{key}_tick_over_rigid"] = 1e6 * med / ticks / rigid
        if engine == "mujoco":
            n = int(round(1.0 / params.control.control_rate / params.mujoco.timestep))
            m, d = plant.m, plant.d
            t, _ = _median_time(lambda: [mujoco.mj_step(m, d) for _ in range(100 * n)], 5)
            out["mujoco_physics_us"] = 1e6 * t / 100
    return out


def bench_model_error(params, lib: GaitLibrary) -> dict:
    """model_error_sweep_s: the torso-mass sweep of gait 1 from -30 % to +30 % in 13 points
    for K1, K4 and adaptive (the default 8 seeded starts at 0.03 rad/s, 40 steps at most),
    in parallel."""
    from .model_error import parse_axes, sweep
    t0 = time.perf_counter()
    data = sweep(params, lib, "gait1", ["K1", "K4", "adaptive"],
                 parse_axes(["m3=-0.3:0.3:13"]))
    return {"model_error_sweep_s": time.perf_counter() - t0,
            "model_error_sweep_walks": sum(c["samples"] for cells in data["by_policy"].values()
                                           for c in cells)}


def bench_library_build(params, lib: GaitLibrary) -> dict:
    """library_build_small_s: the three-gait library (``library_build.small_spec`` of the
    shipped spec) built from scratch, with its two transitions."""
    from .library_build import build_library, small_spec
    from .paths import LIBRARY_SPEC_FILE, read_yaml
    t0 = time.perf_counter()
    built = build_library(params, small_spec(read_yaml(LIBRARY_SPEC_FILE, "library spec")))
    return {"library_build_small_s": time.perf_counter() - t0,
            "library_build_small_transitions_feasible": sum(
                t.feasible for t in built.transitions.values())}


def machine() -> dict:
    return {"cpus": os.cpu_count(), "python": platform.python_version(),
            "machine": platform.machine()}


BENCHES: dict[str, Callable] = {
    "step": bench_step, "sampled": bench_sampled, "jacobian": bench_jacobian,
    "simulate": bench_simulate, "transition": bench_transition,
    "gait_design": bench_gait_design, "tradeoff": bench_tradeoff,
    "robustness": bench_robustness, "gait_add": bench_gait_add, "mujoco": bench_mujoco,
    "model_error": bench_model_error, "library_build": bench_library_build,
}
GROUPS = tuple(BENCHES)


def run(params, lib: GaitLibrary, only: list[str] | None = None,
        extra: dict[str, Callable[[], dict]] | None = None) -> dict:
    """All benchmarks (or the named groups) as one dict; ``extra``: more groups (the ROS
    system's, which ``biped-ros bench`` adds)."""
    groups: dict[str, Callable[[], dict]] = {
        name: (lambda fn=fn: fn(params, lib)) for name, fn in BENCHES.items()}
    groups.update(extra or {})
    unknown = sorted(set(only or []) - set(groups))
    if unknown:
        raise InputError(f"no benchmark group {', '.join(map(repr, unknown))}; the groups are "
                         f"{', '.join(groups)}")
    out = {"machine": machine()}
    for name, fn in groups.items():
        if only and name not in only:
            continue
        t0 = time.perf_counter()
        try:
            out.update(fn())
        except Exception as exc:        # a broken benchmark is reported, not hidden
            out[f"{name}_error"] = f"{type(exc).__name__}: {exc}"
        out.setdefault("group_seconds", {})[name] = time.perf_counter() - t0
    return out


def check(result: dict) -> None:
    """ComputationError naming the groups that broke (after their JSON is printed): a
    benchmark run with a broken group does not end with status 0."""
    broken = {k[:-len("_error")]: v for k, v in result.items() if k.endswith("_error")}
    if broken:
        raise ComputationError("benchmark " + "; ".join(f"{k}: {v}" for k, v in broken.items()))
