"""Locations of the data files shipped with the package."""
from __future__ import annotations

import os
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from .errors import ConfigError

DATA_DIR = Path(str(resources.files("biped_core") / "data")).resolve()
DEFAULT_PARAMS_FILE = DATA_DIR / "robot.yaml"
DEFAULT_LIBRARY_FILE = DATA_DIR / "gait_library.yaml"
LIBRARY_SPEC_FILE = DATA_DIR / "gait_library_spec.yaml"
PAPER_RESULTS_FILE = DATA_DIR / "paper_results.yaml"


def paper_experiment() -> dict:
    """The section-4 experiment of the paper (gait, perturbation, steps): the defaults of
    ``biped simulate`` and what the reproduction and the benchmarks walk."""
    return read_yaml(PAPER_RESULTS_FILE, "paper results")["experiment"]


def in_package_data(path: str | Path) -> bool:
    """Whether ``path`` is one of the package's shipped data files (or inside that folder)."""
    try:
        Path(path).resolve().relative_to(DATA_DIR)
        return True
    except ValueError:
        return False


def output_dir(path: str | Path, what: str = "output folder") -> Path:
    """Create the folder ``path`` (and its parents) or raise ConfigError saying why not; a
    long computation calls this before it starts, so that its result has a place to go."""
    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot create the {what} {p}: {exc.strerror or exc}") from None
    try:
        probe = p / f".write-test-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ConfigError(f"cannot write into the {what} {p}: creating a file there fails "
                          f"({exc.strerror or exc})") from None
    return p


def output_file(path: str | Path, what: str = "output file") -> Path:
    """Check that ``path`` can be written (its folder exists or can be made, and it is not a
    folder) before a long computation starts; raise ConfigError otherwise."""
    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"cannot write the {what} {p}: it is a folder")
    output_dir(p.parent if str(p.parent) else ".", f"folder of the {what}")
    if p.exists() and not os.access(p, os.W_OK):
        raise ConfigError(f"cannot write the {what} {p}: permission denied")
    return p


# libyaml's parser where PyYAML was built with it: the same documents, about ten times
# faster than the pure-Python one on the gait library (0.4 s), which every node, every
# launch and every command reads.
_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def parse_yaml(text: str) -> Any:
    """``yaml.safe_load`` of ``text``, with libyaml's parser where there is one."""
    return yaml.load(text, Loader=_YAML_LOADER)


def read_yaml(path: str | Path, what: str) -> Any:
    """Parse a YAML file or raise ConfigError naming it."""
    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"cannot read {what} {p}: it is a folder")
    try:
        return parse_yaml(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"cannot read {what} {p}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{what} {p}: not a text file (not UTF-8)") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{what} {p}: not valid YAML: {yaml_problem(exc)}") from None


def yaml_problem(exc) -> str:
    """A YAML error in one line: what is wrong and where."""
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    return f"{problem}{where}"
