"""The robot as visualization_msgs/MarkerArray in frame ``world``, for Foxglove and RViz.

Namespaces: ``links`` (the five links and the pelvis, a line list), ``masses`` (the point
masses), ``feet`` (id 0 the stance foot, id 1 the swing foot), ``footprints`` (one per
step, id = the step standing on it), ``ground`` and ``text`` (gait, mode, gain index, step).
The world placement is ``biped_core.world``.
"""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from biped_core.world import LINKS, MASSES, Footprint, WorldPlacement, body_points

FRAME = "world"
LINK_WIDTH = 0.02           # [m]
MASS_DEFAULT = 0.05         # [m] sphere diameter of a leg mass
FOOT = 0.04                 # [m] sphere diameter of a foot
FOOTPRINT = (0.10, 0.05, 0.002)   # [m] length, width, thickness; centred on the ground
GROUND = (200.0, 8.0, 0.002)

STANCE_COLOUR = (0.1, 0.7, 0.2, 1.0)
SWING_COLOUR = (1.0, 0.55, 0.0, 1.0)
LEFT_COLOUR = (0.2, 0.4, 0.9, 0.8)
RIGHT_COLOUR = (0.9, 0.2, 0.2, 0.8)


def _colour(rgba) -> ColorRGBA:
    return ColorRGBA(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])


def _set(point, v) -> None:
    point.x, point.y, point.z = float(v[0]), float(v[1]), float(v[2])


def _point(v) -> Point:
    p = Point()
    _set(p, v)
    return p


def _marker(stamp, ns: str, mid: int, kind: int) -> Marker:
    m = Marker(ns=ns, id=mid, type=kind, action=Marker.ADD)
    m.header.frame_id = FRAME
    m.header.stamp = stamp
    m.pose.orientation.w = 1.0
    return m


def robot(stamp, world: WorldPlacement, points: dict[str, np.ndarray], text: str) -> list[Marker]:
    """Links, masses, the two feet and the text, at the model points of the current step
    (placed by ``refill``)."""
    links = _marker(stamp, "links", 0, Marker.LINE_LIST)
    links.scale.x = LINK_WIDTH
    links.color = _colour((0.3, 0.3, 0.35, 1.0))
    links.points = [Point() for pair in LINKS for _ in pair]
    masses = _marker(stamp, "masses", 0, Marker.SPHERE_LIST)
    masses.scale.x = masses.scale.y = masses.scale.z = MASS_DEFAULT
    masses.color = _colour((0.15, 0.15, 0.2, 1.0))
    masses.points = [Point() for _ in MASSES]
    masses.colors = [_colour((0.5, 0.1, 0.6, 1.0) if n == "torso" else (0.15, 0.15, 0.2, 1.0))
                     for n in MASSES]
    out = [links, masses]
    for mid, colour in ((0, STANCE_COLOUR), (1, SWING_COLOUR)):
        f = _marker(stamp, "feet", mid, Marker.SPHERE)
        f.scale.x = f.scale.y = f.scale.z = FOOT
        f.color = _colour(colour)
        out.append(f)
    t = _marker(stamp, "text", 0, Marker.TEXT_VIEW_FACING)
    t.scale.z = 0.06
    t.color = _colour((0.0, 0.0, 0.0, 1.0))
    out.append(t)
    refill(out, stamp, world, points, text)
    return out


def refill(markers: list[Marker], stamp, world: WorldPlacement, points: dict[str, np.ndarray],
           text: str) -> None:
    """The markers of ``robot`` placed at the model points ``points``, in place: one set of
    messages published again and again."""
    links, masses, foot_st, foot_sw, label = markers
    wp = {k: world.to_world(v) for k, v in points.items()}
    for m in markers:
        m.header.stamp = stamp
    for point, name in zip(links.points, (n for pair in LINKS for n in pair)):
        _set(point, wp[name])
    for point, name in zip(masses.points, MASSES):
        _set(point, wp[name])
    _set(foot_st.pose.position, wp["foot_st"])
    _set(foot_sw.pose.position, wp["foot_sw"])
    _set(label.pose.position, wp["torso"] + np.array([0.0, 0.0, 0.25]))
    label.text = text


def footprint(stamp, fp: Footprint) -> Marker:
    m = _marker(stamp, "footprints", fp.step, Marker.CUBE)
    m.pose.position = _point(fp.position)
    m.pose.orientation.z = float(np.sin(fp.heading / 2))
    m.pose.orientation.w = float(np.cos(fp.heading / 2))
    m.scale.x, m.scale.y, m.scale.z = FOOTPRINT
    m.color = _colour(LEFT_COLOUR if fp.left else RIGHT_COLOUR)
    return m


def ground(stamp) -> Marker:
    m = _marker(stamp, "ground", 0, Marker.CUBE)
    m.pose.position.x = GROUND[0] / 2 - 5.0
    m.pose.position.z = -GROUND[2] / 2 - 0.0005     # just below the footprints' tops
    m.scale.x, m.scale.y, m.scale.z = GROUND
    m.color = _colour((0.85, 0.85, 0.8, 1.0))
    return m


def clear(stamp) -> Marker:
    """DELETEALL: a new run starts with no footprints of the last."""
    m = _marker(stamp, "", 0, Marker.CUBE)
    m.action = Marker.DELETEALL
    return m


def array(markers: list[Marker]) -> MarkerArray:
    return MarkerArray(markers=markers)


class RobotMarkers:
    """The simulator's /biped/markers, behind one object: the robot while it walks, and at
    every impact the robot with its new footprint and the latest ``keep`` footprints."""

    def __init__(self, publisher, model, keep: int, timing=None):
        self.pub, self.model, self.keep = publisher, model, keep
        self.world = WorldPlacement(keep=keep)
        self.label = ""
        self.timing = timing
        self._robot: MarkerArray | None = None      # the walking robot's, refilled

    def start(self, stamp, label: str) -> None:
        """A new run: no footprint of the last one, the ground, the first footprint."""
        self.world = WorldPlacement(keep=self.keep)
        self.label = label
        self.pub.publish(array([clear(stamp), ground(stamp),
                                footprint(stamp, self.world.footprints[0])]))

    def robot(self, x, stamp, step: int) -> None:
        """The robot at state x of the current step (one message, refilled: rclpy sends it
        at publish)."""
        points, text = body_points(self.model, x), f"{self.label}  step {step}"
        if self._robot is None:
            self._robot = array(robot(stamp, self.world, points, text))
        else:
            refill(self._robot.markers, stamp, self.world, points, text)
        self.pub.publish(self._robot)

    def impact(self, x_minus, impact, stamp, step: int) -> None:
        """The robot at the impact, its swing foot on the ground where the next step stands,
        and the footprints."""
        at_impact = robot(stamp, self.world, body_points(self.model, x_minus),
                          f"{self.label}  step {step}")
        self.world.impact(impact.swing_foot, impact.swing_yaw)
        self.pub.publish(array(at_impact + [ground(stamp)] +
                               [footprint(stamp, fp) for fp in self.world.footprints]))
