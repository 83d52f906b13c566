"""The ROS system on other plants: the MuJoCo engines, a plant with its own parameters, and
the free-running simulator (the nodes as separate processes)."""
from __future__ import annotations

import json
import os

import numpy as np
import pytest
import yaml

from biped_core.constraints import PhysicalLimits
from biped_core.mcaplog import read_log
from biped_core.report import step_table

import rosutil

pytestmark = pytest.mark.ros


def impacts(out):
    return [m.msg for m in read_log(out / "run.mcap").topic("/biped/impact")][1:]


def table(out, params):
    return [(r["step"], r["gait"], r["mode"], r["gain_index"]) for r in
            step_table(read_log(out / "run.mcap"), PhysicalLimits.from_params(params))]


def test_the_pinned_engine_walks_the_demo_as_the_rigid_one(demo_runs, tmp_path, params):
    out = tmp_path / "pinned"
    proc = rosutil.launch(out, extra=("--engine", "mujoco-pinned"))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    rigid, pinned = impacts(demo_runs[0]), impacts(out)
    assert len(rigid) == len(pinned) == 20
    worst = max(np.abs(np.asarray(a.pre_impact_state) - np.asarray(b.pre_impact_state)).max()
                for a, b in zip(rigid, pinned))
    assert worst < 1e-5, worst
    assert table(out, params) == table(demo_runs[0], params)
    plant = [m.msg for m in read_log(out / "run.mcap").topic("/biped/plant")]
    assert plant and plant[-1].engine == "mujoco-pinned"


def test_the_demo_walks_its_transition_on_mujocos_contact(tmp_path, params):
    """The demo over ROS on MuJoCo's contact: gait 2 from its own MuJoCo orbit, the
    transition to gait 1 after step 5, every step valid by MuJoCo's contact forces."""
    out = tmp_path / "mujoco"
    proc = rosutil.launch(out, extra=("--engine", "mujoco", "--report"), timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    run = json.loads((out / "run.json").read_text())
    summary = json.loads((out / "report" / "summary.json").read_text())
    assert summary["plant"]["engine"] == "mujoco"
    assert run["status"] == "STEP_LIMIT" and run["physically_valid"]
    assert summary["physically_valid"]
    rows = step_table(read_log(out / "run.mcap"), PhysicalLimits.from_params(params))
    assert [r["gait"] for r in rows[:5]] == ["gait2"] * 5
    assert rows[5]["mode"] == "transition" and rows[-1]["gait"] == "gait1"
    assert all(not r["violations"] for r in rows), [r["violations"] for r in rows]
    assert "Traceback" not in proc.stderr + "".join(
        p.read_text() for p in (out / "logs").glob("*.log"))


def test_a_heavier_torso_is_the_plants_alone_and_the_log_says_so(tmp_path):
    heavy = tmp_path / "heavy.yaml"
    heavy.write_text(yaml.safe_dump({"robot": {"m3": 6.05}}))
    out = tmp_path / "heavy"
    proc = rosutil.launch(out, extra=("--plant-params", str(heavy), "--report"))
    assert proc.returncode in (0, 1), proc.stdout + proc.stderr
    plant = [m.msg for m in read_log(out / "run.mcap").topic("/biped/plant")][-1]
    values = dict(zip(plant.names, zip(plant.plant_values, plant.design_values)))
    assert values["m3"] == (pytest.approx(6.05), 5.5) and values["L1"][0] == values["L1"][1]
    assert "plant: engine rigid, m3 6.05 (design 5.5)" in proc.stdout
    summary = json.loads((out / "report" / "summary.json").read_text())
    assert summary["plant"]["differs"] == ["m3"]
    # The controller and the gait manager were never given the plant's parameters.
    for node in ("controller_node", "gait_manager_node"):
        text = (out / "logs" / f"{node}.log").read_text()
        assert "plant_params" not in text
    sim_args = (out / "logs" / "biped_sim_node.log").read_text()
    assert "Traceback" not in sim_args


def test_a_free_running_run_is_judged_settled_by_its_step_to_step_change():
    """The report judges a free-running run as its gait manager does: converged from the
    step on which the change of x^- from step to step stays below the tolerance to the end
    (its orbit, that of the one-tick computation delay, is not the reference), over the
    last ``min_run`` steps at least (feedback.settle_steps for a free-running run)."""
    from biped_core.report import settled_at
    base = np.zeros(16)

    def rows(changes):
        x, out = base.copy(), []
        for k, c in enumerate(changes, start=1):
            x = x + c * np.eye(16)[0]
            out.append({"step": k, "pre_impact_state": list(x)})
        return out
    # steps 1..8; the transition at step 3; below 1e-3 from step 6 on
    walk = rows([0.1, 0.1, 0.2, 0.05, 2e-3, 5e-4, 1e-4, 1e-5])
    assert settled_at(walk, 3, 1e-3, 1) == 6
    assert settled_at(walk, 7, 1e-3, 1) == 7
    assert settled_at(walk, 3, 1e-3, 3) == 6
    assert settled_at(walk, 3, 1e-3, 5) is None         # 3 settled steps, 5 asked for
    longer = rows([0.1, 0.1, 0.2, 0.05, 2e-3, 5e-4, 1e-4, 1e-5, 1e-5, 1e-5])
    assert settled_at(longer, 3, 1e-3, 5) == 6
    assert settled_at(rows([0.1, 0.1, 0.2, 5e-4, 2e-3]), 3, 1e-3, 1) is None   # not to the end
    assert settled_at(walk[:1], 1, 1e-3, 1) is None


@pytest.mark.wall_clock
def test_free_running_walks_the_demo_and_counts_its_deadline_misses(tmp_path):
    """On the wall clock (under SCHED_FIFO where permitted) the demo walks every step validly
    (its transition comes when the walk has settled, if it does within the run);
    its deadline misses are counted per step (the report's column, the statistics' total),
    and the waits at the impacts for the next step's first torque are measured. With 2 ms
    of delay in the controller (its answers held back, in order) every tick misses its
    deadline."""
    out = tmp_path / "free"
    proc = rosutil.launch(out, extra=("--free-running", "--report"))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    summary = json.loads((out / "report" / "summary.json").read_text())
    assert summary["plant"]["lockstep"] is False and summary["physically_valid"]
    rows = summary["steps_table"]
    # The transition waits for the step-to-step change to fall below the settle tolerance,
    # which the misses' disturbance reaches at a step of chance (or not within the run).
    modes = [r["mode"] for r in rows]
    assert len(rows) == 20 and modes.count("transition") <= 1
    if "transition" in modes:
        assert rows[-1]["gait"] == "gait1"
    run = json.loads((out / "run.json").read_text())
    assert run["calls"][0]["response"]["accepted"]
    assert all("deadline_misses" in r for r in rows)
    assert summary["convergence"] == "step-to-step" and summary["convergence_tol"] == 1e-3
    stats = json.loads((out / "sim_stats.json").read_text())
    assert stats["mode"] == "free-running"
    assert stats["cpus"] == sorted(os.sched_getaffinity(0))     # nothing pinned
    # Free-running runs real-time by default where this machine permits it.
    from biped_bringup.tools.system import RT_PRIORITY
    assert stats["scheduling"] == (f"SCHED_FIFO {RT_PRIORITY}" if rosutil.realtime_permitted()
                                   else "SCHED_OTHER")
    assert stats["deadline_misses"] == sum(r["deadline_misses"] for r in rows)
    # each miss is kept with its step and time (the first MISSES_KEPT), as the steps count them
    from biped_bringup.timing import MISSES_KEPT
    assert stats["deadline_misses"] < MISSES_KEPT
    at = stats["deadline_misses_at"]
    assert [sum(s == r["step"] for s, _ in at) for r in rows] == \
        [r["deadline_misses"] for r in rows]
    assert all(a[1] < b[1] for a, b in zip(at, at[1:]))
    assert 0.0 <= stats["wake_late_us_median"] <= stats["wake_late_us_max"]
    assert stats["wake_late_max_at"][0] in {r["step"] for r in rows}    # the worst, with its tick
    assert len(stats["gc_collections"]) == len(stats["gc_pause_us_max"]) == 3
    assert stats["major_page_faults"] >= 0
    assert stats["impact_wait_ms_median"] > 0
    assert "deadline misses" in (out / "report" / "steps.md").read_text()
    late = tmp_path / "late"
    slow = rosutil.launch(late, extra=("--free-running", "--report", "--controller-delay",
                                       "0.002"))
    assert slow.returncode in (0, 1), slow.stdout + slow.stderr
    slow_stats = json.loads((late / "sim_stats.json").read_text())
    assert slow_stats["deadline_misses"] >= 0.9 * slow_stats["ticks"]
    # kept as they came, up to the bound (the slow walk may fall before it has missed 2000)
    assert len(slow_stats["deadline_misses_at"]) == min(slow_stats["deadline_misses"],
                                                        MISSES_KEPT)
    # every answer is timed, late ones too: the held-back 2 ms show in the round trip, and
    # the controller answered every state (it held the answers back, it did not block)
    assert 2000 <= slow_stats["tick_round_trip_us_median"] < 10000
    assert stats["tick_round_trip_us_p90"] >= stats["tick_round_trip_us_median"]
    assert "Traceback" not in proc.stderr + slow.stderr
