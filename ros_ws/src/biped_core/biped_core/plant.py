"""The zero-order-hold loop: the plant advanced one control tick at a time.

``TickPlant`` is the one interface of every plant, whatever integrates it (``plants``): the
torque computed from the state at tick k is held over [t_k, t_k + 1/rate] while the engine
advances the robot; a step ends at its impact (or a fall), and the tick grid restarts at
every impact. The base class keeps what every engine shares: the step's bookkeeping, the
actuators between command and joints (a delay, saturation: ``actuators``), the physical
constraints checked tick by tick and step by step (``constraints``), and the step's record.
An engine supplies how one tick is integrated and what an impact does.

``Plant`` is the design model's own engine (eq. 2 with Pinocchio, the rigid impact map of
eqs. 3-7), the one implementation of the sampled mode: the offline sampled simulation
(``Simulator`` in the sampled mode) and the ROS simulator node both run on it, so the two
give identical states by construction. Within a 1 ms interval under constant torque the
plant is smooth and slow next to the step size: scipy's RK45 (Dormand-Prince 5(4)) takes it
in one step of 7 evaluations with a local error near 1e-11 (at the settings' tolerance,
1e-10 by default).

A plant simulates any finite state it is given and reports what happens: the impact, a
fall, and each physical constraint broken, once per step.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import pinocchio as pin
from scipy.integrate import RK45
from scipy.integrate._ivp.rk import RkDenseOutput

from . import constraints as C
from .actuators import Actuators
from .errors import InputError
from .events import EventCache, advance, locate
from .integrator import RK45_STAGES, plant_stage
from .model import NQ, NU, STANCE_RIGHT, BipedModel, ImpactResult, actuation, as_state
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

    def tick(self, u) -> TickResult:
        """Hold the command ``u`` for one tick (through the actuators); detect the impact, a
        fall or a broken constraint.

        InputError if ``u`` is not 6 finite numbers (the tick is not taken)."""
        u = np.asarray(u, dtype=float)
        if u.shape != (NU,) or not np.isfinite(u).all():
            u = as_state(u, "torque command", NU)       # or InputError saying what is wrong
        u = self.actuators.apply(u)
        x0 = self.x
        t0 = self._tick * self.dt
        grf, t_end, x_end, event = self._interval(x0, u, t0)
        res = TickResult(violations=self._new(C.tick_values(grf, u)))
        self._ts.append(self.step_time)
        self._xs.append(x0.copy())
        self._us.append(u)
        self._grf.append(grf)
        self._tick += 1
        self.time = self._step_start + t_end
        self.x = x_end
        if event is None and t_end >= self.settings.t_max:
            event = f"no impact within {self.settings.t_max:.3f} s"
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

    def abort(self, reason: str) -> StepRecord:
        """End the step at the current state, which no torque could be computed for."""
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
        (stance-foot contact force at x0, step time reached, state reached, event or None)."""
        raise NotImplementedError

    def _impact(self, x_minus: np.ndarray) -> ImpactResult:
        """The impact that ends a step at ``x_minus``; its ``x_plus`` starts the next."""
        raise NotImplementedError

    def _swing_heights(self):
        """The swing-foot heights of the step's records (None: the model's kinematics)."""
        return None

    def _measure(self, rec: StepRecord) -> None:
        """What the engine measures of the step beyond its states (``StepRecord.measured``)."""


class Plant(TickPlant):
    """The design model's engine: eq. (2) integrated with Pinocchio's ABA over each tick, the
    impact of eqs. (3)-(7)."""

    engine = "rigid"

    def __init__(self, model: BipedModel, settings: StepSettings,
                 limits: C.PhysicalLimits | None, actuators: Actuators | None = None):
        self.events = EventCache(model)
        self._K = np.empty((RK45_STAGES + 1, 2 * NQ))
        self._ys = np.empty(2 * NQ)                 # the stage's state
        self._q, self._dq = self._ys[:NQ], self._ys[NQ:]
        self._ddq0 = np.zeros(NQ)
        self._g_cache = None
        super().__init__(model, settings, limits, actuators)

    @classmethod
    def from_params(cls, params, settings: StepSettings) -> "Plant":
        return cls(BipedModel(params.robot), settings, C.PhysicalLimits.from_params(params))

    def configure(self, settings: StepSettings) -> None:
        super().configure(settings)
        self._g_cache = None

    def _start(self, x0: np.ndarray) -> ImpactResult:
        try:
            with np.errstate(all="raise"):
                impact = self.model.impact(x0)
        except (FloatingPointError, np.linalg.LinAlgError, ValueError, OverflowError) as exc:
            raise InputError(f"the impact map is not defined at this initial state "
                             f"({type(exc).__name__}: {exc})") from None
        if not np.all(np.isfinite(impact.x_plus)):
            raise InputError("the impact map is not finite at this initial state")
        return impact

    def _set_state(self, x_plus: np.ndarray) -> None:
        self._g_cache = None

    def _begin_engine_step(self) -> None:
        self._g_cache = None

    def _impact(self, x_minus: np.ndarray) -> ImpactResult:
        return self.model.impact(x_minus)

    # ---- one interval ----------------------------------------------------------------------
    def _rhs(self, u: np.ndarray):
        ss, data = self.model.ss, self.model.ss_data
        tau = actuation(u)                              # constant over the interval

        def rhs(_t: float, x: np.ndarray) -> np.ndarray:
            self.rhs_evals += 1
            return np.concatenate((x[NQ:], pin.aba(ss, data, x[:NQ], x[NQ:], tau)))
        return rhs

    def _event_values(self, x: np.ndarray) -> list[float]:
        """The event functions at ``x`` (those at the end of the last interval, if it is)."""
        if self._g_cache is not None and self._g_cache[0] is x:
            return self._g_cache[1]
        return [ev.g(x) for ev in self.events(self.settings)]

    def _interval(self, x0: np.ndarray, u: np.ndarray, t0: float):
        rhs = self._rhs(u)
        f0 = rhs(t0, x0)                           # [dq, ddq] under u: eq. (2)
        grf = self.model.ground_reaction(x0[:NQ], x0[NQ:], f0[NQ:])
        try:
            t_end, x_end, event = self.integrate_interval(x0, u, t0, f0, rhs)
        except (RuntimeError, np.linalg.LinAlgError) as exc:
            t_end, x_end, event = self.step_time, x0, f"integration failed: {exc}"
        return grf, t_end, x_end, event

    def integrate_interval(self, x: np.ndarray, u: np.ndarray, t0: float, f0=None, rhs=None):
        """Integrate the plant (eq. 2) under constant torque u over [t0, t0 + dt].

        Returns (t_end, x_end, event name or None): the first of impact, theta_dot <= 0,
        hip too low (and theta_stop if set), located on the dense output. ``f0`` is the
        right-hand side at (t0, x) if the caller has it, ``rhs`` the right-hand side under u.

        The interval is one step of scipy's RK45 (Dormand-Prince 5(4)) when that step meets
        the tolerance, which it does at 1 kHz: the step is taken with scipy's tableau and
        error norm in compiled stages (``integrator.plant_stage``, Pinocchio's ABA between
        them), without building a solver object (whose set-up costs more than the step).
        Otherwise scipy's adaptive RK45 integrates the interval.
        """
        events = self.events(self.settings)
        # A state already past an event (e.g. a fall at the previous tick) is not re-detected.
        g_prev = [g if g > 0 else np.inf for g in self._event_values(x)]
        t1 = t0 + self.dt
        rhs = self._rhs(u) if rhs is None else rhs
        h = t1 - t0                     # as RK45(first_step=t1 - t0) steps from t0 to t1
        f0 = rhs(t0, x) if f0 is None else f0
        K, ys, q, dq = self._K, self._ys, self._q, self._dq
        st = self.settings
        K[0] = f0
        plant_stage(0, K, ys, x, h, self._ddq0, st.rtol, st.atol)
        ss, data, tau = self.model.ss, self.model.ss_data, actuation(u)
        for s in range(1, RK45_STAGES + 1):
            error = plant_stage(s, K, ys, x, h, pin.aba(ss, data, q, dq, tau), st.rtol,
                                st.atol)
        self.rhs_evals += RK45_STAGES
        y1 = ys.copy()
        if not (error < 1 and t0 + h == t1):
            solver = RK45(rhs, t0, x, t1, rtol=st.rtol, atol=st.atol, first_step=t1 - t0)
            hit = advance(solver, events, g_prev, None)
            self._g_cache = None
            if hit is None:
                return solver.t, solver.y.copy(), None
            ev, te, xe = hit
            return te, xe, ev.name
        g_new = [ev.g(y1) for ev in events]
        hits = [i for i, (a, b) in enumerate(zip(g_prev, g_new)) if a > 0.0 >= b]
        if not hits:
            self._g_cache = (y1, g_new)
            return t1, y1, None
        self._g_cache = None
        ev, te, xe = locate(events, hits, RkDenseOutput(t0, t1, x, K.T.dot(RK45.P)), t0, t1,
                            y1)
        return te, xe, ev.name
