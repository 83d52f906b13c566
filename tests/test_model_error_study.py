"""``biped study model-error``: the tolerated ranges it derives, its tables, and the README's
block of them (a one-off measurement, too long for a test: its form is checked here, and a
reduced study is run end to end)."""
from __future__ import annotations

import re
from pathlib import Path

from biped_core import model_error_study as S
from biped_core.reproduce import find_block

ROOT = Path(__file__).resolve().parents[1]


def cells(fractions, failures=None):
    failures = failures or [None] * len(fractions)
    return [{"fraction_converged": f, "first_failure": e} for f, e in zip(fractions, failures)]


def test_the_tolerated_range_is_the_run_of_converged_points_around_the_design_model():
    values = [-0.2, -0.1, 0.0, 0.1, 0.2]
    t = S.tolerated(cells([0.5, 1.0, 1.0, 1.0, 0.0], ["fell", None, None, None, "step 3: torque"]),
                    values)
    assert (t["low"], t["high"], t["below"], t["above"]) == (-0.1, 0.1, "fell", "step 3: torque")
    t = S.tolerated(cells([1.0, 1.0, 1.0, 1.0, 1.0]), values)
    assert (t["low"], t["high"], t["below"], t["above"]) == (-0.2, 0.2, None, None)
    t = S.tolerated(cells([1.0, 0.0, 1.0, 1.0, 1.0]), values)     # no island past a failure
    assert (t["low"], t["above"]) == (0.0, None) and t["below"] == "not converged"
    t = S.tolerated(cells([1.0, 1.0, 0.0, 1.0, 1.0], [None, None, "fell", None, None]), values)
    assert t["low"] is None and t["below"] == "fell"


def test_a_reduced_study_runs_both_walks_and_tabulates_every_policy(params, library,
                                                                     monkeypatch, tmp_path):
    monkeypatch.setattr(S, "AXES", (("m3", (-0.02, 0.0, 0.02)), ("delay", (0, 2))))
    monkeypatch.setattr(S, "POLICIES", ("K1", "adaptive"))
    study = S.run(params, library)
    assert set(study["walks"]) == {"gait1", "transition gait2 -> gait1"}
    for walk in study["walks"].values():
        for p in ("K1", "adaptive"):
            centre = walk["sweeps"]["m3"]["by_policy"][p][1]
            assert centre["point"] == {"m3": 0.0} and centre["fraction_converged"] == 1.0
            assert walk["tolerated"][p]["delay"]["low"] == 0
    table = S.markdown(study)
    assert table.count("| K1 |") == 2 and table.count("| adaptive |") == 2
    S.plot(study, tmp_path / "m.png")
    assert (tmp_path / "m.png").stat().st_size > 0


def test_the_readme_block_has_every_policy_and_axis_of_the_study():
    doc, i, j = find_block(ROOT / "README.md", "model-error")
    text = doc[i:j]
    heads = re.findall(r"^\| policy \|(.*)\|$", text, re.M)
    assert len(heads) == 2
    for h in heads:
        assert [c.strip() for c in h.split("|")] == [n for n, _ in S.AXES]
    for p in S.POLICIES:
        assert len(re.findall(rf"^\| {p} \|", text, re.M)) == 2
