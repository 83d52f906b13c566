"""The per-tick state observers on the sensor path (``estimation``: ``--observer``, fixed
gains, and ``--kalman``, an extended Kalman filter)."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from biped_core import model_error as ME
from biped_core.errors import InputError
from biped_core.experiments import walk_setup
from biped_core.model import NX
from biped_core.modes import SimMode
from biped_core.plants import Conditions, PlantSpec, conditions
from biped_core.robustness import WALK_TOL, directions, start_task
from biped_core.sensing import NoiseSpec
from biped_core.walking import walk


def _start(library, params, k: int = 0) -> np.ndarray:
    x0 = library.references(SimMode.SAMPLED, params.control.control_rate)["gait1"].copy()
    size, d = directions(1, ME.SWEEP_SIZES, ME.SWEEP_SAMPLES, 6)[k]
    x0[NX - 6:] += size * d
    return x0


@pytest.mark.parametrize("estimator", [{"observer": (0.01, 1.0)}, {"kalman": (0.0, 0.0)}],
                         ids=["fixed-gains", "kalman"])
def test_on_the_design_model_without_noise_the_estimate_is_the_state(params, library,
                                                                     estimator):
    """Measured exactly, each tick's prediction is the plant's own tick: the estimates are
    the states, and the walk is the walk without an observer but for the x^- predicted to
    the impact time by another integrator (within its tolerance)."""
    x0 = _start(library, params)
    walks = []
    for est in ({}, estimator):
        cond = Conditions(**est)
        sim, settings, sup = walk_setup(params, library, "gait1", "K1", SimMode.SAMPLED,
                                        WALK_TOL, None, cond)
        assert (sim.observer is None) == (not est)
        estimates = []
        measure = sim.measure_pre_impact
        sim.measure_pre_impact = lambda x, m=measure: estimates.append((x, m(x))) or \
            estimates[-1][1]
        walks.append((walk(sim, sup, x0, 4, settings), estimates))
    (plain, _), (observed, estimates) = walks
    for true, est in estimates:
        assert np.max(np.abs(est - true)) < 1e-8
    assert any(np.any(est != true) for true, est in estimates[1:])   # the observer's own
    for a, b in zip(plain.steps, observed.steps):
        assert np.max(np.abs(a.x_minus - b.x_minus)) < 1e-6


def test_the_observer_settles_a_noisy_walk_that_the_raw_measurement_does_not(params,
                                                                            library):
    """Gait 1 under K1 with sigma 1e-5 rad on the measured angles (the first seeded start
    of the model-error study): the raw measurement leaves its step-to-step change above
    the settle tolerance; the observer's estimate settles it, every step valid."""
    x0 = _start(library, params)
    noisy = ME.point_conditions(params, Conditions(), {"noise_angle": 1e-5})
    mode = ME.walk_mode(noisy, None)
    results = [start_task((params, library, "gait1", "K1", ME.SWEEP_STEPS, x0, mode,
                           replace(noisy, observer=observer)))
               for observer in (None, (0.01, 1.0))]
    raw, observed = results
    assert not raw["converged"] and raw["fell"] is None and raw["violation"] is None
    assert observed["converged"], observed
    assert observed["final_step_change"] < params.feedback.settle_tol < raw["final_step_change"]


def test_the_kalman_filter_settles_noise_on_angles_and_rates_which_fixed_gains_do_not(
        params, library):
    """Gait 1 under K1, sigma 1e-5 rad on the angles and 1e-4 rad/s on the rates (the study's
    first start and seed): neither the raw measurement nor the fixed-gain observer settles
    it; the Kalman filter's gain, computed from the noise, does, every step valid."""
    x0 = _start(library, params)
    noisy = ME.point_conditions(params, Conditions(noise=NoiseSpec(0.0, 1e-4)),
                                {"noise_angle": 1e-5})
    mode = ME.walk_mode(noisy, None)
    raw, fixed, kalman = [start_task((params, library, "gait1", "K1", ME.SWEEP_STEPS, x0, mode,
                                      replace(noisy, **est)))
                          for est in ({}, {"observer": (0.1, 0.1)}, {"kalman": (0.0, 0.0)})]
    for unsettled in (raw, fixed):
        assert not unsettled["converged"] and unsettled["violation"] is None, unsettled
    assert kalman["converged"] and kalman["fell"] is None and kalman["violation"] is None
    assert kalman["final_step_change"] < params.feedback.settle_tol < raw["final_step_change"]


def test_the_kalman_filter_takes_a_noiseless_measurement_as_nearly_exact(params, library):
    """Noise on the angles only: the rates' sigma is 0, taken as ``EXACT_SIGMA`` (a zero R
    with a pseudo-inverse dropped the exact rates, and most walks fell). The first start
    settles, every step valid, and its estimated rates stay on the measured ones."""
    from biped_core.estimation import EXACT_SIGMA, KalmanObserver
    from biped_core.model import NQ
    x0 = _start(library, params)
    noisy = ME.point_conditions(params, Conditions(), {"noise_angle": 1e-5})
    rates = []
    tick = KalmanObserver.tick

    def watched(self, y, *args):
        x = tick(self, y, *args)
        rates.append(float(np.max(np.abs(x[NQ:] - y[NQ:]))))
        return x
    KalmanObserver.tick = watched
    try:
        result = start_task((params, library, "gait1", "K1", ME.SWEEP_STEPS, x0,
                             ME.walk_mode(noisy, None), replace(noisy, kalman=(0.0, 0.0))))
    finally:
        KalmanObserver.tick = tick
    assert result["converged"] and result["fell"] is None and result["violation"] is None
    assert len(rates) > 1000 and max(rates) < 1e3 * EXACT_SIGMA, max(rates)


def test_one_step_on_its_own_starts_a_fresh_estimate(params, library):
    """``simulate_step`` (one step from a given x+) with an observer: its first estimate is
    that step's measurement, whatever an earlier walk left; on the exact design model the
    step is the step without an observer."""
    from biped_core.control import event_output
    g = library.gait("gait1")
    steps = []
    for observer in (None, (0.01, 1.0)):
        sim, settings, _ = walk_setup(params, library, "gait1", "K1", SimMode.SAMPLED,
                                      WALK_TOL, None, Conditions(observer=observer))
        for _ in range(2):                 # the second after the first left its estimate
            out = event_output(g.x_plus, g.x_star, np.zeros(6))
            steps.append(sim.simulate_step(g.x_plus, out, settings))
    a, a2, b, b2 = steps
    assert np.array_equal(a.x_minus, a2.x_minus) and np.array_equal(b.x_minus, b2.x_minus)
    assert np.max(np.abs(a.x_minus - b.x_minus)) < 1e-9


@pytest.mark.parametrize("gains", [(0.0, 1.0), (0.5, 1.5), (float("nan"), 1.0), (0.5,),
                                   ("a", 1.0)])
def test_bad_observer_gains_are_rejected_naming_the_option(params, gains):
    with pytest.raises(InputError, match="--observer: two gains in"):
        conditions(params, observer=gains)


@pytest.mark.parametrize("sigmas", [(-1e-6, 0.0), (float("inf"), 0.0), (0.0,), ("a", 0.0)])
def test_bad_process_noise_is_rejected_naming_the_option(params, sigmas):
    with pytest.raises(InputError, match="--kalman: two process noise sigmas >= 0"):
        conditions(params, kalman=sigmas)


def test_the_observer_needs_the_rigid_impact_and_a_sweep_keeps_it(params):
    for est in ({"observer": (0.1, 1.0)}, {"kalman": (0.0, 0.0)}):
        with pytest.raises(InputError, match="rigid and mujoco-pinned only"):
            Conditions(PlantSpec("mujoco"), **est)
    with pytest.raises(InputError, match="--observer and --kalman are two observers"):
        conditions(params, observer=(0.1, 1.0), kalman=(0.0, 0.0))
    kept = ME.point_conditions(params, conditions(params, kalman=(1e-6, 1e-4)),
                               {"noise_rate": 1e-4})
    assert kept.kalman == (1e-6, 1e-4) and ME.walk_mode(kept, None) == SimMode.SAMPLED
    base = conditions(params, observer=(0.01, 1.0), compensate_delay=2)
    point = ME.point_conditions(params, base, {"noise_angle": 1e-5})
    assert point.observer == (0.01, 1.0) and point.compensate_delay == 2
    assert point.noise.angle == 1e-5 and ME.walk_mode(point, None) == SimMode.SAMPLED
    assert not conditions(params, observer=(0.01, 1.0)).nominal
