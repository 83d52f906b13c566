"""Hybrid simulation of model (7): one step of the closed loop from x^+ to the next impact.

Two modes share the events of ``events``:

* ``continuous``: the closed loop of eq. (11)/(22) integrated with DOP853 (8th order,
  tolerances <= 1e-9; scipy's method with compiled stages, ``integrator``); used for
  analysis (Poincare maps, design);
* ``sampled``: the torque is computed at the control rate from the sampled state and held
  (zero-order hold) while the plant integrates: a ``plant.TickPlant``, the one the ROS
  simulator runs, so that the offline sampled mode and the ROS loop are one loop.

The closed loop is the controller of the design model (the parameter file) on a plant
(``plants.PlantSpec``, by default the design model itself). On a plant with model error the
continuous mode integrates the controller's torque on the plant's dynamics; a torque delay,
saturation, measurement noise (``sensing``) and the MuJoCo engines act at the control rate,
in the sampled mode only.

A fall ends the step with a reason: theta_dot <= 0, stance-hip height below the limit, no
impact within the step time limit, or a closed loop that broke down (a singular decoupling
matrix, a collapsing step size).
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from .control import Controller, Output
from .delay_compensation import DelayPredictor
from .errors import InputError
from .estimation import TickObserver
from .events import EventCache, advance
from .integrator import ClosedLoopDOP853
from .model import NQ, NX, BipedModel, ImpactResult, as_state
from .modes import SimMode
from .plant import TickPlant
from .plants import PlantSpec, make_plant, walks_sampled
from .records import StepRecord, build_record
from .sensing import Sensor
from .settings import StepSettings


class Simulator:
    """The closed loop: the design model's controller on a plant, in either mode.

    ``model`` is the plant's robot (its kinematics, impact and physical verdict),
    ``controller`` the design model's; they are one model unless the plant has model error.
    """

    def __init__(self, model: BipedModel, controller: Controller, spec: PlantSpec | None = None,
                 params=None, sensor: Sensor | None = None):
        self.model = model
        self.controller = controller
        self.spec = spec or PlantSpec()
        self.params = params
        self.sensor = sensor or Sensor()
        self.rhs_evals = 0
        self.events = EventCache(model)
        self._plant: TickPlant | None = None
        self._last_cost = float("nan")
        self.predictor: DelayPredictor | None = None   # delay compensation (sampled mode)
        self.observer: TickObserver | None = None      # a state observer (sampled mode)
        self._x_minus_estimate: np.ndarray | None = None

    @classmethod
    def from_params(cls, params, plant: PlantSpec | None = None,
                    sensor: Sensor | None = None) -> "Simulator":
        """The closed loop of the parameter file's controller on the plant ``plant``."""
        spec = plant or PlantSpec()
        design = BipedModel(params.robot)
        own = spec.params(params)
        model = design if own.robot == params.robot else BipedModel(own.robot)
        return cls(model, Controller(design, params.control), spec, params, sensor)

    @property
    def mismatched(self) -> bool:
        """The plant's dynamics are not the controller's model (model error)."""
        return self.model is not self.controller.model

    # ---- right-hand sides ------------------------------------------------------------
    def load(self, output: Output, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(u, ddq) of the closed loop at x: the controller's torque, and the plant's
        acceleration under it."""
        if not self.mismatched:
            return self.controller.closed_loop(output, x)
        u = self.controller.torque(output, x)
        return u, self.model.forward_dynamics(x[:NQ], x[NQ:NX], u)

    def closed_loop_rhs(self, output: Output, cost: bool = False
                        ) -> Callable[[float, np.ndarray], np.ndarray]:
        """dx/dt of the closed loop (with ``cost``, one more state: the running cost
        int ||u||^2 dt of eq. (10), integrated to the solver's tolerance)."""
        ctrl = self.controller

        def rhs(_t: float, y: np.ndarray) -> np.ndarray:
            self.rhs_evals += 1
            return ctrl.field(output, y, cost=cost)[0]

        def plant_rhs(_t: float, y: np.ndarray) -> np.ndarray:
            self.rhs_evals += 1
            u, ddq = self.load(output, y[:NX])
            dx = np.concatenate([y[NQ:NX], ddq])
            return np.append(dx, u @ u) if cost else dx
        return plant_rhs if self.mismatched else rhs

    # ---- one step --------------------------------------------------------------------
    def simulate_step(self, x_plus, output: Output, settings: StepSettings) -> StepRecord:
        """Integrate one step of the hybrid closed loop (eq. 5) from x^+ until impact (the
        switching surface S) or a fall."""
        x_plus = as_state(x_plus, "initial state")
        if settings.mode == SimMode.SAMPLED:
            plant = self.plant(settings)
            plant.begin(x_plus)
            first = None
            if self.observer is not None:       # one step on its own: a fresh estimate
                self.observer.restart()
                first = self.observer.step_start(self.sensor.measure(plant.x))
            return self._ticks(plant, output, first=first)
        self.require_continuous()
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
                           self.rhs_evals - evals0, load=lambda x: self.load(output, x),
                           loads=loads[:len(xs)])
        if rec.impacted:
            rec.impact = self.model.impact(rec.x_minus)
        if settings.cost:
            rec.torque_integral = self._last_cost
        return rec

    def require_continuous(self) -> None:
        """InputError unless the plant can be integrated in the continuous mode."""
        if walks_sampled(self.spec, self.sensor.active) or self.predictor is not None:
            raise InputError("the MuJoCo engines, a torque delay, saturation, deadline misses, "
                             "measurement noise and delay compensation act at the control "
                             "rate: use the sampled mode (--mode sampled)")

    def _continuous(self, x_plus, output, settings, ts, xs, loads) -> str:
        events = self.events(settings)
        g_prev = events.values(x_plus)
        rhs = self.closed_loop_rhs(output, settings.cost)
        y0 = np.append(x_plus, 0.0) if settings.cost else x_plus
        solver = ClosedLoopDOP853(rhs, y0, settings.t_max, settings.rtol, settings.atol,
                                  self.controller, output, settings.cost,
                                  plant=self.model if self.mismatched else None)
        grid = settings.record_dt
        only_grid = bool(grid) and settings.grid_only
        self._last_cost = float("nan")

        next_k = [1]                # the next grid point to record: next_k * grid

        def record_grid(t_to):
            """The grid points before ``t_to``, from the last step's dense output (built
            only when a point is due)."""
            if not grid or next_k[0] * grid >= t_to:
                return
            dense = solver.dense_output()
            while next_k[0] * grid < t_to:
                ts.append(next_k[0] * grid)
                xs.append(dense(next_k[0] * grid)[:NX])
                loads.append(None)
                next_k[0] += 1

        def on_step(t, y):
            record_grid(t)
            if not only_grid:
                ts.append(t)
                xs.append(y[:NX].copy())
                loads.append(solver.load_at_y())

        try:
            hit = advance(solver, events, g_prev, on_step, settings.max_steps)
        finally:
            self.rhs_evals += solver.fused_evals
        if hit is None:
            if settings.cost:
                self._last_cost = float(solver.y[NX])
            return f"no impact within {settings.t_max:.3f} s"
        ev, te, ye = hit
        record_grid(te)
        ts.append(te)
        xs.append(ye[:NX].copy())
        if settings.cost:
            self._last_cost = float(ye[NX])
        return ev.name

    # ---- the sampled loop ---------------------------------------------------------------
    def plant(self, settings: StepSettings) -> TickPlant:
        """The plant of the sampled mode (built once), with these settings."""
        if self._plant is None:
            self._plant = make_plant(self.params, self.spec, settings, judge=False) \
                if self.params is not None else _design_plant(self.model, settings)
        self._plant.configure(settings)
        return self._plant

    def start(self, x_minus0: np.ndarray, settings: StepSettings,
              carry: np.ndarray | None = None) -> ImpactResult:
        """Start a walk from the pre-impact state x^-_0: the impact that begins step 1 (its
        ``x_plus``: the state step 1 starts from). ``carry``: what the engine's state holds
        beyond x^-_0 (``TickPlant.start_carry``; None: the engine's own default)."""
        if settings.mode == SimMode.SAMPLED:
            plant = self.plant(settings)
            if carry is not None:
                plant.start_carry = carry
            if self.predictor is not None:
                self.predictor.restart()
            if self.observer is not None:
                self.observer.restart()
            self._x_minus_estimate = None
            return plant.reset(x_minus0)
        self.require_continuous()
        return self.model.impact(as_state(x_minus0, "initial state"))

    def walk_step(self, x_plus: np.ndarray, output_of: Callable[[np.ndarray], Output],
                  settings: StepSettings, rebuild: bool = True) -> tuple[StepRecord, Output]:
        """The next step of a walk started with ``start``: (its record, its output). The
        output is built by ``output_of`` from the step's first state as the controller
        measures it, and again where the plant's impact has resolved (unless ``rebuild``
        is off); in the sampled mode the plant goes on from where the last step left it (an
        engine's state is more than the model's 16 numbers)."""
        if settings.mode != SimMode.SAMPLED:
            out = output_of(x_plus)
            return self.simulate_step(x_plus, out, settings), out
        plant = self.plant(settings)
        x = self.sensor.measure(plant.x)
        if self.observer is not None:
            x = self.observer.step_start(x)
        out = output_of(x)
        return self._ticks(plant, out, output_of if rebuild else None, output_of,
                           x if self.observer is not None else None), out

    def measure_pre_impact(self, x_minus: np.ndarray) -> np.ndarray:
        """What the supervisor plans the next step from: the measured ``x_minus`` of the
        step just walked, or the observer's estimate of it."""
        estimate, self._x_minus_estimate = self._x_minus_estimate, None
        return self.sensor.measure(x_minus) if estimate is None else estimate

    def _ticks(self, plant: TickPlant, output: Output, output_of=None,
               next_output=None, first: np.ndarray | None = None) -> StepRecord:
        """The step on the plant: the torque of the measured state, held one tick; the
        output built again (``output_of``) at the tick the plant's impact has resolved
        at, if that is not the step's first (``TickPlant.impact_settled``). With a
        ``predictor``, the torque of the state it will act on (``next_output`` builds the
        output of the next step from its first state; None: this step's output). With an
        ``observer``, its estimates instead of the measurements (``first``: the step's
        first), and of the x^- that ends the step (``measure_pre_impact``)."""
        obs, x, u = self.observer, first, None
        while True:
            if obs is not None and x is None:
                x = obs.tick(self.sensor.measure(plant.x), u, plant.step, plant.stance,
                             plant.settings)
            if output_of is not None and plant.step_time > 0.0 and plant.impact_settled():
                output = output_of(self.sensor.measure(plant.x) if obs is None else x)
            try:
                if obs is None:
                    x = self.sensor.measure(plant.x)
                u = self.controller.torque(output, x) if self.predictor is None else \
                    self.predictor.command(self.controller, output,
                                           next_output or (lambda _x, o=output: o), x,
                                           plant.step, plant.stance, plant.settings)
            except np.linalg.LinAlgError as exc:
                return plant.abort(f"integration failed: {exc}")
            if not np.all(np.isfinite(u)):
                return plant.abort("integration failed: the control law gave a non-finite "
                                   "torque")
            t0 = plant.time
            res = plant.tick(u)
            if res.record is not None:
                if obs is not None and res.impact is not None:
                    self._x_minus_estimate = obs.pre_impact(
                        self.sensor.measure(res.record.x_minus), u, plant.time - t0,
                        plant.settings)
                return res.record
            x = None


def _design_plant(model: BipedModel, settings: StepSettings) -> TickPlant:
    from .rigid import Plant
    return Plant(model, settings, None)
