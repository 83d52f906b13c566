"""A plant that is not the model: its own parameters, measurement noise, a torque delay,
saturation, and the maps over them."""
from __future__ import annotations

import json
import subprocess
from dataclasses import replace

import numpy as np
import pytest
import yaml

from biped_core import model_error as ME
from biped_core.control import event_output
from biped_core.errors import ConfigError, InputError
from biped_core.experiments import perturbation_experiment
from biped_core.hybrid import Simulator
from biped_core.model import NU
from biped_core.modes import SimMode
from biped_core.params import parse_model_error, parse_overlay
from biped_core.plants import Conditions, PlantSpec, conditions
from biped_core.sensing import NoiseSpec


def biped(*args, timeout=600):
    return subprocess.run(["biped", *args], capture_output=True, text=True, timeout=timeout)


def test_a_zero_model_error_is_the_design_model_bit_for_bit():
    base = ["simulate", "--gait", "gait1", "--policy", "adaptive", "--perturb-velocity", "0.03",
            "--steps", "40", "--json"]
    plain, zero = biped(*base), biped(*base, "--model-error", "m3=0")
    assert plain.returncode == zero.returncode == 0, zero.stderr
    assert plain.stdout == zero.stdout


def test_a_heavier_torso_reports_the_orbit_the_walk_settles_on():
    proc = biped("simulate", "--gait", "gait1", "--policy", "adaptive", "--model-error",
                 "m3=+0.10", "--perturb-velocity", "0.03", "--steps", "40", "--json")
    assert proc.returncode == 0, proc.stderr
    d = json.loads(proc.stdout)
    assert d["convergence"] == "step-to-step"
    for key in ("final_step_change", "orbit_distance", "physically_valid", "steps_to_converge"):
        assert key in d
    assert d["plant"]["parameters"]["m3"] == {"plant": pytest.approx(6.05), "design": 5.5}
    assert d["plant"]["differs"] == ["m3"]
    # A verdict counts physics: no walk that fell or broke a constraint converged.
    if d["fell"] or not d["physically_valid"]:
        assert d["steps_to_converge"] is None


def test_the_compiled_closed_loop_on_a_wrong_plant_equals_scipys(params, library):
    from scipy.integrate import solve_ivp

    from biped_core.settings import StepSettings
    spec = PlantSpec.from_options(params, model_error={"m3": 0.1, "L1": -0.05})
    sim = Simulator.from_params(params, spec)
    assert sim.mismatched
    g = library.gait("gait1")
    out = event_output(g.x_plus, g.x_star, np.zeros(NU))
    rec = sim.simulate_step(g.x_plus, out, StepSettings.from_params(
        params, g.step_duration, rtol=1e-10, atol=1e-10))
    ref = solve_ivp(sim.closed_loop_rhs(out), (0, rec.duration), g.x_plus, method="DOP853",
                    rtol=1e-12, atol=1e-12)
    assert np.abs(ref.y[:, -1] - rec.x_minus).max() < 1e-8


def test_plant_overlays_and_model_errors_are_checked(params, tmp_path):
    assert parse_overlay({"robot": {"m3": 6.05}, "limits": {"mu": 0.5}}, "p") == \
        {"m3": 6.05, "mu": 0.5}
    for doc, word in (({"robot": {"Kp": 1.0}}, "only"), ({"control": {}}, "only"),
                      ({"robot": {"m3": -1}}, "positive"), ([], "mapping")):
        with pytest.raises(ConfigError, match=word):
            parse_overlay(doc, "p")
    assert parse_model_error(["m3=+0.10", "L1=-0.05"]) == {"m3": 0.1, "L1": -0.05}
    for bad in (["m3"], ["Kp=0.1"], ["m3=x"], ["m3=-1"], ["m3=0.1", "m3=0.2"]):
        with pytest.raises(InputError):
            parse_model_error(bad)
    spec = PlantSpec.from_options(params, model_error={"m3": 0.0, "mu": 0.0})
    assert spec.is_design_model and spec.values == ()
    heavy = tmp_path / "heavy.yaml"
    heavy.write_text(yaml.safe_dump({"robot": {"m3": 6.05}}))
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"robot": {"Kd": 3}}))
    proc = biped("simulate", "--gait", "gait1", "--steps", "2", "--plant-params", str(bad))
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert "may set only" in proc.stderr
    ok = biped("simulate", "--gait", "gait1", "--steps", "2", "--plant-params", str(heavy),
               "--json")
    assert ok.returncode == 0 and json.loads(ok.stdout)["plant"]["differs"] == ["m3"]


def test_noise_is_seeded_and_acts_on_the_sensor_path_only(params, library):
    def run(seed, angle=1e-4):
        cond = Conditions(PlantSpec(), NoiseSpec(angle, 1e-3, seed))
        return perturbation_experiment(params, library, "gait1", 0.03, "K1", 6,
                                       mode=SimMode.SAMPLED, cond=cond)[0]
    a, b, c = run(1), run(1), run(2)
    assert a["error_per_step"] == b["error_per_step"] != c["error_per_step"]
    assert a["convergence"] == "step-to-step"
    assert a["convergence_tol"] == params.feedback.settle_tol
    quiet = run(1, angle=0.0)
    assert quiet["error_per_step"] != a["error_per_step"]
    with pytest.raises(InputError):
        NoiseSpec(-1.0, 0.0)
    with pytest.raises(InputError, match="sampled mode"):
        perturbation_experiment(params, library, "gait1", 0.03, "K1", 2,
                                cond=Conditions(PlantSpec(), NoiseSpec(1e-4, 0.0)),
                                mode=SimMode.CONTINUOUS)


def test_a_torque_delay_and_saturation_act_in_the_plant_and_are_counted(params, library):
    base = perturbation_experiment(params, library, "gait1", 0.03, "K1", 4,
                                   mode=SimMode.SAMPLED)[0]
    late = perturbation_experiment(params, library, "gait1", 0.03, "K1", 4,
                                   mode=SimMode.SAMPLED,
                                   cond=Conditions(PlantSpec(delay_ticks=2)))[0]
    assert late["error_per_step"] != base["error_per_step"]
    assert late["convergence"] == "step-to-step"
    weak = replace(params, limits=replace(params.limits, torque=5.0))
    d = perturbation_experiment(weak, library, "gait1", 0.03, "K1", 2, mode=SimMode.SAMPLED,
                                cond=Conditions(PlantSpec(saturate=True)))[0]
    assert sum(d["saturated_ticks_per_step"]) > 0
    assert max(d["peak_torque_per_step"]) <= 5.0 + 1e-12
    with pytest.raises(InputError):
        PlantSpec(delay_ticks=-1)


def test_the_free_running_drives_act_as_the_free_running_ros_loop():
    """A step's first command at once; then the previous tick's (a one-tick computation
    delay); at a miss the one before; re-armed at each impact; seeded misses, counted."""
    from biped_core.actuators import Actuators
    u = [np.full(NU, float(k)) for k in range(2000)]
    on_time = Actuators(free_running=0.0)
    assert [on_time.apply(c)[0] for c in u[:4]] == [0.0, 0.0, 1.0, 2.0]
    on_time.switch_stance(0, 1)                      # the clock waits for the new step's first
    assert [on_time.apply(c)[0] for c in u[10:13]] == [10.0, 10.0, 11.0]
    late = Actuators(free_running=0.2, seed=3)
    got = [late.apply(c)[0] for c in u]
    assert got[:2] == [0.0, 0.0]
    lag = [k - g for k, g in enumerate(got)][2:]
    assert set(lag) == {1, 2} and lag.count(2) == late.missed
    assert abs(late.missed / len(lag) - 0.2) < 0.03
    late.restart()
    assert [late.apply(c)[0] for c in u] == got        # the same seed, the same misses
    with pytest.raises(InputError, match="delay of their own"):
        PlantSpec(delay_ticks=1, free_running=0.1)
    with pytest.raises(InputError, match=r"\[0, 1\)"):
        PlantSpec(free_running=1.0)


def test_a_walk_on_the_free_running_drives_settles_on_an_orbit_of_its_own(params, library):
    """Without misses a walk converges to the orbit of its one-tick delay (not the one of
    --delay-ticks 1, whose first tick of a step holds the last step's torque); with misses
    it is judged settled by the settle tolerance, as the free-running ROS loop is."""
    walk = {}
    for name, spec in (("on_time", PlantSpec(free_running=0.0)),
                       ("delay", PlantSpec(delay_ticks=1)),
                       ("misses", PlantSpec(free_running=0.05))):
        walk[name] = perturbation_experiment(params, library, "gait1", 0.03, "adaptive", 12,
                                             mode=SimMode.SAMPLED, cond=Conditions(spec))[0]
    assert walk["on_time"]["convergence"] == "step-to-step"
    assert walk["on_time"]["error_per_step"] != walk["delay"]["error_per_step"]
    assert walk["on_time"]["steps_to_converge"] is not None
    assert walk["on_time"]["physically_valid"] and walk["misses"]["physically_valid"]
    assert walk["on_time"]["convergence_tol"] == params.feedback.convergence_tol
    assert walk["misses"]["convergence_tol"] == params.feedback.settle_tol
    assert walk["misses"]["error_per_step"] != walk["on_time"]["error_per_step"]
    assert Conditions(PlantSpec(free_running=0.05)).stochastic
    assert not Conditions(PlantSpec(free_running=0.0)).stochastic


def test_a_sweep_over_model_error_maps_every_policy(params, library, tmp_path):
    axes = ME.parse_axes(["m3=-0.02:0.02:3"])
    data = ME.sweep(params, library, "gait1", ["K1", "adaptive"], axes, samples=2, steps=30)
    assert data["names"] == ["m3"] and len(data["points"]) == 3
    for cells in data["by_policy"].values():
        assert [c["samples"] for c in cells] == [2, 2, 2]
        centre = cells[1]
        assert centre["point"] == {"m3": 0.0} and centre["fraction_converged"] == 1.0
        for c in cells:
            assert c["converged"] + c["falls"] + c["constraint_violations"] + \
                c["unconverged"] == c["samples"]
    ME.plot_sweep(data, tmp_path / "map.png")
    assert (tmp_path / "map.png").stat().st_size > 0
    grid = ME.parse_axes(["m3=0,0.01", "delay=0,1"])
    assert [a[0] for a in grid] == ["m3", "delay"]
    cond = ME.point_conditions(params, Conditions(), {"leg_mass": 0.1, "delay": 2})
    assert dict(cond.plant.values) == {"m1": pytest.approx(0.9625), "m2": pytest.approx(0.9625)}
    assert cond.plant.delay_ticks == 2 and ME.walk_mode(cond, None) == SimMode.SAMPLED
    for bad in (["nosuch=0:1:2"], ["m3=0:1"], ["m3"], ["m3", "0:1:2"], ["delay=0.5,1"],
                ["m3=0,1", "m3=0,2"]):
        with pytest.raises(InputError):
            ME.parse_axes(bad)


def test_a_walk_judged_by_its_change_ends_with_a_settled_run_of_settle_steps(params,
                                                                              library):
    """Under noise a walk has settled where its step-to-step change stays below the settle
    tolerance to its end over feedback.settle_steps steps at least: a dip in the last steps
    is no convergence, a pause on the way neither. A deterministic walk's change, once
    below its tolerance, stays there: one step suffices."""
    from biped_core.modes import Convergence
    from biped_core.supervisor import GaitSupervisor
    from biped_core.walking import converged_at
    n = params.feedback.settle_steps
    assert n == 5
    for noisy, run in ((True, n), (False, 1)):
        sup = GaitSupervisor.from_params(params, library, "gait1", "K1", noisy=noisy)
        assert sup.settle_steps == run
    tol = 1e-3
    late_dip = [5e-3] * 10 + [5e-4] * (n - 1)
    assert converged_at(late_dip, tol, Convergence.STEP, min_run=n) is None
    assert converged_at(late_dip, tol, Convergence.STEP) == 11        # the old verdict
    settled = [5e-3] * 10 + [5e-4] * n
    assert converged_at(settled, tol, Convergence.STEP, min_run=n) == 11
    paused = [5e-3] * 3 + [5e-4] * n + [5e-3] + [5e-4] * 2
    assert converged_at(paused, tol, Convergence.STEP, min_run=n) is None
    # judged by the distance to the reference (eq. 18), the first step within it
    assert converged_at(late_dip, tol, Convergence.REFERENCE, min_run=n) == 11


def test_under_noise_one_quiet_step_is_no_convergence_of_the_gait_manager(params, library):
    """The gait manager's own verdict (GaitStatus.converged, and the end of a transition's
    CONVERGING phase) follows the rule of the walk's verdict: under noise, the step-to-step
    change below the settle tolerance over the last feedback.settle_steps steps. A hop waits
    for one step within the hop tolerance (a quiet step), as documented. On the design
    model one step within the tolerance suffices for both, as before."""
    from biped_core.modes import Phase, StepMode
    from biped_core.supervisor import GaitSupervisor
    n, tol = params.feedback.settle_steps, params.feedback.settle_tol
    sup = GaitSupervisor.from_params(params, library, "gait2", "K1", noisy=True)
    x = sup.reference("gait2").copy()
    d = np.zeros_like(x)
    d[-1] = 1.0

    def walk(changes):                 # x^- of successive steps with these changes
        nonlocal x
        out = []
        for c in changes:
            x = x + c * d
            out.append((sup.plan_step(x), sup.converged))
        return out

    walk([0.0])                                           # the first step: no change yet
    steps = walk([5 * tol, tol / 2, 5 * tol] + [tol / 2] * (n - 1))
    assert not any(conv for _, conv in steps)             # quiet steps, but no settled run
    assert sup.request_transition("gait1").accepted
    (plan, conv), = walk([tol / 2])                       # the n-th quiet step in a row
    assert plan.mode == StepMode.TRANSITION and conv and sup.phase == Phase.CONVERGING
    (plan, conv), = walk([5 * tol])                       # the transition's jump
    steps = walk([tol / 2] * (n - 1))
    assert not any(conv for _, conv in steps) and sup.phase == Phase.CONVERGING
    (plan, conv), = walk([tol / 2])
    assert conv and sup.phase == Phase.WALKING
    # deterministic: the first step within the tolerance converges and starts the hop
    sup = GaitSupervisor.from_params(params, library, "gait2", "K1")
    ref = sup.reference("gait2")
    assert sup.request_transition("gait1").accepted
    plan = sup.plan_step(ref + 0.5 * sup.convergence_tol * d)
    assert sup.converged and plan.mode == StepMode.TRANSITION


@pytest.mark.parametrize("value, word", [(0, "expected an integer >= 1, got 0"),
                                         (2.5, "got 2.5"), (None, "missing field")])
def test_a_bad_settle_steps_is_a_config_error_naming_it(value, word):
    from biped_core.params import parse_params
    from biped_core.paths import DEFAULT_PARAMS_FILE
    doc = yaml.safe_load(DEFAULT_PARAMS_FILE.read_text())
    if value is None:
        del doc["feedback"]["settle_steps"]
    else:
        doc["feedback"]["settle_steps"] = value
    with pytest.raises(ConfigError, match="feedback") as err:
        parse_params(doc, "robot.yaml")
    assert word in str(err.value) and "settle_steps" in str(err.value)


def test_a_noisy_start_is_judged_by_its_whole_walk_not_by_one_quiet_step(params, library):
    """Under noise the step-to-step change wanders about the settle tolerance: the first
    seeded start at sigma 1e-5 rad dips below 1e-3 at step 4 and rises above it again.
    A sweep's start walks all its steps and is judged by the change to its end."""
    from biped_core.experiments import walk_setup
    from biped_core.model import NX
    from biped_core.robustness import WALK_TOL, directions, start_task
    from biped_core.walking import converged_at, walk
    cond = ME.point_conditions(params, Conditions(), {"noise_angle": 1e-5})
    mode = ME.walk_mode(cond, None)
    x0 = library.references(mode, params.control.control_rate)["gait1"].copy()
    size, d = directions(1, ME.SWEEP_SIZES, ME.SWEEP_SAMPLES, 6)[0]
    x0[NX - 6:] += size * d
    sim, settings, sup = walk_setup(params, library, "gait1", "K1", mode, WALK_TOL, None, cond)
    changes = walk(sim, sup, x0, ME.SWEEP_STEPS, settings).changes()
    tol = params.feedback.settle_tol
    quiet = next(k for k, c in enumerate(changes) if c < tol)
    assert quiet < ME.SWEEP_STEPS - 1 and max(changes[quiet + 1:]) > tol   # a dip, not a stay
    r = start_task((params, library, "gait1", "K1", ME.SWEEP_STEPS, x0, mode, cond))
    assert r["steps"] == converged_at(changes, tol, sup.convergence, min_run=sup.settle_steps)
    assert r["converged"] == (r["steps"] is not None)
    assert r["final_step_change"] == pytest.approx(changes[-1])


def test_the_sweep_command_writes_json_and_a_heat_map(tmp_path):
    proc = biped("robustness", "--gait", "gait1", "--policy", "K1", "adaptive",
                 "--model-error-sweep", "m3", "-0.02:0.02:3", "--samples", "2",
                 "--out", str(tmp_path), "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "model_error.json").is_file() and (tmp_path / "model_error.png").is_file()
    assert proc.stdout.strip().splitlines()[-1].startswith("2 policies over 3 points")


def test_conditions_name_every_option(params, tmp_path):
    cond = conditions(params, "rigid", None, ["m3=+0.1"], 3, True, (1e-4, 1e-3), 7, "rigid")
    assert cond.plant.delay_ticks == 3 and cond.plant.saturate
    assert cond.noise == NoiseSpec(1e-4, 1e-3, 7) and cond.gains == "rigid"
    assert not cond.nominal and not cond.known_orbit
    assert Conditions().nominal and Conditions().known_orbit
