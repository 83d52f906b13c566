"""What the MuJoCo engines share: MuJoCo's models loaded, its warnings kept, and a tick's
substeps, with a substep taken again at a shorter length to locate an event inside it.

Both engines tick at the control rate like ``rigid.Plant`` and hold the torque over the
tick, which MuJoCo integrates in substeps of its own timestep (``mujoco`` in robot.yaml). An
event (an impact, a fall) found at the end of a substep is located inside it: the substep
is taken again from its start with a shorter timestep, its length found by Brent's method.
MuJoCo's own warnings (an unstable simulation) end the step as a fall with their text; they
are never printed.
"""
from __future__ import annotations

import mujoco
import numpy as np
from scipy.optimize import brentq

from .settings import EVENT_XTOL

_WARNINGS: list[str] = []


def _collect_warning(text: str) -> None:
    _WARNINGS.append(str(text).strip())


mujoco.set_mju_user_warning(_collect_warning)


def load(xml: str) -> tuple[mujoco.MjModel, mujoco.MjData]:
    m = mujoco.MjModel.from_xml_string(xml)
    return m, mujoco.MjData(m)


class Substeps:
    """MuJoCo's substeps of one tick, with a substep taken again at a shorter length."""

    def __init__(self, m: mujoco.MjModel, d: mujoco.MjData, h: float):
        self.m, self.d, self.h = m, d, h

    def save(self):
        d = self.d
        return d.qpos.copy(), d.qvel.copy(), d.act.copy(), d.time

    def restore(self, saved) -> None:
        d = self.d
        d.qpos[:], d.qvel[:], d.act[:], d.time = saved

    def step(self, length: float | None = None) -> str | None:
        """One substep (of ``length``); MuJoCo's warning if it found the state unstable."""
        seen = len(_WARNINGS)
        if length is None:
            mujoco.mj_step(self.m, self.d)
        else:
            self.m.opt.timestep = length
            try:
                mujoco.mj_step(self.m, self.d)
            finally:
                self.m.opt.timestep = self.h
        return _WARNINGS[-1] if len(_WARNINGS) > seen else None

    def locate(self, saved, g, length: float) -> float:
        """The length in (0, length] at which g (of the state reached) crosses zero,
        taking the substep again from ``saved``; the state is left there."""
        def at(tau: float) -> float:
            self.restore(saved)
            self.step(tau)
            return g()
        tiny = length * 1e-9
        tau = brentq(at, tiny, length, xtol=EVENT_XTOL, rtol=4 * np.finfo(float).eps) \
            if at(tiny) > 0.0 else tiny
        at(tau)
        return tau
