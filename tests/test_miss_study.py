"""``biped study misses``: a single deadline miss of the free-running drives, forced at one
tick (``Actuators.forced_misses``), and what it does to gait 1's settled walk; the README's
block of the study (a one-off run of it, about a minute on two cores: its form is checked
here, and two of its ticks are walked again)."""
from __future__ import annotations

import re

import numpy as np
import pytest

from biped_core import miss_study as S
from biped_core.actuators import Actuators
from biped_core.errors import BipedError, InputError
from biped_core.reproduce import find_block

from conftest import ROOT


def commands(n: int) -> list[np.ndarray]:
    return [np.full(6, float(k)) for k in range(n)]


def test_a_forced_miss_holds_the_older_command_at_that_tick_of_that_step_only():
    drawn, forced = Actuators(free_running=0.3, seed=4), Actuators(free_running=0.3, seed=4)
    forced.forced_misses = frozenset({(1, 5), (2, 3)})
    out = {"drawn": [], "forced": []}
    for name, a in (("drawn", drawn), ("forced", forced)):
        a.restart()
        for step in (1, 2):
            out[name] += [float(a.apply(u)[0]) for u in commands(8)]
            a.switch_stance(0, 1)
    d, f = out["drawn"], out["forced"]
    differ = [i for i in range(len(d)) if d[i] != f[i]]
    # the random draws are the same (same seed, one draw per tick from tick 2 on), so only
    # the forced ticks may differ, and there the older command acts (tick j holds j - 2)
    assert set(differ) <= {5, 8 + 3}
    assert f[5] == 3.0 and f[8 + 3] == 1.0
    assert forced.missed == drawn.missed + len(differ)
    none = Actuators(free_running=0.0)
    none.forced_misses = frozenset({(1, 1), (1, 0)})   # ticks 0 and 1 have nothing older
    none.restart()
    assert [float(none.apply(u)[0]) for u in commands(4)] == [0.0, 0.0, 1.0, 2.0]
    assert none.missed == 0


def test_a_miss_early_in_the_step_fades_and_one_just_before_the_impact_moves_the_orbit(
        params, library):
    # tick 47 begins about 300 ms before the impact of the 346 ms step, tick 342 about 4 ms
    study = S.run(params, library, ticks=[47, 342])
    assert study["nominal_change"] < 1e-9           # the orbit of the one-tick delay
    early, late = study["rows"]
    assert 290 < early["ms_before_impact"] < 310 and 2 < late["ms_before_impact"] < 6
    assert early["valid"] and late["valid"]
    assert early["change"] < 0.1 * params.feedback.settle_tol
    assert late["change"] > params.feedback.settle_tol
    assert late["moved_x_minus"] > 10 * early["moved_x_minus"]
    table = S.markdown(study)
    assert "2 of the 2 ticks" not in table and "1 of the 2 ticks missed alone" in table


def test_the_readme_block_tabulates_every_tick_of_the_step():
    doc, i, j = find_block(ROOT / "README.md", "misses")
    text = doc[i:j]
    rows = re.findall(r"^\| ([\d.]+ (?:– [\d.]+|or more)) \| (\d+) \|", text, re.M)
    assert rows, "no table in the README's misses block"
    total = int(re.search(r"of the (\d+) ticks missed alone", text).group(1))
    assert sum(int(n) for _, n in rows) == total
    steps = int(re.search(r"\((\d+) ticks, ", text).group(1))
    assert total == steps - S.FIRST_TICK


def test_the_study_refuses_what_it_cannot_map_before_its_sweep(params, library):
    with pytest.raises(InputError, match="--step"):
        S.run(params, library, step=1)
    with pytest.raises(BipedError, match="unknown gain policy"):
        S.run(params, library, policy="K9")
    with pytest.raises(BipedError):
        S.run(params, library, gait="no_such_gait")
    # step 3: the walk from gait 1's reference has not settled on the one-tick orbit yet
    with pytest.raises(BipedError, match="has not settled by step 3.*later --step"):
        S.run(params, library, step=3, ticks=[100])


def test_the_command_writes_its_table_figure_and_readme_block(params, library, monkeypatch,
                                                               tmp_path, capsys):
    """``biped study misses --gait gait1 --step 12 --out DIR --readme FILE``, in process, on
    two ticks of the step (the full study takes about a minute)."""
    import argparse
    import json

    from biped_core.study_commands import study
    full = S.run
    seen = {}

    def two_ticks(*args, **kwargs):
        seen.update(kwargs)
        return full(*args, ticks=[47, 342], **kwargs)
    monkeypatch.setattr(S, "run", two_ticks)
    readme = tmp_path / "README.md"
    readme.write_text("before\n<!-- misses:begin -->\nold\n<!-- misses:end -->\nafter\n")
    out = tmp_path / "out"
    study(argparse.Namespace(study="misses", params=None, library=None, out=str(out),
                             readme=str(readme), json=False, quiet=True, gait="gait1",
                             policy=None, step=12))
    assert seen == {"gait": "gait1", "step": 12}      # the unset policy: the study's own
    data = json.loads((out / "misses.json").read_text())
    assert [r["tick"] for r in data["rows"]] == [47, 342]
    assert (out / "misses.png").stat().st_size > 0
    table = (out / "misses.md").read_text()
    doc = readme.read_text()
    assert doc.startswith("before\n") and doc.endswith("after\n") and "old" not in doc
    assert table.strip() in doc and "1 of the 2 ticks missed alone" in capsys.readouterr().out
