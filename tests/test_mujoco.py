"""The MuJoCo engines: the model generated from robot.yaml, the state mapping, the pinned
engine's conformance with the design model, and the contact engine's walk on its own gains."""
from __future__ import annotations

import json
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from biped_core import mjcf
from biped_core.control import event_output
from biped_core.model import NQ, NU, STANCE_LEFT, STANCE_RIGHT, BipedModel, actuation
from biped_core.modes import SimMode
from biped_core.mujoco_map import StateMap
from biped_core.plants import PlantSpec, make_plant
from biped_core.settings import StepSettings


@pytest.fixture(scope="module")
def free(params):
    m = mujoco.MjModel.from_xml_string(mjcf.free_xml(params))
    return m, mujoco.MjData(m), StateMap(m, BipedModel(params.robot),
                                         params.mujoco.foot_radius)


@pytest.mark.parametrize("stance", [STANCE_RIGHT, STANCE_LEFT])
def test_mujoco_state_maps_to_the_model_state_and_back_in_both_stances(free, library, stance):
    m, d, smap = free
    model = smap.model
    for name in ("gait1", "gait2"):
        for x in (library.gait(name).x_plus, library.gait(name).x_star):
            smap.set_state(d, x, stance, yaw=0.3, foot=(1.0, -0.2, 0.0))
            back, _ = smap.model_state(d, stance)
            assert np.abs(back - x).max() < 1e-12
            # The feet where the model puts them: the stance foot at its placement, the swing
            # foot at the model's swing-foot point, turned by the yaw and mirrored (eq. 6).
            c, s = np.cos(0.3), np.sin(0.3)
            mirror = np.array([1.0, -1.0, 1.0]) if stance == STANCE_LEFT else np.ones(3)
            rel = model.swing_foot(x[:NQ]) * mirror
            want = np.array([1.0, -0.2, 0.0]) + [c * rel[0] - s * rel[1],
                                                 s * rel[0] + c * rel[1], rel[2]]
            sides = ("right", "left") if stance == STANCE_RIGHT else ("left", "right")
            assert np.abs(d.site_xpos[smap.site[sides[0]]] - [1.0, -0.2, 0.0]).max() < 1e-12
            assert np.abs(d.site_xpos[smap.site[sides[1]]] - want).max() < 1e-12


def test_the_mjcf_holds_every_number_of_robot_yaml(params):
    """The models are generated from the parameter file: a changed parameter changes them."""
    from dataclasses import replace
    heavy = replace(params, robot=replace(params.robot, m3=7.25, L1=0.3))
    for build in (mjcf.free_xml, mjcf.pinned_xml):
        m = mujoco.MjModel.from_xml_string(build(heavy))
        assert abs(sum(m.body_mass) - heavy.robot.total_mass) < 1e-12
    assert "7.25" in mjcf.free_xml(heavy) and "0.3" in mjcf.pinned_xml(heavy)


def test_pinned_accelerations_equal_pinocchios_along_gait1s_step(params, library):
    """MuJoCo's dynamics on the model's tree equal Pinocchio's (with MuJoCo's point inertias)
    to 1e-8 at every tick of gait 1's step; those inertias move the nominal accelerations by
    less than 1e-6."""
    g = library.gait("gait1")
    st = StepSettings.from_params(params, g.step_duration, mode=SimMode.SAMPLED)
    rigid = make_plant(params, PlantSpec(), st, judge=False)
    pinned = make_plant(params, PlantSpec("mujoco-pinned"), st, judge=False)
    inertial = mjcf.pinocchio_model(params)
    out = event_output(g.x_plus, g.x_star, np.zeros(NU))
    from biped_core.control import Controller
    ctrl = Controller(BipedModel(params.robot), params.control)
    rigid.begin(g.x_plus)
    worst = moved = 0.0
    ticks = 0
    while True:
        x = rigid.x.copy()
        u = ctrl.torque(out, x)
        a_mj = pinned.accelerations(x, u)
        a_pin = inertial.forward_dynamics(x[:NQ], x[NQ:], u)
        worst = max(worst, np.abs(a_mj - a_pin).max())
        moved = max(moved, np.abs(a_pin - rigid.model.forward_dynamics(x[:NQ], x[NQ:], u)).max())
        ticks += 1
        if rigid.tick(u).event is not None:
            break
    assert ticks > 300
    assert worst < 1e-8, worst
    assert moved < 1e-6, moved
    assert np.abs(actuation(u)[:2]).max() == 0.0


def test_pinned_engine_walks_the_rigid_engines_steps(params, library):
    """Ten steps of the section-4 walk: every x^- of the pinned engine within 1e-5 of the
    rigid engine's (here within 1e-9)."""
    from biped_core.experiments import perturbation_experiment
    from biped_core.plants import Conditions
    runs = {e: perturbation_experiment(params, library, "gait1", 0.03, "adaptive", 10,
                                       mode=SimMode.SAMPLED, cond=Conditions(PlantSpec(e)))[1]
            for e in ("rigid", "mujoco-pinned")}
    diffs = [np.abs(a.x_minus - b.x_minus).max()
             for a, b in zip(runs["rigid"].steps, runs["mujoco-pinned"].steps)]
    assert len(diffs) == 10 and max(diffs) < 1e-9, diffs


def test_contact_engine_walks_the_papers_experiment_on_its_own_gains(tmp_path):
    """The acceptance walk: MuJoCo's soft contact, its own orbit and gains, 0.03 rad/s."""
    proc = subprocess.run(["biped", "simulate", "--engine", "mujoco", "--gait", "gait1",
                           "--perturb-velocity", "0.03", "--policy", "adaptive", "--steps",
                           "30", "--json"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    d = json.loads(proc.stdout)
    assert d["fell"] is None and d["physically_valid"], d["first_violation"]
    assert d["convergence"] == "step-to-step" and d["steps_to_converge"] is not None
    assert d["final_step_change"] < d["convergence_tol"] <= 1e-3
    assert d["gains_of"] == "mujoco" and d["plant"]["engine"] == "mujoco"
    assert max(d["stance_slip_per_step"]) < 5e-3 and max(d["stance_yaw_per_step"]) < 0.1


def test_the_library_carries_the_contact_engines_orbits_where_they_exist(library, params):
    """gait 1, gait 2 and L17 have an orbit on MuJoCo's contact, each stabilized by K1 and
    K2 on the engine's own linearization (the README's engine study: gait 2's K3 and K4
    are not)."""
    rate = params.control.control_rate
    for name in ("gait1", "gait2", "L17"):
        e = library.gait(name).engine_entry("mujoco", rate)
        assert e is not None and e["residual"] < 1e-9 and len(e["carry"]) == 4
        assert set(e["gains"]) == {"K1", "K2", "K3", "K4"}
        closed = e["closed_loop_eigenvalues"]
        assert all(abs(complex(*closed[k][0])) < 1 for k in ("K1", "K2")), name


def test_a_walk_from_a_gaits_reference_starts_on_the_engines_orbit(library, params):
    """A walk that starts at the reference of a gait the library holds a MuJoCo orbit of
    starts with that orbit's carry: gait 2 unperturbed stays on its orbit (without the carry
    its first step lands 0.19 away, and it falls within 8 steps)."""
    from biped_core.experiments import perturbation_experiment
    from biped_core.plants import conditions
    s, res = perturbation_experiment(params, library, "gait2", 0.0, "K1", 3, mode="sampled",
                                     cond=conditions(params, engine="mujoco"))
    assert s["fell"] is None and s["physically_valid"]
    assert max(s["step_change_per_step"]) < 1e-8, s["step_change_per_step"]


def test_a_step_from_a_reset_with_the_carry_repeats_the_walks_step(library, params):
    """MuJoCo's state at a touchdown is the model's x^- and the carry (the old stance foot's
    velocity and spin): a reset at both walks the very step the walk walked next."""
    from biped_core.engine_gains import engine_settings
    from biped_core.hybrid import Simulator
    g = library.gait("gait1")
    e = g.engines["mujoco"]
    settings = engine_settings(params, g)
    spec = PlantSpec("mujoco")

    def output(x):
        return event_output(x, g.x_star, np.zeros(NU))
    walk = Simulator.from_params(params, spec)
    plant = walk.plant(settings)
    x_plus = walk.start(e["fixed_point"], settings, np.asarray(e["carry"])).x_plus
    ends = []
    for _ in range(2):
        rec, _ = walk.walk_step(x_plus, output, settings)
        ends.append((rec.x_minus, plant.touchdown_carry.copy()))
        x_plus = plant.x
    assert np.linalg.norm(ends[0][0] - e["fixed_point"]) < 1e-9      # the orbit: a fixed point
    for carry, bound in ((ends[0][1], 1e-9), (None, None)):
        fresh = Simulator.from_params(params, spec)
        rec, _ = fresh.walk_step(fresh.start(ends[0][0], settings, carry).x_plus, output,
                                 settings)
        gap = np.linalg.norm(rec.x_minus - ends[1][0])
        if bound is not None:
            assert gap < bound, gap
        else:
            assert gap > 1e-4, gap          # without it: the stance foot starts at rest


def test_the_librarys_engine_orbits_were_computed_from_the_shipped_settings(library, params):
    """An orbit computed from another robot.yaml, other MuJoCo settings or another version of
    the step map is not this engine's: the shipped library carries none."""
    from biped_core.engine_gains import made_with
    for engine in ("mujoco", "mujoco-pinned"):
        assert library.stale_engine_entries(engine, made_with(params, engine)) == []
    changed = type(params.mujoco)(**{**params.mujoco.__dict__, "timestep": 1e-4})
    other = type(params)(**{**params.__dict__, "mujoco": changed})
    assert library.stale_engine_entries("mujoco", made_with(other, "mujoco")) != []


COMPENSATING = """
import numpy as np
from biped_core.control import Controller, nominal_output
from biped_core.delay_compensation import DelayPredictor
from biped_core.library import load_library
from biped_core.model import BipedModel
from biped_core.modes import SimMode
from biped_core.params import load_params
from biped_core.settings import StepSettings
params, g = load_params(None), load_library(None).gait("gait1")
model = BipedModel(params.robot)
pred = DelayPredictor(model, 2)
out = nominal_output(g.x_plus, g.x_star)
st = StepSettings.from_params(params, g.step_duration, mode=SimMode.SAMPLED)
for _ in range(3):
    pred.command(Controller(model, params.control), out, lambda x: out, g.x_plus, 1, 0, st)
"""


@pytest.mark.parametrize("compensating", [False, True], ids=["plain", "compensating"])
def test_controller_and_gait_manager_import_nothing_of_any_engine(compensating):
    """They do not know which engine runs, nor read the plant's parameters. A controller
    that compensates a delay integrates its own design model (``rigid`` and the
    zero-order-hold loop of ``plant``, imported only then), and still nothing of the
    plant's description (``plants``), of the closed loop (``hybrid``) or of MuJoCo."""
    allowed = ("biped_core.plant",) if compensating else ()
    code = ("import sys, controller_node.node, gait_manager_node.node\n" +
            (COMPENSATING if compensating else "") +
            "bad = sorted(m for m in sys.modules if m.split('.')[0] == 'mujoco' or m in "
            "('biped_core.plant', 'biped_core.plants', 'biped_core.hybrid') or "
            "m.startswith('biped_core.mujoco'))\n"
            f"print(','.join(m for m in bad if m not in {allowed!r}))\n"
            "print('rigid' if 'biped_core.rigid' in sys.modules else '')")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split("\n")[0] == ""
    assert proc.stdout.strip() == ("rigid" if compensating else ""), proc.stdout
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    for node in ("controller_node/controller_node/node.py",
                 "gait_manager_node/gait_manager_node/node.py"):
        text = (root / node).read_text()
        for word in ("plant_params", "PlantInfo", "PlantSpec", "mujoco_", "load_overlay"):
            assert word not in text, (node, word)


def test_a_robustness_map_on_mujoco_starts_around_the_engines_own_orbit(params, library):
    """The starts of a map lie around the orbit the walk aims at: on MuJoCo with its own
    gains, the engine's. (From the design model's x*, 0.3 away, no start of 0.05 rad/s
    converged: every walk fell in its first step.)"""
    from biped_core.plants import conditions
    from biped_core.robustness import robustness_maps
    cond = conditions(params, "mujoco", None, [], 0, False, (0.0, 0.0), 0, "own")
    m = robustness_maps(params, library, ["gait1"], ["adaptive"], sizes=(0.05,), samples=2,
                        steps=14, mode=SimMode.SAMPLED, cond=cond)[0]
    assert m["per_size"][0]["converged"] == 2, m["per_size"][0]
