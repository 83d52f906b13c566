"""Parameters of the robot, the controller and the limits, read from one YAML file.

The shipped file is ``biped_core/data/robot.yaml``; every number of docs/model.md lives
there and nowhere else. ``load_params(path)`` reads another file with the same
schema (for a user's own robot).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import ConfigError
from .paths import DEFAULT_PARAMS_FILE, read_yaml


@dataclass(frozen=True)
class RobotParams:
    """Structural parameters (docs/model.md): point masses, no rotational inertia."""

    g: float
    L1: float
    L2: float
    W: float
    L3: float
    m1: float
    m2: float
    m3: float

    @property
    def total_mass(self) -> float:
        return 2.0 * (self.m1 + self.m2) + self.m3


@dataclass(frozen=True)
class ControlParams:
    """Output PD gains of eqs. (11) and (22) and the control rate of the sampled loop."""

    Kp: float
    Kd: float
    epsilon: float
    control_rate: float


@dataclass(frozen=True)
class DlqrWeight:
    name: str
    Q: float
    R: float


@dataclass(frozen=True)
class FeedbackParams:
    """Table 1 weights, the epsilon of Algorithm 1 and the convergence tolerance."""

    dlqr: tuple[DlqrWeight, ...]
    algorithm_epsilon: float
    convergence_tol: float


@dataclass(frozen=True)
class Limits:
    """Physical limits of the ground and the actuators, and fall thresholds."""

    mu: float
    torque: float
    hip_height_min: float
    step_time_factor: float


@dataclass(frozen=True)
class DesignMargins:
    """Margins the periodic-gait design of eq. (10) keeps from its physical constraints."""

    swing_clearance: float
    min_normal_force: float
    min_theta_dot: float
    min_liftoff_velocity: float


@dataclass(frozen=True)
class Params:
    robot: RobotParams
    control: ControlParams
    feedback: FeedbackParams
    transition_delta: float
    transition_torque_envelope: float
    limits: Limits
    design: DesignMargins
    source: str = field(default="", compare=False)


def _section(doc: dict, name: str, path: str) -> dict:
    sec = doc.get(name)
    if not isinstance(sec, dict):
        raise ConfigError(f"{path}: missing section '{name}'")
    return sec


def number_field(sec: dict, key: str, where: str) -> float:
    """The finite number ``sec[key]`` of a data file, or a ConfigError naming it."""
    if key not in sec:
        raise ConfigError(f"{where}: missing field '{key}'")
    try:
        val = float(sec[key])
    except (TypeError, ValueError):
        raise ConfigError(f"{where}.{key}: expected a number, got {sec[key]!r}") from None
    if not math.isfinite(val):
        raise ConfigError(f"{where}.{key}: not finite")
    return val


def _positive(sec: dict, key: str, where: str, allow_zero: bool = False) -> float:
    val = number_field(sec, key, where)
    if val < 0 or (val == 0 and not allow_zero):
        raise ConfigError(f"{where}.{key}: expected a positive finite number, got {val!r}")
    return val


def parse_params(doc: Any, path: str = "<params>") -> Params:
    """Validate a parsed YAML document and build ``Params``; raise ConfigError if malformed."""
    if not isinstance(doc, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level")
    r = _section(doc, "robot", path)
    robot = RobotParams(**{k: _positive(r, k, f"{path}:robot") for k in
                           ("g", "L1", "L2", "W", "L3", "m1", "m2", "m3")})
    c = _section(doc, "control", path)
    control = ControlParams(**{k: _positive(c, k, f"{path}:control") for k in
                               ("Kp", "Kd", "epsilon", "control_rate")})
    f = _section(doc, "feedback", path)
    rows = f.get("dlqr")
    if not isinstance(rows, list) or not rows:
        raise ConfigError(f"{path}:feedback.dlqr: expected a non-empty list of {{name, Q, R}}")
    weights = []
    for i, row in enumerate(rows):
        if not isinstance(row, dict) or "name" not in row:
            raise ConfigError(f"{path}:feedback.dlqr[{i}]: expected {{name, Q, R}}")
        where = f"{path}:feedback.dlqr[{i}]"
        weights.append(DlqrWeight(str(row["name"]), _positive(row, "Q", where),
                                  _positive(row, "R", where)))
    feedback = FeedbackParams(tuple(weights), _positive(f, "algorithm_epsilon", f"{path}:feedback"),
                              _positive(f, "convergence_tol", f"{path}:feedback"))
    t = _section(doc, "transition", path)
    lim = _section(doc, "limits", path)
    limits = Limits(**{k: _positive(lim, k, f"{path}:limits") for k in
                       ("mu", "torque", "hip_height_min", "step_time_factor")})
    d = _section(doc, "design", path)
    design = DesignMargins(**{k: _positive(d, k, f"{path}:design") for k in
                              ("swing_clearance", "min_normal_force", "min_theta_dot",
                               "min_liftoff_velocity")})
    return Params(robot, control, feedback, _positive(t, "delta", f"{path}:transition"),
                  _positive(t, "torque_envelope", f"{path}:transition"), limits, design,
                  source=path)


def load_params(path: str | Path | None = None) -> Params:
    """Read a parameter file (default: the shipped ``robot.yaml``)."""
    p = Path(path) if path is not None else DEFAULT_PARAMS_FILE
    doc = read_yaml(p, "parameter file")
    return parse_params(doc, str(p))
