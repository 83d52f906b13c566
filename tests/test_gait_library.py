"""Periodic gait design (paper section 2.2, eq. 10), the shipped gait library beyond the
paper, multi-hop transitions and the robustness map."""
from dataclasses import replace

import numpy as np
import pytest

from biped_core.dlqr import closed_loop_eigenvalues
from biped_core.gait import zero_dynamics_values
from biped_core.gait_design import GaitSpec, design_gait, evaluate_gait
from biped_core.hybrid import Simulator
from biped_core.model import NU
from biped_core.poincare import jacobians, poincare_map
from biped_core.robustness import robustness_map
from biped_core.supervisor import GaitSupervisor
from biped_core.walking import walk

PHYSICAL = ("normal force", "friction cone", "swing foot above ground", "theta_dot",
            "lift-off", "torque bound")


def physical_margins(sim, gait, params):
    """The design's constraints at the gait, judged as a verdict is: on a 1 ms grid and at
    every step of the integrator (a design samples its 2 ms grid only)."""
    spec = GaitSpec.from_params(params, gait.step_length, gait.step_duration)
    spec = replace(spec, settings=replace(spec.settings, record_dt=1e-3, grid_only=False))
    ev = evaluate_gait(sim, gait.x_star, spec)
    return ev.margins, ev


def test_design_of_a_016m_gait_from_the_paper_start(params, library, settings):
    g1 = library.gait("gait1")
    sim = Simulator.from_params(params)
    paper_cost = evaluate_gait(sim, g1.x_star, GaitSpec.from_params(
        params, g1.step_length, g1.step_duration)).cost
    spec = GaitSpec.from_params(params, 0.16, g1.step_duration)
    res = design_gait(params, spec, [g1.x_star])
    assert res.feasible
    assert res.residual < 1e-9
    res_now = np.linalg.norm(poincare_map(sim, res.x_star, res.x_star, np.zeros(NU),
                                          settings().strict()) - res.x_star)
    assert res_now < 1e-9
    ev = evaluate_gait(sim, res.x_star, spec)
    assert np.all(ev.ineq > 0), ev.margins
    assert abs(sim.model.swing_foot(res.x_star[:8])[0] - 0.16) < 1e-6
    assert res.cost <= paper_cost


def test_library_spans_012_to_020_m_with_at_least_seven_gaits(library):
    lengths = sorted(g.step_length for g in library.gaits.values())
    assert len(lengths) >= 7
    assert lengths[0] == pytest.approx(0.12, abs=1e-6)
    assert lengths[-1] == pytest.approx(0.20, abs=1e-6)
    assert sum(g.source == "designed" for g in library.gaits.values()) >= 5


def test_every_library_gait_is_periodic_stable_and_feasible(params, library, settings):
    sim = Simulator.from_params(params)
    for name, g in library.gaits.items():
        r = np.linalg.norm(poincare_map(sim, g.x_star, g.x_star, np.zeros(NU),
                                        settings(name).strict()) - g.x_star)
        assert r < 1e-9, name
        margins, _ = physical_margins(sim, g, params)
        for c in PHYSICAL:
            assert margins[c] > 0, (name, c, margins[c])
        if g.source == "designed":
            assert margins["swing-foot clearance"] >= 0, name
        lin = jacobians(params, g.x_star, settings(name))
        assert set(g.gains) == {"K1", "K2", "K3", "K4"}
        for k, K in g.gains.items():
            rho = np.max(np.abs(closed_loop_eigenvalues(lin, K)))
            assert rho < 1.0, (name, k, rho)


def test_every_designed_gait_keeps_the_zero_dynamics_band_of_the_gait_it_starts_from(library,
                                                                                   spec):
    """[q2, theta_dot, dq2] of x* within ``zero_dynamics_within`` of its start's: what eq. (26)
    must correct in one step."""
    band = np.asarray(spec["zero_dynamics_within"], dtype=float)
    for entry in spec["designed"]:
        g, start = library.gait(entry["name"]), library.gait(entry["starts"][0])
        gap = np.abs(zero_dynamics_values(g.x_star) - zero_dynamics_values(start.x_star))
        assert np.all(gap <= band), (entry["name"], gap, band)
        assert g.design["converged"] is True, entry["name"]


def test_every_neighbouring_pair_has_a_transition(library):
    order = sorted(library.gaits, key=lambda n: library.gaits[n].step_length)
    for a, b in zip(order, order[1:]):
        assert (a, b) in library.transitions and (b, a) in library.transitions, (a, b)
        for pair in ((a, b), (b, a)):
            assert library.transitions[pair].info.get("feasible") is True, pair


def test_multi_hop_transition_from_shortest_to_longest(params, library, settings):
    order = sorted(library.gaits, key=lambda n: library.gaits[n].step_length)
    first, last = order[0], order[-1]
    sim = Simulator.from_params(params)
    st = settings(first, rtol=1e-9, atol=1e-9)
    sup = GaitSupervisor.from_params(params, library, first, "adaptive")
    req = sup.request_transition(last)
    assert req.accepted and req.path == order and len(req.xi) == len(order) - 1
    res = walk(sim, sup, library.gait(first).x_star, 120, st, stop_when_converged=True)
    assert res.fell is None
    assert sup.gait == last and sup.phase == "walking"
    assert np.linalg.norm(res.steps[-1].x_minus - library.gait(last).x_star) < 2e-6
    hops = [p.gait for p in res.plans if p.mode == "transition"]
    assert hops == order[1:]
    for rec in res.steps:
        assert rec.min_normal_force > 0
        assert rec.max_friction_ratio <= params.limits.mu
        assert rec.min_swing_height > 0
        assert rec.impact.liftoff_velocity > 0


def test_a_gait_outside_the_library_is_rejected(params, library):
    sup = GaitSupervisor.from_params(params, library, "gait1", "adaptive")
    r = sup.request_transition("L99")
    assert not r.accepted and "unknown gait 'L99'" in r.message
    assert sup.phase == "walking" and sup.target is None


def test_robustness_map_is_seeded_and_sensible(params, library):
    a = robustness_map(params, library, "gait1", "adaptive", sizes=(0.02, 1.5), samples=4, seed=3)
    b = robustness_map(params, library, "gait1", "adaptive", sizes=(0.02, 1.5), samples=4, seed=3)
    assert a["fraction_converged"] == b["fraction_converged"]
    assert a["fraction_converged"][0] == 1.0
    assert a["fraction_converged"][1] < 1.0
