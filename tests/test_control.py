"""The input-output linearizing controller of eq. (11)."""
import numpy as np

from biped_core.control import Controller, event_output
from biped_core.model import NQ, PHASE_ROW, B, BipedModel


def test_closed_loop_output_dynamics_are_the_pd_of_eq11(params, library):
    model = BipedModel(params.robot)
    ctrl = Controller(model, params.control)
    g = library.gait("gait1")
    out = event_output(g.x_plus, g.x_star, np.array([0.02, -0.01, 0.0, 0.03, 0.01, -0.02]))
    rng = np.random.default_rng(1)
    kp = params.control.Kp / params.control.epsilon ** 2
    kd = params.control.Kd / params.control.epsilon
    for _ in range(10):
        x = g.x_plus + rng.normal(scale=0.02, size=16)
        u, ddq = ctrl.closed_loop(out, x)
        # ddq is the plant's response to u (eq. 1).
        assert np.allclose(ddq, model.forward_dynamics(x[:NQ], x[NQ:], u), atol=1e-9)
        # And the output obeys y'' = -Kp/eps^2 y - Kd/eps y'.
        th, dth = PHASE_ROW @ x[:NQ], PHASE_ROW @ x[NQ:]
        h, dh, ddh = out.evaluate(th)
        y, dy = x[2:NQ] - h, x[NQ + 2:] - dh * dth
        ddy = ddq[2:] - dh * (PHASE_ROW @ ddq) - ddh * dth ** 2
        assert np.allclose(ddy, -kp * y - kd * dy, atol=1e-8)
        # Same torque as eq. (11) written with explicit Lie derivatives and D^-1.
        D, H = model.mass_matrix(x[:NQ]), model.nonlinear_effects(x[:NQ], x[NQ:])
        Jy = np.hstack([np.zeros((6, 2)), np.eye(6)]) - np.outer(dh, PHASE_ROW)
        LgLf = Jy @ np.linalg.solve(D, B)
        Lf2 = -Jy @ np.linalg.solve(D, H) - ddh * dth ** 2
        u11 = -np.linalg.solve(LgLf, Lf2) - np.linalg.solve(LgLf, kp * y + kd * dy)
        assert np.allclose(u, u11, rtol=1e-9, atol=1e-9)


def test_the_commanded_torque_is_the_closed_loops_u_and_says_when_it_is_undefined(params,
                                                                                   library):
    """``Controller.torque`` (one compiled call, what the controller commands at a tick)
    gives the u of ``closed_loop`` to rounding, a new array each call, and LinAlgError where
    the decoupling matrix is singular (1 + h_3'/2 = 0)."""
    from types import SimpleNamespace

    import pytest
    ctrl = Controller(BipedModel(params.robot), params.control)
    g = library.gait("gait1")
    out = event_output(g.x_plus, g.x_star, np.array([0.02, -0.01, 0.0, 0.03, 0.01, -0.02]))
    rng = np.random.default_rng(2)
    first = None
    for _ in range(20):
        x = g.x_plus + rng.normal(scale=0.02, size=16)
        u = ctrl.torque(out, x)
        assert u.shape == (6,)
        assert np.allclose(u, ctrl.closed_loop(out, x)[0], rtol=1e-12, atol=1e-12)
        first = u if first is None else first
    assert not np.shares_memory(first, u) and not np.array_equal(first, u)
    coef = np.zeros_like(out.coefficients)
    coef[1, 0] = -2.0                   # h_3' = -2 everywhere
    shape = out.shape.copy()
    shape[1] = 1.0
    with pytest.raises(np.linalg.LinAlgError, match="singular"):
        ctrl.torque(SimpleNamespace(coefficients=coef, shape=shape), g.x_plus)
