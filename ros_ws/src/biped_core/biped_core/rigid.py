"""The ``rigid`` engine: the design model's own plant (eq. 2 with Pinocchio, the rigid impact
map of eqs. 3-7) under the zero-order hold of ``plant.TickPlant``.

``Plant`` is the one implementation of the sampled mode: the offline sampled simulation
(``Simulator`` in the sampled mode) and the ROS simulator node both run on it, so the two
give identical states by construction. Within a 1 ms interval under constant torque the
plant is smooth and slow next to the step size: scipy's RK45 (Dormand-Prince 5(4)) takes it
in one step of 7 evaluations with a local error near 1e-11 (at the settings' tolerance,
1e-10 by default).
"""
from __future__ import annotations

from functools import partial

import numpy as np
import pinocchio as pin
from scipy.integrate import RK45
from scipy.integrate._ivp.rk import RkDenseOutput

from . import constraints as C
from .actuators import Actuators
from .errors import InputError
from .events import EventCache, advance, locate
from .integrator import RK45_STAGES, plant_stage
from .model import NQ, BipedModel, ImpactResult
from .plant import TickPlant
from .settings import StepSettings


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
        self._tau = np.zeros(NQ)                    # B u of the tick (``actuation``)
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
    def _rhs(self, tau: np.ndarray):
        """dx/dt of eq. (2) under the generalized force ``tau`` = B u (``actuation``)."""
        ss, data = self.model.ss, self.model.ss_data

        def rhs(_t: float, x: np.ndarray) -> np.ndarray:
            self.rhs_evals += 1
            return np.concatenate((x[NQ:], pin.aba(ss, data, x[:NQ], x[NQ:], tau)))
        return rhs

    def _event_values(self, x: np.ndarray) -> list[float]:
        """The event functions at ``x`` (those at the end of the last interval, if it is)."""
        if self._g_cache is not None and self._g_cache[0] is x:
            return self._g_cache[1]
        return self.events(self.settings).values(x)

    def _interval(self, x0: np.ndarray, u: np.ndarray, t0: float):
        tau = self._tau                            # B u, constant over the interval
        tau[2:] = u
        rhs = self._rhs(tau)
        f0 = rhs(t0, x0)                           # [dq, ddq] under u: eq. (2)
        grf = partial(self.model.ground_reaction, x0[:NQ], x0[NQ:], f0[NQ:])
        try:
            t_end, x_end, event = self.integrate_interval(x0, tau, t0, f0, rhs)
        except (RuntimeError, np.linalg.LinAlgError) as exc:
            t_end, x_end, event = self.step_time, x0, f"integration failed: {exc}"
        return grf, t_end, x_end, event

    def integrate_interval(self, x: np.ndarray, tau: np.ndarray, t0: float, f0=None,
                           rhs=None):
        """Integrate the plant (eq. 2) under the constant torque ``tau`` = B u over [t0, t0 +
        dt].

        Returns (t_end, x_end, event name or None): the first of impact, theta_dot <= 0,
        hip too low (and theta_stop if set), located on the dense output. ``f0`` is the
        right-hand side at (t0, x) if the caller has it, ``rhs`` the right-hand side under tau.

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
        rhs = self._rhs(tau) if rhs is None else rhs
        h = t1 - t0                     # as RK45(first_step=t1 - t0) steps from t0 to t1
        f0 = rhs(t0, x) if f0 is None else f0
        K, ys, q, dq = self._K, self._ys, self._q, self._dq
        st = self.settings
        K[0] = f0
        plant_stage(0, K, ys, x, h, self._ddq0, st.rtol, st.atol)
        ss, data = self.model.ss, self.model.ss_data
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
        g_new = events.values(y1)
        hits = [i for i, (a, b) in enumerate(zip(g_prev, g_new)) if a > 0.0 >= b]
        if not hits:
            self._g_cache = (y1, g_new)
            return t1, y1, None
        self._g_cache = None
        ev, te, xe = locate(events, hits, RkDenseOutput(t0, t1, x, K.T.dot(RK45.P)), t0, t1,
                            y1)
        return te, xe, ev.name


class DesignLoop:
    """The design model's zero-order-hold loop for a prediction (``Plant``, unjudged: the
    delay predictor's, the observer's): built at its first use and configured once per
    settings object, not at every tick."""

    def __init__(self, model: BipedModel):
        self.model = model
        self._plant: Plant | None = None
        self._settings: StepSettings | None = None     # what it is configured for

    def plant(self, settings: StepSettings) -> Plant:
        if self._plant is None:
            self._plant = Plant(self.model, settings, None)
        elif settings is not self._settings:
            self._plant.configure(settings)
        self._settings = settings
        return self._plant
