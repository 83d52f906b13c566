"""Physical validity of a walk: the constraints of a step, defined once.

A step of the hybrid model (7) is physically valid when, along the whole step,

* the stance foot stays on the ground: the normal force F_n > 0;
* it does not slip: |F_t| <= mu F_n (Coulomb friction);
* the swing foot stays above the ground between lift-off and touchdown;
* the old stance foot lifts off after the impact that ends the step (its vertical velocity
  just after the impact is > 0);
* the robot walks forward: theta_dot > 0;
* every actuator stays within its torque limit: |u_i| <= u_max;
* and, where an engine can measure them (MuJoCo's contact: ``plants``), the stance foot's
  contact point slides at most ``max_slip`` and the foot turns at most ``max_stance_yaw``
  over the step.

These are the "physical constraints" of eqs. (10), (25)-(26). Every consumer (the step
records and walk summaries, ``biped simulate`` and ``biped transition simulate``, the
robustness map, gait and transition design, the ROS simulator and ``biped report``)
evaluates them through this module; the limits mu and u_max are those of the parameter
file (``limits.mu``, ``limits.torque``).

Each constraint reduces a step to one value (the extreme of its quantity over the step)
and compares it with a limit: a ``Margin`` has a name, a value and a limit, so that a
violation reads "step 2: normal force -25.8 N <= 0".
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .model import NQ, PHASE_ROW

NORMAL_FORCE = "normal force"
FRICTION = "friction ratio"
SWING_FOOT = "swing-foot height"
LIFTOFF = "lift-off velocity"
THETA_DOT = "theta_dot"
TORQUE = "torque"
SLIP = "stance slip"
STANCE_YAW = "stance yaw"

# The share of the step at each end in which the swing foot is still leaving the ground or
# already landing: the middle of the step is where a foot that scuffs the ground shows.
# Below the ground anywhere strictly inside the step is a violation all the same.
SWING_WINDOW = (0.05, 0.95)


@dataclass(frozen=True)
class Constraint:
    """One physical constraint: ``value > limit`` (a lower bound) or ``value <= limit``."""

    name: str
    key: str            # the name of its value in JSON summaries and the library file
    unit: str
    lower: bool
    meaning: str

    def met(self, value: float, limit: float) -> bool:
        if not math.isfinite(value):
            return False
        return value > limit if self.lower else value <= limit


CONSTRAINTS = {c.name: c for c in (
    Constraint(NORMAL_FORCE, "min_normal_force", "N", True,
               "the stance foot stays on the ground"),
    Constraint(FRICTION, "max_friction_ratio", "", False, "the stance foot does not slip"),
    Constraint(SWING_FOOT, "min_swing_height", "m", True,
               "the swing foot stays above the ground"),
    Constraint(THETA_DOT, "min_theta_dot", "rad/s", True, "the robot walks forward"),
    Constraint(LIFTOFF, "liftoff_velocity", "m/s", True,
               "the old stance foot lifts off after the impact"),
    Constraint(TORQUE, "peak_torque", "N m", False,
               "every actuator stays within its torque limit"),
    Constraint(SLIP, "stance_slip", "m", False,
               "the stance foot's contact point does not slide over the step"),
    Constraint(STANCE_YAW, "stance_yaw", "rad", False,
               "the stance foot does not turn over the step"),
)}


# The constraints every step of the design model is judged by (the engine-measured ones, slip
# and yaw, come on top where an engine measures them).
MODEL_CONSTRAINTS = (NORMAL_FORCE, FRICTION, SWING_FOOT, THETA_DOT, LIFTOFF, TORQUE)


@dataclass(frozen=True)
class PhysicalLimits:
    """The limits of the constraints: mu of the ground, u_max of the actuators, and the slip
    and turn of a stance foot (the ``mujoco`` section; inf without one)."""

    mu: float
    torque: float
    slip: float = math.inf
    stance_yaw: float = math.inf

    @classmethod
    def from_params(cls, params) -> "PhysicalLimits":
        mj = params.mujoco
        return cls(params.limits.mu, params.limits.torque,
                   mj.max_slip if mj else math.inf, mj.max_stance_yaw if mj else math.inf)

    def limit(self, name: str) -> float:
        return {FRICTION: self.mu, TORQUE: self.torque, SLIP: self.slip,
                STANCE_YAW: self.stance_yaw}.get(name, 0.0)


@dataclass(frozen=True)
class Margin:
    """How one step (or one tick) stands against one constraint."""

    constraint: str
    value: float
    limit: float

    @property
    def met(self) -> bool:
        return CONSTRAINTS[self.constraint].met(self.value, self.limit)

    def slack(self, extra: float = 0.0) -> float:
        """Distance from the limit moved inward by ``extra``: > 0 when the constraint holds
        with ``extra`` to spare (the inequality form used by the design optimizers)."""
        c = CONSTRAINTS[self.constraint]
        if not np.isfinite(self.value):
            return -1.0
        return self.value - self.limit - extra if c.lower else self.limit - extra - self.value

    def message(self, step: int | None = None) -> str:
        c = CONSTRAINTS[self.constraint]
        op = ("<=" if c.lower else ">") if not self.met else (">" if c.lower else "<=")
        unit = f" {c.unit}" if c.unit else ""
        head = f"step {step}: " if step is not None else ""
        return f"{head}{c.name} {self.value:.4g}{unit} {op} {self.limit:g}"

    def as_dict(self, step: int | None = None) -> dict:
        out = {"constraint": self.constraint, "value": self.value, "limit": self.limit}
        return {"step": step, **out} if step is not None else out


# ---- the quantities, over one sample or a whole step --------------------------------------
def contact_values(grf: np.ndarray) -> tuple[float, float]:
    """(lowest normal force, highest friction ratio) over rows [F_x, F_y, F_z] of contact
    forces (or one such row). The friction ratio |F_t| / F_n is taken where the foot
    presses (F_n > 0); where it does not, the normal-force constraint is the one broken."""
    if grf.ndim == 1:                                   # one tick: plain floats
        fx, fy, fn = float(grf[0]), float(grf[1]), float(grf[2])
        return fn, (math.hypot(fx, fy) / fn if fn > 0 else math.inf)
    fn = grf[:, 2]
    pressing = fn > 0
    ratio = (np.hypot(grf[pressing, 0], grf[pressing, 1]) / fn[pressing]).max() \
        if np.any(pressing) else np.inf
    return float(fn.min()), float(ratio)


def torque_value(u: np.ndarray) -> float:
    """The largest |u_i| over the rows of ``u`` (or over one torque vector) [N m]."""
    return float(np.abs(u).max()) if np.size(u) else 0.0


def theta_dot_values(x: np.ndarray) -> np.ndarray:
    """theta_dot = -dq1 - dq3/2 at each row [q, dq] of ``x``."""
    return np.atleast_2d(x)[:, NQ:] @ PHASE_ROW


def swing_height_value(t: np.ndarray, z_sw: np.ndarray) -> float | None:
    """The lowest swing-foot height between lift-off and touchdown [m].

    The swing foot leaves the ground at t = 0 and touches it at the impact, so only the
    samples strictly inside the step count. Within the first and the last 5 % the foot is
    still near the ground by construction; there the value only says whether it went below
    (a negative height). Otherwise it is the lowest height over the middle of the step."""
    t, z = np.asarray(t, float), np.asarray(z_sw, float)
    if len(t) < 3:
        return None                          # no sample inside the step: nothing to judge
    inner = z[1:-1]
    if inner.min() <= 0.0:
        return float(inner.min())
    lo, hi = SWING_WINDOW
    duration = t[-1]
    mid = (t > lo * duration) & (t < hi * duration)
    return float(z[mid].min()) if np.any(mid) else float(inner.min())


def step_values(t, x, u, grf, z_sw, liftoff: float | None) -> dict[str, float]:
    """The value of each constraint over one step (``liftoff``: None if it did not impact)."""
    fn, ratio = contact_values(grf)
    out = {NORMAL_FORCE: fn, FRICTION: ratio, THETA_DOT: float(theta_dot_values(x).min()),
           TORQUE: torque_value(u)}
    swing = swing_height_value(t, z_sw)
    if swing is not None:
        out[SWING_FOOT] = swing
    if liftoff is not None:
        out[LIFTOFF] = float(liftoff)
    return out


def keyed(values: dict[str, float]) -> dict[str, float]:
    """``values`` under their JSON names (min_normal_force, max_friction_ratio, ...)."""
    return {CONSTRAINTS[name].key: v for name, v in values.items()}


def margins(values: dict[str, float], limits: PhysicalLimits) -> list[Margin]:
    """One ``Margin`` per constraint present in ``values``, in the order of CONSTRAINTS."""
    return [Margin(name, float(values[name]), limits.limit(name))
            for name in CONSTRAINTS if name in values]


def violations(values: dict[str, float], limits: PhysicalLimits) -> list[Margin]:
    """The margins of ``values`` that break their constraint."""
    out = []
    for name, c in CONSTRAINTS.items():
        if name in values and not c.met(values[name], lim := limits.limit(name)):
            out.append(Margin(name, float(values[name]), lim))
    return out


def tick_values(grf: np.ndarray, u: np.ndarray) -> dict[str, float]:
    """The constraints one lockstep tick can judge by itself: contact and torque."""
    fn, ratio = contact_values(grf)
    return {NORMAL_FORCE: fn, FRICTION: ratio, TORQUE: torque_value(u)}


@dataclass
class Verdict:
    """The physical verdict of a walk: which steps broke which constraint."""

    per_step: list[list[Margin]]

    @property
    def valid(self) -> bool:
        return not any(self.per_step)

    @property
    def first(self) -> tuple[int, Margin] | None:
        for k, vs in enumerate(self.per_step, 1):
            if vs:
                return k, vs[0]
        return None

    def messages(self) -> list[list[str]]:
        return [[m.message(k) for m in vs] for k, vs in enumerate(self.per_step, 1)]

    def summary(self) -> dict:
        """The JSON fields of a walk: ``violations_per_step``, ``first_violation``,
        ``physically_valid``."""
        first = self.first
        return {"violations_per_step": self.messages(),
                "first_violation": first[1].as_dict(first[0]) if first else None,
                "physically_valid": self.valid}
