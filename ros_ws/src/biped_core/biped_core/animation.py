"""The walk of a logged run, drawn from the log alone: ``walk.gif`` (a 3D animation, the
camera following the robot), ``footprints.png`` (the foot placements seen from above) and
the torques of the physical joints with the step boundaries.

The robot is placed in the world as the simulator's markers place it (``world``), from the
logged states and impacts; the robot model (the parameter file's) gives the points.
"""
from __future__ import annotations

from array import array
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .model import NQ, NU, PHYSICAL_JOINTS, BipedModel, physical_joints
from .world import LINKS, MASSES, Footprint, WorldPlacement, body_points

FPS = 10                    # frames per second of simulated time
MAX_FRAMES = 240
PALETTE_COLOURS = 48
GAIT_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
                "tab:pink", "tab:olive", "tab:cyan", "tab:gray")


def stamp_seconds(msg) -> float:
    """The header stamp of a decoded message [s]."""
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


@dataclass
class TickArrays:
    """The 1 kHz messages of one run and topic, in stamp order, as arrays."""

    t: np.ndarray                   # (N,) header stamps [s]
    steps: np.ndarray               # (N,) step index
    stance: np.ndarray              # (N,) stance leg (HybridState; -1 for torques)
    values: np.ndarray              # (N, 16) q then dq, or (N, 6) the effort

    def __len__(self) -> int:
        return len(self.t)


class Ticks:
    """What the report reads of a 1 kHz topic (HybridState or TorqueCommand), kept as
    columns while the log is read: 4 + n numbers per message instead of a decoded message
    each (a long run has millions). ``add`` is read_log's ``slim`` for the topic."""

    FIELDS = 4                      # stamp, run_id, step_index, stance_leg

    def __init__(self, width: int, values: Callable[[object], Iterable[float]]):
        self.width = width
        self._values = values
        self._buf = array("d")

    @classmethod
    def states(cls) -> "Ticks":
        return cls(2 * NQ, lambda m: (*m.q, *m.dq))

    @classmethod
    def torques(cls) -> "Ticks":
        return cls(NU, lambda m: m.effort)

    def add(self, msg) -> None:
        """Keep the numbers of ``msg``; returns None, so read_log keeps no message."""
        self._buf.extend((stamp_seconds(msg), msg.run_id, msg.step_index,
                          getattr(msg, "stance_leg", -1)))
        self._buf.extend(self._values(msg))

    def of_run(self, run: int | None, at_most: int | None = None) -> TickArrays:
        """The ticks of ``run`` in stamp order; with ``at_most``, every n-th of them, n the
        smallest stride that keeps at most that many (a long log's figures cost what a
        short one's do)."""
        buf = np.frombuffer(self._buf, dtype=float).reshape(-1, self.FIELDS + self.width)
        kept = np.arange(len(buf)) if run is None else np.flatnonzero(buf[:, 1] == run)
        kept = kept[np.argsort(buf[kept, 0], kind="stable")]
        if at_most is not None and len(kept) > at_most:
            kept = kept[::-(-len(kept) // at_most)]
        rows = buf[kept]                    # the one copy: of the rows kept
        return TickArrays(rows[:, 0].copy(), rows[:, 2].astype(int), rows[:, 3].astype(int),
                          rows[:, self.FIELDS:].copy())


@dataclass
class LoggedWalk:
    """States, placements and footprints of one logged run."""

    t: np.ndarray                   # (N,) tick times [s], from the run's start
    steps: np.ndarray               # (N,) step index of each state
    x: np.ndarray                   # (N, 16)
    stance: np.ndarray              # (N,) physical stance leg
    placements: dict[int, tuple[np.ndarray, np.ndarray]]   # step -> (p, L)
    footprints: list[Footprint]
    impact_times: list[float]
    gait_of_step: dict[int, str]
    transition_steps: set[int]


def logged_walk(model: BipedModel, states: TickArrays, impacts: list,
                commands: dict) -> LoggedWalk:
    """Rebuild the world placement of a run from its HybridStates, ImpactEvents (step 0 the
    reset) and StepCommands (by step index)."""
    t0 = stamp_seconds(impacts[0]) if impacts else (states.t[0] if len(states) else 0.0)
    world = WorldPlacement()
    placements = {1: (world.p.copy(), world.L.copy())}
    for ev in impacts:
        if ev.step_index == 0:
            continue
        imp = model.impact(np.asarray(ev.pre_impact_state, dtype=float))
        world.impact(imp.swing_foot, imp.swing_yaw)
        placements[world.step] = (world.p.copy(), world.L.copy())
    return LoggedWalk(
        t=states.t - t0, steps=states.steps, x=states.values.reshape(-1, 2 * NQ),
        stance=states.stance, placements=placements,
        footprints=list(world.footprints),
        impact_times=[stamp_seconds(ev) - t0 for ev in impacts if ev.step_index > 0],
        gait_of_step={k: c.gait for k, c in commands.items()},
        transition_steps={k for k, c in commands.items() if c.mode == 1})


def _world_points(model: BipedModel, walk: LoggedWalk, i: int) -> dict[str, np.ndarray]:
    p, L = walk.placements.get(int(walk.steps[i]), walk.placements[max(walk.placements)])
    return {k: p + v @ L.T for k, v in body_points(model, walk.x[i]).items()}


def frame_ticks(walk: LoggedWalk) -> np.ndarray:
    """The state shown in each frame of the animation (an index into ``walk.t``): one frame
    every 1/FPS s of simulated time, at most MAX_FRAMES."""
    if len(walk.t) == 0:
        return np.zeros(0, dtype=int)
    times = np.arange(walk.t[0], walk.t[-1], 1.0 / FPS)
    if len(times) > MAX_FRAMES:
        times = np.linspace(walk.t[0], walk.t[-1], MAX_FRAMES)
    return np.searchsorted(walk.t, times).clip(0, len(walk.t) - 1)


class WalkView:
    """The animation's figure. The camera follows the robot: the scene is drawn relative to
    the midpoint of its hips, in fixed axes, so that the axes, panes and ticks are drawn once
    and each frame only draws the robot, its footprints and the title over them (blitting:
    4x faster than a full draw per frame, which redraws every tick label of the 3D axes)."""

    STANCE_FOOT, SWING_FOOT, MASS = "green", "darkorange", "purple"

    def __init__(self, model: BipedModel, walk: LoggedWalk):
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        self.model, self.walk, self._plt = model, walk, plt
        gaits = sorted(set(walk.gait_of_step.values()))
        colour = {g: GAIT_COLOURS[i % len(GAIT_COLOURS)] for i, g in enumerate(gaits)}
        self.fig = fig = plt.figure(figsize=(5.6, 3.6), dpi=72)
        self.ax = ax = fig.add_axes((0.0, 0.0, 1.0, 0.92), projection="3d")
        ax.set_xlim(-0.6, 0.6)
        ax.set_ylim(-0.45, 0.45)
        ax.set_zlim(0.0, 0.65)
        ax.set_box_aspect((1.2, 0.9, 0.65), zoom=1.25)
        ax.view_init(elev=12, azim=-70)
        ax.set_xlabel("Δx [m]")                      # from the hips' midpoint (in the title)
        ax.set_ylabel("Δy [m]")
        ax.grid(False)
        for pane in (ax.xaxis.pane, ax.yaxis.pane, ax.zaxis.pane):
            pane.fill = False
        empty = ([], [], [])
        self.prints = {g: ax.plot(*empty, ls="none", marker="s", ms=6.3, color=c)[0]
                       for g, c in [*colour.items(), (None, "k")]}
        self.links = [ax.plot(*empty, color="0.25", lw=2.5)[0] for _ in LINKS]
        self.masses = ax.plot(*empty, ls="none", marker="o", ms=5.0, color=self.MASS)[0]
        self.feet = {"foot_st": ax.plot(*empty, ls="none", marker="o", ms=5.5,
                                        color=self.STANCE_FOOT)[0],
                     "foot_sw": ax.plot(*empty, ls="none", marker="o", ms=5.5,
                                        color=self.SWING_FOOT)[0]}
        self.moving = [*self.prints.values(), *self.links, self.masses, *self.feet.values()]
        self.title = fig.suptitle("", fontsize=10, y=0.97)
        fig.canvas.draw()                              # the static scene, once
        self.scene = fig.canvas.copy_from_bbox(fig.bbox)

    def points(self, i: int) -> dict[str, np.ndarray]:
        """The robot's points at state ``i``, relative to the frame's centre (the hips'
        midpoint on the ground)."""
        pts = _world_points(self.model, self.walk, i)
        centre = pts["hip_mid"] * np.array([1.0, 1.0, 0.0])
        return {**{k: v - centre for k, v in pts.items()}, "centre": centre}

    def draw(self, i: int) -> None:
        walk, empty = self.walk, ([], [], [])
        pts = self.points(i)
        k, centre = int(walk.steps[i]), pts["centre"]
        shown = {g: [] for g in self.prints}
        for fp in walk.footprints:
            if fp.step <= k and abs(fp.position[0] - centre[0]) < 0.8:
                g = walk.gait_of_step.get(fp.step)
                shown[g if g in self.prints else None].append(fp.position - centre)
        for g, line in self.prints.items():
            line.set_data_3d(*(np.transpose(shown[g]) if shown[g] else empty))
        for line, (a, b) in zip(self.links, LINKS):
            line.set_data_3d(*np.transpose([pts[a], pts[b]]))
        self.masses.set_data_3d(*np.transpose([pts[n] for n in MASSES]))
        for name, line in self.feet.items():
            line.set_data_3d(*np.transpose([pts[name]]))
        gait = walk.gait_of_step.get(k, "?")
        self.title.set_text(
            f"{gait}, step {k}{' (transition)' if k in walk.transition_steps else ''}"
            f", t = {walk.t[i]:.2f} s, hips at x = {centre[0]:.2f} m")
        self.fig.canvas.restore_region(self.scene)
        for artist in self.moving:
            self.ax.draw_artist(artist)
        self.fig.draw_artist(self.title)

    def image(self):
        """The frame drawn last, as an RGB image (Pillow)."""
        from PIL import Image
        return Image.fromarray(np.asarray(self.fig.canvas.buffer_rgba())).convert("RGB")

    def pixel(self, point: np.ndarray) -> tuple[float, float]:
        """Where a point relative to the frame's centre lands in the image: (column, row)."""
        from mpl_toolkits.mplot3d import proj3d
        x, y, _ = proj3d.proj_transform(*point, self.ax.get_proj())
        col, up = self.ax.transData.transform((x, y))
        return float(col), float(self.fig.canvas.get_width_height()[1] - up)

    def close(self) -> None:
        self._plt.close(self.fig)


def gif_palette():
    """The animation's palette: the figure's own colours exactly (the feet, the masses, the
    gaits' footprints, black) and a ramp of greys for the rest (links, axes, text and the
    anti-aliased edges), PALETTE_COLOURS in all. (A palette fitted to a frame's pixels,
    which are nearly all grey, had turned the orange swing foot grey-brown.)"""
    from matplotlib.colors import to_rgb
    from PIL import Image
    named = [WalkView.STANCE_FOOT, WalkView.SWING_FOOT, WalkView.MASS, "k", *GAIT_COLOURS]
    colours = [tuple(round(255 * c) for c in to_rgb(n)) for n in named]
    greys = PALETTE_COLOURS - len(colours)
    colours += [(v, v, v) for v in np.linspace(0, 255, greys).round().astype(int)]
    pal = Image.new("P", (1, 1))
    pal.putpalette([int(c) for rgb in colours for c in rgb])
    return pal


def write_walk_gif(model: BipedModel, walk: LoggedWalk, path: Path) -> int:
    """The animation, one frame per ``frame_ticks``; returns the number of frames. Drawn by
    matplotlib (``WalkView``), encoded by Pillow."""
    from PIL import Image
    frames = frame_ticks(walk)
    if len(frames) == 0:
        return 0
    view = WalkView(model, walk)
    images = []
    for i in frames:
        view.draw(i)
        images.append(view.image())
    view.close()
    # One palette for every frame keeps the file small; Pillow encodes the GIF.
    palette = gif_palette()
    frames_p = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in images]
    frames_p[0].save(path, save_all=True, append_images=frames_p[1:], loop=0,
                     duration=int(1000 / FPS), optimize=True)
    return len(frames_p)


MAX_LABELS = 120            # step numbers a footprint figure writes at most


def write_footprints(walk: LoggedWalk, path: Path) -> None:
    """The footprints from above, coloured by the gait walked on them, transitions marked."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    gaits = sorted(set(walk.gait_of_step.values()))
    colour = {g: GAIT_COLOURS[i % len(GAIT_COLOURS)] for i, g in enumerate(gaits)}
    fig, ax = plt.subplots(figsize=(10, 3.2))
    # One scatter per gait (and one for the transition steps), and at most MAX_LABELS step
    # numbers: the figure of a long run has as many artists as a short one's.
    by_gait: dict = {}
    for fp in walk.footprints:
        by_gait.setdefault(walk.gait_of_step.get(fp.step), []).append(fp.position[:2])
    for g, xy in by_gait.items():
        xy = np.array(xy)
        ax.scatter(xy[:, 0], xy[:, 1], marker="s", s=60, color=colour.get(g, "k"), label=g)
    marked = np.array([fp.position[:2] for fp in walk.footprints
                       if fp.step in walk.transition_steps]).reshape(-1, 2)
    if len(marked):
        ax.scatter(marked[:, 0], marked[:, 1], marker="o", s=220, facecolors="none",
                   edgecolors="red", lw=1.5, label="transition step")
    every = max(1, -(-len(walk.footprints) // MAX_LABELS))
    for fp in walk.footprints[::every]:
        ax.annotate(str(fp.step), fp.position[:2], textcoords="offset points", xytext=(0, 7),
                    ha="center", fontsize=7)
    if by_gait or len(marked):                  # a log cut before its first footprint: none
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ys = [fp.position[1] for fp in walk.footprints] or [0.0]
    ax.set_ylim(min(ys) - 0.12, max(ys) + 0.12)
    ax.set_xlabel("x [m] (walking direction)")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)
    ax.set_title("Footprints (the step standing on each), coloured by gait")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def physical_torques(walk: LoggedWalk, torques: TickArrays, t0: float):
    """(t, U): the torque commands as torques of the physical joints (right/left hip roll,
    hip pitch, knee), by the stance leg of the state each answers."""
    tick_at = {round(float(walk.t[i] + t0), 9): i for i in range(len(walk.t))}
    ts, us = [], []
    for t, effort in zip(torques.t, torques.values):
        i = tick_at.get(round(float(t), 9))
        if i is None:
            continue
        x = walk.x[i]
        _, _, eff = physical_joints(x[:NQ], x[NQ:], effort, int(walk.stance[i]))
        ts.append(t - t0)
        us.append(eff[:6])
    return np.array(ts), np.array(us).reshape(-1, 6)


def plot_torques(walk: LoggedWalk, t: np.ndarray, U: np.ndarray, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(6, 1, figsize=(10, 11), sharex=True)
    for j, ax in enumerate(axes):
        ax.plot(t, U[:, j], lw=0.7)
        ax.set_ylabel(f"{PHYSICAL_JOINTS[j].replace('_', ' ')}\n[N m]", fontsize=8)
        ax.grid(alpha=0.3)
        # One collection per kind of line, not one artist per impact: a long run's figure
        # then costs the memory of a short one's.
        marked = [k + 1 in walk.transition_steps for k in range(1, len(walk.impact_times) + 1)]
        for sel, colour, lw in ((False, "0.6", 0.4), (True, "r", 0.9)):
            ts = [ti for ti, m in zip(walk.impact_times, marked) if m == sel]
            if ts:
                ax.vlines(ts, 0, 1, transform=ax.get_xaxis_transform(), colors=colour, lw=lw)
    axes[-1].set_xlabel("simulation time [s] (grey: impacts; red: the start of a transition "
                        "step)")
    fig.suptitle("Torques of the physical joints")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
