"""Step-to-step supervision: which output each step walks under, and multi-step walking.

The supervisor is shared by the offline simulation and the ROS gait manager, so that both
make the same decisions from the same pre-impact states. For step k it turns x^-_{k-1}
into a ``StepPlan``:

* ``event``: event-based output of eq. (12) toward the current gait's x*, with
  beta_k = -K_{n_k}(x_{k-1} - x*) from the gain scheduler (Algorithm 1 or a fixed gain);
* ``transition``: the transition output of eq. (23) from the source gait's x^+ to the
  target gait's x*, with the library's xi (one step), after which the target gait's
  event-based controller takes over with Algorithm 1 restarted at n = 1;
* ``nominal``: the target gait's fixed h_d (the "naive switch" baseline).

Transition sequencing: a request is accepted only while no other is under way; it is
planned as a path of one-step transitions through the library (fewest hops). Each hop
waits for a step at which the walk is within ``hop_tolerance`` of the current gait (||dx||,
or the step-to-step change where that is the measure), then walks one transition step.
Under noise that is one quiet step, not the settled run that ``converged`` asks for: a run
delayed the hop without a better transition, and under 5 % deadline misses it never came
(the README's free-running section). Baselines replace the transition step by a ``direct``
switch (event-based output toward the new gait from the actual state) or a ``naive``
switch (the new gait's fixed h_d).
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from .control import Output, event_output, nominal_output, transition_output
from .errors import BipedError
from .library import GaitLibrary
from .model import NU, as_state
from .modes import Baseline, Convergence, Phase, StepMode
from .scheduler import NO_FEEDBACK, GainScheduler, check_policy


@dataclass(frozen=True)
class StepPlan:
    """What one step walks under; everything the controller needs besides x^+."""

    step: int
    gait: str                       # the gait whose x* the step aims at
    mode: StepMode
    gain_index: int                 # n_k (0: no feedback)
    amplitude: np.ndarray           # beta_k (event) or xi (transition), 6 values [rad]
    x_desired: np.ndarray           # desired final state x^- (16)
    h_start: np.ndarray | None      # the state h starts from (transition, nominal: a gait's
                                    # x^+); None: the step's actual x^+ (event, eq. 12)
    error_norm: float               # ||x_{k-1} - x_ref|| of the gait aimed at

    def output(self, x_plus: np.ndarray) -> Output:
        """The virtual-constraint output for this step, given the step's actual x^+."""
        if self.mode == StepMode.EVENT:
            return event_output(x_plus, self.x_desired, self.amplitude)
        if self.mode == StepMode.TRANSITION:
            return transition_output(self.h_start, self.x_desired, self.amplitude)
        return nominal_output(self.h_start, self.x_desired)


@dataclass
class TransitionRequest:
    accepted: bool
    message: str
    path: list[str] = field(default_factory=list)   # gaits visited, current first
    first_step: int = -1
    xi: list[np.ndarray] = field(default_factory=list)


class GaitSupervisor:
    """Gait, gain policy and transition state machine of one walk.

    ``references`` maps each gait to the state its walk converges to, the reference of dx
    in eq. (15): x* in continuous time; the sampled loop has nearby fixed points of its
    own (``GaitLibrary.references``). The desired final state of the outputs is always the
    gait's x*. ``convergence`` says what the walk converges to: its reference (the design
    model's orbit), or, on a plant with an orbit of its own (model error, a delay, MuJoCo),
    whatever orbit it settles on: the step-to-step change below the tolerance. A hop of a
    transition waits for convergence in the same sense."""

    def __init__(self, library: GaitLibrary, gait: str, policy: str, epsilon: float,
                 convergence_tol: float, references: dict[str, np.ndarray] | None = None,
                 hop_tolerance: float | None = None,
                 convergence: Convergence = Convergence.REFERENCE, settle_steps: int = 1):
        self.library = library
        self.settle_steps = settle_steps    # judged by the change: its shortest settled run
        self._settles = deque(maxlen=max(1, settle_steps))    # the last steps' measures
        self.gait = library.gait(gait).name
        self.policy = policy
        self.epsilon = epsilon
        self.convergence_tol = convergence_tol
        self.hop_tolerance = convergence_tol if hop_tolerance is None else hop_tolerance
        self.references = dict(references or {})
        self.scheduler = self._scheduler(self.gait, policy)
        self.hops: deque[str] = deque()
        self.target: str | None = None
        self.baseline: Baseline | None = None
        self.phase = Phase.WALKING
        self.next_step = 1
        self.first_transition_step = -1
        self.last_error = float("nan")
        self.last_change = float("inf")         # ||x_{k-1} - x_{k-2}||: inf at a walk's start
        self.convergence = Convergence(convergence)
        self._x_last: np.ndarray | None = None
        self.last_mode = StepMode.EVENT
        self.converged = False

    @classmethod
    def from_params(cls, params, library: GaitLibrary, gait: str, policy: str,
                    references: dict[str, np.ndarray] | None = None,
                    hop_tolerance: float | None = None,
                    convergence: Convergence = Convergence.REFERENCE,
                    noisy: bool = False) -> "GaitSupervisor":
        """A supervisor with Algorithm 1's epsilon and the convergence tolerance of the
        parameter file (``settle_tol`` for a walk whose states are measured with noise, over
        a final run of ``settle_steps`` steps)."""
        fb = params.feedback
        tol, settle_steps = fb.settling(noisy)
        return cls(library, gait, policy, fb.algorithm_epsilon, tol, references,
                   hop_tolerance, Convergence.STEP if noisy else convergence, settle_steps)

    # ---- helpers ----------------------------------------------------------------------
    def reference(self, gait: str) -> np.ndarray:
        """The reference of dx = x - x_ref for ``gait`` in this walk's simulation mode."""
        ref = self.references.get(gait)
        return self.library.gait(gait).x_star if ref is None else ref

    def x_desired(self, gait: str) -> np.ndarray:
        """The gait's desired final state x^-, the end of its virtual constraints."""
        return self.library.gait(gait).x_star

    def _offset(self, gait: str, beta: np.ndarray) -> np.ndarray:
        """beta_k with the gait's offset beta* where its orbit has one (eq. 15 about the
        orbit (x*, beta*) the engine walks)."""
        offset = self.library.gait(gait).beta_offset
        return beta if offset is None else beta + offset

    def _scheduler(self, gait: str, policy: str) -> GainScheduler:
        g = self.library.gait(gait)
        if policy != NO_FEEDBACK and not g.gains:
            raise BipedError(f"gait {gait!r} has no gains in the library; run "
                             f"`biped library build`")
        check_policy(policy, list(g.gains))
        return GainScheduler(g.gains, policy, self.epsilon, self.convergence_tol)

    def set_policy(self, policy: str) -> None:
        """Switch between ``adaptive``, a fixed ``K_m`` and ``none`` (takes effect next step)."""
        self.scheduler = self._scheduler(self.gait, policy)
        self.policy = policy

    def plan_path(self, target: str) -> list[str]:
        """Fewest feasible one-step transitions from the current gait to ``target`` (breadth
        first); an infeasible transition of the library is never part of a plan."""
        self.library.gait(target)
        prev: dict[str, str | None] = {self.gait: None}
        queue = deque([self.gait])
        while queue:
            g = queue.popleft()
            if g == target:
                break
            for (src, dst), tr in self.library.transitions.items():
                if src == g and dst not in prev and tr.feasible:
                    prev[dst] = g
                    queue.append(dst)
        if target not in prev:
            return []
        path = [target]
        while prev[path[-1]] is not None:
            path.append(prev[path[-1]])
        return path[::-1]

    # ---- requests -----------------------------------------------------------------------
    def request_transition(self, target: str, use_transition_controller: bool = True,
                           baseline: str = Baseline.DIRECT) -> TransitionRequest:
        """Accept or reject a transition request; an accepted one starts at the next step
        at which the walk has converged to the current gait. Rejections change nothing."""
        if target not in self.library.gaits:
            return TransitionRequest(False, f"unknown gait {target!r}; the library holds "
                                            f"{', '.join(self.library.names())}")
        if self.phase != Phase.WALKING:
            return TransitionRequest(False, f"a transition to {self.target!r} is already under "
                                            f"way (phase {self.phase})")
        if target == self.gait:
            return TransitionRequest(False, f"already walking {target!r}")
        if not use_transition_controller:
            if baseline not in list(Baseline):
                return TransitionRequest(False, f"unknown baseline {baseline!r}; expected "
                                                f"one of {', '.join(Baseline)}")
            path = [self.gait, target]
        else:
            path = self.plan_path(target)
            if not path:
                return TransitionRequest(False, self.why_no_path(target))
        self.hops = deque(path[1:])
        self.target = target
        self.baseline = None if use_transition_controller else Baseline(baseline)
        self.phase = Phase.WAITING
        xi = [self.library.transitions[(a, b)].xi for a, b in zip(path, path[1:])] \
            if use_transition_controller else []
        return TransitionRequest(True, "accepted", path, self.next_step, xi)

    def why_no_path(self, target: str) -> str:
        """Why no plan leads to ``target``: no transition at all, or only infeasible ones."""
        bad = [f"{a}->{b}" for (a, b), tr in self.library.transitions.items() if not tr.feasible]
        text = f"no chain of feasible one-step transitions leads from {self.gait!r} to {target!r}"
        if bad:
            text += f" (the library marks {', '.join(bad)} infeasible)"
        return text + "; design the missing ones with `biped transition design --save`"

    # ---- planning -------------------------------------------------------------------------
    def plan_step(self, x_prev) -> StepPlan:
        """The plan of step ``next_step`` from the pre-impact state that ended the last step:
        its output and beta_k, which make the step the closed-loop map P_{n_k} of eq. (16)."""
        x_prev = as_state(x_prev, "pre-impact state")
        k = self.next_step
        dx = x_prev - self.reference(self.gait)
        err = float(np.linalg.norm(dx))
        self.last_error = err
        if self._x_last is not None:
            self.last_change = float(np.linalg.norm(x_prev - self._x_last))
        self._x_last = x_prev
        self._settles.append(err if self.convergence == Convergence.REFERENCE
                             else self.last_change)
        self.converged = self.settled(self.convergence_tol)
        if self.hops and self._settles[-1] < self.hop_tolerance:
            plan = self._hop_plan(k, x_prev)
        else:
            if self.phase == Phase.CONVERGING and not self.hops and self.converged:
                self.phase, self.target, self.baseline = Phase.WALKING, None, None
            beta, n = self.scheduler.beta(dx)
            plan = StepPlan(k, self.gait, StepMode.EVENT, n, self._offset(self.gait, beta),
                            self.x_desired(self.gait), None, err)
        self.next_step = k + 1
        self.last_mode = plan.mode
        return plan

    def settled(self, tol: float) -> bool:
        """Whether the walk has converged to within ``tol`` at the last step planned from:
        its measure (the error to the reference, or the step-to-step change) below ``tol``
        over the last ``settle_steps`` steps, the rule of ``walking.converged_at`` (one step
        on the design model; under noise a single quiet step does not count)."""
        s = self._settles
        return len(s) == s.maxlen and max(s) < tol

    def _hop_plan(self, k: int, x_prev: np.ndarray) -> StepPlan:
        """One transition step (or baseline switch) from the current gait to the next hop."""
        source, dest = self.gait, self.hops.popleft()
        if self.phase == Phase.WAITING:
            self.first_transition_step = k
        x_dest = self.reference(dest)
        err_dest = float(np.linalg.norm(x_prev - x_dest))
        x_goal = self.x_desired(dest)
        self.scheduler = self._scheduler(dest, self.policy)     # Algorithm 1 restarts at n = 1
        if self.baseline is None:
            xi = self.library.transitions[(source, dest)].xi
            plan = StepPlan(k, dest, StepMode.TRANSITION, 0, xi.copy(), x_goal,
                            self.library.gait(source).x_plus, err_dest)
        elif self.baseline == Baseline.DIRECT:
            beta, n = self.scheduler.beta(x_prev - x_dest)
            plan = StepPlan(k, dest, StepMode.EVENT, n, self._offset(dest, beta), x_goal, None,
                            err_dest)
        else:
            plan = StepPlan(k, dest, StepMode.NOMINAL, 0, np.zeros(NU), x_goal,
                            self.library.gait(dest).x_plus, err_dest)
        self.gait = dest
        self.phase = Phase.CONVERGING
        return plan

    def status(self) -> dict:
        return {"gait": self.gait, "target": self.target or self.gait, "phase": self.phase,
                "gain_index": self.scheduler.index if self.policy != NO_FEEDBACK else 0,
                "error_norm": self.last_error, "converged": self.converged,
                "step_change": self.last_change, "mode": self.last_mode,
                "policy": self.policy, "hops": list(self.hops)}
