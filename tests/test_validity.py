"""Physical validity, defined once (biped_core.constraints), and verdicts that count it."""
import itertools
import json
import subprocess

import numpy as np
import pytest

from biped_core import constraints as C
from biped_core.control import event_output
from biped_core.errors import InputError
from biped_core.experiments import perturbation_experiment, transition_experiment
from biped_core.model import NU
from biped_core.modes import SimMode
from biped_core.rigid import Plant


def test_margins_name_value_and_limit():
    assert C.Margin(C.NORMAL_FORCE, -25.8, 0.0).message(2) == "step 2: normal force -25.8 N <= 0"
    m = C.Margin(C.FRICTION, 1.2, 0.7)
    assert not m.met and m.message() == "friction ratio 1.2 > 0.7"
    assert C.Margin(C.TORQUE, 59.0, 60.0).met and not C.Margin(C.TORQUE, 60.5, 60.0).met
    assert C.Margin(C.NORMAL_FORCE, 7.0, 0.0).slack(5.0) == pytest.approx(2.0)
    assert C.Margin(C.FRICTION, 0.5, 0.7).slack() == pytest.approx(0.2)
    assert not C.Margin(C.THETA_DOT, float("nan"), 0.0).met


def test_friction_is_judged_where_the_foot_presses():
    grf = np.array([[1.0, 0.0, 10.0], [50.0, 0.0, 1e-13], [3.0, 4.0, -2.0]])
    fn, ratio = C.contact_values(grf)
    assert fn == -2.0
    assert ratio == pytest.approx(1.0 / 10.0) or ratio > 1e10      # pressing rows only
    assert C.contact_values(np.array([0.0, 0.0, -1.0]))[1] == np.inf


def test_swing_foot_below_the_ground_anywhere_inside_the_step_breaks_it():
    t = np.linspace(0.0, 1.0, 101)
    z = 0.05 * np.sin(np.pi * t)
    assert C.swing_height_value(t, z) == pytest.approx(z[6], rel=1e-9)    # middle 90 %
    z2 = z.copy()
    z2[2] = -1e-4                                  # a scuff right after lift-off
    assert C.swing_height_value(t, z2) == -1e-4


def test_a_large_push_is_not_a_valid_walk_and_never_converged(params, library):
    """The 0.1 rad/s K1 walk breaks the physics at once, so it is never called converged."""
    summ, _ = perturbation_experiment(params, library, "gait1", 0.1, "K1", 30)
    assert summ["physically_valid"] is False
    assert summ["first_violation"]["step"] <= 2
    assert summ["steps_to_converge"] is None
    step2 = " ".join(summ["violations_per_step"][1])
    assert "normal force" in step2 and "torque" in step2
    assert set(summ["first_violation"]) == {"step", "constraint", "value", "limit"}


def test_stop_on_violation_ends_the_walk_at_the_first_broken_step(params, library):
    summ, res = perturbation_experiment(params, library, "gait1", 0.1, "K1", 30,
                                        stop_on_violation=True)
    assert summ["steps_walked"] == summ["first_violation"]["step"] == len(res.steps)


def test_the_paper_experiment_is_valid_for_every_feedback_policy(params, library):
    for policy in ("K1", "K2", "K3", "K4", "adaptive"):
        summ, _ = perturbation_experiment(params, library, "gait1", 0.03, policy, 30)
        assert summ["physically_valid"], (policy, summ["first_violation"])
        assert summ["violations_per_step"] == [[]] * 30
        assert summ["steps_to_converge"] is not None


def test_the_naive_switch_slips_and_is_reported_so(params, library):
    summ, _ = transition_experiment(params, library, "gait2", "gait1", baseline="naive")
    assert summ["physically_valid"] is False
    assert summ["first_violation"]["constraint"] == C.FRICTION
    assert summ["steps_to_converge"] is None
    ok, _ = transition_experiment(params, library, "gait2", "gait1")
    assert ok["physically_valid"] and ok["steps_to_converge"] is not None


def test_offline_sampled_mode_is_the_plant(sim, params, library, settings):
    """The sampled step of the Simulator and ticks of a Plant driven by hand agree bit for
    bit: they are one loop."""
    g = library.gait("gait1")
    st = settings("gait1", mode=SimMode.SAMPLED)
    out = event_output(g.x_plus, g.x_star, np.zeros(NU))
    rec = sim.simulate_step(g.x_plus, out, st)
    plant = Plant.from_params(params, st)
    plant.begin(g.x_plus)
    res = None
    while res is None or res.record is None:
        res = plant.tick(sim.controller.torque(out, plant.x))
    assert res.event == "impact"
    assert np.array_equal(res.record.x_minus, rec.x_minus)
    assert np.array_equal(res.record.u, rec.u) and res.record.duration == rec.duration


def test_the_plant_reports_each_broken_constraint_once_per_step(params, library, settings):
    g = library.gait("gait1")
    plant = Plant.from_params(params, settings("gait1", mode=SimMode.SAMPLED))
    plant.begin(g.x_plus)
    over = np.full(NU, 70.0)                         # beyond u_max = 60 N m
    first = plant.tick(over)
    assert [m.constraint for m in first.violations][-1] == C.TORQUE
    assert "torque 70 N m > 60" in first.violations[-1].message()
    again = plant.tick(over)
    assert C.TORQUE not in [m.constraint for m in again.violations]
    with pytest.raises(InputError, match="NaN"):
        plant.tick(np.full(NU, np.nan))


def test_a_deferred_tick_settles_to_the_same_step_and_verdicts(sim, params, library,
                                                              settings):
    """The ROS simulator's ticks (``defer``: the state first, the record and the checks at
    ``settle``) give the step, its record and the violations an undeferred plant gives;
    a tick left unsettled is settled by the next one, which reports its violations."""
    g = library.gait("gait1")
    st = settings("gait1", mode=SimMode.SAMPLED)
    out = event_output(g.x_plus, g.x_star, np.zeros(NU))
    runs = {}
    for mode in ("now", "settle", "next tick"):
        plant = Plant.from_params(params, st)
        plant.begin(g.x_plus)
        broken = []                                     # (tick, message)
        for k in itertools.count():
            u = sim.controller.torque(out, plant.x)
            if k == 100:
                u[5] = -61.0                            # beyond u_max = 60 N m, this tick only
            res = plant.tick(u, defer=mode != "now")
            broken += [(k, m.message()) for m in res.violations]
            if res.record is not None:
                break
            assert (plant._unsettled is not None) == (mode != "now")
            if mode == "settle":
                broken += [(k, m.message()) for m in plant.settle()]
                assert plant._unsettled is None and plant.settle() == []
        runs[mode] = (res.event, res.record, broken)
    event, rec, broken = runs["now"]
    assert event == "impact" and broken == [(100, "torque 61 N m > 60")]
    assert runs["settle"][2] == broken and runs["next tick"][2] == [(101, broken[0][1])]
    for other_event, other_rec, _ in runs.values():
        assert other_event == event
        assert np.array_equal(other_rec.x_minus, rec.x_minus)
        assert np.array_equal(other_rec.u, rec.u)
        np.testing.assert_equal(other_rec.values, rec.values)


def test_the_plant_simulates_any_finite_state_or_says_why_not(params, settings):
    plant = Plant.from_params(params, settings("gait1", mode=SimMode.SAMPLED))
    with pytest.raises(InputError):
        plant.reset(np.full(16, 1e300))
    with pytest.raises(InputError, match="16 numbers"):
        plant.reset(np.ones(15))


def test_reproduce_into_a_readme_without_the_block_is_a_clear_error(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text("# no reproduction block here\n")
    proc = subprocess.run(["biped", "reproduce", "--out", str(tmp_path / "r"), "--readme",
                           str(readme)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "no <!-- reproduction:begin -->" in proc.stderr
    assert readme.read_text() == "# no reproduction block here\n"


def test_simulate_json_carries_the_verdict():
    proc = subprocess.run(["biped", "simulate", "--gait", "gait1", "--perturb-velocity", "0.1",
                           "--policy", "K1", "--steps", "3", "--json"], capture_output=True,
                          text=True, timeout=120)
    d = json.loads(proc.stdout)
    assert d["physically_valid"] is False and d["steps_to_converge"] is None
    assert len(d["violations_per_step"]) == 3 and d["first_violation"]["step"] <= 2
