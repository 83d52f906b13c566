"""Robot model: Pinocchio's D and H against an independent Lagrangian, symmetry, impact."""
import numpy as np
import pytest

from biped_core.errors import InputError
from biped_core.model import MIRROR_Q, NQ, BipedModel, as_state, theta

import lagrangian

RNG = np.random.default_rng(20261212)


def random_states(n):
    q = RNG.uniform(-0.6, 0.6, size=(n, NQ))
    dq = RNG.uniform(-3.0, 3.0, size=(n, NQ))
    return q, dq


@pytest.fixture(scope="module")
def model(params):
    return BipedModel(params.robot)


@pytest.fixture(scope="module")
def mirrored(params):
    return BipedModel(params.robot, mirrored=True)


def rel(a, b):
    return np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300)


def test_mass_matrix_matches_point_mass_lagrangian(model, robot_dict):
    for q, _ in zip(*random_states(20)):
        D = model.mass_matrix(q)
        assert rel(D, lagrangian.mass_matrix(q, robot_dict)) < 1e-9
        assert np.allclose(D, D.T, rtol=0, atol=1e-14)
        assert np.linalg.eigvalsh(D).min() > 0


def test_coriolis_gravity_matches_point_mass_lagrangian(model, robot_dict):
    for q, dq in zip(*random_states(20)):
        assert rel(model.nonlinear_effects(q, dq),
                   lagrangian.nonlinear_effects(q, dq, robot_dict)) < 1e-9


def test_mirrored_stance_is_the_symmetry_of_eq6(model, mirrored, robot_dict):
    for q, dq in zip(*random_states(10)):
        D_m = mirrored.mass_matrix(q)
        assert rel(D_m, MIRROR_Q @ model.mass_matrix(MIRROR_Q @ q) @ MIRROR_Q) < 1e-12
        assert rel(D_m, lagrangian.mass_matrix(q, robot_dict, w_sign=-1.0)) < 1e-9
        Pi = MIRROR_Q
        assert rel(mirrored.nonlinear_effects(q, dq),
                   Pi @ model.nonlinear_effects(Pi @ q, Pi @ dq)) < 1e-12


def test_kinematics_follow_model_md(model, robot_dict):
    q, _ = random_states(1)
    q = q[0]
    jets = [lagrangian.jet_const(0.0)] + [lagrangian.jet_const(v) for v in q]
    fk = lagrangian.forward_kinematics(jets, robot_dict)
    pts = model.points(q)
    assert np.allclose(pts["foot_sw"], fk["foot_sw"][0], atol=1e-14)
    assert np.allclose(pts["hip_st"], fk["hip_st"][0], atol=1e-14)
    assert np.allclose(pts["torso"], fk["masses"][2][1][0], atol=1e-14)
    assert theta(q) == pytest.approx(-q[0] - 0.5 * q[2])


@pytest.mark.parametrize("gait,length", [("gait1", 0.160), ("gait2", 0.151)])
def test_published_states_lie_on_switching_surface(model, published, gait, length):
    """docs/model.md check 1."""
    foot = model.swing_foot(published[gait][:NQ])
    assert abs(foot[2]) < 5e-4
    assert foot[0] == pytest.approx(length, abs=0.002)
    assert foot[1] == pytest.approx(0.165, abs=0.005)


@pytest.mark.parametrize("gait", ["gait1", "gait2"])
def test_impact_map_against_independent_formulation(model, published, robot_dict, gait):
    x = published[gait]
    ours = model.impact(x)
    ref = lagrangian.impact(x, robot_dict)
    assert rel(ours.dqe_plus, ref["dqe_plus"]) < 1e-9
    assert rel(ours.impulse, ref["impulse"]) < 1e-9
    # Sanity (docs/model.md): energy never rises, the ground pushes, the old stance foot lifts off.
    assert ours.kinetic_energy_ratio < 1.0
    assert ours.impulse[2] > 0
    assert ours.liftoff_velocity > 0
    # The swing foot is at rest after the impact (translation and yaw).
    assert np.allclose(ref["E"] @ ours.dqe_plus, 0.0, atol=1e-10)


@pytest.mark.parametrize("gait", ["gait1", "gait2"])
def test_relabeling_puts_old_stance_foot_behind_on_the_ground(model, published, gait):
    x = published[gait]
    res = model.impact(x)
    foot_new_swing = model.swing_foot(res.x_plus[:NQ])
    # In the mirrored-back frame the old stance foot is one step behind, at the same side.
    assert foot_new_swing[0] == pytest.approx(-res.swing_foot[0], abs=1e-3)
    assert abs(foot_new_swing[1]) == pytest.approx(abs(res.swing_foot[1]), abs=1e-3)
    assert abs(foot_new_swing[2]) < 5e-4
    # Joint angles are relabeled: new [q3..q8] = Pi-mirrored old [q8..q3].
    assert np.allclose(res.x_plus[2:NQ], (MIRROR_Q @ np.concatenate([[0, 0], x[2:NQ][::-1]]))[2:])
    # The new swing foot moves up after the impact (lift-off).
    vel = model.swing_foot_velocity(res.x_plus[:NQ], res.x_plus[NQ:])
    assert vel[2] == pytest.approx(res.liftoff_velocity, rel=1e-9)


def test_bad_states_are_rejected_with_a_clear_error(model):
    with pytest.raises(InputError, match="expected 16 numbers, got 15"):
        model.impact(np.zeros(15))
    x = np.zeros(16)
    x[3] = np.nan
    with pytest.raises(InputError, match="NaN"):
        as_state(x)
