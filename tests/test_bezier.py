"""Virtual-constraint profiles: eq. (9) Bezier, the h_s of eq. (13), the h_m of eq. (24)."""
from math import comb

import numpy as np
import pytest

from biped_core.bezier import bezier_between, shaping_bump, transition_bump
from biped_core.control import event_output, transition_output
from biped_core.model import NQ, theta, theta_dot

TOL = 1e-12


def bernstein(alpha, s):
    return sum(alpha[k] * comb(3, k) * s ** k * (1 - s) ** (3 - k) for k in range(4))


def test_power_basis_equals_bernstein_form(library):
    g = library.gait("gait1")
    bz = bezier_between(g.x_plus, g.x_star)
    for th in np.linspace(bz.theta_ini - 0.02, bz.theta_f + 0.02, 17):
        s = (th - bz.theta_ini) / (bz.theta_f - bz.theta_ini)
        h, dh, ddh = bz.evaluate(th)
        assert np.allclose(h, bernstein(bz.alpha, s), atol=1e-14)
        eps = 1e-6
        num = (bz.evaluate(th + eps)[0] - bz.evaluate(th - eps)[0]) / (2 * eps)
        assert np.allclose(dh, num, atol=1e-7)
        num2 = (bz.evaluate(th + eps)[1] - bz.evaluate(th - eps)[1]) / (2 * eps)
        assert np.allclose(ddh, num2, atol=1e-6)


def test_bezier_matches_both_states(library):
    """Coefficients from x+ and x- (docs/model.md check 2): positions and slopes at both ends."""
    g = library.gait("gait2")
    bz = bezier_between(g.x_plus, g.x_star)
    for x in (g.x_plus, g.x_star):
        h, dh, _ = bz.evaluate(theta(x[:NQ]))
        assert np.allclose(h, x[2:NQ], atol=TOL)
        assert np.allclose(dh, x[NQ + 2:] / theta_dot(x[NQ:]), atol=1e-11)


def _bump_conditions(bump, th_start, th_end, th_peak, amp):
    def h(t):
        p, dp, ddp = bump.evaluate(t)
        return p * amp, dp * amp, ddp * amp
    h0, dh0, _ = h(th_start)
    assert np.max(np.abs(h0)) < TOL and np.max(np.abs(dh0)) < TOL
    assert np.allclose(h(th_peak)[0], amp, rtol=0, atol=TOL)
    he, dhe, ddhe = h(th_end)
    assert max(np.max(np.abs(he)), np.max(np.abs(dhe)), np.max(np.abs(ddhe))) < TOL
    return h


def test_shaping_term_meets_eq13(library):
    g = library.gait("gait1")
    th_i, th_f = theta(g.x_plus[:NQ]), theta(g.x_star[:NQ])
    beta = np.array([0.03, -0.02, 0.01, 0.05, -0.04, 0.02])
    junction = 0.1 * th_i + 0.9 * th_f
    bump = shaping_bump(th_i, th_f)
    assert bump.theta_end == pytest.approx(junction, abs=0)
    h = _bump_conditions(bump, th_i, junction, 0.5 * (th_i + th_f), beta)
    # Identically zero on [0.1 th_i + 0.9 th_f, th_f] ...
    for t in np.linspace(junction, th_f, 11):
        assert all(np.max(np.abs(v)) == 0.0 for v in h(t))
    # ... and position, velocity, acceleration continuous at the junction.
    # The polynomial piece tends to zero from the left (its value, slope and curvature
    # vanish at the junction), linearly in the distance for the curvature.
    near = [max(np.max(np.abs(v)) for v in h(junction - d)) for d in (1e-9, 1e-10, 1e-13)]
    assert near[2] < 1e-9 and 8 < near[0] / near[1] < 12
    # Through the controller's output: y = q_a - h_e - h_s.
    out = event_output(g.x_plus, g.x_star, beta)
    ref = bezier_between(g.x_plus, g.x_star)
    t = 0.5 * (th_i + th_f)
    assert np.allclose(out.evaluate(t)[0] - ref.evaluate(t)[0], beta, atol=TOL)


def test_transition_term_meets_eq24(library):
    g1, g2 = library.gait("gait1"), library.gait("gait2")
    th_i2, th_f1 = theta(g2.x_plus[:NQ]), theta(g1.x_star[:NQ])
    xi = np.array([-0.0377, -0.0510, -0.0487, 0.0191, 0.0926, -0.0054])
    _bump_conditions(transition_bump(th_i2, th_f1), th_i2, th_f1, 0.5 * (th_i2 + th_f1), xi)
    out = transition_output(g2.x_plus, g1.x_star, xi)
    h_end = out.evaluate(th_f1)[0]
    assert np.allclose(h_end, g1.x_star[2:NQ], atol=TOL)    # h_T ends on gait 1's x-
    h_start = out.evaluate(th_i2)[0]
    assert np.allclose(h_start, g2.x_plus[2:NQ], atol=TOL)  # and starts on gait 2's x+
