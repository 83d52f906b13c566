"""Delay compensation (``biped_core.delay_compensation``): the controller's prediction of the
state each command acts on, exact on the design model, and what it does to a delayed walk."""
from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest
import yaml

from biped_core.control import event_output
from biped_core.delay_compensation import DelayPredictor
from biped_core.experiments import perturbation_experiment
from biped_core.hybrid import Simulator
from biped_core.mcaplog import read_log
from biped_core.model import NU
from biped_core.modes import SimMode
from biped_core.plants import Conditions, PlantSpec
from biped_core.settings import StepSettings
from biped_core.supervisor import GaitSupervisor
from biped_core.walking import walk

import rosutil


def _walk(params, library, delay: int, compensate: int, steps: int = 15) -> dict:
    cond = Conditions(PlantSpec(delay_ticks=delay), compensate_delay=compensate)
    return perturbation_experiment(params, library, "gait1", 0.03, "adaptive", steps,
                                   mode=SimMode.SAMPLED, cond=cond)[0]


@pytest.mark.parametrize("delay", [2, 8])
def test_a_compensated_delay_walks_valid_where_the_plain_controller_breaks_a_limit(
        params, library, delay):
    """Gait 1 from a 0.03 rad/s start: with the delay alone its swing foot dips below the
    ground in step 2 (-0.34 mm at 2 ticks, -9.1 mm at 8); compensated, every step is valid
    and the walk settles (7 and 9 steps)."""
    plain = _walk(params, library, delay, 0)
    assert not plain["physically_valid"]
    assert plain["first_violation"]["constraint"] == "swing-foot height"
    assert plain["first_violation"]["step"] == 2
    fixed = _walk(params, library, delay, delay)
    assert fixed["physically_valid"] and fixed["fell"] is None, fixed["first_violation"]
    assert fixed["steps_to_converge"] is not None and fixed["steps_to_converge"] <= 10
    assert fixed["plant"]["compensate_delay"] == delay


def test_the_prediction_is_the_state_the_command_acts_on_on_the_design_model(params, library):
    """Each command is the law at the state the plant is in d ticks later: within a step,
    and across the impact, where the last d commands of a step act on the next step's first
    d ticks (until 2026-12-24 all of them on x+ itself). The predictor and the plant are one
    integrator, so the two agree to rounding."""
    d = 3
    g = library.gait("gait1")
    settings = StepSettings.from_params(params, g.step_duration, mode=SimMode.SAMPLED)
    sim = Simulator.from_params(params, PlantSpec(delay_ticks=d))
    sim.predictor = DelayPredictor(sim.controller.model, d)
    targets = []
    law = sim.controller.torque
    sim.controller.torque = lambda out, x: (targets.append(np.array(x)), law(out, x))[1]
    x_plus = sim.start(g.x_star, settings).x_plus
    recs = []
    for _ in range(2):
        rec, _ = sim.walk_step(x_plus, lambda x: event_output(x, g.x_star, np.zeros(NU)),
                               settings)
        assert rec.impacted
        recs.append(rec)
        x_plus = rec.impact.x_plus
    n = len(recs[0].x) - 1                       # the ticks of step 1 (the last: x-)
    assert len(targets) == n + len(recs[1].x) - 1
    within = range(1, n - d)                     # the first tick fills the line
    errors = [np.abs(targets[k] - recs[0].x[k + d]).max() for k in within]
    assert max(errors) < 1e-12, max(errors)
    # The last d commands of step 1 act on step 2's ticks 0 .. d-1 (x+ the first).
    assert np.abs(recs[1].x[0] - recs[0].impact.x_plus).max() < 1e-12
    across = [np.abs(targets[n - d + j] - recs[1].x[j]).max() for j in range(d)]
    assert max(across) < 1e-9, across
    # and step 2's own commands again within it
    errors = [np.abs(targets[n + k] - recs[1].x[k + d]).max()
              for k in range(len(recs[1].x) - 1 - d)]
    assert max(errors) < 1e-12, max(errors)


@pytest.mark.parametrize("args, line", [
    (["--delay-ticks", "2", "--compensate-delay", "-1"],
     "--compensate-delay: ticks in [0, 1000], got -1"),
    (["--compensate-delay", "2", "--mode", "continuous"], "use the sampled mode")])
def test_a_bad_compensation_is_refused_in_one_line(args, line):
    """A negative count, and a compensation asked of the continuous mode (which would
    ignore it): status 2 and one line."""
    proc = subprocess.run(["biped", "simulate", "--gait", "gait1", *args],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith("biped: error: ") and line in proc.stderr, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and proc.stdout == ""


@pytest.mark.ros
def test_the_ros_controller_compensates_as_the_offline_loop_does(tmp_path, params, library,
                                                                 settings):
    """``biped-ros launch --delay-ticks 2 --compensate-delay 2``: the controller node's
    predictor walks gait 1 valid (without it the launch ends with 1, test_exit_status), and
    the lockstep loop walks the offline sampled loop's steps."""
    scenario = tmp_path / "s.yaml"
    scenario.write_text(yaml.safe_dump({"gait": "gait1", "steps": 8}))
    proc = rosutil.launch(tmp_path / "run", scenario,
                          extra=("--delay-ticks", "2", "--compensate-delay", "2", "--report"))
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "every step physically valid" in proc.stdout, proc.stdout[-1500:]
    ros = [m.msg for m in read_log(tmp_path / "run" / "run.mcap").topic("/biped/impact")][1:]
    sim = Simulator.from_params(params, PlantSpec(delay_ticks=2))
    sim.predictor = DelayPredictor(sim.controller.model, 2)
    sup = GaitSupervisor.from_params(params, library, "gait1", "adaptive",
                                     library.references("sampled", params.control.control_rate))
    core = walk(sim, sup, sup.reference("gait1"), 8, settings("gait1", mode="sampled"))
    assert len(ros) == len(core.steps) == 8
    for e, rec in zip(ros, core.steps):
        assert np.max(np.abs(np.asarray(e.pre_impact_state) - rec.x_minus)) < 1e-6


def test_a_bad_compensation_is_refused_by_the_launch_and_by_the_node(tmp_path):
    """Before anything starts (no run folder), and by the controller node run alone: status
    2 and one line."""
    from ament_index_python.packages import get_package_prefix
    env = rosutil.env_for(rosutil.fresh_domain())
    out = tmp_path / "run"
    launch = subprocess.run(["biped-ros", "launch", "--compensate-delay", "-1", "--out",
                             str(out)], capture_output=True, text=True, timeout=120, env=env)
    assert launch.returncode == 2 and not out.exists(), launch.stderr
    assert launch.stderr.strip() == \
        "biped-ros: error: --compensate-delay: ticks in [0, 1000], got -1"
    node = f"{get_package_prefix('controller_node')}/lib/controller_node/controller_node"
    proc = subprocess.run([node, "--ros-args", "-p", "compensate_delay:=-1"],
                          capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip() == \
        "controller_node: compensate_delay: ticks in [0, 1000], got -1"


@pytest.mark.ros
def test_the_report_of_a_delayed_demo_judges_it_by_its_own_orbit(tmp_path):
    """The demo (gait 2, the transition to gait 1 after step 5) under a delay of 2 ticks,
    compensated: the plant walks an orbit of its own (1.1e-5 from gait 1's reference), so
    its report judges convergence by the step-to-step change, as the gait manager does, and
    says when it settled (it said nothing, the reference being out of reach)."""
    proc = rosutil.launch(tmp_path / "run", extra=("--delay-ticks", "2",
                                                   "--compensate-delay", "2", "--report"))
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    summary = json.loads((tmp_path / "run" / "report" / "summary.json").read_text())
    assert summary["convergence"] == "step-to-step" and summary["convergence_tol"] == 2e-6
    assert summary["converged_at_step"] is not None and summary["converged_at_step"] <= 20
    assert f"converged at step {summary['converged_at_step']} (settled: step-to-step " \
           f"change below 2e-06)" in proc.stdout, proc.stdout[-1500:]
