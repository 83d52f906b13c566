"""The ``biped`` command as a user runs it: JSON output and clear errors."""
import json
import os
import signal
import subprocess
import time

import pytest
import yaml

from biped_core.library import DEFAULT_LIBRARY_FILE


def biped(*args, check=True):
    proc = subprocess.run(["biped", *args], capture_output=True, text=True, timeout=600)
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc


@pytest.fixture(scope="module")
def checks():
    return {g: json.loads(biped("gait", "check", "--gait", g, "--json").stdout)
            for g in ("gait1", "gait2")}


def test_gait_check_reports_model_md_checks(checks):
    for name, length, bound in (("gait1", 0.160, 0.03), ("gait2", 0.151, 0.005)):
        c = checks[name]
        assert abs(c["z_sw_published"]) < 5e-4
        assert c["step_length"] == pytest.approx(length, abs=0.002)
        assert c["step_width"] == pytest.approx(0.165, abs=0.005)
        assert 0.30 < c["step_duration"] < 0.40
        assert c["residual_published"] < bound
        assert c["residual_fixed_point"] < 1e-9
        re, im = c["eigenvalues_open_loop"][0]
        assert re < -1 and len(c["eigenvalues_open_loop"]) == 3
        assert c["kinetic_energy_ratio"] < 1
        assert c["liftoff_velocity"] > 0
        assert c["impact_impulse"][2] > 0
        assert c["min_normal_force"] > 0
        assert c["max_friction_ratio"] < c["mu"]


def test_gait_list_json(library):
    data = json.loads(biped("gait", "list", "--json").stdout)
    names = [g["name"] for g in data["gaits"]]
    assert {"gait1", "gait2"} <= set(names)
    for g in data["gaits"]:
        assert set(g) == {"name", "step_length", "speed", "step_duration", "source"}
        assert g["source"] in ("published", "designed")


def assert_clean_error(proc, *fragments):
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    for f in fragments:
        assert f in proc.stderr, proc.stderr


def test_unknown_gait_is_a_clear_error():
    assert_clean_error(biped("gait", "check", "--gait", "gait9", check=False),
                       "unknown gait 'gait9'", "gait1")


def test_library_with_a_missing_field_is_a_clear_error(tmp_path):
    doc = yaml.safe_load(DEFAULT_LIBRARY_FILE.read_text())
    del doc["gaits"]["gait2"]["computed"]["step_length"]
    bad = tmp_path / "lib.yaml"
    bad.write_text(yaml.safe_dump(doc))
    assert_clean_error(biped("gait", "list", "--library", str(bad), check=False),
                       "gaits.gait2.computed: missing field 'step_length'")


def test_state_of_wrong_length_and_nan_are_clear_errors():
    assert_clean_error(biped("simulate", "--gait", "gait1", "--steps", "1", "--state",
                             ",".join(["0.1"] * 15), check=False), "expected 16 numbers, got 15")
    nan_state = ",".join(["0.1"] * 15 + ["nan"])
    assert_clean_error(biped("simulate", "--gait", "gait1", "--steps", "1", "--state",
                             nan_state, check=False), "NaN")
    assert_clean_error(biped("simulate", "--gait", "gait1", "--perturb-velocity", "nan",
                             check=False), "finite")


def test_robustness_command_compares_policies_and_plots(tmp_path):
    out = tmp_path / "robust"
    data = json.loads(biped("robustness", "--gait", "gait1", "--policy", "adaptive", "none",
                            "--sizes", "0.02", "--samples", "2", "--steps", "12", "--json",
                            "--out", str(out)).stdout)
    assert [m["policy"] for m in data["maps"]] == ["adaptive", "none"]
    adaptive, none = data["maps"]
    assert adaptive["fraction_converged"] == [1.0]     # 0.02 rad/s is well inside the basin
    assert none["fraction_converged"] == [0.0]         # the open-loop map is unstable
    assert (out / "robustness.png").stat().st_size > 0
    bad = biped("robustness", "--gait", "gait1", "--policy", "K9", check=False)
    assert bad.returncode == 2 and "K9" in bad.stderr and "Traceback" not in bad.stderr


def test_bench_step_reports_its_pinocchio_floor():
    """make bench's step group: the measured step, the floor of the same number of
    right-hand sides costing only Pinocchio's work, and their ratio, all measured."""
    out = json.loads(biped("bench", "--only", "step").stdout)
    assert out["rhs_evals_per_step"] > 100
    assert 0 < out["rhs_pinocchio_us"] < out["rhs_us"]
    assert out["step_floor_ms"] == pytest.approx(
        out["rhs_evals_per_step"] * out["rhs_pinocchio_us"] / 1e3, rel=1e-9)
    assert out["step_over_floor"] == pytest.approx(out["step_ms"] / out["step_floor_ms"],
                                                   rel=1e-9)
    assert out["step_over_floor"] > 1
    assert "step_error" not in out


@pytest.mark.parametrize("to_group", [False, True])
def test_a_stopped_sweep_leaves_no_worker_behind(tmp_path, to_group):
    """SIGTERM to the command, or Ctrl-C to the terminal's whole process group: the command
    says it was interrupted and exits 130, its pool's workers end with it."""
    proc = subprocess.Popen(["biped", "robustness", "--gait", "gait1", "--samples", "40",
                             "--quiet", "--out", str(tmp_path)], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        workers, deadline = [], time.monotonic() + 120
        while len(workers) < 2 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.1)
            workers = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True,
                                     text=True).stdout.split()
        assert len(workers) >= 2, "the sweep's pool did not start"
        time.sleep(1.0)                               # tasks are running now
        if to_group:
            os.killpg(proc.pid, signal.SIGINT)
        else:
            proc.send_signal(signal.SIGTERM)
        text, _ = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 130 and text.strip() == "biped: interrupted", text
    deadline = time.monotonic() + 5
    while any(os.path.exists(f"/proc/{w}") for w in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [w for w in workers if os.path.exists(f"/proc/{w}")]


def test_a_computation_that_does_not_reach_its_goal_is_status_1_not_bad_input(monkeypatch,
                                                                              capsys):
    from biped_core import cli, commands
    from biped_core.errors import ComputationError

    def fails(_args):
        raise ComputationError("gait L12: no feasible design for L = 0.12 m (Iteration limit "
                               "reached)")
    monkeypatch.setattr(commands, "simulate", fails)
    assert cli.main(["simulate", "--gait", "gait1"]) == 1
    assert capsys.readouterr().err.strip() == ("biped: failed: gait L12: no feasible design "
                                               "for L = 0.12 m (Iteration limit reached)")
    monkeypatch.undo()
    assert cli.main(["simulate", "--gait", "nope"]) == 2         # bad input stays 2


def test_bench_refuses_an_unknown_group_and_fails_on_a_broken_one(params, library):
    bad = biped("bench", "--only", "step", "nosuch", check=False)
    assert bad.returncode == 2 and "no benchmark group 'nosuch'" in bad.stderr
    assert bad.stdout == "" and "Traceback" not in bad.stderr
    from biped_core import bench
    from biped_core.errors import ComputationError
    out = bench.run(params, library, ["broken"], extra={"broken": lambda: 1 / 0})
    assert out["broken_error"].startswith("ZeroDivisionError")
    with pytest.raises(ComputationError, match="broken: ZeroDivisionError"):
        bench.check(out)
