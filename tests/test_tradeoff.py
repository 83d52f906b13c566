"""The paper's central claim, measured: convergence speed against control effort (Fig. 4)."""
import json
import subprocess

import numpy as np
import pytest

from biped_core.dlqr import dlqr_gain, dlqr_gain_full
from biped_core.poincare import jacobians

FIELDS = {"policy", "size", "direction", "steps_to_converge", "effort", "excess_effort",
          "peak_torque", "peak_deviation", "beta_norm_per_step", "physically_valid"}


def tradeoff(*args):
    proc = subprocess.run(["biped", "tradeoff", "--gait", "gait1", "--json", *args],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("tradeoff")
    data = tradeoff("--out", str(out))
    return data, out


def test_the_default_sweep_has_every_policy_at_every_size(sweep):
    data, out = sweep
    assert data["gait"] == "gait1" and data["dlqr"] == "reduced"
    assert len(data["sizes"]) >= 4 and min(data["sizes"]) <= 0.005 and max(data["sizes"]) >= 0.08
    for r in data["results"]:
        assert FIELDS <= set(r)
    pairs = {(r["policy"], r["size"]) for r in data["results"]}
    for p in ("K1", "K2", "K3", "K4", "adaptive", "none"):
        for s in data["sizes"]:
            assert (p, s) in pairs
    assert (out / "tradeoff.png").stat().st_size > 0 and (out / "tradeoff.json").is_file()


def test_at_003_k4_is_faster_than_k1_and_deviates_more(sweep):
    rows = {r["policy"]: r for r in sweep[0]["results"] if r["size"] == 0.03}
    k1, k4, ad = rows["K1"], rows["K4"], rows["adaptive"]
    assert all(r["physically_valid"] for r in (k1, k4, ad))
    assert k4["steps_to_converge"] < k1["steps_to_converge"]
    assert ad["steps_to_converge"] <= k4["steps_to_converge"] + 1
    assert k4["peak_deviation"] > k1["peak_deviation"]
    assert k4["excess_effort"] > k1["excess_effort"]
    assert rows["none"]["steps_to_converge"] is None


def test_a_walk_that_breaks_physics_never_converges_in_the_sweep(sweep):
    for r in sweep[0]["results"]:
        if not r["physically_valid"]:
            assert r["steps_to_converge"] is None


def test_the_literal_reading_runs_and_says_so():
    data = tradeoff("--dlqr", "full", "--sizes", "0.03")
    assert data["dlqr"] == "full"
    assert {r["policy"] for r in data["results"]} == {"K1", "K2", "K3", "K4", "adaptive", "none"}


def test_the_full_dare_equals_the_reduced_reading_here(params, library, settings):
    lin = jacobians(params, library.gait("gait1").x_star, settings())
    for w in params.feedback.dlqr:
        K, Kf = dlqr_gain(lin, w.Q, w.R), dlqr_gain_full(lin, w.Q, w.R)
        assert np.max(np.abs(K - Kf)) < 1e-4 * np.max(np.abs(K))


def test_epsilon_sweep_rows_say_their_epsilon():
    data = tradeoff("--sizes", "0.03", "--epsilons", "0.01", "0.2")
    eps = {r["epsilon"]: r for r in data["results"]}
    assert set(eps) == {0.01, 0.2} and all(r["policy"] == "adaptive" for r in eps.values())
    assert eps[0.2]["steps_to_converge"] <= eps[0.01]["steps_to_converge"]
