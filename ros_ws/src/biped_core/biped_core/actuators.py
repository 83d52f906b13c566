"""What stands between a torque command and the joints: a delay of whole ticks and the
actuators' saturation. Both belong to the plant (``plants``), so that the offline walks and
the ROS simulator apply them the same way; with neither, a command reaches the joints as it
is, bit for bit.
"""
from __future__ import annotations

from collections import deque

import numpy as np

MAX_DELAY_TICKS = 1000          # the longest torque delay: a second at 1 kHz


class Actuators:
    """The torque the joints get for a command: the command of ``delay_ticks`` ticks ago
    (the first command of a run fills the line: a drive holds what it has), clipped to
    +-``limit`` when ``saturate`` (each clipped tick counted).

    ``free_running`` (a probability p) is instead the drive of the free-running ROS
    simulator: a step's first command acts at once (it arms the drives, the clock having
    waited for it), and from then on each tick's torque is the previous tick's command (the
    answer to the state published one tick before: a computation delay of one tick), or,
    with probability p (a deadline miss, seeded by ``seed``, counted), the command before
    that one. ``forced_misses`` holds (step, tick of the step) pairs at which the
    free-running drives miss whatever the draw (a study's single misses, ``miss_study``):
    steps count from 1 at the run's start, ticks from 0 at the step's start, and from tick
    2 on there is an older command to hold."""

    def __init__(self, delay_ticks: int = 0, saturate: bool = False, limit: float = np.inf,
                 free_running: float | None = None, seed: int = 0):
        if delay_ticks < 0:
            raise ValueError("a torque delay is a number of ticks >= 0")
        if free_running is not None and delay_ticks:
            raise ValueError("the free-running drives have a delay of their own")
        self.delay_ticks = int(delay_ticks)
        self.free_running, self.seed = free_running, int(seed)
        self.missed = 0                         # deadline misses since the run began
        self.forced_misses: frozenset = frozenset()
        self._step, self._step_tick = 1, 0      # where the free-running drives are
        self._rng = np.random.default_rng(self.seed)
        self.saturate = bool(saturate)
        self.limit = float(limit)
        self.saturated = 0                      # clipped ticks since the counter was read
        self._line: deque = deque()

    @property
    def passthrough(self) -> bool:
        return self.delay_ticks == 0 and not self.saturate and self.free_running is None

    def restart(self) -> None:
        """A new run: no command in the line."""
        self._line.clear()
        self.saturated = 0
        self.missed = 0
        self._step, self._step_tick = 1, 0
        self._rng = np.random.default_rng(self.seed)

    def apply(self, u: np.ndarray) -> np.ndarray:
        """The torque the joints get this tick for the command ``u``."""
        if self.passthrough:
            return u
        if self.free_running is not None:
            u = self._free_running(u)
        elif self.delay_ticks:
            if not self._line:
                self._line.extend([u] * self.delay_ticks)
            self._line.append(u)
            u = self._line.popleft()
        if self.saturate and np.any(np.abs(u) > self.limit):
            self.saturated += 1
            u = np.clip(u, -self.limit, self.limit)
        return u

    def _free_running(self, u: np.ndarray) -> np.ndarray:
        line = self._line                       # the step's last two commands
        tick = (self._step, self._step_tick)
        self._step_tick += 1
        if not line:
            out = u                             # the step's first command, at once
        elif len(line) == 1 or (self._rng.random() >= self.free_running
                                and tick not in self.forced_misses):
            out = line[-1]                      # the answer to the previous tick's state
        else:
            out = line[-2]                      # it came late: the drives hold the older one
            self.missed += 1
        line.append(u)
        if len(line) > 2:
            line.popleft()
        return out

    def switch_stance(self, old: int, new: int) -> None:
        """An impact: the commands still in the line act on the same physical joints, now
        in the new stance's convention (``model.relabel_torque``)."""
        from .model import relabel_torque
        if self.free_running is not None:       # the clock waits for the step's first command
            self._line.clear()
            self._step, self._step_tick = self._step + 1, 0
            return
        self._line = deque(relabel_torque(u, old, new) for u in self._line)

    def take_saturated(self) -> int:
        """The clipped ticks counted since the last call (a step's count)."""
        n, self.saturated = self.saturated, 0
        return n
