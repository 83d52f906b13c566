"""The transition controller (paper section 3.3) and the gait-transition sequencing."""
import numpy as np
import pytest

from biped_core.experiments import transition_experiment
from biped_core.hybrid import Simulator
from biped_core.transition import (
    design_xi,
    step_limits,
    transition_margins,
    transition_step,
)


@pytest.fixture(scope="module")
def runs(params, library):
    return {b: transition_experiment(params, library, "gait2", "gait1", baseline=b, record_dt=1e-3)
            for b in (None, "direct", "naive")}


def test_every_library_xi_meets_every_constraint_and_its_torque_bound(params, library,
                                                                       settings):
    """Each of the library's transitions walked again from its source's x^+ (1 ms grid and
    the integrator's steps): eq. (26), every physical constraint, and the torque bound it
    was designed within (the envelope, or u_max where the library says inf)."""
    sim = Simulator.from_params(params)
    names = ["(26)", "normal force", "friction", "swing foot above ground", "theta_dot",
             "lift-off", "impact", "torque"]
    assert len(library.transitions) == 16
    for (a, b), tr in library.transitions.items():
        ts = transition_step(sim, library.gait(a), library.gait(b), tr.xi,
                             settings(a, record_dt=1e-3))
        assert ts.final_state_error < params.transition_delta, (a, b)        # eq. (26)
        m = transition_margins(ts, step_limits(params, tr.info["torque_bound"]),
                               params.transition_delta)
        for name, v in zip(names, m):
            assert v > 0, (a, b, name, v)
        assert ts.step.impacted and ts.step.fall is None, (a, b)
        assert tr.feasible and tr.info["converged"] is True, (a, b)
        assert np.isfinite(tr.info["torque_bound"]), (a, b)     # all within the envelope


def test_transition_converges_to_gait1_within_physical_limits(runs, params):
    summ, res = runs[None]
    assert summ["fell"] is None
    assert summ["steps_to_converge"] is not None
    assert "transition" in summ["mode_per_step"]
    k0 = summ["request_after_step"]
    for rec in res.steps[k0:]:
        assert rec.min_normal_force > 0
        assert rec.max_friction_ratio <= params.limits.mu
        assert rec.min_swing_height > 0
        assert rec.impact.liftoff_velocity > 0
    assert summ["error_per_step"][-1] < 2e-6


def test_transition_peak_torque_is_no_higher_than_the_direct_switch(runs):
    assert runs[None][0]["peak_torque"] <= runs["direct"][0]["peak_torque"]
    assert runs[None][0]["peak_torque"] <= runs["naive"][0]["peak_torque"]


def test_baselines_are_what_they_say(runs):
    direct = runs["direct"][0]
    naive = runs["naive"][0]
    k0 = direct["request_after_step"]
    assert direct["mode_per_step"][k0] == "event" and direct["gait_per_step"][k0] == "gait1"
    assert direct["gain_index_per_step"][k0] == 1                    # Algorithm 1 restarts
    assert naive["mode_per_step"][k0] == "nominal"
    for s in (direct, naive):
        assert "transition" not in s["mode_per_step"]


def test_transition_is_deterministic(params, library, runs):
    again, _ = transition_experiment(params, library, "gait2", "gait1", record_dt=1e-3)
    assert again["error_per_step"] == runs[None][0]["error_per_step"]
    src, dst = library.gait("gait2"), library.gait("gait1")
    a = design_xi(params, src, dst, maxiter=30)
    b = design_xi(params, src, dst, maxiter=30)
    assert np.array_equal(a.xi, b.xi) and a.evaluations == b.evaluations
