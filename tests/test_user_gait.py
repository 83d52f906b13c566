"""A user's own gait, end to end: designed next to its neighbours with its transitions,
walked to offline and over ROS; infeasible transitions never walked; the shipped data
never written."""
from __future__ import annotations

import hashlib
import json
import subprocess
from pathlib import Path

import pytest
import yaml

from biped_core.errors import ConfigError
from biped_core.library import DEFAULT_LIBRARY_FILE, load_library, save_library
from biped_core.library_add import load_add_spec
from biped_core.modes import RunStatus
from biped_core.paths import DATA_DIR
from biped_core.supervisor import GaitSupervisor

import rosutil

NAME, LENGTH = "my155", 0.155
QUICK = ("--maxiter", "8", "--restarts", "0", "--box-scale", "0.3",
         "--transition-maxiter", "120")


def biped(*args, cwd=None, timeout=900):
    return subprocess.run(["biped", *args], capture_output=True, text=True, timeout=timeout,
                          cwd=cwd)


def data_digest() -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in DATA_DIR.iterdir()}


@pytest.fixture(scope="module")
def user_library(tmp_path_factory):
    """my155 designed between gait2 (0.151 m) and gait1 (0.160 m), with no --out: the
    library goes to gait_library.yaml in the working folder."""
    cwd = tmp_path_factory.mktemp("user")
    before = data_digest()
    proc = biped("gait", "design", "--step-length", str(LENGTH), "--name", NAME, "--json",
                 *QUICK, cwd=cwd)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert data_digest() == before                    # the shipped data is untouched
    return cwd / "gait_library.yaml", json.loads(proc.stdout)


def test_the_new_gait_is_placed_between_its_neighbours_with_feasible_transitions(user_library):
    path, out = user_library
    assert out["neighbours"] == ["gait2", "gait1"] and out["connected"]
    lib = load_library(path)
    g = lib.gait(NAME)
    assert abs(g.step_length - LENGTH) < 1e-6 and g.residual < 1e-9
    assert set(g.gains) == {"K1", "K2", "K3", "K4"}
    assert g.sampled and "fixed_point" in g.sampled
    for pair in (("gait2", NAME), (NAME, "gait2"), ("gait1", NAME), (NAME, "gait1")):
        assert lib.transitions[pair].feasible, (pair, lib.transitions[pair].info)
    assert len(lib.gaits) == len(load_library().gaits) + 1


@pytest.mark.parametrize("source", ["gait2", "gait1"])
def test_each_neighbour_walks_to_the_new_gait(user_library, source):
    proc = biped("transition", "simulate", "--from", source, "--to", NAME, "--library",
                 str(user_library[0]), "--json")
    assert proc.returncode == 0, proc.stderr
    d = json.loads(proc.stdout)
    assert d["path"] == [source, NAME]
    assert d["physically_valid"] and d["fell"] is None and d["steps_to_converge"] is not None


@pytest.mark.ros
def test_walk_to_the_new_gait_over_ros(user_library, tmp_path):
    from biped_interfaces.srv import ListGaits, ResetSimulation, TransitionToGait
    lib = str(user_library[0])
    with rosutil.running_system(tmp_path, {"biped_sim_node": {"autostart": False,
                                                              "library_file": lib},
                                           "gait_manager_node": {"library_file": lib}},
                                record=False) as (system, c):
        gaits = c.call("list_gaits", ListGaits.Request())
        assert NAME in gaits.names and f"gait2->{NAME}" in gaits.transitions
        assert c.call("reset", ResetSimulation.Request(gait="gait2"), 30).success
        assert rosutil.spin_until(c, lambda: c.gait_status is not None)
        r = c.call("transition_to_gait", TransitionToGait.Request(
            target_gait=NAME, use_transition_controller=True))
        assert r.accepted and list(r.plan) == ["gait2", NAME], r.message
        assert rosutil.spin_until(c, lambda: c.gait_status.current_gait == NAME and
                                  c.gait_status.phase == 0 and c.gait_status.converged, 120)
        assert c.sim_status.status == RunStatus.RUNNING
        assert not any(m.status == RunStatus.CONSTRAINT_VIOLATED for m in c.status_history)


@pytest.mark.ros
def test_the_launcher_takes_the_user_library(user_library, tmp_path):
    scenario = tmp_path / "s.yaml"
    scenario.write_text(yaml.safe_dump({"gait": "gait2", "steps": 12, "calls": [
        {"after_step": 3, "call": "transition_to_gait", "target": NAME}]}))
    proc = rosutil.launch(tmp_path / "run", scenario=scenario,
                          extra=("--library", str(user_library[0]), "--report"))
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    rows = json.loads((tmp_path / "run" / "report" / "summary.json").read_text())["steps_table"]
    assert rows[-1]["gait"] == NAME and rows[-1]["error_norm"] < 1e-6


def test_an_infeasible_transition_is_saved_marked_and_routed_around(tmp_path):
    shipped = tmp_path / "lib.yaml"
    shipped.write_text(DEFAULT_LIBRARY_FILE.read_text())
    before = data_digest()
    proc = biped("transition", "design", "--from", "L12", "--to", "L20", "--save",
                 "--maxiter", "30", "--library", str(shipped), "--out",
                 str(tmp_path / "lib2.yaml"), "--json")
    # Saved, marked, and still a design that did not reach its goal: status 1, one line.
    assert proc.returncode == 1, proc.stderr
    assert proc.stderr.startswith("biped: failed: no feasible xi for L12 -> L20")
    assert "INFEASIBLE" in proc.stderr and "Traceback" not in proc.stderr
    lib = load_library(tmp_path / "lib2.yaml")
    assert not lib.transitions[("L12", "L20")].feasible
    assert lib.transitions[("L12", "L20")].info["why_infeasible"]
    sup = GaitSupervisor(lib, "L12", "adaptive", 0.05, 2e-6)
    req = sup.request_transition("L20")
    assert req.accepted and len(req.path) == 9          # through every neighbour, not direct
    assert data_digest() == before


def test_a_transition_with_no_feasible_route_is_refused_with_the_reason(tmp_path, params):
    lib = load_library()
    lib.transitions[("gait2", "gait1")].info["feasible"] = False
    path = tmp_path / "lib.yaml"
    save_library(lib, path)
    proc = biped("transition", "simulate", "--from", "gait2", "--to", "gait1", "--library",
                 str(path))
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "gait2->gait1" in proc.stderr and "infeasible" in proc.stderr
    sup = GaitSupervisor.from_params(params, load_library(path), "gait2", "adaptive")
    r = sup.request_transition("gait1")
    assert not r.accepted and "infeasible" in r.message
    assert "gait2->gait1" not in [f"{a}->{b}" for (a, b), t in
                                  load_library(path).transitions.items() if t.feasible]


def test_no_command_writes_into_the_shipped_data_by_default(tmp_path):
    before = data_digest()
    proc = biped("transition", "design", "--from", "gait2", "--to", "gait1", "--save",
                 "--maxiter", "2", cwd=tmp_path)
    # Two SLSQP iterations do not reach a feasible xi: saved marked so, and status 1.
    assert proc.returncode == 1 and "marked INFEASIBLE" in proc.stderr, proc.stderr
    assert (tmp_path / "gait_library.yaml").is_file()
    again = biped("transition", "design", "--from", "gait2", "--to", "gait1", "--save",
                  "--maxiter", "2", cwd=tmp_path)
    assert again.returncode == 2 and "exists and was not read" in again.stderr
    assert data_digest() == before


def test_a_spec_of_gaits_to_add_is_checked(tmp_path):
    good = tmp_path / "add.yaml"
    good.write_text("gaits:\n  - {name: a, step_length: 0.145}\n  - {name: b, step_length: "
                    "0.165, starts: [gait1]}\n")
    rows = load_add_spec(good)
    assert [r["name"] for r in rows] == ["a", "b"] and rows[1]["starts"] == ["gait1"]
    for text in ("gaits: []\n", "gaits:\n  - {name: a}\n",
                 "gaits:\n  - {name: a, step_length: 0.1}\n  - {name: a, step_length: 0.2}\n"):
        bad = tmp_path / "bad.yaml"
        bad.write_text(text)
        with pytest.raises(ConfigError):
            load_add_spec(bad)
    proc = biped("library", "add", str(tmp_path / "bad.yaml"), "--out", str(tmp_path / "o"))
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert not Path(tmp_path / "o").exists()
