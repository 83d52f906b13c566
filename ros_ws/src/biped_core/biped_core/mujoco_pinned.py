"""The ``mujoco-pinned`` engine: MuJoCo's dynamics on the model's own tree.

Each stance is the model's tree rooted at the stance foot (``mjcf.pinned_xml``), with the
model's two unactuated foot joints; the impact is the rigid map of eqs. (3)-(7). Only the
dynamics engine differs from the design model's: the conformance check of the model
against an engine no one here wrote (``mujoco_engine`` locates its events).
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

from .errors import InputError
from .events import EventCache
from .mjcf import pinned_xml
from .model import NQ, BipedModel, ImpactResult
from .mujoco_engine import Substeps, load
from .plant import TickPlant


class PinnedPlant(TickPlant):
    """MuJoCo's dynamics on the model's own tree; the impact is the rigid map."""

    engine = "mujoco-pinned"

    def __init__(self, params, settings, limits, actuators=None):
        mj = params.require_mujoco()
        self.m, self.d = load(pinned_xml(params))
        self.sub = Substeps(self.m, self.d, mj.pinned_timestep)
        model = BipedModel(params.robot)
        self.events = EventCache(model)
        super().__init__(model, settings, limits, actuators)
        self._substeps = int(round(self.dt / mj.pinned_timestep))
        if not math.isclose(self._substeps * mj.pinned_timestep, self.dt, rel_tol=1e-9):
            raise InputError(f"mujoco.pinned_timestep {mj.pinned_timestep} does not divide the "
                             f"control period {self.dt}")

    def _start(self, x0: np.ndarray) -> ImpactResult:
        impact = self.model.impact(x0)
        if not np.all(np.isfinite(impact.x_plus)):
            raise InputError("the impact map is not finite at this initial state")
        return impact

    def _set_state(self, x: np.ndarray) -> None:
        self.d.qpos[:], self.d.qvel[:] = x[:NQ], x[NQ:]
        mujoco.mj_forward(self.m, self.d)

    def _begin_engine_step(self) -> None:
        self._set_state(self.x)

    def _impact(self, x_minus: np.ndarray) -> ImpactResult:
        return self.model.impact(x_minus)

    def _state(self) -> np.ndarray:
        return np.concatenate([self.d.qpos, self.d.qvel])

    def accelerations(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """MuJoCo's ddq at the state x under the torque u (the conformance check)."""
        self._set_state(x)
        self.d.ctrl[:] = u
        mujoco.mj_forward(self.m, self.d)
        return self.d.qacc.copy()

    def _interval(self, x0: np.ndarray, u: np.ndarray, t0: float):
        d, sub = self.d, self.sub
        d.ctrl[:] = u
        mujoco.mj_forward(self.m, d)
        grf = self.model.ground_reaction(x0[:NQ], x0[NQ:], d.qacc)
        events = self.events(self.settings)
        g0 = events.values(x0)
        start = sub.save()
        for _ in range(self._substeps):
            warning = sub.step()
            if warning:
                return grf, self.step_time, x0, f"integration failed: MuJoCo: {warning}"
        x1 = self._state()
        hits = [i for i, g1 in enumerate(events.values(x1)) if g0[i] > 0.0 >= g1]
        if not hits:
            return grf, t0 + self.dt, x1, None
        # Find the substep of the first crossing, then the instant inside it.
        sub.restore(start)
        for k in range(self._substeps):
            saved = sub.save()
            sub.step()
            x = self._state()
            crossed = [i for i in hits if events[i].g(x) <= 0.0]
            if crossed:
                ev = events[crossed[0]]
                tau = sub.locate(saved, lambda: ev.g(self._state()), sub.h)
                return grf, t0 + k * sub.h + tau, self._state(), ev.name
        return grf, t0 + self.dt, x1, events[hits[0]].name
