"""Walking: many steps of the closed loop under the supervisor's plans (eq. 17), and what a
walk leaves behind.

``walk`` starts a walk from a pre-impact state (``hybrid.Simulator.start``), asks the
``supervisor.GaitSupervisor`` for the plan of every step from the state the sensor gives it,
and walks the step on the closed loop; ``WalkResult`` holds the steps and their plans.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import constraints as C
from .hybrid import Simulator
from .model import NX, as_state
from .modes import Convergence, Phase
from .records import StepRecord
from .settings import StepSettings
from .supervisor import GaitSupervisor, StepPlan


def first_below(values, tol: float, start: int = 1) -> int | None:
    """The index (counted from ``start``) of the first value below ``tol``, or None: where a
    walk has converged in the sense of eq. (18)."""
    return next((k for k, v in enumerate(values, start) if v < tol), None)


def converged_at(values, tol: float, convergence: Convergence, start: int = 1,
                 min_run: int = 1) -> int | None:
    """The step a walk has converged at, judged by ``values`` after each step (counted from
    ``start``): on the design model, the first within ``tol`` of the reference (eq. 18);
    by the step-to-step change (an orbit of the plant's own), the first step from which the
    change stays below ``tol`` to the end of the walk, over at least ``min_run`` steps
    (``feedback.settle_steps`` under noise or deadline misses, else 1): a walk that pauses on
    its way (as it leaves a start placed on an orbit that only the reset reaches) has not
    converged, nor has one whose change under noise dips below the tolerance in its last few
    steps."""
    values = list(values)
    if convergence == Convergence.REFERENCE:
        return first_below(values, tol, start)
    k = len(values)
    while k > 0 and values[k - 1] < tol:
        k -= 1
    return k + start if len(values) - k >= max(1, min_run) else None


def judged_converged_at(supervisor: GaitSupervisor, values, start: int = 1) -> int | None:
    """``converged_at`` in the supervisor's sense: its tolerance, its convergence (to the
    reference or by the change) and its shortest settled run."""
    return converged_at(values, supervisor.convergence_tol, supervisor.convergence, start,
                        supervisor.settle_steps)


def step_changes(x0: np.ndarray, x_minus: list[np.ndarray]) -> list[float]:
    """||x_k - x_{k-1}|| after each step k (x_0 the initial state)."""
    prev, out = x0, []
    for x in x_minus:
        out.append(float(np.linalg.norm(x - prev)))
        prev = x
    return out


def result_converged(supervisor: GaitSupervisor, x: np.ndarray) -> bool:
    """Whether a walk may stop after its last step, converged in the supervisor's sense:
    within the tolerance of the reference (eq. 18). A walk judged by its step-to-step change
    never stops early: one step's change below the tolerance says nothing of the next ones
    (under measurement noise the change wanders about the tolerance; a walk may pause on its
    way), so it walks all its steps and ``converged_at`` judges the change to its end."""
    return supervisor.convergence == Convergence.REFERENCE and \
        bool(np.linalg.norm(x - supervisor.reference(supervisor.gait)) <
             supervisor.convergence_tol)


@dataclass
class WalkResult:
    steps: list[StepRecord]
    plans: list[StepPlan]
    x0: np.ndarray
    fell: str | None

    def errors(self, reference_of) -> list[float]:
        """||x_k - x_ref|| after each step, to the reference of the gait it aimed at."""
        return [float(np.linalg.norm(s.x_minus - reference_of(p.gait)))
                for s, p in zip(self.steps, self.plans)]

    def verdict(self, limits: C.PhysicalLimits) -> C.Verdict:
        """Which steps broke which physical constraint."""
        return C.Verdict([rec.violations(limits) for rec in self.steps])

    def changes(self) -> list[float]:
        """||x_k - x_{k-1}|| after each step (x_0 the initial state)."""
        return step_changes(self.x0, [s.x_minus for s in self.steps])

    def settle_values(self, convergence: Convergence, reference_of) -> list[float]:
        """After each step, what convergence is judged by: the distance to the reference of
        the gait aimed at, or the step-to-step change."""
        if convergence == Convergence.REFERENCE:
            return self.errors(reference_of)
        return self.changes()

    def converged_at(self, supervisor: GaitSupervisor) -> int | None:
        """The step the walk has converged at, as its supervisor judges it."""
        return judged_converged_at(supervisor, self.settle_values(supervisor.convergence,
                                                                  supervisor.reference))


def walk(sim: Simulator, supervisor: GaitSupervisor, x0_minus, steps: int,
         settings: StepSettings, requests: dict[int, tuple] | None = None,
         stop_when_converged: bool = False,
         stop_on_violation: C.PhysicalLimits | None = None,
         first: tuple[int, StepSettings] | None = None,
         carry: np.ndarray | None = None) -> WalkResult:
    """Walk up to ``steps`` steps from the pre-impact state x0 (step 1 starts at Delta(x0)):
    the composition of eq. (17), of each step's map P_{n_k} (eq. 21).

    ``requests`` maps a step index k to ``request_transition`` arguments, made after step k
    ended (k = 0: before the first step). ``stop_when_converged``: end the walk at the step
    ``result_converged`` allows (never under the step-to-step change). Each record's
    ``impact`` is the impact that ends it. With ``stop_on_violation`` (the limits to judge
    by), the walk ends with the first step that breaks a physical constraint. ``first`` =
    (n, settings): the first n steps are integrated with these settings instead (a denser
    record, say). ``carry``: the engine's state beyond x0 (``Simulator.start``; a walk on an
    engine's orbit starts with the orbit's, ``experiments.orbit_carry``).
    """
    x = as_state(x0_minus, "initial state", NX)
    x_plus = sim.start(x, first[1] if first is not None and first[0] > 0 else settings,
                       carry).x_plus
    records: list[StepRecord] = []
    plans: list[StepPlan] = []
    fell = None
    requests = dict(requests or {})
    for k in range(0, steps + 1):
        if k > 0:
            plan = supervisor.plan_step(sim.measure_pre_impact(x))
            st = first[1] if first is not None and k <= first[0] else settings
            rec, _ = sim.walk_step(x_plus, plan.output, st)
            records.append(rec)
            plans.append(plan)
            if rec.fall:
                fell = f"step {k}: {rec.fall}"
                break
            x, x_plus = rec.x_minus, rec.impact.x_plus
            if stop_on_violation is not None and rec.violations(stop_on_violation):
                break
        if k in requests:
            supervisor.request_transition(*requests[k])
        if stop_when_converged and k > 0 and supervisor.phase == Phase.WALKING and \
                result_converged(supervisor, x):
            break
    return WalkResult(records, plans, as_state(x0_minus, "initial state", NX), fell)
