"""The engines side by side (``biped study engines``) and the README's table of them."""
from __future__ import annotations

import json
import re
import subprocess

import pytest

from conftest import ROOT


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("engines")
    proc = subprocess.run(["biped", "study", "engines", "--out", str(out), "--quiet"],
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr
    return out


def numbers(text: str) -> list[float]:
    return [float(v) for v in re.findall(r"[-+]?\d+\.\d+(?:e[-+]?\d+)?|[-+]?\d+(?:e[-+]?\d+)?",
                                         text)]


def table_rows(md: str) -> dict[str, str]:
    """'table / first cell' -> the row's other cells."""
    out, walk = {}, None
    for line in md.splitlines():
        if line.startswith("**"):
            walk = line.strip("*")
        elif line.startswith("| ") and not line.startswith(("| plant", "| gait |")):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            out[f"{walk} / {cells[0]}"] = " | ".join(cells[1:])
    return out


def test_the_study_walks_every_plant_and_reports_why_a_walk_failed(study):
    data = json.loads((study / "engines.json").read_text())
    assert list(data) == ["gait1, 0.03 rad/s, adaptive", "transition gait2 -> gait1",
                          "mujoco orbits"]
    orbits = data.pop("mujoco orbits")
    assert orbits["gait1"] is not None and orbits["gait2"] is not None
    assert all(r < 1 for k, r in orbits["gait1"]["spectral_radius"].items() if k != "none")
    for walk, rows in data.items():
        assert list(rows) == ["rigid", "mujoco-pinned", "mujoco, rigid gains",
                              "mujoco, own gains"]
        for r in rows.values():
            bad = r["fell"] or not r["physically_valid"]
            assert (r["steps_to_converge"] is None) or not bad     # a verdict counts physics
            assert r["verdict"].startswith(("fell", "broke")) == bool(bad)
        assert rows["mujoco-pinned"]["steps_to_converge"] == rows["rigid"]["steps_to_converge"]
        assert rows["rigid"]["orbit_offset"] == 0.0
    for walk in data:                   # both walks converge on MuJoCo's own gains
        own = data[walk]["mujoco, own gains"]
        assert own["steps_to_converge"] is not None and own["gains_of"] == "mujoco", walk


def test_the_readme_table_is_what_the_study_computes(study):
    readme = (ROOT / "README.md").read_text()
    block = readme.split("<!-- engines:begin -->")[1].split("<!-- engines:end -->")[0]
    ours_readme, ours_now = table_rows(block), table_rows((study / "engines.md").read_text())
    assert ours_readme.keys() == ours_now.keys() and len(ours_now) == 8 + 9
    for key, text in ours_now.items():
        a, b = numbers(ours_readme[key]), numbers(text)
        assert len(a) == len(b), (key, ours_readme[key], text)
        for x, y in zip(a, b):
            assert abs(x - y) <= 2e-3 + 2e-3 * abs(y), (key, ours_readme[key], text)
