"""The plant a walk runs on, when it is not the design model: which engine integrates it, its
own robot (model error), and its actuators (a torque delay, saturation).

A ``PlantSpec`` says everything in which the plant differs from the model the controller was
designed on; ``make_plant`` builds the ``plant.TickPlant`` it describes. The controller, its
gains, its gait and the supervisor keep the design model (the parameter file): only the
plant, and its physical verdict (its own friction), change. ``PlantSpec()`` is the design
model itself, and a spec whose values equal the design model's is that same plant, so that
its walks are bit-identical to walks without a spec.

Engines (``modes.Engine``):

* ``rigid``: the design model's own engine (``rigid.Plant``), on the plant's robot;
* ``mujoco-pinned``: MuJoCo's dynamics on the model's own tree, the rigid impact map
  (``mujoco_pinned.PinnedPlant``): the conformance check of the model against an engine
  written elsewhere;
* ``mujoco``: a free-floating robot on MuJoCo's soft contact, which resolves the impacts
  (``mujoco_contact.ContactPlant``): the robustness question.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from . import constraints as C
from .actuators import MAX_DELAY_TICKS, Actuators
from .delay_compensation import compensated_ticks
from .errors import InputError
from .estimation import observer_gains, process_noise
from .model import NQ, NU, NX, BipedModel, as_state
from .modes import Engine, choice
from .params import PLANT_KEYS, Params, load_overlay, plant_value, with_plant_values
from .plant import TickPlant
from .rigid import Plant
from .sensing import NoiseSpec
from .settings import StepSettings


@dataclass(frozen=True)
class PlantSpec:
    """How the plant differs from the design model (the defaults: not at all)."""

    engine: Engine = Engine.RIGID
    values: tuple[tuple[str, float], ...] = ()     # the plant's own (name, value), PLANT_KEYS
    delay_ticks: int = 0                           # the command of this many ticks ago acts
    saturate: bool = False                         # clip |u_i| to limits.torque, counted
    free_running: float | None = None              # the free-running ROS loop's drives,
    miss_seed: int = 0                             # a deadline missed with this chance
    origin: dict = field(default_factory=dict, compare=False, hash=False)  # how it was given

    def __post_init__(self):
        object.__setattr__(self, "engine", choice(Engine, self.engine, "engine"))
        if not (isinstance(self.delay_ticks, int) and 0 <= self.delay_ticks <= MAX_DELAY_TICKS):
            raise InputError(f"the torque delay must be an integer in [0, {MAX_DELAY_TICKS}] "
                             f"ticks, got {self.delay_ticks!r}")
        if self.free_running is not None:
            if not 0.0 <= float(self.free_running) < 1.0:
                raise InputError(f"the free-running deadline-miss rate must lie in [0, 1), "
                                 f"got {self.free_running!r}")
            if self.delay_ticks:
                raise InputError("the free-running drives have a delay of their own (one "
                                 "tick): give no torque delay with them")

    @classmethod
    def from_options(cls, params: Params, engine=Engine.RIGID, plant_params=None,
                     model_error=None, delay_ticks: int = 0,
                     saturate: bool = False, free_running: float | None = None,
                     miss_seed: int = 0) -> "PlantSpec":
        """A spec from a plant overlay file (``plant_params``: a robot.yaml overlay), relative
        errors {name: rel} applied on top (``model_error``), a delay, saturation, and the
        free-running loop's drives with their seeded deadline misses. Values
        equal to the design model's are dropped: such a plant is the design model."""
        values: dict[str, float] = {}
        if plant_params:
            values.update(load_overlay(plant_params))
        for name, rel in (model_error or {}).items():
            values[name] = values.get(name, plant_value(params, name)) * (1.0 + rel)
        kept = tuple((k, float(v)) for k, v in sorted(values.items(), key=lambda kv:
                                                       PLANT_KEYS.index(kv[0]))
                     if float(v) != plant_value(params, k))
        origin = {"plant_params": str(plant_params) if plant_params else None,
                  "model_error": dict(model_error or {})}
        return cls(Engine(engine), kept, int(delay_ticks), bool(saturate),
                   None if free_running is None else float(free_running), int(miss_seed),
                   origin)

    @property
    def is_design_model(self) -> bool:
        """The plant is the design model itself: the rigid engine on the model's robot, with
        actuators that pass every command as it is."""
        return self.engine == Engine.RIGID and not self.values and not self.sampled_only

    @property
    def sampled_only(self) -> bool:
        """The plant acts at the control rate (another engine, a delay, saturation, the
        free-running drives): it is walked in the sampled mode only."""
        return self.engine != Engine.RIGID or bool(self.delay_ticks) or self.saturate or \
            self.free_running is not None

    @property
    def known_orbit(self) -> bool:
        """Whether the plant walks the design model's orbits (the library's references): the
        rigid engine on the model's dynamics (its friction may differ: it only judges) with
        no delay. Elsewhere a walk converges to an orbit of its own, if any."""
        return self.engine == Engine.RIGID and not self.delay_ticks \
            and self.free_running is None and all(k == "mu" for k, _ in self.values)

    def params(self, params: Params) -> Params:
        """The plant's own parameters: the design model's with the plant's values."""
        return with_plant_values(params, dict(self.values)) if self.values else params

    def limits(self, params: Params) -> C.PhysicalLimits:
        """The limits of the plant's physical verdict (its own friction)."""
        return C.PhysicalLimits.from_params(self.params(params))

    def describe(self, params: Params) -> dict:
        """What the plant is, for JSON summaries and logs: the engine, every value of the
        plant beside the design model's, the delay and the saturation."""
        own = dict(self.values)
        return {"engine": str(self.engine),
                "parameters": {k: {"plant": own.get(k, plant_value(params, k)),
                                   "design": plant_value(params, k)} for k in PLANT_KEYS},
                "differs": sorted(own), "torque_delay_ticks": self.delay_ticks,
                "saturate": self.saturate, "free_running_miss_rate": self.free_running,
                "miss_seed": self.miss_seed, **{k: v for k, v in self.origin.items() if v}}


def initial_state(x_ref: np.ndarray, perturbation=(), state=()) -> np.ndarray:
    """x^-_0 of a run: a full state, or x_ref with a velocity perturbation added to dq3..dq8
    (6 values) or dq1..dq8 (8 values). InputError for anything else."""
    if len(state):
        return as_state(state, "reset state")
    x0 = np.array(x_ref, dtype=float)
    if len(perturbation):
        p = as_state(perturbation, "velocity perturbation", len(perturbation))
        if len(p) not in (NU, NQ):
            raise InputError(f"velocity perturbation: expected 6 (dq3..dq8) or 8 (dq1..dq8) "
                             f"values, got {len(p)}")
        x0[NX - len(p):] += p
    return x0


def walks_sampled(plant: PlantSpec, noise_active: bool) -> bool:
    """Whether a walk must be in the sampled mode: the plant acts at the control rate
    (``PlantSpec.sampled_only``) or the controller measures with noise, drawn per tick."""
    return plant.sampled_only or noise_active


def make_plant(params: Params, spec: PlantSpec, settings: StepSettings,
               judge: bool = True) -> TickPlant:
    """The plant ``spec`` describes, with the step settings ``settings`` and, with
    ``judge``, the physical constraints checked at every tick (the ROS simulator's checks;
    offline walks judge the records)."""
    own = spec.params(params)
    limits = spec.limits(params) if judge else None
    actuators = Actuators(spec.delay_ticks, spec.saturate, params.limits.torque,
                          spec.free_running, spec.miss_seed)
    if spec.engine == Engine.RIGID:
        return Plant(BipedModel(own.robot), settings, limits, actuators)
    from .mujoco_contact import ContactPlant
    from .mujoco_pinned import PinnedPlant
    cls = PinnedPlant if spec.engine == Engine.MUJOCO_PINNED else ContactPlant
    return cls(own, settings, limits, actuators)


def with_engine(spec: PlantSpec | None, engine) -> PlantSpec:
    """``spec`` (or the design model) on another engine."""
    return replace(spec or PlantSpec(), engine=choice(Engine, engine, "engine"))


GAINS = ("own", "rigid")


@dataclass(frozen=True)
class Conditions:
    """Everything a walk runs on and sees that is not the design model: its plant, the noise
    on what the controller and the supervisor measure, and which gains an engine with an
    orbit of its own walks with (``own``: the library's for that engine, if it holds them;
    ``rigid``: the design model's), and the delay the controller compensates."""

    plant: PlantSpec = field(default_factory=PlantSpec)
    noise: NoiseSpec = field(default_factory=NoiseSpec)
    gains: str = "own"
    compensate_delay: int = 0       # the ticks of delay the controller predicts over
                                    # (``delay_compensation``; 0: none)
    observer: tuple[float, float] | None = None   # the gains of a state observer on the
                                    # sensor path (``estimation``; None: the measurements)
    kalman: tuple[float, float] | None = None     # the process noise of a Kalman filter on
                                    # the sensor path instead (``estimation``)
    step_to_step: bool = False      # judge convergence by the step-to-step change even where
                                    # the orbit is known (a sweep judges all points alike)

    def __post_init__(self):
        if self.gains not in GAINS:
            raise InputError(f"unknown gains {self.gains!r}; expected one of {', '.join(GAINS)}")
        compensated_ticks(self.compensate_delay, "--compensate-delay")
        if self.observer is not None and self.kalman is not None:
            raise InputError("--observer and --kalman are two observers: name one")
        if self.observer is not None:
            object.__setattr__(self, "observer", observer_gains(self.observer))
        if self.kalman is not None:
            object.__setattr__(self, "kalman", process_noise(self.kalman))
        if self.estimated and self.plant.engine == Engine.MUJOCO:
            name = "--observer" if self.observer is not None else "--kalman"
            raise InputError(f"{name} predicts each step's start by the design model's rigid "
                             f"impact, and MuJoCo's contact starts a step at its touchdown: "
                             f"the engines rigid and mujoco-pinned only")

    @property
    def estimated(self) -> bool:
        """The controller and the supervisor use an observer's estimate of the state."""
        return self.observer is not None or self.kalman is not None

    @property
    def nominal(self) -> bool:
        """The design model itself, measured exactly, under the plain controller."""
        return self.plant.is_design_model and not self.noise.active and \
            not self.compensate_delay and not self.estimated

    @property
    def stochastic(self) -> bool:
        """Its ticks are not deterministic (measurement noise, deadline misses): a walk is
        judged settled by the step-to-step change to ``feedback.settle_tol``."""
        return self.noise.active or bool(self.plant.free_running)

    @property
    def known_orbit(self) -> bool:
        """A walk converges to the library's reference (else: the step-to-step change)."""
        return self.plant.known_orbit and not self.step_to_step

    def describe(self, params: Params) -> dict:
        return {**self.plant.describe(params),
                "noise": {"angle": self.noise.angle, "rate": self.noise.rate,
                          "seed": self.noise.seed},
                "gains": self.gains, "compensate_delay": self.compensate_delay,
                "observer": list(self.observer) if self.observer else None,
                "kalman": list(self.kalman) if self.kalman is not None else None}


def conditions(params: Params, engine=Engine.RIGID, plant_params=None, model_error=(),
               delay_ticks: int = 0, saturate: bool = False, noise=(0.0, 0.0),
               noise_seed: int = 0, gains: str = "own",
               free_running: float | None = None, compensate_delay: int = 0,
               observer=None, kalman=None) -> Conditions:
    """``Conditions`` from the options of a command (``--engine``, ``--plant-params``,
    ``--model-error NAME=REL ...``, ``--delay-ticks``, ``--saturate``, ``--noise ANGLE RATE``,
    ``--noise-seed`` (which also seeds the misses), ``--gains``, ``--free-running``,
    ``--compensate-delay``, ``--observer``, ``--kalman``)."""
    from .params import parse_model_error
    spec = PlantSpec.from_options(params, engine, plant_params, parse_model_error(model_error),
                                  delay_ticks, saturate, free_running, noise_seed)
    return Conditions(spec, NoiseSpec(float(noise[0]), float(noise[1]), int(noise_seed)), gains,
                      int(compensate_delay), None if observer is None else tuple(observer),
                      None if kalman is None else tuple(kalman))
