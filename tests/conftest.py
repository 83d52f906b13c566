"""Shared fixtures. Every test run gets its own ROS domain on localhost only."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]

# Isolate this run's DDS traffic: localhost only, and a domain id of its own.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
# Every process a test starts inherits this mark, so that a test looks for leftovers among
# its own session's processes only (make test runs two pytest workers side by side).
os.environ["BIPED_TEST_SESSION"] = f"{os.getppid()}-{os.environ.get('PYTEST_XDIST_WORKER', 'main')}"

from biped_core.hybrid import Simulator  # noqa: E402
from biped_core.library import load_library  # noqa: E402
from biped_core.params import load_params  # noqa: E402
from biped_core.paths import LIBRARY_SPEC_FILE, PAPER_RESULTS_FILE, read_yaml  # noqa: E402
from biped_core.settings import StepSettings  # noqa: E402


def _shared_dir(tmp_path_factory) -> Path:
    """A folder common to the pytest workers of this session."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


@pytest.fixture(autouse=True)
def machine_share(request, tmp_path_factory):
    """A test marked wall_clock (it meets wall-clock deadlines) has the machine to itself: it
    holds the session's machine lock exclusively, every other test holds it shared, so the
    other pytest worker waits between its tests. (Two ROS systems side by side on two cores
    starve a free-running loop for tens of milliseconds: its walk then falls, as a robot's
    would, and the test would measure the neighbour, not the mode.)"""
    import fcntl
    alone = request.node.get_closest_marker("wall_clock") is not None
    with open(_shared_dir(tmp_path_factory) / "machine.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX if alone else fcntl.LOCK_SH)
        yield


@pytest.fixture(scope="session")
def params():
    return load_params()


@pytest.fixture(scope="session")
def library():
    return load_library()


@pytest.fixture(scope="session")
def spec():
    return read_yaml(LIBRARY_SPEC_FILE, "library spec")


@pytest.fixture(scope="session")
def paper():
    return read_yaml(PAPER_RESULTS_FILE, "paper results")


@pytest.fixture(scope="session")
def published(spec):
    """The published pre-impact states, by gait name."""
    return {name: np.asarray(g["x_minus"], dtype=float) for name, g in spec["published"].items()}


@pytest.fixture(scope="session")
def demo_runs(tmp_path_factory):
    """The demo scenario over ROS, twice: the first with its report, the second to compare.
    Run once per ``make test``: the pytest workers share it (the first one runs it, under a
    file lock, the others read it)."""
    import fcntl

    import rosutil
    shared = _shared_dir(tmp_path_factory)
    runs = [shared / "demo" / f"demo{i}" for i in range(2)]
    with open(shared / "demo.lock", "w") as lock, \
            open(shared / "machine.lock", "w") as machine:
        fcntl.flock(lock, fcntl.LOCK_EX)
        fcntl.flock(machine, fcntl.LOCK_SH)         # (a session fixture: before machine_share)
        if not (shared / "demo" / "done").exists():
            for i, out in enumerate(runs):
                out.mkdir(parents=True, exist_ok=True)
                proc = rosutil.launch(out, extra=("--report",) if i == 0 else ())
                assert proc.returncode == 0, proc.stdout + proc.stderr
                (out / "launch.out").write_text(proc.stdout)
            assert rosutil.no_leftover_processes() == []
            (shared / "demo" / "done").write_text("")
    return runs


@pytest.fixture(scope="session")
def settings(params, library):
    """StepSettings.from_params for a gait of the library (by name), with overrides."""
    def make(gait: str = "gait1", **overrides) -> StepSettings:
        return StepSettings.from_params(params, library.gait(gait).step_duration, **overrides)
    return make


@pytest.fixture()
def sim(params):
    return Simulator.from_params(params)


@pytest.fixture(scope="session")
def robot_dict(params):
    r = params.robot
    return {"g": r.g, "L1": r.L1, "L2": r.L2, "W": r.W, "L3": r.L3, "m1": r.m1, "m2": r.m2,
            "m3": r.m3}
