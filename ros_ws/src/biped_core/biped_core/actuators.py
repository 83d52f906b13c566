"""What stands between a torque command and the joints: a delay of whole ticks and the
actuators' saturation. Both belong to the plant (``plants``), so that the offline walks and
the ROS simulator apply them the same way; with neither, a command reaches the joints as it
is, bit for bit.
"""
from __future__ import annotations

from collections import deque

import numpy as np


class Actuators:
    """The torque the joints get for a command: the command of ``delay_ticks`` ticks ago
    (the first command of a run fills the line: a drive holds what it has), clipped to
    +-``limit`` when ``saturate`` (each clipped tick counted)."""

    def __init__(self, delay_ticks: int = 0, saturate: bool = False, limit: float = np.inf):
        if delay_ticks < 0:
            raise ValueError("a torque delay is a number of ticks >= 0")
        self.delay_ticks = int(delay_ticks)
        self.saturate = bool(saturate)
        self.limit = float(limit)
        self.saturated = 0                      # clipped ticks since the counter was read
        self._line: deque = deque()

    @property
    def passthrough(self) -> bool:
        return self.delay_ticks == 0 and not self.saturate

    def restart(self) -> None:
        """A new run: no command in the line."""
        self._line.clear()
        self.saturated = 0

    def apply(self, u: np.ndarray) -> np.ndarray:
        """The torque the joints get this tick for the command ``u``."""
        if self.passthrough:
            return u
        if self.delay_ticks:
            if not self._line:
                self._line.extend([u] * self.delay_ticks)
            self._line.append(u)
            u = self._line.popleft()
        if self.saturate and np.any(np.abs(u) > self.limit):
            self.saturated += 1
            u = np.clip(u, -self.limit, self.limit)
        return u

    def switch_stance(self, old: int, new: int) -> None:
        """An impact: the commands still in the line act on the same physical joints, now
        in the new stance's convention (``model.relabel_torque``)."""
        from .model import relabel_torque
        self._line = deque(relabel_torque(u, old, new) for u in self._line)

    def take_saturated(self) -> int:
        """The clipped ticks counted since the last call (a step's count)."""
        n, self.saturated = self.saturated, 0
        return n
