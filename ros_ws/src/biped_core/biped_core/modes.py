"""The named choices of the core, as enums (they compare equal to their strings, so they
travel through JSON, YAML and ROS parameters unchanged)."""
from __future__ import annotations

from enum import IntEnum, StrEnum


class SimMode(StrEnum):
    """How a step is integrated: the analysis mode, or the zero-order hold of the ROS loop."""

    CONTINUOUS = "continuous"
    SAMPLED = "sampled"


class Engine(StrEnum):
    """What integrates the plant (``plants``): the design model, or MuJoCo."""

    RIGID = "rigid"                  # the design model: Pinocchio, the rigid impact map
    MUJOCO = "mujoco"                # a free-floating robot on MuJoCo's soft contact
    MUJOCO_PINNED = "mujoco-pinned"  # MuJoCo's dynamics on the model's own tree, rigid impact


class StepMode(StrEnum):
    """Which output a step walks under."""

    EVENT = "event"              # event-based output of eq. (12) with beta_k
    TRANSITION = "transition"    # transition output of eq. (23) with xi
    NOMINAL = "nominal"          # the gait's own h_d of eq. (8) (naive-switch baseline)


class Convergence(StrEnum):
    """What a walk converges to: the gait's known orbit, or an orbit of the plant's own."""

    REFERENCE = "reference"      # ||x_k - x_ref|| below the tolerance: the design model's orbit
    STEP = "step-to-step"        # ||x_k - x_{k-1}|| below it: the plant's own orbit, if any


class Phase(StrEnum):
    """Where a walk stands with respect to a transition request."""

    WALKING = "walking"          # on a gait, no transition under way
    WAITING = "waiting"          # accepted, waiting for convergence to start the next hop
    CONVERGING = "converging"    # a transition step walked, converging to the new gait


class StepEnd(StrEnum):
    """How a step of the plant ends (besides a fall's reason, which says why)."""

    IMPACT = "impact"            # the swing foot reached the switching surface
    THETA_STOP = "theta_stop"    # theta reached a set value (a virtual continuation)
    FALL = "fall"                # the robot fell (``TickResult.reason`` says why)


class RunStatus(IntEnum):
    """The simulator's status of a run: the constants of biped_interfaces/SimStatus (a test
    checks that the two agree), for code that reads them without ROS."""

    IDLE = 0
    RUNNING = 1
    FALLEN = 2
    CONSTRAINT_VIOLATED = 3
    LOCKSTEP_TIMEOUT = 4
    STEP_LIMIT = 5
    PAUSED = 6
    FAULT = 7
    FOREIGN_TRAFFIC = 8


class Baseline(StrEnum):
    """The comparisons of section 4 that walk a switch without the transition controller."""

    DIRECT = "direct"            # event-based output toward the new gait from the actual state
    NAIVE = "naive"              # the new gait's fixed h_d


def choice(enum: type[StrEnum], value, what: str):
    """``value`` as a member of ``enum``, or InputError naming the choices."""
    from .errors import InputError
    try:
        return enum(value)
    except ValueError:
        raise InputError(f"unknown {what} {value!r}; expected one of "
                         f"{', '.join(m.value for m in enum)}") from None
