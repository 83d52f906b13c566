"""Hybrid simulation of model (7): one step of the closed loop from x^+ to the next impact.

Two modes share the events of ``events``:

* ``continuous``: the closed loop of eq. (11)/(22) integrated with DOP853 (8th order,
  tolerances <= 1e-9; scipy's method with compiled stages, ``integrator``); used for
  analysis (Poincare maps, design);
* ``sampled``: the torque is computed at the control rate from the sampled state and held
  (zero-order hold) while the plant integrates: the ``Plant`` the ROS simulator runs, so
  that the offline sampled mode and the ROS loop are one loop.

A fall ends the step with a reason: theta_dot <= 0, stance-hip height below the limit, no
impact within the step time limit, or a closed loop that broke down (a singular decoupling
matrix, a collapsing step size).
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from .control import Controller, Output
from .events import EventCache, advance
from .integrator import ClosedLoopDOP853
from .model import NQ, NX, BipedModel, as_state, joint_torque
from .modes import SimMode
from .plant import Plant
from .records import StepRecord, build_record
from .settings import StepSettings


class Simulator:
    """The closed loop of one robot model: integrates steps in either mode."""

    def __init__(self, model: BipedModel, controller: Controller):
        self.model = model
        self.controller = controller
        self.rhs_evals = 0
        self.events = EventCache(model)
        self._plant: Plant | None = None
        self._last_cost = float("nan")

    @classmethod
    def from_params(cls, params) -> "Simulator":
        model = BipedModel(params.robot)
        return cls(model, Controller(model, params.control))

    # ---- right-hand sides ------------------------------------------------------------
    def closed_loop_rhs(self, output: Output) -> Callable[[float, np.ndarray], np.ndarray]:
        ctrl = self.controller

        def rhs(_t: float, x: np.ndarray) -> np.ndarray:
            self.rhs_evals += 1
            return ctrl.field(output, x)[0]
        return rhs

    @staticmethod
    def _reuse(solver: ClosedLoopDOP853):
        """(u, ddq) at the solver's state if its last right-hand side was evaluated there:
        the last stage of a step is its end point (FSAL), so the record need not evaluate
        the closed loop again."""
        terms = solver.terms_at_y()
        if terms is None:
            return None
        D, H, dy = terms
        ddq = dy[NQ:NX]
        return joint_torque(D, H, ddq), ddq

    def closed_loop_cost_rhs(self, output: Output) -> Callable[[float, np.ndarray], np.ndarray]:
        """The closed loop with one more state, the running cost int ||u||^2 dt of eq. (10),
        so that the cost is integrated to the solver's tolerance (smooth in the gait)."""
        ctrl = self.controller

        def rhs(_t: float, y: np.ndarray) -> np.ndarray:
            self.rhs_evals += 1
            return ctrl.field(output, y, cost=True)[0]
        return rhs

    # ---- one step --------------------------------------------------------------------
    def simulate_step(self, x_plus, output: Output, settings: StepSettings) -> StepRecord:
        """Integrate one step of the closed loop from x^+ until impact or a fall."""
        x_plus = as_state(x_plus, "initial state")
        if settings.mode == SimMode.SAMPLED:
            return self._sampled(x_plus, output, settings)
        evals0 = self.rhs_evals
        ts: list[float] = [0.0]
        xs: list[np.ndarray] = [x_plus.copy()]
        loads: list = [None]
        try:
            reason = self._continuous(x_plus, output, settings, ts, xs, loads)
        except (RuntimeError, np.linalg.LinAlgError) as exc:
            # The closed loop broke down: the robot is falling. Keep what was integrated.
            reason = f"integration failed: {exc}"
        rec = build_record(self.model, x_plus, ts, xs, reason, output,
                           self.rhs_evals - evals0, controller=self.controller,
                           loads=loads[:len(xs)])
        if rec.impacted:
            rec.impact = self.model.impact(rec.x_minus)
        if settings.cost:
            rec.torque_integral = self._last_cost
        return rec

    def _continuous(self, x_plus, output, settings, ts, xs, loads) -> str:
        events = self.events(settings)
        g_prev = [ev.g(x_plus) for ev in events]
        if settings.cost:
            y0, rhs = np.append(x_plus, 0.0), self.closed_loop_cost_rhs(output)
        else:
            y0, rhs = x_plus, self.closed_loop_rhs(output)
        solver = ClosedLoopDOP853(rhs, y0, settings.t_max, settings.rtol, settings.atol,
                                  self.controller, output, settings.cost)
        grid = settings.record_dt
        self._last_cost = float("nan")

        def record_grid(dense, t_from, t_to):
            if grid:
                for k in range(int(np.floor(t_from / grid)) + 1, int(np.floor(t_to / grid)) + 1):
                    if k * grid < t_to:
                        ts.append(k * grid)
                        xs.append(dense(k * grid)[:NX])
                        loads.append(None)

        def on_step(t, y):
            record_grid(solver.dense_output() if grid else None, ts[-1], t)
            ts.append(t)
            xs.append(y[:NX].copy())
            loads.append(self._reuse(solver))

        try:
            hit = advance(solver, events, g_prev, on_step, settings.max_steps)
        finally:
            self.rhs_evals += solver.fused_evals
        if hit is None:
            if settings.cost:
                self._last_cost = float(solver.y[NX])
            return f"no impact within {settings.t_max:.3f} s"
        ev, te, ye = hit
        record_grid(solver.dense_output() if grid else None, ts[-1], te)
        ts.append(te)
        xs.append(ye[:NX].copy())
        if settings.cost:
            self._last_cost = float(ye[NX])
        return ev.name

    def _sampled(self, x_plus: np.ndarray, output: Output, settings: StepSettings) -> StepRecord:
        """The step on the ``Plant``: the torque of the sampled state, held one tick."""
        if self._plant is None:
            self._plant = Plant(self.model, settings, None)
        plant = self._plant
        plant.configure(settings)
        plant.begin(x_plus)
        while True:
            try:
                u = self.controller.torque(output, plant.x)
            except np.linalg.LinAlgError as exc:
                return plant.abort(f"integration failed: {exc}")
            if not np.all(np.isfinite(u)):
                return plant.abort("integration failed: the control law gave a non-finite "
                                   "torque")
            res = plant.tick(u)
            if res.record is not None:
                return res.record
