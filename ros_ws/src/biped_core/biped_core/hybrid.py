"""Hybrid simulation of model (7): one step from x^+ to the next impact, and walking.

Two modes share the event logic:

* ``continuous``: the closed loop of eq. (11)/(22) integrated with scipy's DOP853
  (8th order, tolerances <= 1e-9); used for analysis (Poincare maps, design).
* ``sampled``: the torque is computed at the control rate from the sampled state and
  held (zero-order hold) while the plant integrates; exactly what the ROS loop does,
  tick by tick, through ``integrate_interval``. Within a 1 ms interval under constant
  torque the plant is smooth and slow next to the step size: scipy's RK45 (Dormand-Prince
  5(4)) takes it in one step of 7 evaluations with a local error near 1e-11, half the work
  of DOP853, which matters at 1 kHz in the ROS loop.

The step ends at the switching surface S = {z_sw = 0, x_sw > 0, foot moving down}. The
crossing while the foot leaves the ground behind the stance foot (x_sw < 0) is masked by
the event function z_sw + max(0, -x_sw), continuous and equal to z_sw in front. The event
is located on the solver's dense output with Brent's method to |z_sw| < 1e-12 m.

A fall ends the step with a reason: theta_dot <= 0, stance-hip height below the limit,
or no impact within ``step_time_factor`` times the nominal step time.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
import pinocchio as pin
from scipy.integrate import DOP853, RK45
from scipy.optimize import brentq

from .control import Controller, Output
from .errors import InputError
from .model import (NQ, NU, NX, STANCE_RIGHT, BipedModel, ImpactResult, as_state, theta,
                    theta_dot)
from .params import Params

MODES = ("continuous", "sampled")
ANALYSIS_TOL = 1e-10       # rtol = atol of the continuous mode by default
STRICT_TOL = 1e-12         # for fixed points and Jacobians
SAMPLED_TOL = 1e-10        # plant integration inside one zero-order-hold interval
EVENT_XTOL = 1e-15         # Brent tolerance on time; |dz/dt| < 1 m/s gives |z_sw| < 1e-12


@dataclass(frozen=True)
class StepSettings:
    """How one step is integrated."""

    mode: str = "continuous"
    rtol: float = ANALYSIS_TOL
    atol: float = ANALYSIS_TOL
    control_rate: float = 1000.0        # sampled mode [Hz]
    t_max: float = 1.05                 # fall if no impact by then [s]
    hip_height_min: float = 0.30        # fall below this stance-hip height [m]
    record_dt: float | None = None      # also record on this uniform grid (continuous mode)
    theta_stop: float | None = None     # end the step when theta reaches this (no impact)
    impact: bool = True                 # False: ignore the ground (virtual continuation)
    cost: bool = False                  # also integrate int ||u||^2 dt (continuous mode)
    max_steps: int = 20000              # solver steps before the step counts as failed

    def __post_init__(self):
        if self.mode not in MODES:
            raise InputError(f"unknown simulation mode {self.mode!r}; expected one of {MODES}")
        if not (0 < self.rtol <= 1e-6 and 0 < self.atol <= 1e-6):
            raise InputError("integration tolerances must lie in (0, 1e-6]")
        if not self.control_rate > 0:
            raise InputError("control_rate must be positive")


def settings_from_params(params: Params, nominal_step_time: float = 0.35,
                         **overrides) -> StepSettings:
    """StepSettings with the limits and control rate of a parameter file."""
    base = dict(control_rate=params.control.control_rate,
                t_max=params.limits.step_time_factor * nominal_step_time,
                hip_height_min=params.limits.hip_height_min)
    base.update(overrides)
    return StepSettings(**base)


@dataclass
class StepRecord:
    """One step from x^+ to x^- (or to a fall), with its physical margins."""

    x_plus: np.ndarray
    x_minus: np.ndarray
    duration: float
    impacted: bool
    fall: str | None
    t: np.ndarray                   # record grid [s]
    x: np.ndarray                   # (N, 16) states on the grid
    u: np.ndarray                   # (N, 6) torques [N m]
    grf: np.ndarray                 # (N, 3) stance-foot contact force [N]
    z_sw: np.ndarray                # (N,) swing-foot height [m]
    rhs_evals: int
    output: Output | None = None
    impact: ImpactResult | None = None
    torque_integral: float = float("nan")     # int ||u||^2 dt over the step [N^2 m^2 s]

    @property
    def peak_torque_per_joint(self) -> np.ndarray:
        return np.max(np.abs(self.u), axis=0) if len(self.u) else np.zeros(NU)

    @property
    def peak_torque(self) -> float:
        return float(np.max(self.peak_torque_per_joint))

    @property
    def min_normal_force(self) -> float:
        return float(np.min(self.grf[:, 2]))

    @property
    def max_friction_ratio(self) -> float:
        fn = np.maximum(self.grf[:, 2], 1e-12)
        return float(np.max(np.hypot(self.grf[:, 0], self.grf[:, 1]) / fn))

    @property
    def min_theta_dot(self) -> float:
        """Lowest theta_dot over the step [rad/s] (must stay > 0: the robot walks forward)."""
        return float(np.min([theta_dot(xi[NQ:]) for xi in self.x]))

    @property
    def swing_clearance(self) -> float:
        """Largest swing-foot height over the step [m]."""
        return float(np.max(self.z_sw))

    @property
    def min_interior_swing_height(self) -> float:
        """Lowest swing-foot height over the middle 90 % of the step [m] (must be > 0)."""
        inner = (self.t > 0.05 * self.duration) & (self.t < 0.95 * self.duration)
        return float(np.min(self.z_sw[inner])) if np.any(inner) else float("nan")

    def constraint_violations(self, mu: float) -> list[str]:
        """The physical constraints this step breaks: the stance foot lifting off (F_n <= 0)
        or slipping (|F_t| > mu F_n), the swing foot through the ground before the impact,
        and no lift-off after it (when ``impact`` is set)."""
        out = []
        if self.min_normal_force <= 0:
            out.append(f"normal force {self.min_normal_force:.3g} N <= 0")
        elif self.max_friction_ratio > mu:
            out.append(f"friction ratio {self.max_friction_ratio:.3g} > mu = {mu:g}")
        if self.min_interior_swing_height < 0:
            out.append(f"swing foot {self.min_interior_swing_height:.3g} m below the ground")
        if self.impact is not None and self.impact.liftoff_velocity <= 0:
            out.append(f"no lift-off after the impact ({self.impact.liftoff_velocity:.3g} m/s)")
        return out


class _Event:
    """A terminal event g(x) = 0 crossed downwards (g from > 0 to <= 0)."""

    def __init__(self, name: str, g: Callable[[np.ndarray], float]):
        self.name, self.g = name, g


def _advance(solver, events: Sequence[_Event], g_prev: list[float],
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
        for i, ev in enumerate(events):
            g_new = ev.g(solver.y)
            if g_prev[i] > 0.0 >= g_new:
                hits.append(i)
            g_prev[i] = g_new
        if hits:
            dense = solver.dense_output()
            best = None
            for i in hits:
                ev = events[i]
                te = brentq(lambda s: ev.g(dense(s)), t_old, solver.t, xtol=EVENT_XTOL,
                            rtol=4 * np.finfo(float).eps)
                if best is None or te < best[1]:
                    best = (ev, te)
            return best[0], best[1], dense(best[1])
        if on_step is not None:
            on_step(solver.t, solver.y)
    return None


class Simulator:
    """The plant and its closed loop for one robot model; integrates steps and walks."""

    def __init__(self, model: BipedModel, controller: Controller):
        self.model = model
        self.controller = controller
        self.rhs_evals = 0
        self._event_cache: dict = {}
        self._last_cost = float("nan")

    @classmethod
    def from_params(cls, params: Params) -> "Simulator":
        model = BipedModel(params.robot)
        return cls(model, Controller(model, params.control))

    # ---- right-hand sides ------------------------------------------------------------
    def closed_loop_rhs(self, output: Output) -> Callable[[float, np.ndarray], np.ndarray]:
        ctrl = self.controller

        def rhs(_t: float, x: np.ndarray) -> np.ndarray:
            self.rhs_evals += 1
            return np.concatenate((x[NQ:], ctrl.acceleration(output, x)))
        return rhs

    def closed_loop_cost_rhs(self, output: Output) -> Callable[[float, np.ndarray], np.ndarray]:
        """The closed loop with one more state, the running cost int ||u||^2 dt of eq. (10),
        so that the cost is integrated to the solver's tolerance (smooth in the gait)."""
        ctrl = self.controller

        def rhs(_t: float, y: np.ndarray) -> np.ndarray:
            self.rhs_evals += 1
            x = y[:NX]
            u, ddq = ctrl.closed_loop(output, x)
            return np.concatenate((x[NQ:], ddq, (u @ u,)))
        return rhs

    def plant_rhs(self, u: np.ndarray) -> Callable[[float, np.ndarray], np.ndarray]:
        """The open-loop plant (eq. 2) under a constant torque u."""
        ss, data = self.model.ss, self.model.ss_data
        tau = np.concatenate(([0.0, 0.0], u))           # B u, constant over the interval

        def rhs(_t: float, x: np.ndarray) -> np.ndarray:
            self.rhs_evals += 1
            return np.concatenate((x[NQ:], pin.aba(ss, data, x[:NQ], x[NQ:], tau)))
        return rhs

    # ---- events ----------------------------------------------------------------------
    def _events(self, settings: StepSettings) -> list[_Event]:
        key = (settings.hip_height_min, settings.theta_stop, settings.impact)
        cached = self._event_cache.get(key)
        if cached is None:
            cached = self._event_cache[key] = self._make_events(settings)
        return cached

    def _make_events(self, settings: StepSettings) -> list[_Event]:
        model = self.model

        def ground(x: np.ndarray) -> float:
            p = model.swing_foot(x[:NQ])
            return float(p[2] + max(0.0, -p[0]))

        events = [_Event("theta_dot <= 0 (the robot stalls or walks backwards)",
                         lambda x: theta_dot(x[NQ:])),
                  _Event(f"stance hip below {settings.hip_height_min:.3f} m",
                         lambda x: model.hip_height(x[:NQ]) - settings.hip_height_min)]
        if settings.impact:
            events.insert(0, _Event("impact", ground))
        if settings.theta_stop is not None:
            events.append(_Event("theta_stop", lambda x: settings.theta_stop - theta(x[:NQ])))
        return events

    # ---- one zero-order-hold interval (the ROS simulator's tick) ----------------------
    def integrate_interval(self, x: np.ndarray, u: np.ndarray, dt: float,
                           settings: StepSettings, t0: float = 0.0):
        """Integrate the plant under constant torque u over [t0, t0 + dt].

        Returns (t_end, x_end, event_name or None). The event is the first of: impact,
        theta_dot <= 0, hip too low; its state is located on the dense output.
        """
        events = self._events(settings)
        g_prev = [ev.g(x) for ev in events]
        # A state already past an event (e.g. a fall at the previous tick) is not re-detected.
        g_prev = [g if g > 0 else np.inf for g in g_prev]
        t1 = t0 + dt
        solver = RK45(self.plant_rhs(u), t0, x, t1, rtol=settings.rtol,
                      atol=settings.atol, first_step=t1 - t0)
        hit = _advance(solver, events, g_prev, None)
        if hit is None:
            return solver.t, solver.y.copy(), None
        ev, te, xe = hit
        return te, xe, ev.name

    # ---- one step --------------------------------------------------------------------
    def simulate_step(self, x_plus, output: Output, settings: StepSettings) -> StepRecord:
        """Integrate one step of the closed loop from x^+ until impact or a fall."""
        x_plus = as_state(x_plus, "initial state")
        evals0 = self.rhs_evals
        ts: list[float] = [0.0]
        xs: list[np.ndarray] = [x_plus.copy()]
        us: list[np.ndarray] | None = None
        try:
            if settings.mode == "continuous":
                end = self._continuous(x_plus, output, settings, ts, xs)
            else:
                us = []
                end = self._sampled(x_plus, output, settings, ts, xs, us)
        except (RuntimeError, np.linalg.LinAlgError) as exc:
            # The closed loop broke down (a singular decoupling matrix, a collapsing step
            # size): the robot is falling. Keep what was integrated and say why.
            end = ts[-1], xs[-1], f"integration failed: {exc}"
            if us is not None:
                del us[len(xs):]
                us += [us[-1] if us else np.zeros(NU)] * (len(xs) - len(us))
        rec = self.make_record(x_plus, ts, xs, us, end[2], output, self.rhs_evals - evals0)
        if settings.cost and settings.mode == "continuous":
            rec.torque_integral = self._last_cost
        return rec

    def make_record(self, x_plus: np.ndarray, ts, xs, us, reason: str | None,
                    output: Output | None, rhs_evals: int = 0) -> StepRecord:
        """A StepRecord from the states on a grid (and, in the sampled mode, the torque held
        from each of them); ``reason`` is "impact", "theta_stop" or why the step fell."""
        impacted = reason == "impact"
        fall = None if impacted or reason == "theta_stop" else reason
        t = np.asarray(ts, dtype=float)
        X = np.asarray(xs, dtype=float)
        if us is not None and len(us) != len(X):
            raise ValueError(f"{len(us)} torques for {len(X)} states")
        U, grf = self._loads(output, X, us)
        zsw = np.array([self.model.swing_foot(xi[:NQ])[2] for xi in X])
        return StepRecord(x_plus=np.asarray(x_plus, dtype=float), x_minus=X[-1].copy(),
                          duration=float(t[-1]), impacted=impacted, fall=fall, t=t, x=X, u=U,
                          grf=grf, z_sw=zsw, rhs_evals=rhs_evals, output=output)

    def _continuous(self, x_plus, output, settings, ts, xs):
        events = self._events(settings)
        g_prev = [ev.g(x_plus) for ev in events]
        if settings.cost:
            y0, rhs = np.append(x_plus, 0.0), self.closed_loop_cost_rhs(output)
        else:
            y0, rhs = x_plus, self.closed_loop_rhs(output)
        solver = DOP853(rhs, 0.0, y0, settings.t_max, rtol=settings.rtol, atol=settings.atol)
        grid = settings.record_dt
        self._last_cost = float("nan")

        def record_grid(dense, t_from, t_to):
            if grid:
                for k in range(int(np.floor(t_from / grid)) + 1, int(np.floor(t_to / grid)) + 1):
                    if k * grid < t_to:
                        ts.append(k * grid)
                        xs.append(dense(k * grid)[:NX])

        def on_step(t, y):
            record_grid(solver.dense_output() if grid else None, ts[-1], t)
            ts.append(t)
            xs.append(y[:NX].copy())

        hit = _advance(solver, events, g_prev, on_step, settings.max_steps)
        if hit is None:
            if settings.cost:
                self._last_cost = float(solver.y[NX])
            return solver.t, solver.y[:NX].copy(), (f"no impact within {settings.t_max:.3f} s")
        ev, te, ye = hit
        record_grid(solver.dense_output() if grid else None, ts[-1], te)
        ts.append(te)
        xs.append(ye[:NX].copy())
        if settings.cost:
            self._last_cost = float(ye[NX])
        return te, ye[:NX].copy(), ev.name

    def _sampled(self, x_plus, output, settings, ts, xs, us):
        dt = 1.0 / settings.control_rate
        x, t = x_plus, 0.0
        for k in range(int(np.ceil(settings.t_max / dt))):
            u = self.controller.torque(output, x)
            us.append(u)
            t, x, reason = self.integrate_interval(x, u, dt, settings, t0=k * dt)
            ts.append(t)
            xs.append(x.copy())
            if reason is not None:
                us.append(u)
                return t, x, reason
        us.append(self.controller.torque(output, x))
        return t, x, f"no impact within {settings.t_max:.3f} s"

    def _loads(self, output: Output, X: np.ndarray, us):
        """Torques and contact forces on the record grid."""
        n = len(X)
        U = np.empty((n, NU))
        grf = np.empty((n, 3))
        for i, xi in enumerate(X):
            if us is None:
                ui, ddq = self.controller.closed_loop(output, xi)
            else:
                ui = us[i]                     # the held torque acting on the interval from xi
                ddq = self.model.forward_dynamics(xi[:NQ], xi[NQ:], ui)
            U[i] = ui
            grf[i] = self.model.ground_reaction(xi[:NQ], xi[NQ:], ddq)
        return U, grf


def check_torque(u, limit: float) -> np.ndarray:
    """``u`` as 6 finite torques within +-limit [N m], or InputError saying what is wrong."""
    u = as_state(u, "torque command", NU)
    worst = int(np.argmax(np.abs(u)))
    if abs(u[worst]) > limit:
        raise InputError(f"torque command out of range: |u[{worst}]| = {abs(u[worst]):.3f} N m "
                         f"> {limit:g} N m")
    return u


@dataclass
class TickResult:
    """What one zero-order-hold tick of the plant did."""

    event: str | None = None                  # None, "impact" or "fall"
    reason: str = ""
    record: StepRecord | None = None          # the step that just ended
    impact: ImpactResult | None = None        # its impact (event == "impact")
    violations: list[str] = field(default_factory=list)


class Plant:
    """The simulated robot, advanced one tick at a time under a torque held from outside.

    This is the ROS simulator's plant: each tick integrates [t, t + 1/rate] under the held
    torque with the same ``integrate_interval`` as the offline sampled mode, on the same
    tick grid (restarted at every impact), so both give identical states.
    """

    def __init__(self, sim: Simulator, settings: StepSettings, params: Params):
        if settings.mode != "sampled":
            raise InputError("the plant runs in the sampled mode")
        self.sim = sim
        self.settings = settings
        self.dt = 1.0 / settings.control_rate
        self.mu = params.limits.mu
        self.torque_limit = params.limits.torque
        self.time = 0.0                 # simulation time, monotonic across resets [s]
        self.step = 0
        self.stance = STANCE_RIGHT
        self.x: np.ndarray | None = None
        self._tick = 0
        self._step_start = 0.0
        self._ts: list[float] = []
        self._xs: list[np.ndarray] = []
        self._us: list[np.ndarray] = []

    @property
    def step_time(self) -> float:
        return self._tick * self.dt

    def reset(self, x_minus0) -> ImpactResult:
        """Start step 1 at Delta(x^-_0); the initial state counts as the impact of step 0."""
        impact = self.sim.model.impact(as_state(x_minus0, "initial state"))
        self._start_step(impact.x_plus, 1, STANCE_RIGHT)
        return impact

    def _start_step(self, x_plus: np.ndarray, step: int, stance: int) -> None:
        self.x = x_plus.copy()
        self.step = step
        self.stance = stance
        self._tick = 0
        self._step_start = self.time
        self._ts, self._xs, self._us = [], [], []

    def push(self, impulse_model) -> None:
        """An impulse on the torso (model axes) applied to the current state."""
        self.x = self.sim.model.push(self.x, impulse_model)

    def tick(self, u) -> TickResult:
        """Hold ``u`` for one tick; detect the impact, a fall or a constraint violation."""
        u = check_torque(u, self.torque_limit)
        model = self.sim.model
        x0 = self.x
        ddq = model.forward_dynamics(x0[:NQ], x0[NQ:], u)
        grf = model.ground_reaction(x0[:NQ], x0[NQ:], ddq)
        res = TickResult()
        if grf[2] <= 0.0:
            res.violations.append(f"normal force {grf[2]:.2f} N <= 0 at step {self.step}, "
                                  f"t = {self.time:.4f} s (the stance foot would lift off)")
        elif np.hypot(grf[0], grf[1]) > self.mu * grf[2]:
            res.violations.append(f"friction ratio {np.hypot(grf[0], grf[1]) / grf[2]:.3f} > "
                                  f"mu = {self.mu:g} at step {self.step}, t = {self.time:.4f} s "
                                  f"(the stance foot would slip)")
        self._ts.append(self.step_time)
        self._xs.append(x0.copy())
        self._us.append(u)
        try:
            t_end, x_end, event = self.sim.integrate_interval(x0, u, self.dt, self.settings,
                                                              t0=self._tick * self.dt)
        except (RuntimeError, np.linalg.LinAlgError) as exc:
            t_end, x_end, event = self.step_time, x0, f"integration failed: {exc}"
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
        res.record = self.sim.make_record(self._xs[0], self._ts, self._xs, self._us, event, None)
        if event == "impact":
            res.event = "impact"
            res.impact = model.impact(x_end)
            self._start_step(res.impact.x_plus, self.step + 1, 1 - self.stance)
        else:
            res.event, res.reason = "fall", f"step {self.step}: {event}"
        return res
