"""Parameters of the robot, the controller and the limits, read from one YAML file.

The shipped file is ``biped_core/data/robot.yaml``; every number of docs/model.md lives
there and nowhere else. ``load_params(path)`` reads another file with the same
schema (for a user's own robot).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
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
    settle_tol: float
    settle_steps: int           # the shortest run of settled steps a walk judged by
                                # settle_tol ends with (``walking.converged_at``)

    def settling(self, noisy: bool) -> tuple[float, int]:
        """The tolerance a walk's convergence is judged by, and the shortest run of settled
        steps it must end with: under noise or deadline misses the settle tolerance over
        ``settle_steps``, else the convergence tolerance, where one step suffices."""
        return (self.settle_tol, self.settle_steps) if noisy else (self.convergence_tol, 1)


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
class MujocoParams:
    """The MuJoCo engines' own settings (the ``mujoco`` section): timesteps, contact, limits."""

    point_inertia: float
    pinned_integrator: str
    pinned_timestep: float
    integrator: str
    timestep: float
    foot_radius: float
    solref: tuple[float, float]
    solimp: tuple[float, float, float]
    condim: int
    torsional_friction: float
    rolling_friction: float
    impratio: float
    touchdown_depth: float
    max_slip: float
    max_stance_yaw: float


@dataclass(frozen=True)
class Params:
    robot: RobotParams
    control: ControlParams
    feedback: FeedbackParams
    transition_delta: float
    transition_torque_envelope: float
    limits: Limits
    design: DesignMargins
    mujoco: MujocoParams | None = None
    source: str = field(default="", compare=False)

    def require_mujoco(self) -> MujocoParams:
        """The ``mujoco`` section, or ConfigError: a parameter file without it cannot run the
        MuJoCo engines."""
        if self.mujoco is None:
            raise ConfigError(f"{self.source or 'the parameter file'}: no 'mujoco' section; the "
                              f"MuJoCo engines need one (see the shipped robot.yaml)")
        return self.mujoco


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


def _count(sec: dict, key: str, where: str) -> int:
    if key not in sec:
        raise ConfigError(f"{where}: missing field '{key}'")
    val = sec[key]
    if isinstance(val, bool) or not isinstance(val, int) or val < 1:
        raise ConfigError(f"{where}.{key}: expected an integer >= 1, got {val!r}")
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
                              _positive(f, "convergence_tol", f"{path}:feedback"),
                              _positive(f, "settle_tol", f"{path}:feedback"),
                              _count(f, "settle_steps", f"{path}:feedback"))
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
                  _mujoco(doc.get("mujoco"), f"{path}:mujoco"), source=path)


INTEGRATORS = ("Euler", "RK4", "implicit", "implicitfast")


def _numbers(sec: dict, key: str, where: str, n: int) -> tuple[float, ...]:
    vals = sec.get(key)
    if not isinstance(vals, list) or len(vals) != n:
        raise ConfigError(f"{where}.{key}: expected a list of {n} numbers")
    return tuple(_positive({key: v}, key, where) for v in vals)


def _mujoco(m: Any, where: str) -> MujocoParams | None:
    if m is None:
        return None
    if not isinstance(m, dict):
        raise ConfigError(f"{where}: expected a mapping")
    for key in ("integrator", "pinned_integrator"):
        if m.get(key) not in INTEGRATORS:
            raise ConfigError(f"{where}.{key}: expected one of {', '.join(INTEGRATORS)}, "
                              f"got {m.get(key)!r}")
    condim = m.get("condim")
    if condim not in (1, 3, 4, 6):
        raise ConfigError(f"{where}.condim: expected 1, 3, 4 or 6, got {condim!r}")
    pos = {k: _positive(m, k, where) for k in (
        "point_inertia", "pinned_timestep", "timestep", "foot_radius", "torsional_friction",
        "rolling_friction", "impratio", "touchdown_depth", "max_slip", "max_stance_yaw")}
    return MujocoParams(integrator=m["integrator"], pinned_integrator=m["pinned_integrator"],
                        condim=int(condim), solref=_numbers(m, "solref", where, 2),
                        solimp=_numbers(m, "solimp", where, 3), **pos)


# ---- the plant's own parameters (model error) -----------------------------------------------
PLANT_KEYS = ("g", "L1", "L2", "W", "L3", "m1", "m2", "m3", "mu")


def plant_value(params: Params, name: str) -> float:
    """One parameter a plant may have of its own: a structural one, or the friction mu."""
    return params.limits.mu if name == "mu" else getattr(params.robot, name)


def with_plant_values(params: Params, values: dict[str, float]) -> Params:
    """``params`` with some of ``PLANT_KEYS`` replaced (each a positive finite number)."""
    robot = {k: float(v) for k, v in values.items() if k != "mu"}
    out = replace(params, robot=replace(params.robot, **robot)) if robot else params
    if "mu" in values:
        out = replace(out, limits=replace(out.limits, mu=float(values["mu"])))
    return out


def parse_overlay(doc: Any, where: str) -> dict[str, float]:
    """A robot.yaml overlay (``robot:`` with any of g, L1, L2, W, L3, m1, m2, m3, and
    ``limits:`` with mu) as {name: value}; ConfigError for anything else."""
    if not isinstance(doc, dict) or not doc:
        raise ConfigError(f"{where}: expected a mapping with 'robot' and/or 'limits'")
    unknown = set(doc) - {"robot", "limits"}
    if unknown:
        raise ConfigError(f"{where}: a plant overlay has only 'robot' (any of "
                          f"{', '.join(PLANT_KEYS[:-1])}) and 'limits' (mu); got "
                          f"{', '.join(sorted(map(str, unknown)))}")
    out = {}
    for sec, allowed in (("robot", PLANT_KEYS[:-1]), ("limits", ("mu",))):
        part = doc.get(sec) or {}
        if not isinstance(part, dict):
            raise ConfigError(f"{where}:{sec}: expected a mapping")
        bad = set(part) - set(allowed)
        if bad:
            raise ConfigError(f"{where}:{sec}: a plant overlay may set only "
                              f"{', '.join(allowed)}; got {', '.join(sorted(map(str, bad)))}")
        out.update({k: _positive(part, k, f"{where}:{sec}") for k in part})
    return out


def load_overlay(path: str | Path) -> dict[str, float]:
    """The plant overlay file ``path`` as {name: value}."""
    return parse_overlay(read_yaml(path, "plant parameter file"), str(path))


def parse_model_error(items) -> dict[str, float]:
    """``["m3=+0.10", "L1=-0.05"]`` as {name: relative error}; InputError names a bad item.
    A relative error must lie in (-1, 10): the parameter stays positive."""
    from .errors import InputError
    out: dict[str, float] = {}
    for item in items or []:
        name, sep, rel = str(item).partition("=")
        name = name.strip()
        if not sep or name not in PLANT_KEYS:
            raise InputError(f"--model-error {item!r}: expected NAME=REL with NAME one of "
                             f"{', '.join(PLANT_KEYS)}")
        try:
            val = float(rel)
        except ValueError:
            raise InputError(f"--model-error {item!r}: {rel!r} is not a number") from None
        if not (math.isfinite(val) and -1.0 < val < 10.0):
            raise InputError(f"--model-error {item!r}: a relative error must lie in (-1, 10)")
        if name in out:
            raise InputError(f"--model-error: {name} is given twice")
        out[name] = val
    return out


def load_params(path: str | Path | None = None) -> Params:
    """Read a parameter file (default: the shipped ``robot.yaml``)."""
    p = Path(path) if path is not None else DEFAULT_PARAMS_FILE
    doc = read_yaml(p, "parameter file")
    return parse_params(doc, str(p))
