"""The robot in the world: the model's stance-foot frames placed one after another.

The model always stands on its stance foot at the origin, in the right-stance convention
(docs/model.md). In the world, each step's frame is where the previous step's swing foot
landed, turned by that foot's yaw, and mirrored (the other leg stands): a point r of the
model during step k lies at p_k + L_k r, with

    p_{k+1} = p_k + L_k f_k,        L_{k+1} = L_k Rz(phi_k) diag(1, -1, 1),

f_k the swing foot's position at the impact ending step k and phi_k the yaw of its shin
there (``ImpactResult.swing_foot``, ``swing_yaw``). Step 1 stands at the world origin,
facing x, on the right leg. Used by the simulator's markers and by ``biped report``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .model import NQ, STANCE_LEFT, BipedModel

MIRROR_Y = np.diag([1.0, -1.0, 1.0])
# The five links, as pairs of model points (BipedModel.points plus the stance foot).
LINKS = (("foot_st", "knee_st"), ("knee_st", "hip_st"), ("hip_st", "hip_sw"),
         ("hip_mid", "torso"), ("hip_sw", "knee_sw"), ("knee_sw", "foot_sw"))
MASSES = ("shin_st", "thigh_st", "torso", "thigh_sw", "shin_sw")


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass
class Footprint:
    step: int               # the step that stands on it
    position: np.ndarray    # world [m]
    heading: float          # yaw of the foot [rad]
    left: bool              # the left foot


@dataclass
class WorldPlacement:
    """Where each step's model frame lies in the world, accumulated impact by impact."""

    step: int = 1
    p: np.ndarray = field(default_factory=lambda: np.zeros(3))
    L: np.ndarray = field(default_factory=lambda: np.eye(3))
    footprints: list[Footprint] = field(default_factory=list)
    keep: int = 0           # footprints kept, the latest (0: every one of the walk)

    def __post_init__(self):
        if not self.footprints:
            self.footprints.append(Footprint(self.step, self.p.copy(), 0.0, False))

    @property
    def left_stance(self) -> bool:
        return bool(np.linalg.det(self.L) < 0)

    @property
    def heading(self) -> float:
        return float(np.arctan2(self.L[1, 0], self.L[0, 0]))

    def to_world(self, r: np.ndarray) -> np.ndarray:
        """Model points (..., 3) of the current step in world coordinates."""
        return self.p + np.asarray(r) @ self.L.T

    def impact(self, swing_foot: np.ndarray, swing_yaw: float) -> Footprint:
        """The step ends: the swing foot lands and becomes the next step's stance foot."""
        self.p = self.p + self.L @ np.asarray(swing_foot, dtype=float)
        self.L = self.L @ _rz(swing_yaw) @ MIRROR_Y
        self.step += 1
        fp = Footprint(self.step, self.p.copy(), self.heading, self.left_stance)
        self.footprints.append(fp)
        if self.keep:
            del self.footprints[:-self.keep]
        return fp


def body_points(model: BipedModel, q: np.ndarray) -> dict[str, np.ndarray]:
    """The model points of the robot at q (stance foot at the origin, model axes)."""
    pts = model.points(q[:NQ])
    pts["foot_st"] = np.zeros(3)
    pts["hip_mid"] = 0.5 * (pts["hip_st"] + pts["hip_sw"])
    return pts


def stance_is_left(stance: int) -> bool:
    return stance == STANCE_LEFT
