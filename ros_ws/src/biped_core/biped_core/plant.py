"""The zero-order-hold loop: the plant advanced one control tick at a time.

``TickPlant`` is the one interface of every plant, whatever integrates it (``plants``): the
torque computed from the state at tick k is held over [t_k, t_k + 1/rate] while the engine
advances the robot; a step ends at its impact (or a fall), and the tick grid restarts at
every impact. The base class keeps what every engine shares: the step's bookkeeping, the
actuators between command and joints (a delay, saturation: ``actuators``), the physical
constraints checked tick by tick and step by step (``constraints``), and the step's record.
An engine supplies how one tick is integrated and what an impact does.

The design model's own engine is ``rigid.Plant``; MuJoCo's are ``mujoco_pinned`` and
``mujoco_contact``.

A plant simulates any finite state it is given and reports what happens: the impact, a
fall, and each physical constraint broken, once per step.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from . import constraints as C
from .actuators import Actuators
from .model import NQ, NU, STANCE_RIGHT, BipedModel, ImpactResult, as_state
from .modes import SimMode, StepEnd
from .records import IMPACT, StepRecord, build_record
from .settings import StepSettings

FALL = StepEnd.FALL


@dataclass
class TickResult:
    """What one zero-order-hold tick of the plant did."""

    event: str | None = None                  # None, IMPACT, THETA_STOP or FALL
    reason: str = ""
    record: StepRecord | None = None          # the step that just ended
    impact: ImpactResult | None = None        # its impact (event == IMPACT)
    violations: list[C.Margin] = field(default_factory=list)   # newly broken this step


class TickPlant:
    """The simulated robot under a torque held from outside, one tick at a time.

    ``model`` is the plant's own robot (its kinematics, impact and physical verdict: it may
    differ from the controller's design model). With ``limits`` each tick also judges the
    physical constraints (the ROS simulator's checks); without, the caller judges the
    step's record (the offline walks). Engines implement ``_interval``, ``_impact`` and
    ``_start``; the rest is here. An engine whose touchdown state holds more than x^- (the
    ``carry``) gives it as ``touchdown_carry`` and starts a reset with ``start_carry``."""

    engine = ""
    carry_size = 0                      # the length of the engine's carry

    def __init__(self, model: BipedModel, settings: StepSettings,
                 limits: C.PhysicalLimits | None, actuators: Actuators | None = None):
        self.model = model
        self.limits = limits
        self.actuators = actuators or Actuators()
        self.configure(settings)
        self.rhs_evals = 0
        self.time = 0.0                 # simulation time, monotonic across resets [s]
        self.step = 0
        self.stance = STANCE_RIGHT
        self.x: np.ndarray | None = None
        self.start_carry: np.ndarray | None = None      # used by the next reset, then dropped
        self.touchdown_carry = np.zeros(self.carry_size)
        self._begin_step(np.zeros(2 * NQ), 0, STANCE_RIGHT)

    def configure(self, settings: StepSettings) -> None:
        """Use these settings from the next step on (a reset onto another gait changes the
        step time limit)."""
        self.settings = replace(settings, mode=SimMode.SAMPLED)
        self.dt = 1.0 / settings.control_rate

    @property
    def step_time(self) -> float:
        return self._tick * self.dt

    def impact_settled(self) -> bool:
        """Whether the step's impact has resolved at the current tick, for the first time: the
        state h_e of eq. (12) is built from. The design model's impact is instantaneous: the
        step's first tick. (MuJoCo's contact resolves it over the first ms of the step.)"""
        return self._tick == self._settled_tick

    # ---- starting ------------------------------------------------------------------------
    def reset(self, x_minus0) -> ImpactResult:
        """Start a run: step 1 begins from the pre-impact state x^-_0, as the engine's impact
        starts it (the rigid map: at Delta(x^-_0)); x^-_0 counts as the impact of step 0.

        Any finite state is accepted. InputError if the state is not 16 finite numbers or
        the engine cannot start from it."""
        x0 = as_state(x_minus0, "initial state")
        impact = self._start(x0)
        self.actuators.restart()
        self._begin_step(impact.x_plus, 1, STANCE_RIGHT)
        return impact

    def begin(self, x_plus, step: int = 1, stance: int = STANCE_RIGHT) -> None:
        """Start step ``step`` at the post-impact state ``x_plus``."""
        x_plus = as_state(x_plus, "post-impact state")
        self.stance = stance
        self._set_state(x_plus)
        self._begin_step(x_plus, step, stance)

    def _begin_step(self, x_plus: np.ndarray, step: int, stance: int) -> None:
        self.x = np.array(x_plus, dtype=float)
        self.step = step
        self.stance = stance
        self._tick = 0
        self._settled_tick = 0
        self._step_start = self.time
        self._evals0 = self.rhs_evals
        self._ts: list[float] = []
        self._xs: list[np.ndarray] = []
        self._us: list[np.ndarray] = []
        self._grf: list[np.ndarray] = []
        self._reported: set[str] = set()
        self._unsettled = None          # (t, x, u, contact force) of a tick not yet settled
        self._begin_engine_step()

    def push(self, impulse_model) -> None:
        """An impulse on the torso (model axes) applied to the current state."""
        self.x = self.model.push(self.x, impulse_model)
        self._set_state(self.x)

    # ---- one tick --------------------------------------------------------------------------
    def _new(self, values: dict[str, float]) -> list[C.Margin]:
        if self.limits is None:
            return []
        out = [m for m in C.violations(values, self.limits) if m.constraint not in self._reported]
        self._reported.update(m.constraint for m in out)
        return out

    def tick(self, u, defer: bool = False) -> TickResult:
        """Hold the command ``u`` for one tick (through the actuators); detect the impact, a
        fall or a broken constraint.

        ``defer``: a tick that ends no step returns as soon as its state is known, and its
        record and its checks wait for ``settle()``, which must come before the next tick
        (the ROS simulator publishes the state first, so that they overlap the controller's
        work); a tick left unsettled is settled by the next one, its violations in that
        one's result. InputError if ``u`` is not 6 finite numbers (the tick is not taken)."""
        u = np.asarray(u, dtype=float)
        if u.shape != (NU,) or not np.isfinite(u).all():
            u = as_state(u, "torque command", NU)       # or InputError saying what is wrong
        earlier = self.settle()
        u = self.actuators.apply(u)
        x0 = self.x
        t0 = self._tick * self.dt
        grf, t_end, x_end, event = self._interval(x0, u, t0)
        self._unsettled = (t0, x0, u, grf)
        self._tick += 1
        self.time = self._step_start + t_end
        self.x = x_end
        if event is None and t_end >= self.settings.t_max:
            event = f"no impact within {self.settings.t_max:.3f} s"
        if event is None and defer:
            return TickResult(violations=earlier)
        res = TickResult(violations=earlier + self.settle())
        if event is None:
            return res
        self._ts.append(t_end)
        self._xs.append(x_end.copy())
        self._us.append(u)
        res.record = self.finish(event)
        res.violations += self._new(res.record.values)
        if event == IMPACT:
            res.event, res.impact = IMPACT, res.record.impact
            self.actuators.switch_stance(self.stance, 1 - self.stance)
            self._begin_step(res.impact.x_plus, self.step + 1, 1 - self.stance)
        elif res.record.fall is None:
            res.event = event                       # theta_stop: the step ends without impact
        else:
            res.event, res.reason = FALL, f"step {self.step}: {event}"
        return res

    def settle(self) -> list[C.Margin]:
        """The last tick's record and, with ``limits``, its checks (what ``tick(u, defer=True)``
        left): the constraints it newly broke. Nothing if the tick is settled."""
        if self._unsettled is None:
            return []
        t0, x0, u, grf = self._unsettled
        self._unsettled = None
        grf = grf() if callable(grf) else grf
        self._ts.append(t0)
        self._xs.append(x0.copy())
        self._us.append(u)
        self._grf.append(grf)
        return self._new(C.tick_values(grf, u)) if self.limits is not None else []

    def abort(self, reason: str) -> StepRecord:
        """End the step at the current state, which no torque could be computed for."""
        self.settle()
        self._ts.append(self.step_time)
        self._xs.append(self.x.copy())
        self._us.append(self._us[-1] if self._us else np.zeros(NU))
        return self.finish(reason)

    def finish(self, reason: str) -> StepRecord:
        """The record of the step so far, ended for ``reason`` (with its impact if any)."""
        rec = build_record(self.model, self._xs[0], self._ts, self._xs, reason, None,
                           self.rhs_evals - self._evals0, us=self._us, grf=self._grf,
                           z_sw=self._swing_heights())
        rec.saturated_ticks = self.actuators.take_saturated()
        self._measure(rec)
        if rec.impacted:
            rec.impact = self._impact(rec.x_minus)
        return rec

    # ---- what an engine supplies -------------------------------------------------------------
    def _start(self, x_minus0: np.ndarray) -> ImpactResult:
        """The impact that starts a run from x^-_0 (its ``x_plus``: step 1's first state)."""
        raise NotImplementedError

    def _set_state(self, x_plus: np.ndarray) -> None:
        """Put the engine at the state ``x_plus`` of the current stance."""
        raise NotImplementedError

    def _begin_engine_step(self) -> None:
        """A step begins (the engine's per-step bookkeeping)."""

    def _interval(self, x0: np.ndarray, u: np.ndarray, t0: float):
        """Advance one tick from ``x0`` (at step time t0) under the held torque ``u``:
        (stance-foot contact force at x0, or a function of no arguments giving it when the
        tick is settled; step time reached, state reached, event or None)."""
        raise NotImplementedError

    def _impact(self, x_minus: np.ndarray) -> ImpactResult:
        """The impact that ends a step at ``x_minus``; its ``x_plus`` starts the next."""
        raise NotImplementedError

    def _swing_heights(self):
        """The swing-foot heights of the step's records (None: the model's kinematics)."""
        return None

    def _measure(self, rec: StepRecord) -> None:
        """What the engine measures of the step beyond its states (``StepRecord.measured``)."""
