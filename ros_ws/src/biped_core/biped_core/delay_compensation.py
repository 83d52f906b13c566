"""Delay compensation: the controller predicts, on its own design model, the state its command
will act on (a predictor in the manner of Smith's), across the step's impact.

Under a torque delay of d ticks (``actuators``) the command sent at tick k acts at tick
k + d, after the d commands still in flight. Without compensation a delay of two ticks or
more breaks every walk of gait 1: the first d ticks after each impact get the old step's last
commands (the same physical joints, relabeled), and the new swing foot dips below the
ground just after lift-off. The predictor integrates the design model from the measured
state under the commands in flight:

* if the step goes on over them, the command is the control law (eq. 11) at the predicted
  state x(k + d);
* if the step's impact comes among them, the command acts in the next step: it is the law at
  the state the next step reaches from the predicted post-impact state x+ (eq. 3) under the
  commands still in flight after the impact (relabeled, as the drives relabel them), for
  the output built from x+ (eq. 12) with this step's plan (its beta; the supervisor plans
  the next step only at the measured impact), in this step's joint convention.

Exact on the design model itself (the predictor and the plant are one integrator), across
the impact too; under model error or noise it predicts with the model's error. (Until
2026-12-24 every command whose impact came among those in flight was the law at x+ itself,
though all but the first act one or more ticks after it: the compensated walks of gait 1
and of the transition to it then settled 5e-6 to 3e-4 from the reference, and the
transition under 8 ticks broke the friction limit in step 8.) The ROS controller node uses
it too (its parameter ``compensate_delay``).
"""
from __future__ import annotations

from collections import deque
from typing import TYPE_CHECKING, Callable

import numpy as np

from .actuators import MAX_DELAY_TICKS
from .control import Controller, Output
from .errors import InputError
from .model import BipedModel, relabel_torque
from .settings import StepSettings

if TYPE_CHECKING:
    from .plant import TickPlant


def compensated_ticks(ticks, what: str) -> int:
    """The ticks of delay a controller compensates (0: none), or InputError naming ``what``
    (the option or the parameter)."""
    if not (isinstance(ticks, int) and 0 <= ticks <= MAX_DELAY_TICKS):
        raise InputError(f"{what}: ticks in [0, {MAX_DELAY_TICKS}], got {ticks!r}")
    return ticks


class DelayPredictor:
    """The commands a controller has in flight for a delay of ``ticks`` ticks, and the
    command to send now for the state it will act on (``command``)."""

    def __init__(self, model: BipedModel, ticks: int):
        if compensated_ticks(ticks, "a compensated delay") == 0:
            raise InputError("a compensated delay of 0 ticks needs no predictor")
        self.model = model
        self.ticks = ticks
        self._sent: deque = deque(maxlen=self.ticks)   # in flight, the oldest first
        self._stance: int | None = None                # the convention they are in
        self._loop = None                              # rigid.DesignLoop, at first use

    def restart(self) -> None:
        """A new run: nothing in flight (its first command fills the drives' line)."""
        self._sent.clear()
        self._stance = None

    def switch_stance(self, old: int, new: int) -> None:
        """An impact: the commands in flight act on the same physical joints, in the new
        stance's convention (as ``Actuators.switch_stance``)."""
        self._sent = deque((relabel_torque(u, old, new) for u in self._sent),
                           maxlen=self.ticks)

    def _predictor(self, settings: StepSettings) -> TickPlant:
        """The design model's zero-order-hold loop (``rigid.Plant``, unjudged): the
        controller's own model, imported only by a controller that compensates."""
        if self._loop is None:
            from .rigid import DesignLoop
            self._loop = DesignLoop(self.model)
        return self._loop.plant(settings)

    def command(self, controller: Controller, output: Output,
                next_output: Callable[[np.ndarray], Output], x: np.ndarray, step: int,
                stance: int, settings: StepSettings) -> np.ndarray:
        """The torque to send at the measured state ``x`` of step ``step`` (stance
        ``stance``): the law at the state it will act on. ``next_output`` builds the
        output of a step from its first state."""
        if self._stance is not None and stance != self._stance:
            self.switch_stance(self._stance, stance)
        self._stance = stance
        target, out, relabel = x, output, None
        if self._sent:
            pred = self._predictor(settings)
            pred.begin(x, step, stance)
            sent = list(self._sent)
            for i, u in enumerate(sent):
                res = pred.tick(u)
                if res.record is not None:
                    break
            else:
                res = None
            if res is None:
                target = pred.x
            elif res.impact is not None:
                x_plus = res.impact.x_plus
                out, relabel = next_output(x_plus), (1 - stance, stance)
                target = self._after_impact(pred, x_plus, step + 1, 1 - stance,
                                            [relabel_torque(u, stance, 1 - stance)
                                             for u in sent[i + 1:]])
        u = controller.torque(out, target)
        if relabel is not None:
            u = relabel_torque(u, *relabel)
        self._send(u)
        return u

    @staticmethod
    def _after_impact(pred: "TickPlant", x_plus: np.ndarray, step: int, stance: int,
                      rest: list) -> np.ndarray:
        """The state of the next step (``step``, ``stance``) after the commands ``rest``
        (in its convention) from x+: the one the command being sent acts on. x+ itself if a
        step shorter than the delay ends among them too."""
        if not rest:
            return x_plus
        pred.begin(x_plus, step, stance)
        for u in rest:
            if pred.tick(u).record is not None:
                return x_plus
        return pred.x

    def _send(self, u: np.ndarray) -> None:
        if not self._sent:                  # a run's first command fills the drives' line
            self._sent.extend([u] * self.ticks)
        else:
            self._sent.append(u)
