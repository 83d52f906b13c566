"""A gait library that anyone can rebuild: a build with its last digits moved (every design
evaluation integrated ten times tighter) designs the same gaits and transitions."""
import subprocess

import numpy as np
import pytest
import yaml

from biped_core.library import load_library
from biped_core.library_build import SMALL_SPEC_GAITS, small_spec


@pytest.fixture(scope="module")
def rebuilt(spec, tmp_path_factory):
    """The three-gait library built twice at once by `biped library build` at the lowest
    priority (they use the cores the other tests leave idle and take none from the 1 kHz
    loops beside them): with today's settings, and ten times tighter."""
    tmp = tmp_path_factory.mktemp("rebuilt")
    (tmp / "small.yaml").write_text(yaml.safe_dump(small_spec(spec)))
    procs = [subprocess.Popen(["nice", "-n", "19", "biped", "library", "build", "--quiet",
                               "--spec", str(tmp / "small.yaml"), "--out",
                               str(tmp / f"{name}.yaml"), "--tolerance-factor", factor],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for name, factor in (("a", "1"), ("b", "0.1"))]
    for p in procs:
        out, err = p.communicate(timeout=900)
        assert p.returncode == 0, err
    return load_library(tmp / "a.yaml"), load_library(tmp / "b.yaml")


def test_a_small_library_rebuilt_ten_times_tighter_has_the_same_gaits(rebuilt):
    a, b = rebuilt
    assert a.names() == b.names() and set(a.names()) == set(SMALL_SPEC_GAITS)
    for name in a.names():
        ga, gb = a.gait(name), b.gait(name)
        # 4e-10 (L17) and 1.2e-9 (L18) here; with forward-difference gradients L18 had once
        # moved 4.6e-6 (README, rebuilding).
        assert np.max(np.abs(ga.x_star - gb.x_star)) < 1e-6, name
        assert ga.residual < 1e-9 and gb.residual < 1e-9
        if ga.source == "designed":
            # Each design ended on SLSQP's convergence test, not a limit, and says so.
            assert ga.design["converged"] and gb.design["converged"], name
            assert abs(ga.design["cost"] - gb.design["cost"]) <= 1e-3 * ga.design["cost"]


def test_a_small_library_rebuilt_ten_times_tighter_has_the_same_transitions(rebuilt):
    """The same xi, each feasible, each within the torque envelope in both builds or without
    it in both, each design ended on SLSQP's convergence test."""
    a, b = rebuilt
    assert a.transitions.keys() == b.transitions.keys() and len(a.transitions) == 2
    for key, ta in a.transitions.items():
        tb = b.transitions[key]
        assert ta.feasible and tb.feasible, key
        assert ta.info["converged"] is True and tb.info["converged"] is True, key
        assert np.isfinite(ta.info["torque_bound"]) == np.isfinite(tb.info["torque_bound"]), key
        # 4e-6 (gait1 -> L17) and 2e-6 (L17 -> L18) here.
        assert np.max(np.abs(ta.xi - tb.xi)) < 1e-4, key
        assert abs(ta.info["peak_torque"] - tb.info["peak_torque"]) < 1e-4, key
