"""Scenario files: what a launched run does.

```yaml
gait: gait2                   # gait to start on
perturbation: []              # velocity perturbation: [] | 6 values (dq3..dq8) | 8 (dq1..dq8)
steps: 20                     # steps to walk, then the run ends
policy: adaptive              # gain policy of the gait manager
free_running: false           # true: the simulator runs on the wall clock (no lockstep)
calls:                        # service calls, each made after step `after_step` ended
  - {after_step: 5, call: transition_to_gait, target: gait1}
  - {after_step: 8, call: set_gain_policy, policy: K4}
  - {after_step: 9, call: push, impulse: [2.0, 0.0, 0.0]}
  - {after_step: 10, call: transition_to_gait, target: nosuch, expect: rejected}
```

The simulator pauses at each of those impacts until the calls are made, so a scenario
gives the same run every time. A call that is refused ends the run as one that did not go
as written (status 1), unless it says ``expect: rejected``; a call that says so and is
accepted ends it so too. ``check`` tests the scenario against the gait library and the
gain policies before anything starts.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from biped_core.errors import ConfigError
from biped_core.paths import read_yaml

CALLS = {
    "transition_to_gait": {"target": str, "use_transition_controller": bool, "baseline": str},
    "set_gain_policy": {"policy": str},
    "push": {"impulse": list},
}
EXPECT = ("accepted", "rejected")
REQUIRED = {"transition_to_gait": ("target",), "set_gain_policy": ("policy",),
            "push": ("impulse",)}
KEYS = {"gait", "perturbation", "steps", "policy", "calls", "free_running", "realtime"}


@dataclass(frozen=True)
class Call:
    after_step: int
    call: str
    args: dict
    expect: str = "accepted"


@dataclass(frozen=True)
class Scenario:
    gait: str = "gait2"
    perturbation: tuple[float, ...] = ()
    steps: int = 20
    policy: str = "adaptive"
    free_running: bool = False
    calls: tuple[Call, ...] = field(default_factory=tuple)

    @property
    def breakpoints(self) -> list[int]:
        return sorted({c.after_step for c in self.calls})

    def check(self, library, where: str = "scenario") -> None:
        """ConfigError if the scenario names a gait the library lacks or a gain policy none
        of its gaits has: bad input, found before any process starts."""
        from biped_core.errors import BipedError
        from biped_core.scheduler import check_policy
        try:
            library.gait(self.gait)
            for gait in library.gaits.values():
                check_policy(self.policy, list(gait.gains))
            for c in self.calls:
                if c.call == "set_gain_policy" and c.expect == "accepted":
                    check_policy(c.args["policy"], list(library.gait(self.gait).gains))
        except BipedError as exc:
            raise ConfigError(f"{where}: {exc}") from None


def parse_scenario(doc: Any, where: str = "<scenario>") -> Scenario:
    if not isinstance(doc, dict):
        raise ConfigError(f"{where}: expected a mapping")
    unknown = set(doc) - KEYS
    if unknown:
        raise ConfigError(f"{where}: unknown keys {sorted(unknown)}; expected {sorted(KEYS)}")
    steps = doc.get("steps", 20)
    if not isinstance(steps, int) or steps < 1:
        raise ConfigError(f"{where}: 'steps' must be a positive integer, got {steps!r}")
    pert = doc.get("perturbation") or []
    if not isinstance(pert, list) or len(pert) not in (0, 6, 8) or \
            not all(isinstance(v, (int, float)) and math.isfinite(v) for v in pert):
        raise ConfigError(f"{where}: 'perturbation' must be [] or 6 or 8 finite numbers")
    calls = []
    for i, c in enumerate(doc.get("calls") or []):
        w = f"{where}: calls[{i}]"
        if not isinstance(c, dict) or c.get("call") not in CALLS:
            raise ConfigError(f"{w}: 'call' must be one of {sorted(CALLS)}")
        after = c.get("after_step")
        if not isinstance(after, int) or not 1 <= after < steps:
            raise ConfigError(f"{w}: 'after_step' must be an integer in [1, {steps - 1}]")
        spec = CALLS[c["call"]]
        expect = c.get("expect", "accepted")
        if expect not in EXPECT:
            raise ConfigError(f"{w}: 'expect' must be one of {', '.join(EXPECT)}")
        args = {k: v for k, v in c.items() if k not in ("call", "after_step", "expect")}
        for k, v in args.items():
            if k not in spec:
                raise ConfigError(f"{w}: unknown argument {k!r} for {c['call']}")
            if not isinstance(v, spec[k]):
                raise ConfigError(f"{w}: {k!r} must be a {spec[k].__name__}")
        for k in REQUIRED[c["call"]]:
            if k not in args:
                raise ConfigError(f"{w}: {c['call']} needs {k!r}")
        calls.append(Call(after, c["call"], args, expect))
    free = doc.get("free_running", doc.get("realtime", False))      # realtime: the old name
    return Scenario(gait=str(doc.get("gait", "gait2")), perturbation=tuple(float(v) for v in pert),
                    steps=steps, policy=str(doc.get("policy", "adaptive")),
                    free_running=bool(free), calls=tuple(calls))


def load_scenario(path: str | Path) -> Scenario:
    return parse_scenario(read_yaml(path, "scenario"), str(path))
