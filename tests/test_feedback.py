"""Event-based feedback (paper section 3.2): DLQR gains, Table 2, Algorithm 1, section 4."""
import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from biped_core.analysis import gains_report
from biped_core.dlqr import closed_loop_eigenvalues, dlqr_gain
from biped_core.errors import InputError
from biped_core.experiments import perturbation_experiment
from biped_core.poincare import jacobians
from biped_core.scheduler import GainScheduler


@pytest.fixture(scope="module")
def lin(params, library, settings):
    return jacobians(params, library.gait("gait1").x_star, settings())


@pytest.fixture(scope="module")
def report(params, library):
    return gains_report(params, library, "gait1")


def test_each_gain_stabilizes_the_linearized_map(report, params):
    names = [w.name for w in params.feedback.dlqr]
    assert names == ["K1", "K2", "K3", "K4"]
    for n in names:
        assert report["spectral_radius"][n] < 1.0
        assert len(report["eigenvalues"][n]) == 3
    assert report["spectral_radius"]["none"] > 1.0     # no feedback: unstable


def test_heavier_state_weight_converges_faster(report):
    r = report["spectral_radius"]
    assert r["K4"] < r["K3"] < r["K2"] < r["K1"]


def test_reduced_riccati_solution_is_the_full_dlqr(lin, params):
    """The gain computed on range(V) equals the 16-state DLQR gain (to its conditioning)."""
    w = params.feedback.dlqr[0]
    K = dlqr_gain(lin, w.Q, w.R)
    P = solve_discrete_are(lin.A, lin.F, w.Q * np.eye(16), w.R * np.eye(6))
    K_full = np.linalg.solve(w.R * np.eye(6) + lin.F.T @ P @ lin.F, lin.F.T @ P @ lin.A)
    assert np.max(np.abs(K - K_full)) < 1e-4 * np.max(np.abs(K))
    ev = closed_loop_eigenvalues(lin, K)
    assert np.all(np.abs(ev[3:]) < 1e-3)          # only three nontrivial directions


def test_library_gains_match_recomputed_ones(report, library):
    for n, K in library.gait("gait1").gains.items():
        assert np.allclose(K, np.asarray(report["gains"][n]), rtol=1e-4,
                           atol=1e-4 * np.abs(K).max())


@pytest.mark.parametrize("policy", ["K1", "K2", "K3", "K4", "adaptive"])
def test_every_policy_converges_from_the_section4_perturbation(params, library, policy):
    summ, _ = perturbation_experiment(params, library, "gait1", 0.03, policy, 30)
    assert summ["fell"] is None
    assert summ["steps_to_converge"] is not None and summ["steps_to_converge"] <= 30
    assert summ["error_per_step"][-1] < 2e-6


def test_without_feedback_the_walk_diverges(params, library):
    summ, _ = perturbation_experiment(params, library, "gait1", 0.03, "none", 30)
    assert summ["steps_to_converge"] is None
    errs = summ["error_per_step"]
    assert summ["fell"] is not None or errs[-1] > 10 * errs[0]


def test_adaptive_converges_as_fast_as_k4_and_faster_than_k1(params, library):
    n = {p: perturbation_experiment(params, library, "gait1", 0.03, p, 30)[0]["steps_to_converge"]
         for p in ("K1", "K4", "adaptive")}
    assert n["adaptive"] <= n["K4"] + 1
    assert n["adaptive"] < n["K1"]


def test_algorithm1_moves_only_when_both_conditions_hold(params, library):
    summ, res = perturbation_experiment(params, library, "gait1", 0.03, "adaptive", 30)
    idx = summ["gain_index_per_step"]
    assert idx[0] == 1
    assert all(b >= a for a, b in zip(idx, idx[1:]))       # never decreases
    assert max(idx) <= 4
    gains = library.gait("gait1").gains
    names = list(gains)
    x_star = library.gait("gait1").x_star
    x_prev = res.x0
    for k in range(len(idx) - 1):
        dx_prev = x_prev - x_star
        dx = res.steps[k].x_minus - x_star
        m = idx[k]
        # Replay Algorithm 1 independently from the recorded states; below the convergence
        # tolerance (the dead band: the error, or the step-to-step change) the gain is kept.
        tol = params.feedback.convergence_tol
        while m < 4 and np.linalg.norm(dx) >= tol and np.linalg.norm(dx - dx_prev) >= tol:
            beta = -gains[names[m]] @ dx
            if np.linalg.norm(dx) < np.linalg.norm(dx_prev) and np.linalg.norm(beta) < 5e-2:
                m += 1
            else:
                break
        assert idx[k + 1] == m
        x_prev = res.steps[k].x_minus
    assert max(idx) > 1                                     # it did adapt here


def test_scheduler_holds_when_the_error_grows():
    K = {f"K{i}": np.eye(6, 16) * 0.01 for i in range(1, 5)}
    s = GainScheduler(K, "adaptive", 5e-2)
    dx = np.full(16, 0.1)
    assert s.beta(dx)[1] == 1
    assert s.beta(dx * 2)[1] == 1              # error grew: stay
    assert s.beta(dx * 0.1)[1] == 4            # error fell, every candidate small: climb to 4
    assert s.beta(dx * 0.01)[1] == 4           # never beyond 4
    with pytest.raises(InputError, match="unknown gain policy 'K9'"):
        GainScheduler(K, "K9", 5e-2)


def test_scheduler_keeps_its_gain_on_an_orbit_of_its_own():
    """A walk settled on an orbit of its own (MuJoCo's contact under a torque delay):
    ||dx|| stays put, and a rounding-level decrease is no reason to climb; a real decrease
    with the same error is."""
    K = {f"K{i}": np.eye(6, 16) * 0.01 for i in range(1, 5)}
    dx = np.full(16, 0.1)
    s = GainScheduler(K, "adaptive", 5e-2, dead_band=2e-6)
    assert s.beta(dx)[1] == 1
    assert s.beta(dx * (1 - 1e-12))[1] == 1        # settled 0.4 from x*: the gain is kept
    s = GainScheduler(K, "adaptive", 5e-2, dead_band=2e-6)
    s.beta(dx * 1.01)
    assert s.beta(dx)[1] == 4                      # a real decrease to the same error: climb


def test_sampled_loop_converges_to_its_own_fixed_point(params, library):
    g = library.gait("gait1")
    assert g.sampled["control_rate"] == params.control.control_rate
    assert np.linalg.norm(g.sampled["fixed_point"] - g.x_star) < 5e-2
    summ, _ = perturbation_experiment(params, library, "gait1", 0.03, "adaptive", 15,
                                      mode="sampled")
    assert summ["fell"] is None
    assert summ["steps_to_converge"] is not None
