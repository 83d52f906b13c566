"""The gait library: a YAML data file read by the core, the commands and the nodes.

Per gait it holds what was published (if anything) and what was computed from it: the
fixed point x* of P(x; x, 0) (``poincare.periodic_gait``), x^+ = Delta(x*), the step's
geometry and timing, the open-loop eigenvalues, the gains K1..K4 and their closed-loop
eigenvalues, and the fixed point of the sampled (zero-order hold) loop. Per ordered pair of
gaits it holds the transition parameters xi (eq. 25) with the design's verdict. Every
entry says whether it is ``published`` or ``designed``; computed values sit under
``computed``.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .errors import ConfigError, UnknownGaitError
from .model import NU, NX
from .modes import SimMode
from .params import number_field
from .paths import DEFAULT_LIBRARY_FILE, in_package_data, output_file, read_yaml
from .serialize import plain

FORMAT = "biped-gait-library"
VERSION = 1
SOURCES = ("published", "designed")


@dataclass
class Gait:
    """One periodic gait."""

    name: str
    source: str                             # "published" or "designed"
    x_star: np.ndarray                      # fixed point: desired final state x^- (16)
    x_plus: np.ndarray                      # Delta(x*) (16)
    residual: float                         # ||P(x*; x*, 0) - x*||
    step_length: float                      # [m]
    step_width: float                       # [m]
    step_duration: float                    # [s]
    speed: float                            # [m/s]
    published: dict = field(default_factory=dict)
    eigenvalues_open_loop: list = field(default_factory=list)
    gains: dict[str, np.ndarray] = field(default_factory=dict)
    closed_loop_eigenvalues: dict[str, list] = field(default_factory=dict)
    design: dict = field(default_factory=dict)
    sampled: dict = field(default_factory=dict)   # {control_rate, fixed_point, residual, ...}
    # An engine's own orbit and gains (``engine_gains``): engine -> {control_rate,
    # fixed_point, residual, gains, eigenvalues, ...}
    engines: dict[str, dict] = field(default_factory=dict)
    # An engine's orbit with an offset beta* of the end coefficients (``orbit_search``): the
    # event-based step walks beta* - K dx. None: no offset (the design model's orbits).
    beta_offset: np.ndarray | None = None

    def engine_entry(self, engine: str, control_rate: float) -> dict | None:
        """The engine's own orbit and gains at this control rate, if the library has them."""
        e = self.engines.get(str(engine))
        return e if e and abs(e["control_rate"] - control_rate) < 1e-9 else None

    def engine_carry(self, engine: str, control_rate: float) -> np.ndarray | None:
        """What the engine's state holds on its own orbit beyond x* (its ``carry``: the
        trailing foot's motion at touchdown), where the library holds the orbit: a walk that
        starts on the orbit starts with it."""
        e = self.engine_entry(engine, control_rate)
        return None if e is None or e.get("carry") is None else np.asarray(e["carry"], float)


@dataclass
class TransitionParams:
    """xi of eq. (25) for the one-step transition from ``source`` to ``target``."""

    source: str
    target: str
    xi: np.ndarray
    info: dict = field(default_factory=dict)

    @property
    def feasible(self) -> bool:
        """Whether its design met (26) and every physical constraint: only a feasible
        transition is ever walked."""
        return bool(self.info.get("feasible", False))


@dataclass
class GaitLibrary:
    gaits: dict[str, Gait]
    transitions: dict[tuple[str, str], TransitionParams] = field(default_factory=dict)
    notes: str = ""
    path: str = ""

    def gait(self, name: str) -> Gait:
        try:
            return self.gaits[name]
        except KeyError:
            raise UnknownGaitError(f"unknown gait {name!r}; the library {self.path or ''} holds: "
                                   f"{', '.join(sorted(self.gaits)) or '(none)'}") from None

    def transition(self, source: str, target: str) -> TransitionParams | None:
        self.gait(source)
        self.gait(target)
        return self.transitions.get((source, target))

    def names(self) -> list[str]:
        """The gaits' names, by step length (shortest first)."""
        return sorted(self.gaits, key=lambda n: (self.gaits[n].step_length, n))

    def remove_gait(self, name: str) -> None:
        """Remove a gait and every transition to or from it."""
        self.gait(name)
        del self.gaits[name]
        self.transitions = {k: t for k, t in self.transitions.items() if name not in k}

    def set_transition(self, tr: "TransitionParams") -> None:
        """Add (or replace) the transition ``tr.source`` -> ``tr.target``."""
        self.transition(tr.source, tr.target)
        self.transitions[(tr.source, tr.target)] = tr

    def neighbour_pairs(self) -> list[tuple[str, str]]:
        """Every ordered pair of gaits adjacent in step length."""
        order = self.names()
        return [p for a, b in zip(order, order[1:]) for p in ((a, b), (b, a))]

    def references(self, mode: str, control_rate: float,
                   engine: str = "rigid") -> dict[str, np.ndarray]:
        """The state each gait's walk converges to in a simulation mode (the reference of
        dx in eq. 15): x* in continuous time, the stored fixed point of the sampled loop in
        the sampled mode at its control rate (gaits without one for that rate: x*), and an
        engine's own orbit where the library holds one for it."""
        if mode != SimMode.SAMPLED:
            return {n: g.x_star for n, g in self.gaits.items()}
        out = {}
        for n, g in self.gaits.items():
            own = g.engine_entry(engine, control_rate)
            out[n] = own["fixed_point"] if own else (
                g.sampled["fixed_point"] if g.sampled and abs(
                    g.sampled["control_rate"] - control_rate) < 1e-9 else g.x_star)
        return out

    def for_engine(self, engine: str, control_rate: float) -> "GaitLibrary":
        """This library with each gait's gains those of ``engine``'s own step map where it
        holds them (the rest keep the design model's)."""
        gaits = {}
        for n, g in self.gaits.items():
            own = g.engine_entry(engine, control_rate)
            offset = own.get("beta_offset") if own else None
            gaits[n] = replace(g, gains=own["gains"], beta_offset=offset if offset is not None
                               and np.any(offset) else None) if own else g
        return GaitLibrary(gaits, self.transitions, self.notes, self.path)

    def stale_engine_entries(self, engine: str, made_with: str) -> list[str]:
        """The gaits whose orbit on ``engine`` was computed from other settings than those
        whose hash is ``made_with`` (``engine_gains.made_with``)."""
        return [n for n, g in self.gaits.items() if str(engine) in g.engines and
                g.engines[str(engine)].get("made_with") != made_with]

    def gains_source(self, engine: str, control_rate: float) -> dict[str, str]:
        """Whose gains each gait walks with on ``engine``: the engine's own or the design
        model's ("rigid")."""
        return {n: str(engine) if g.engine_entry(engine, control_rate) else "rigid"
                for n, g in self.gaits.items()}


# ---- parsing ----------------------------------------------------------------------------------
def _array(value: Any, shape: tuple[int, ...], where: str) -> np.ndarray:
    """A finite array of ``shape`` (a vector of shape[0] numbers or a matrix), or ConfigError."""
    what = f"{shape[0]} numbers" if len(shape) == 1 else f"a {shape[0]}x{shape[1]} matrix"
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: expected {what}") from None
    if arr.shape != shape:
        raise ConfigError(f"{where}: expected {what}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{where}: contains NaN or infinite values")
    return arr


def _positive(sec: dict, key: str, where: str) -> float:
    val = number_field(sec, key, where)
    if val <= 0:
        raise ConfigError(f"{where}.{key}: expected a positive number, got {val!r}")
    return val


def _require(sec: dict, key: str, where: str) -> Any:
    if not isinstance(sec, dict) or key not in sec:
        raise ConfigError(f"{where}: missing field '{key}'")
    return sec[key]


def _parse_gait(name: str, doc: Any, where: str) -> Gait:
    if not isinstance(doc, dict):
        raise ConfigError(f"{where}: expected a mapping")
    source = _require(doc, "source", where)
    if source not in SOURCES:
        raise ConfigError(f"{where}.source: expected one of {SOURCES}, got {source!r}")
    comp = _require(doc, "computed", where)
    cw = f"{where}.computed"
    gains = {}
    for gname, K in (comp.get("gains") or {}).items():
        gains[str(gname)] = _array(K, (NU, NX), f"{cw}.gains.{gname}")
    published = doc.get("published") or {}
    sampled = dict(comp.get("sampled") or {})
    if sampled:
        sampled["fixed_point"] = _array(_require(sampled, "fixed_point", f"{cw}.sampled"),
                                        (NX,), f"{cw}.sampled.fixed_point")
        sampled["control_rate"] = number_field(sampled, "control_rate", f"{cw}.sampled")
    if source == "published":
        _array(_require(published, "x_minus", f"{where}.published"), (NX,),
               f"{where}.published.x_minus")
    engines = {}
    for ename, e in (comp.get("engines") or {}).items():
        ew = f"{cw}.engines.{ename}"
        if not isinstance(e, dict):
            raise ConfigError(f"{ew}: expected a mapping")
        e = dict(e)
        e["fixed_point"] = _array(_require(e, "fixed_point", ew), (NX,), f"{ew}.fixed_point")
        e["control_rate"] = number_field(e, "control_rate", ew)
        e["gains"] = {str(k): _array(K, (NU, NX), f"{ew}.gains.{k}")
                      for k, K in (_require(e, "gains", ew) or {}).items()}
        if e.get("beta_offset") is not None:
            e["beta_offset"] = _array(e["beta_offset"], (NU,), f"{ew}.beta_offset")
        engines[str(ename)] = e
    return Gait(
        name=name, source=source,
        x_star=_array(_require(comp, "x_star", cw), (NX,), f"{cw}.x_star"),
        x_plus=_array(_require(comp, "x_plus", cw), (NX,), f"{cw}.x_plus"),
        residual=number_field(comp, "residual", cw),
        step_length=_positive(comp, "step_length", cw),
        step_width=number_field(comp, "step_width", cw),
        step_duration=_positive(comp, "step_duration", cw),
        speed=_positive(comp, "speed", cw),
        published=published,
        eigenvalues_open_loop=list(comp.get("eigenvalues_open_loop") or []),
        gains=gains,
        closed_loop_eigenvalues=dict(comp.get("closed_loop_eigenvalues") or {}),
        design=dict(doc.get("design") or {}),
        sampled=sampled,
        engines=engines,
    )


def parse_library(doc: Any, path: str = "<library>") -> GaitLibrary:
    """Validate a parsed YAML document; raise ConfigError naming the first problem."""
    if not isinstance(doc, dict):
        raise ConfigError(f"gait library {path}: expected a mapping at the top level")
    if doc.get("format") != FORMAT:
        raise ConfigError(f"gait library {path}: 'format' must be {FORMAT!r}")
    if doc.get("version") != VERSION:
        raise ConfigError(f"gait library {path}: unsupported version {doc.get('version')!r}")
    gdocs = doc.get("gaits")
    if not isinstance(gdocs, dict) or not gdocs:
        raise ConfigError(f"gait library {path}: 'gaits' must be a non-empty mapping")
    gaits = {str(n): _parse_gait(str(n), g, f"gait library {path}: gaits.{n}")
             for n, g in gdocs.items()}
    transitions = {}
    for i, t in enumerate(doc.get("transitions") or []):
        where = f"gait library {path}: transitions[{i}]"
        src, dst = str(_require(t, "from", where)), str(_require(t, "to", where))
        for g in (src, dst):
            if g not in gaits:
                raise ConfigError(f"{where}: refers to unknown gait {g!r}")
        transitions[(src, dst)] = TransitionParams(
            src, dst, _array(_require(t, "xi", where), (NU,), f"{where}.xi"),
            {k: v for k, v in t.items() if k not in ("from", "to", "xi")})
    counts = doc.get("counts")
    if counts is not None:
        # Written first, checked last: a file cut short (or edited by hand) says so.
        have = {"gaits": len(gaits), "transitions": len(transitions)}
        if not isinstance(counts, dict) or any(counts.get(k) != v for k, v in have.items()):
            raise ConfigError(f"gait library {path}: holds {have['gaits']} gaits and "
                              f"{have['transitions']} transitions but says {counts}: the file "
                              f"is incomplete (cut short?) or inconsistent")
    return GaitLibrary(gaits, transitions, str(doc.get("notes", "")), path)


def load_library(path: str | Path | None = None) -> GaitLibrary:
    """Read a gait library (default: the shipped ``gait_library.yaml``)."""
    p = Path(path) if path is not None else DEFAULT_LIBRARY_FILE
    doc = read_yaml(p, "gait library")
    return parse_library(doc, str(p))


# ---- writing ----------------------------------------------------------------------------------
def eigen_pairs(ev: np.ndarray, n: int | None = None) -> list[list[float]]:
    """Eigenvalues as [re, im] pairs (the first n, already sorted)."""
    ev = np.asarray(ev)[:n] if n else np.asarray(ev)
    return [[float(e.real), float(e.imag)] for e in ev]


def library_document(lib: GaitLibrary) -> dict:
    gaits = {}
    for name, g in lib.gaits.items():
        entry: dict[str, Any] = {"source": g.source}
        if g.published:
            entry["published"] = g.published
        if g.design:
            entry["design"] = g.design
        entry["computed"] = {
            "x_star": g.x_star, "x_plus": g.x_plus, "residual": g.residual,
            "step_length": g.step_length, "step_width": g.step_width,
            "step_duration": g.step_duration, "speed": g.speed,
            "eigenvalues_open_loop": g.eigenvalues_open_loop,
            "gains": g.gains, "closed_loop_eigenvalues": g.closed_loop_eigenvalues,
        }
        if g.sampled:
            entry["computed"]["sampled"] = g.sampled
        if g.engines:
            entry["computed"]["engines"] = g.engines
        gaits[name] = entry
    transitions = [{"from": t.source, "to": t.target, "xi": t.xi, **t.info}
                   for t in lib.transitions.values()]
    return plain({"format": FORMAT, "version": VERSION,
                  "counts": {"gaits": len(gaits), "transitions": len(transitions)},
                  "notes": lib.notes, "gaits": gaits, "transitions": transitions},
                 nonfinite_as_none=False)


def output_path(out: str | None, library: str | None) -> Path:
    """Where a command that changes a library writes it: ``out``; else the library file it
    read (``library``), unless that is the package's shipped data; else
    ``gait_library.yaml`` in the working folder (never over an existing file that was not
    read). Checked for writing before any work starts."""
    if out:
        p = Path(out)
    elif library and not in_package_data(library):
        p = Path(library)
    else:
        p = Path.cwd() / "gait_library.yaml"
        if p.exists():
            raise ConfigError(f"{p} exists and was not read: pass --library {p.name} to add "
                              f"to it, or --out to name another file")
    return output_file(p, "library file")


def save_library(lib: GaitLibrary, path: str | Path) -> None:
    """Write the library (atomically: a partial file never replaces a good one)."""
    p = Path(path)
    tmp = p.with_suffix(p.suffix + ".tmp")
    text = ("# Gait library: built by `biped library build`; see README.\n"
            + yaml.safe_dump(library_document(lib), sort_keys=False, width=100,
                             default_flow_style=None))
    try:
        tmp.write_text(text)
        tmp.replace(p)
    except OSError as exc:
        raise ConfigError(f"cannot write the gait library {p}: {exc.strerror}") from None
