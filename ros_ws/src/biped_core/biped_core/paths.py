"""Locations of the data files shipped with the package."""
from __future__ import annotations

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


def read_yaml(path: str | Path, what: str) -> Any:
    """Parse a YAML file or raise ConfigError naming it."""
    p = Path(path)
    try:
        return yaml.safe_load(p.read_text())
    except OSError as exc:
        raise ConfigError(f"cannot read {what} {p}: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{what} {p}: not valid YAML: {exc}") from None
