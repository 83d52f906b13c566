"""The paper's results next to ours: `biped reproduce` and the README's table."""
import json
import re
import subprocess

import pytest

from conftest import ROOT


@pytest.fixture(scope="module")
def repro(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro")
    proc = subprocess.run(["biped", "reproduce", "--out", str(out)], capture_output=True,
                          text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr
    return out


def numbers(text: str) -> list[float]:
    return [float(v) for v in re.findall(r"[-+]?\d+\.\d+(?:e[-+]?\d+)?|[-+]?\d+", text)]


def rows(md: str) -> dict[str, str]:
    out = {}
    for line in md.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 3 and not set(cells[0]) <= {"-"} and cells[0] != "quantity":
            out[cells[0]] = cells[2]
    return out


def test_reproduction_outputs(repro):
    for f in ("reproduction.md", "reproduction.json", "fig3_phase_portraits.png",
              "fig4_torques.png", "fig5_transition_phase_portraits.png",
              "fig6_transition_torques.png"):
        assert (repro / f).stat().st_size > 0, f
    data = json.loads((repro / "reproduction.json").read_text())
    assert set(data["table2"]) == {"K1", "K2", "K3", "K4", "none"}
    for k in ("K1", "K4", "adaptive"):
        assert data["steps_to_converge"][k]["ours"] is not None
    tc = data["transition"]["transition controller"]
    assert tc["fell"] is None and tc["steps_to_converge"] is not None
    assert tc["peak_torque"] <= data["transition"]["direct switch"]["peak_torque"]


def test_readme_table_is_what_the_code_computes(repro):
    readme = (ROOT / "README.md").read_text()
    block = readme.split("<!-- reproduction:begin -->")[1].split("<!-- reproduction:end -->")[0]
    ours_readme, ours_now = rows(block), rows((repro / "reproduction.md").read_text())
    assert ours_readme.keys() == ours_now.keys() and len(ours_now) >= 15
    for key, text in ours_now.items():          # to the last printed digit
        assert numbers(ours_readme[key]) == numbers(text), (key, ours_readme[key], text)
