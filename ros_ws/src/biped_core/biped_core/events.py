"""The events that end a step of the hybrid model (7), located on the solver's dense output.

The step ends at the switching surface S = {z_sw = 0, x_sw > 0, foot moving down}. The
crossing while the foot leaves the ground behind the stance foot (x_sw < 0) is masked by
the event function z_sw + max(0, -x_sw), continuous and equal to z_sw in front. The event
is located on the solver's dense output with Brent's method to |z_sw| < 1e-12 m.

A fall ends the step too: theta_dot <= 0 or a stance-hip height below the limit
(``StepSettings.hip_height_min``).
"""
from __future__ import annotations

from typing import Callable, Sequence

import numpy as np
from scipy.optimize import brentq

from .model import NQ, BipedModel, theta, theta_dot
from .records import IMPACT, THETA_STOP
from .settings import EVENT_XTOL, StepSettings


class Event:
    """A terminal event g(x) = 0 crossed downwards (g from > 0 to <= 0). ``of_points``: for
    an event of the robot's kinematics, g from the swing foot's position and the stance
    hip's height at x (``BipedModel.foot_and_hip``), the same value as g(x)."""

    def __init__(self, name: str, g: Callable[[np.ndarray], float],
                 of_points: Callable[[np.ndarray, float], float] | None = None):
        self.name, self.g, self.of_points = name, g, of_points


class StepEvents(list):
    """The events of a step (a list of ``Event``) and ``values``: all of them at one state."""

    def __init__(self, model: BipedModel, events: list[Event]):
        super().__init__(events)
        self.model = model

    def values(self, x: np.ndarray) -> list[float]:
        """Each event's g at x, as g(x) gives it, with the kinematics computed once."""
        foot, hip = self.model.foot_and_hip(x[:NQ])
        return [ev.g(x) if ev.of_points is None else ev.of_points(foot, hip) for ev in self]


def step_events(model: BipedModel, settings: StepSettings) -> StepEvents:
    """The events of a step of eq. (5): the impact on the switching surface S (unless
    ``settings.impact`` is off), the two falls, and ``theta_stop``."""
    def kinematic(name: str, of_points: Callable[[np.ndarray, float], float]) -> Event:
        """An event of the swing foot and the stance hip: g(x) from their positions at x."""
        return Event(name, lambda x: of_points(*model.foot_and_hip(x[:NQ])), of_points)

    events = [Event("theta_dot <= 0 (the robot stalls or walks backwards)",
                    lambda x: theta_dot(x[NQ:])),
              kinematic(f"stance hip below {settings.hip_height_min:.3f} m",
                        lambda _foot, hip: hip - settings.hip_height_min)]
    if settings.impact:
        events.insert(0, kinematic(IMPACT, lambda foot, _hip:
                                   float(foot[2] + max(0.0, -foot[0]))))
    if settings.theta_stop is not None:
        events.append(Event(THETA_STOP, lambda x: settings.theta_stop - theta(x[:NQ])))
    return StepEvents(model, events)


class EventCache:
    """The events of each distinct setting, built once per model."""

    def __init__(self, model: BipedModel):
        self.model = model
        self._cache: dict = {}

    def __call__(self, settings: StepSettings) -> list[Event]:
        key = (settings.hip_height_min, settings.theta_stop, settings.impact)
        if key not in self._cache:
            self._cache[key] = step_events(self.model, settings)
        return self._cache[key]


def locate(events: Sequence[Event], hits: list[int], dense, t0: float, t1: float,
           y1: np.ndarray):
    """The first of the events ``hits`` crossed on [t0, t1]: (event, time, state), located on
    the dense output with Brent's method. Where the interpolant does not cross although the
    step's end does (a violent step), the event is placed at the end of the step."""
    best = None
    for i in hits:
        ev = events[i]
        if ev.g(dense(t0)) > 0.0 >= ev.g(dense(t1)):
            te = brentq(lambda s: ev.g(dense(s)), t0, t1, xtol=EVENT_XTOL,
                        rtol=4 * np.finfo(float).eps)
        else:
            te = t1
        if best is None or te < best[1]:
            best = (ev, te)
    ev, te = best
    return ev, te, (y1.copy() if te == t1 else dense(te))


def advance(solver, events: StepEvents, g_prev: list[float],
            on_step: Callable[[float, np.ndarray], None] | None, max_steps: int = 10 ** 9):
    """Step ``solver`` to its bound or to the first event; returns (event, t, x) or None."""
    n = 0
    while solver.status == "running":
        t_old = solver.t
        n += 1
        if n > max_steps:
            raise RuntimeError(f"no progress: {max_steps} solver steps by t = {t_old:.6f} s")
        solver.step()
        if solver.status == "failed":
            raise RuntimeError(f"step size collapsed at t = {t_old:.6f} s")
        hits = []
        for i, g_new in enumerate(events.values(solver.y)):
            if g_prev[i] > 0.0 >= g_new:
                hits.append(i)
            g_prev[i] = g_new
        if hits:
            return locate(events, hits, solver.dense_output(), t_old, solver.t, solver.y)
        if on_step is not None:
            on_step(solver.t, solver.y)
    return None
