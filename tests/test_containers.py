"""The container files (fast, no container: make container-test builds and runs them): no
version in them disagrees with requirements.txt, and the image is set up by make setup."""
from __future__ import annotations

import re

import yaml

from conftest import ROOT

DOCKER = ROOT / "docker"
PIN = re.compile(r"(?<![\w.-])([A-Za-z0-9][A-Za-z0-9_.-]*)\s*==\s*([0-9][\w.+!-]*)")


def requirements() -> dict[str, str]:
    pins = {}
    for line in (ROOT / "requirements.txt").read_text().splitlines():
        m = PIN.match(line.strip())
        if m:
            pins[m.group(1).lower().replace("_", "-")] = m.group(2)
    return pins


def test_no_container_file_names_a_version_requirements_txt_does_not():
    pins = requirements()
    assert len(pins) > 50
    files = sorted(p for p in DOCKER.iterdir() if p.is_file())
    assert {"Dockerfile", "Dockerfile.ros-official", "compose.yaml"} <= {p.name for p in files}
    wrong = []
    for f in files:
        for name, version in PIN.findall(f.read_text()):
            if pins.get(name.lower().replace("_", "-")) != version:
                wrong.append(f"{f.name}: {name}=={version} (requirements.txt: "
                             f"{pins.get(name.lower())})")
    assert wrong == []


def test_the_image_is_set_up_by_make_setup_and_the_compose_file_runs_every_node():
    text = (DOCKER / "Dockerfile").read_text()
    assert "make setup" in text and "bookworm" in text
    compose = yaml.safe_load((DOCKER / "compose.yaml").read_text())
    commands = {name: " ".join(map(str, s["command"])) for name, s in
                compose["services"].items()}
    for exe in ("biped_sim_node", "controller_node", "gait_manager_node", "biped_recorder"):
        assert any("/lib/" in c and c.split()[0].endswith(exe) for c in commands.values()), exe
    assert any("biped-ros scenario" in c for c in commands.values())
