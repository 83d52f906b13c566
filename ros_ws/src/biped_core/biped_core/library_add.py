"""A user's own gait, connected: designed next to its neighbours in step length, with the
one-step transitions to and from each of them, in one consistent library.

The new gait is designed (eq. 10) from its nearest neighbour with that neighbour's
zero-dynamics values [q2, theta_dot, dq2] kept within the band of the library spec
(``zero_dynamics_within``), the quantities eq. (26) must correct in one step; then the xi of
each new neighbour transition, both ways, as ``biped library build`` designs them (within
the torque envelope, or else within u_max only). A transition that misses (26) or a
physical constraint is kept marked infeasible, with the reasons, and is never walked.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import BipedError
from .gait import zero_dynamics_values
from .gait_design import GaitSpec
from .library import Gait, GaitLibrary
from .library_build import TRANSITION_MAXITER, design_library_gait, transition_task
from .parallel import pmap
from .paths import LIBRARY_SPEC_FILE, read_yaml

MIN_STEP, MAX_STEP = 0.05, 0.35       # [m] step lengths this robot can be asked for


@dataclass
class Added:
    """What adding one gait did."""

    gait: Gait
    neighbours: list[str]
    transitions: list[dict] = field(default_factory=list)   # {from, to, feasible, why}
    band: dict = field(default_factory=dict)                 # neighbour -> zero-dynamics gap

    def summary(self) -> dict:
        g = self.gait
        return {"name": g.name, "step_length": g.step_length, "speed": g.speed,
                "step_duration": g.step_duration, "cost": g.design.get("cost"),
                "residual": g.residual, "neighbours": self.neighbours,
                "zero_dynamics_gap": self.band, "transitions": self.transitions,
                "connected": any(t["feasible"] for t in self.transitions if t["to"] == g.name)
                and any(t["feasible"] for t in self.transitions if t["from"] == g.name)}


def neighbours_of(lib: GaitLibrary, step_length: float) -> list[str]:
    """The gaits just shorter and just longer in step length (one or two names)."""
    shorter = [n for n, g in lib.gaits.items() if g.step_length < step_length]
    longer = [n for n, g in lib.gaits.items() if g.step_length > step_length]
    out = []
    if shorter:
        out.append(max(shorter, key=lambda n: lib.gaits[n].step_length))
    if longer:
        out.append(min(longer, key=lambda n: lib.gaits[n].step_length))
    return out


def add_gait(params, lib: GaitLibrary, name: str, step_length: float,
             speed: float | None = None, starts: list[str] | None = None,
             torque_bound: float | None = None, maxiter: int = 80, restarts: int = 2,
             box_scale: float | None = None, transition_maxiter: int = TRANSITION_MAXITER,
             say=None) -> Added:
    """Design the gait ``name`` of ``step_length`` into ``lib`` (in place), with the
    transitions between it and its neighbours."""
    say = say or (lambda m: None)
    if name in lib.gaits:
        raise BipedError(f"the library already has a gait {name!r}")
    if not MIN_STEP <= step_length <= MAX_STEP:
        raise BipedError(f"the step length must lie in [{MIN_STEP}, {MAX_STEP}] m for this "
                         f"robot, got {step_length}")
    spec_file = read_yaml(LIBRARY_SPEC_FILE, "library spec")
    near = neighbours_of(lib, step_length)
    if not near:
        raise BipedError("the library holds no gait to design from")
    start_names = starts or sorted(near, key=lambda n: abs(lib.gaits[n].step_length
                                                           - step_length))
    start_gaits = [lib.gait(n) for n in start_names]
    gspec = GaitSpec.from_params(params, step_length, start_gaits[0].step_duration, speed,
                                 torque_bound)
    band = spec_file.get("zero_dynamics_within")
    if band:
        gspec = gspec.near_gait(start_gaits[0].x_star, band)
    scale = float(box_scale if box_scale is not None else spec_file.get("design_box_scale", 1.0))
    say(f"gait {name}: designing L = {step_length} m from {start_names} (neighbours {near})")
    gait = design_library_gait(params, name, gspec, [g.x_star for g in start_gaits],
                               start_names, say=say, box_scale=scale, maxiter=maxiter,
                               restarts=restarts)
    lib.gaits[name] = gait
    added = Added(gait, near)
    zd = zero_dynamics_values(gait.x_star)
    for n in near:
        gap = np.abs(zd - zero_dynamics_values(lib.gait(n).x_star))
        added.band[n] = {"q2": gap[0], "theta_dot": gap[1], "dq2": gap[2],
                         "within_band": bool(band is None or np.all(gap <= np.asarray(band)
                                                                    + 1e-9))}
    pairs = [p for n in near for p in ((n, name), (name, n))]
    say(f"gait {name}: designing the transitions {', '.join(f'{a}->{b}' for a, b in pairs)}")
    results = pmap(transition_task, [(params, lib, a, b, transition_maxiter, 1.0)
                                     for a, b in pairs], desc="transitions")
    for (a, b), tr in zip(pairs, results):
        lib.transitions[(a, b)] = tr
        why = tr.info.get("why_infeasible") or []
        added.transitions.append({"from": a, "to": b, "feasible": tr.feasible, "why": why,
                                  "peak_torque": tr.info.get("peak_torque"),
                                  "final_state_error": tr.info.get("final_state_error")})
        say(f"transition {a} -> {b}: " + ("feasible" if tr.feasible else
                                          "INFEASIBLE: " + "; ".join(why)))
    return added


def load_add_spec(path) -> list[dict]:
    """A spec of gaits to add: ``gaits: [{name, step_length, speed?, starts?}]``."""
    from .errors import ConfigError
    from .params import number_field
    doc = read_yaml(path, "gait spec")
    rows = doc.get("gaits") if isinstance(doc, dict) else None
    if not isinstance(rows, list) or not rows:
        raise ConfigError(f"gait spec {path}: expected 'gaits: [{{name, step_length}}, ...]'")
    out = []
    for i, r in enumerate(rows):
        where = f"gait spec {path}: gaits[{i}]"
        if not isinstance(r, dict) or not isinstance(r.get("name"), str):
            raise ConfigError(f"{where}: expected {{name, step_length}}")
        out.append({"name": r["name"], "step_length": number_field(r, "step_length", where),
                    "speed": number_field(r, "speed", where) if "speed" in r else None,
                    "starts": list(r.get("starts") or []) or None})
    names = [r["name"] for r in out]
    if len(set(names)) != len(names):
        raise ConfigError(f"gait spec {path}: a name appears twice")
    return out
