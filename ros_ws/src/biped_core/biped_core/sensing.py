"""What the controller and the supervisor see of the plant: its state, with seeded
measurement noise when asked (``Sensor``).

The noise is Gaussian, independent per component and per measurement: sigma ``angle`` [rad]
on q1..q8 and ``rate`` [rad/s] on dq1..dq8. It acts on the sensor path only (the state the
controller computes its torque from at every tick, the x+ its output is built from, the x-
the supervisor plans the next step from); the plant itself, and its physical verdict, keep
the true state. A sensor without noise returns the state itself, so that a walk without
noise is bit-identical to one that never had a sensor.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .model import NQ, NX

MAX_SIGMA = 1.0             # [rad, rad/s]: far beyond what any walk here survives


@dataclass(frozen=True)
class NoiseSpec:
    """Measurement noise: sigma of the angles [rad] and of the rates [rad/s], and the seed."""

    angle: float = 0.0
    rate: float = 0.0
    seed: int = 0

    def __post_init__(self):
        for name, v in (("angle", self.angle), ("rate", self.rate)):
            if not (math.isfinite(v) and 0.0 <= v <= MAX_SIGMA):
                raise InputError(f"the {name} noise sigma must lie in [0, {MAX_SIGMA:g}], "
                                 f"got {v!r}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise InputError(f"the noise seed must be an integer >= 0, got {self.seed!r}")

    @property
    def active(self) -> bool:
        return self.angle > 0.0 or self.rate > 0.0

    def sensor(self, stream: int = 0) -> "Sensor":
        """A sensor drawing from its own seeded stream (``stream`` tells apart the sensors of
        one run, e.g. the controller's and the gait manager's)."""
        return Sensor(self, stream)


class Sensor:
    """``measure(x)``: x with the noise of its ``NoiseSpec`` added (x itself without)."""

    def __init__(self, spec: NoiseSpec | None = None, stream: int = 0):
        self.spec = spec or NoiseSpec()
        self._sigma = np.concatenate([np.full(NQ, self.spec.angle), np.full(NQ, self.spec.rate)])
        self._rng = np.random.default_rng([self.spec.seed, stream])

    @property
    def active(self) -> bool:
        return self.spec.active

    def measure(self, x: np.ndarray) -> np.ndarray:
        if not self.spec.active:
            return x
        return x + self._sigma * self._rng.standard_normal(NX)
