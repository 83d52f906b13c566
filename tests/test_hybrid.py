"""Hybrid simulation: one step, event location, sampled vs continuous, falls."""
import numpy as np
import pytest

from biped_core.analysis import sampled_vs_continuous
from biped_core.control import event_output
from biped_core.model import NQ, NU
from biped_core.poincare import poincare_step


@pytest.mark.parametrize("gait,bound", [("gait1", 0.03), ("gait2", 0.005)])
def test_one_step_from_published_state_returns_near_it(sim, published, settings, gait, bound):
    """docs/model.md check 2: ||P(x-) - x-|| with the Bezier built from Delta(x-) and x-."""
    x = published[gait]
    rec = poincare_step(sim, x, x, np.zeros(NU), settings(gait))
    assert np.linalg.norm(rec.x_minus - x) < bound
    assert 0.30 < rec.duration < 0.40
    assert rec.impacted and rec.fall is None


@pytest.mark.parametrize("mode", ["continuous", "sampled"])
def test_impact_is_located_on_the_switching_surface(sim, library, settings, mode):
    g = library.gait("gait1")
    rec = sim.simulate_step(g.x_plus, event_output(g.x_plus, g.x_star, np.zeros(NU)),
                            settings(mode=mode))
    foot = sim.model.swing_foot(rec.x_minus[:NQ])
    assert rec.impacted
    assert abs(foot[2]) < 1e-9
    assert foot[0] > 0
    assert sim.model.swing_foot_velocity(rec.x_minus[:NQ], rec.x_minus[NQ:])[2] < 0


def test_sampled_mode_at_1khz_tracks_the_continuous_mode(params, library):
    """Joint positions stay within 1e-3 rad of the continuous mode over one step. The
    zero-order hold is a first-order effect in the sampling period: velocities differ by
    up to a few 1e-2 rad/s (the sawtooth of the held torque)."""
    for name in ("gait1", "gait2"):
        d = sampled_vs_continuous(params, library, name)
        assert d["max_position_difference"] < 1e-3
        assert d["max_velocity_difference"] < 5e-2
        assert d["final_state_difference"] < 1.5e-2
        assert d["duration_difference"] < 1e-4


def test_sampled_error_is_first_order_in_the_period(params, library):
    import dataclasses
    p2 = dataclasses.replace(params, control=dataclasses.replace(params.control,
                                                                 control_rate=2000.0))
    e1 = sampled_vs_continuous(params, library, "gait1")["final_state_difference"]
    e2 = sampled_vs_continuous(p2, library, "gait1")["final_state_difference"]
    assert 1.7 < e1 / e2 < 2.3


def test_records_hold_physical_margins(sim, library, settings):
    g = library.gait("gait1")
    rec = sim.simulate_step(g.x_plus, event_output(g.x_plus, g.x_star, np.zeros(NU)),
                            settings(record_dt=1e-3))
    assert rec.min_normal_force > 0
    assert rec.max_friction_ratio < 0.7
    assert rec.min_swing_height > 0
    assert rec.swing_clearance > 0.005
    assert 5.0 < rec.peak_torque < 12.0        # nominal walking peaks near 8 N m
    assert rec.t[-1] == pytest.approx(rec.duration)
    assert len(rec.t) == len(rec.x) == len(rec.u) == len(rec.grf)


def test_a_stalling_robot_is_reported_as_a_fall(sim, library, settings):
    g = library.gait("gait1")
    x = g.x_plus.copy()
    x[NQ:] *= 0.2                                   # far too slow to vault over the stance leg
    rec = sim.simulate_step(x, event_output(x, g.x_star, np.zeros(NU)), settings())
    assert not rec.impacted
    assert rec.fall is not None and "theta_dot" in rec.fall


def test_no_impact_within_the_time_limit_is_a_fall(sim, library, settings):
    g = library.gait("gait1")
    rec = sim.simulate_step(g.x_plus, event_output(g.x_plus, g.x_star, np.zeros(NU)),
                            settings(t_max=0.1))
    assert not rec.impacted and "no impact within 0.100 s" in rec.fall


def test_a_collapsing_hip_is_a_fall(sim, library, settings):
    g = library.gait("gait1")
    rec = sim.simulate_step(g.x_plus, event_output(g.x_plus, g.x_star, np.zeros(NU)),
                            settings(hip_height_min=0.536))
    assert not rec.impacted and "stance hip below" in rec.fall


def _integrate(solver):
    pieces = []
    while solver.status == "running":
        solver.step()
        pieces.append(solver.dense_output())
    return pieces


@pytest.mark.parametrize("cost", [False, True])
def test_compiled_stages_integrate_as_scipys_dop853(sim, library, cost):
    """The core's integrator is scipy's DOP853 with compiled stages: the same steps and the
    same solution between them, far inside the tolerance. The steps agree to the rounding
    that the closed loop's high gains amplify in the error estimate: relative 1e-6 in the
    step sizes, so that the sliver before the end may be one step more or less."""
    from scipy.integrate import DOP853

    from biped_core.integrator import ClosedLoopDOP853
    g = library.gait("gait2")
    out = event_output(g.x_plus, g.x_star, np.full(NU, 0.02))
    rhs = sim.closed_loop_rhs(out, cost)
    y0 = np.append(g.x_plus, 0.0) if cost else g.x_plus
    ref = DOP853(rhs, 0.0, y0, 0.25, rtol=1e-10, atol=1e-10)
    ours = ClosedLoopDOP853(rhs, y0, 0.25, 1e-10, 1e-10, sim.controller, out, cost)
    a, b = _integrate(ref), _integrate(ours)
    assert ours.status == ref.status == "finished"
    assert abs(len(a) - len(b)) <= 1 and len(a) > 20
    assert abs(ours.fused_evals - (ref.nfev - ours.nfev)) <= 12
    m = min(len(a), len(b)) - 1
    ta, tb = np.array([p.t for p in a]), np.array([p.t for p in b])
    assert np.allclose(ta[:m], tb[:m], rtol=1e-5, atol=0)
    ts = np.linspace(0.0, 0.25, 251)
    ya = np.array([a[min(np.searchsorted(ta, t), len(a) - 1)](t) for t in ts])
    yb = np.array([b[min(np.searchsorted(tb, t), len(b) - 1)](t) for t in ts])
    assert np.abs(ya - yb).max() < 1e-11
    assert np.allclose(ours.y, ref.y, rtol=0, atol=1e-11)


def test_compiled_stages_report_a_singular_decoupling_matrix(sim, library):
    """A state where LgLf y is singular stops the step with the closed loop's own error."""
    from biped_core.integrator import ClosedLoopDOP853
    g = library.gait("gait1")
    out = event_output(g.x_plus, g.x_star, np.zeros(NU))
    solver = ClosedLoopDOP853(sim.closed_loop_rhs(out), g.x_plus, 0.3, 1e-9, 1e-9,
                              sim.controller, out)
    coef = np.zeros_like(out.coefficients)
    coef[1, 0] = -2.0                   # h_3' = -2 everywhere: 1 + h_3'/2 = 0
    shape = out.shape.copy()
    shape[1] = 1.0
    solver._args = (coef, shape) + solver._args[2:]
    with pytest.raises(np.linalg.LinAlgError, match="singular"):
        solver.step()
