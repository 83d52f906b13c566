"""The wall-clock timing of a run, in bounded memory: the simulator's round trips, the work of
its tick split by part and (free-running) the deadline misses, and the controller's work of
a tick split by part; written as JSON when a run ends (``sim_stats.json``,
``controller_stats.json``: what ``biped-ros bench`` reads)."""
from __future__ import annotations

import functools
import gc
import json
import os
import resource
import time

import numpy as np

PARTS = ("wait_take", "convert", "plant", "records", "markers", "publish")
CONTROLLER_PARTS = ("wait_take", "convert", "control", "publish")
MISSES_KEPT = 2000    # free-running: the deadline misses whose step and time are kept
# Fast DDS's timed-events thread, by the name the kernel shows for it: reliable delivery
# wakes it about four times per lockstep round trip (best effort does not), and on a pinned
# loop it then preempts the publisher (see the README's Performance section).
EVENT_THREAD = "dds.ev"


class Stats:
    """A running median of timings in bounded memory: the samples of the run so far, kept
    at most ``cap`` (every other one dropped when full); the maximum is every value's."""

    def __init__(self, cap: int = 4096):
        self.cap, self.samples, self.n, self.stride, self._skip = cap, [], 0, 1, 0
        self.peak = float("-inf")

    def add(self, v: float) -> None:
        self.n += 1
        if v > self.peak:
            self.peak = v
        self._skip += 1
        if self._skip < self.stride:
            return
        self._skip = 0
        self.samples.append(v)
        if len(self.samples) >= self.cap:
            self.samples = self.samples[::2]
            self.stride *= 2

    def median(self) -> float:
        return float(np.median(self.samples)) if self.samples else float("nan")

    def percentile(self, q: float) -> float:
        return float(np.percentile(self.samples, q)) if self.samples else float("nan")

    def max(self) -> float:
        return self.peak if self.n else float("nan")


def freeze_start_up() -> None:
    """Move what the process made to start (its imports, its nodes) out of the cyclic
    collector's reach, and count the collector's pauses from here on: a full collection
    then walks only what the runs make (in a process like the simulator's 45-49 ms before,
    under 1 ms after: see the README)."""
    gc.collect()
    gc.freeze()
    gc_pauses()


def major_faults() -> int:
    """This process's major page faults so far."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_majflt


def thread_wakeups(prefix: str = EVENT_THREAD) -> int | None:
    """The voluntary context switches so far of this process's threads whose name begins with
    ``prefix`` (each a wake-up after a wait), from /proc; None if no such thread (another
    middleware) or no /proc."""
    total, seen = 0, False
    try:
        tasks = os.listdir("/proc/self/task")
    except OSError:
        return None
    for tid in tasks:
        try:
            with open(f"/proc/self/task/{tid}/comm") as f:
                if not f.read().startswith(prefix):
                    continue
            with open(f"/proc/self/task/{tid}/status") as f:
                for line in f:
                    if line.startswith("voluntary_ctxt_switches:"):
                        total, seen = total + int(line.split()[1]), True
        except OSError:                 # the thread ended meanwhile
            continue
    return total if seen else None


def wakeups_per_tick(since: int | None, ticks: int, prefix: str = EVENT_THREAD) -> float | None:
    """The wake-ups of the threads ``prefix`` names (``thread_wakeups``) since their count
    ``since``, per tick of ``ticks`` (None if not counted)."""
    now = thread_wakeups(prefix)
    if since is None or now is None or ticks <= 0:
        return None
    return (now - since) / ticks


class Split:
    """The work of a node's ticks, part by part: ``start()`` when a tick's work begins,
    ``lap(part)`` ends the part under way, ``done()`` ends the tick. A tick's parts count
    only once it is done: one that ended early (a state left waiting for its plan, a
    rejected torque) is dropped at the next ``start()``, so the parts' medians are over the
    ticks of the tick's own median."""

    def __init__(self, parts: tuple[str, ...]):
        self.parts = {p: Stats() for p in parts}
        # The node's work of one tick [s]: the controller's from its wake-up; the
        # simulator's from its torque's conversion on (``done(since=...)`` in its node).
        self.tick = Stats()
        self._laps: list[tuple[str, float]] = []
        self._t = self._t0 = time.perf_counter()
        self._faults = major_faults()
        self._wakeups = thread_wakeups()

    def event_wakeups(self, ticks: int | None = None) -> float | None:
        """The middleware's event thread's wake-ups since this split began, per tick of
        ``ticks`` (None: the ticks done)."""
        return wakeups_per_tick(self._wakeups, self.tick.n if ticks is None else ticks)

    def faults(self) -> int:
        """The process's major page faults since this split began (each a page read from
        disk while the process waited)."""
        return major_faults() - self._faults

    def start(self, at: float | None = None) -> None:
        """A tick's work begins (at the ``time.perf_counter()`` value ``at``, or now)."""
        self._t = self._t0 = time.perf_counter() if at is None else at
        self._laps.clear()

    def lap(self, part: str) -> float:
        """End the part of the tick under way; its duration [s]."""
        now = time.perf_counter()
        dt = now - self._t
        self._laps.append((part, dt))
        self._t = now
        return dt

    def done(self, since: float | None = None) -> None:
        """The tick's work, from its ``start()`` (or from the ``time.perf_counter()`` value
        ``since``), is over: it and its parts count."""
        self.tick.add(time.perf_counter() - (self._t0 if since is None else since))
        for part, dt in self._laps:
            self.parts[part].add(dt)
        self._laps.clear()

    def medians(self) -> dict:
        return {"tick_work_us_median": 1e6 * self.tick.median(),
                **{f"tick_{p}_us_median": 1e6 * s.median() for p, s in self.parts.items()}}


class RunTiming(Split):
    """The simulator's timings of one run."""

    def __init__(self, sim_start: float):
        super().__init__(PARTS)
        gc_pauses().reset()               # the collector's pauses of this run
        self.wall_start = time.monotonic()
        self.sim_start = sim_start
        self.round_trip = Stats()         # state published -> its torque received [s]
        self.period = Stats()             # one state's publication to the next's, within a
                                          # step (neither one its step's first tick) [s]
        self.markers = Stats()            # one /biped/markers message built and published
        self.ticks = 0
        self.misses = 0                   # free-running ticks whose torque was late or missing
        self.misses_at: list = []         # the first MISSES_KEPT of them: [step, t_k [s]]
        self.wake_late = Stats()          # free-running: the wall clock past a tick's
                                          # deadline when the simulator woke for it [s]
        self.worst_at = None              # [step, t_k [s]] of the latest-woken of them
        self.impact_wait = Stats()        # free-running: an impact to its next step's torque [s]

    def miss(self, step: int, t: float) -> None:
        """A free-running tick of step ``step`` at plant time ``t`` missed its deadline."""
        self.misses += 1
        if len(self.misses_at) < MISSES_KEPT:
            self.misses_at.append([step, t])

    def woke_late(self, late: float, step: int, t: float) -> None:
        """A free-running tick of step ``step`` at plant time ``t`` was woken for ``late``
        seconds past its deadline (the tick woken latest is kept)."""
        if late > self.wake_late.peak:
            self.worst_at = [step, t]
        self.wake_late.add(late)

    def stats(self, sim_time: float, markers_every: int, mode: str,
              scheduling: str = "") -> dict:
        wall = time.monotonic() - self.wall_start
        return {"mode": mode, "scheduling": scheduling,
                "cpus": sorted(os.sched_getaffinity(0)), "ticks": self.ticks,
                "sim_seconds": sim_time - self.sim_start,
                "wall_seconds": wall, "real_time_factor": (sim_time - self.sim_start) / wall,
                "tick_round_trip_us_median": 1e6 * self.round_trip.median(),
                "tick_round_trip_us_p90": 1e6 * self.round_trip.percentile(90),
                "tick_round_trip_us_p99": 1e6 * self.round_trip.percentile(99),
                "ros_tick_us": 1e6 * self.period.median(),
                **self.medians(), "markers_publish_us_median": 1e6 * self.markers.median(),
                "markers_every_ticks": markers_every, "deadline_misses": self.misses,
                "deadline_misses_at": self.misses_at,
                "wake_late_us_median": 1e6 * self.wake_late.median(),
                "wake_late_us_p99": 1e6 * self.wake_late.percentile(99),
                "wake_late_us_max": 1e6 * self.wake_late.max(),
                "wake_late_max_at": self.worst_at,
                "impact_wait_ms_median": 1e3 * self.impact_wait.median(),
                "impact_wait_ms_max": 1e3 * self.impact_wait.max(),
                "major_page_faults": self.faults(),
                "event_thread_wakeups_per_tick": self.event_wakeups(self.ticks),
                **gc_pauses().stats()}

    def write(self, path: str, sim_time: float, markers_every: int, mode: str,
              scheduling: str = "") -> str | None:
        """Write the statistics to ``path`` (``scheduling``: how the simulator ran); the
        error's text if that fails."""
        return write_json(path, self.stats(sim_time, markers_every, mode, scheduling))


class GcPauses:
    """The cyclic garbage collector's pauses in this process (``gc.callbacks``): the
    collections of each generation and the longest pause of each [s]. One per process
    (``gc_pauses()``)."""

    def __init__(self):
        self.reset()
        self._t = 0.0
        gc.callbacks.append(self._on)

    def reset(self) -> None:
        self.counts, self.longest = [0, 0, 0], [0.0, 0.0, 0.0]

    def _on(self, phase: str, info: dict) -> None:
        if phase == "start":
            self._t = time.perf_counter()
            return
        g, dt = info["generation"], time.perf_counter() - self._t
        self.counts[g] += 1
        self.longest[g] = max(self.longest[g], dt)

    def stats(self) -> dict:
        return {"gc_collections": list(self.counts),
                "gc_pause_us_max": [1e6 * t for t in self.longest]}


@functools.cache
def gc_pauses() -> GcPauses:
    """This process's ``GcPauses``, watching from its first call on."""
    return GcPauses()


def write_json(path: str, stats: dict) -> str | None:
    """Write ``stats`` to ``path``; the error's text if that fails."""
    try:
        with open(path, "w") as f:
            json.dump(stats, f, indent=2)
    except OSError as exc:
        return f"cannot write {path}: {exc.strerror}"
    return None
