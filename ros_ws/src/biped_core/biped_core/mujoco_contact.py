"""The ``mujoco`` engine: a free-floating robot on MuJoCo's soft contact
(``mjcf.free_xml``), whose impacts MuJoCo resolves (``mujoco_engine`` locates its events,
``mujoco_map`` maps its state to the model's). The impact protocol:

* touchdown is the instant the swing foot, in front of the stance foot and after it left
  the ground, first reaches ``touchdown_depth`` inside the ground, located in its substep;
  x^- is the state there, before MuJoCo has applied any contact force to that foot;
* the step ends there and the next starts at once, its tick grid from the touchdown: its
  first state is the touchdown state seen from the new stance foot (the pre-impact
  velocities), from which the controller builds the output of eq. (12) as it always does;
* the controller keeps running while MuJoCo resolves the impact over the first ms of the
  new step (its torque is never zeroed);
* the impact ends when the old stance foot leaves the ground (lift-off): its duration, the
  lift-off velocity, the impulse on the new stance foot and the settled state there are
  reported with the step the impact began (``StepRecord.info``), and the lift-off velocity
  is that step's lift-off constraint.

The physical verdict uses MuJoCo's own contact forces: the stance foot's lowest normal
force and highest friction ratio over every substep after the touchdown instant, the
swing foot's lowest height (its sphere's) between lift-off and touchdown, the slip of the
stance foot's contact point and its turn (the yaw q0) over the step.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

from . import constraints as C
from .errors import InputError
from .events import EventCache
from .mjcf import free_xml
from .model import NQ, STANCE_LEFT, STANCE_RIGHT, BipedModel, ImpactResult
from .mujoco_engine import Substeps, load
from .mujoco_map import StateMap
from .plant import TickPlant
from .records import IMPACT, StepRecord


class ContactPlant(TickPlant):
    """A free-floating robot on MuJoCo's soft contact (the impact protocol above)."""

    engine = "mujoco"

    def __init__(self, params, settings, limits, actuators=None):
        mj = params.require_mujoco()
        self.m, self.d = load(free_xml(params))
        self.sub = Substeps(self.m, self.d, mj.timestep)
        model = BipedModel(params.robot)
        self.map = StateMap(self.m, model, mj.foot_radius)
        self.depth = mj.touchdown_depth
        self.events = EventCache(model)
        self._f = np.zeros(6)
        super().__init__(model, settings, limits, actuators)
        self._substeps = int(round(self.dt / mj.timestep))
        if not math.isclose(self._substeps * mj.timestep, self.dt, rel_tol=1e-9):
            raise InputError(f"mujoco.timestep {mj.timestep} does not divide the control "
                             f"period {self.dt}")

    # ---- placing the robot ---------------------------------------------------------------
    def _forward(self) -> None:
        mujoco.mj_kinematics(self.m, self.d)
        mujoco.mj_comVel(self.m, self.d)

    def place_at_touchdown(self, x_minus: np.ndarray, stance: int) -> None:
        """The robot at the pre-impact state x^- of a step on ``stance``, its swing foot
        touching the ground (``touchdown_depth`` inside it), its stance foot at rest."""
        self.map.set_state(self.d, x_minus, stance)
        self.d.qpos[2] -= self.map.foot_distance(self.d, self.map.side(1 - stance)) + self.depth
        mujoco.mj_forward(self.m, self.d)

    def _start(self, x0: np.ndarray) -> ImpactResult:
        self.place_at_touchdown(x0, STANCE_LEFT)     # step 0 stands on the left leg
        if not np.all(np.isfinite(self.d.qpos)):
            raise InputError("this initial state cannot be placed on the ground")
        return self._touchdown_impact(x0, STANCE_RIGHT)

    def _set_state(self, x: np.ndarray) -> None:
        """The robot standing on its stance foot at the post-impact state x, the foot just
        touching the ground (MuJoCo settles its contact in the first ms), the swing foot
        wherever x puts it."""
        self.map.set_state(self.d, x, self.stance)
        self.d.qpos[2] -= self.map.foot_distance(self.d, self.map.side(self.stance)) + self.depth
        mujoco.mj_forward(self.m, self.d)

    def push(self, impulse_model) -> None:
        """An impulse [N s] on the torso (model axes) through MuJoCo: dv = M^-1 J' p."""
        f = np.asarray(impulse_model, float) * np.array(
            [1.0, -1.0 if self.stance == STANCE_LEFT else 1.0, 1.0])     # model -> physical
        yaw = self._heading()
        c, s = math.cos(yaw), math.sin(yaw)
        p = np.array([c * f[0] - s * f[1], s * f[0] + c * f[1], f[2]])
        J = np.zeros((3, self.m.nv))
        torso = mujoco.mj_name2id(self.m, mujoco.mjtObj.mjOBJ_BODY, "torso")
        mujoco.mj_jacBody(self.m, self.d, J, None, torso)
        dv = np.zeros(self.m.nv)
        mujoco.mj_solveM(self.m, self.d, dv.reshape(1, -1), (J.T @ p).reshape(1, -1))
        self.d.qvel[:] += dv
        self._forward()
        self.x = self.map.model_state(self.d, self.stance)[0]

    # ---- what the contact measures ---------------------------------------------------------
    def _begin_engine_step(self) -> None:
        if self.step == 0:
            return                                  # no robot yet
        self._fn_min, self._ratio_max = math.inf, 0.0
        self._slip = 0.0
        self._lifted_at: float | None = None
        self._liftoff_v = math.nan
        self._impulse = np.zeros(3)
        self._settled: np.ndarray | None = None
        self._swing_min = math.inf
        self._zsw: list[float] = []
        self._elapsed = 0.0
        self._forward()
        self._yaw0 = self.map.model_state(self.d, self.stance)[1]

    def _foot_forces(self) -> dict[str, np.ndarray]:
        """Each foot's total contact force (world) of the substep just taken (MuJoCo computes
        them at the substep's start)."""
        out = {}
        d = self.d
        for i in range(d.ncon):
            c = d.contact[i]
            for side, gid in self.map.foot.items():
                if gid in (c.geom1, c.geom2):
                    mujoco.mj_contactForce(self.m, d, i, self._f)
                    f = c.frame.reshape(3, 3).T @ self._f[:3]
                    out[side] = out.get(side, 0.0) + (f if c.geom1 == self.map.floor else -f)
        return out

    def _slip_speed(self, side: str, qvel) -> float:
        """Horizontal speed of the material point of ``side``'s sphere at the ground."""
        gid = self.map.foot[side]
        J = np.zeros((3, self.m.nv))
        Jr = np.zeros((3, self.m.nv))
        mujoco.mj_jacGeom(self.m, self.d, J, Jr, gid)
        v, w = J @ qvel, Jr @ qvel
        v = v + np.cross(w, [0.0, 0.0, -self.map.radius])
        return math.hypot(v[0], v[1])

    def _record_substep(self, saved, h: float) -> None:
        """The contact forces, slip and lift-off of the substep just taken from ``saved``."""
        forces = self._foot_forces()
        stance, swing = self.map.side(self.stance), self.map.side(1 - self.stance)
        fs = forces.get(stance, np.zeros(3))
        if self._elapsed > 0.0:                     # not the touchdown instant itself
            self._fn_min = min(self._fn_min, float(fs[2]))
            if fs[2] > 0.0:
                self._ratio_max = max(self._ratio_max, math.hypot(fs[0], fs[1]) / fs[2])
        self._slip += self._slip_speed(stance, saved[1]) * h
        if self._lifted_at is None:
            if swing in forces:
                self._impulse += fs * h
            else:
                self._lifted_at = self._elapsed
                J = np.zeros((3, self.m.nv))
                mujoco.mj_jacSite(self.m, self.d, J, None, self.map.site[swing])
                self._liftoff_v = float((J @ saved[1])[2])
                self._settled = self._saved_state(saved)
        self._elapsed += h

    def _saved_state(self, saved) -> np.ndarray:
        here = self.sub.save()
        self.sub.restore(saved)
        self._forward()
        x = self.map.model_state(self.d, self.stance)[0]
        self.sub.restore(here)
        return x

    def _heading(self) -> float:
        """The physical stance shin's yaw in the world [rad]."""
        R = self.d.xmat[self.map.shin[self.map.side(self.stance)]].reshape(3, 3)
        return math.atan2(R[1, 0], R[0, 0])

    def _ahead(self) -> bool:
        """The swing foot is in front of the stance foot, along the stance shin's heading."""
        st, sw = self.map.side(self.stance), self.map.side(1 - self.stance)
        d = self.d
        rel = d.site_xpos[self.map.site[sw]] - d.site_xpos[self.map.site[st]]
        yaw = self._heading()
        return math.cos(yaw) * rel[0] + math.sin(yaw) * rel[1] > 0.0

    def _interval(self, x0: np.ndarray, u: np.ndarray, t0: float):
        d, sub, swing = self.d, self.sub, self.map.side(1 - self.stance)
        d.ctrl[:] = self.map.torque(u, x0, self.stance)
        self._zsw.append(self.map.foot_distance(d, swing))
        events = [ev for ev in self.events(self.settings) if ev.name != IMPACT]
        g0 = [ev.g(x0) for ev in events]
        grf = np.zeros(3)
        for k in range(self._substeps):
            saved = sub.save()
            warning = sub.step()
            if warning:
                self._forward()
                return grf, self.step_time, x0, f"integration failed: MuJoCo: {warning}"
            self._record_substep(saved, sub.h)
            grf = self._model_axes(self._foot_forces().get(self.map.side(self.stance),
                                                           np.zeros(3)))
            mujoco.mj_kinematics(self.m, d)
            dist = self.map.foot_distance(d, swing)
            if self._lifted_at is not None and dist <= 0.0 and not self._ahead():
                self._swing_min = min(self._swing_min, dist)          # a scuff behind
            if self._lifted_at is not None and dist < -self.depth and self._ahead():
                sub.locate(saved, lambda: self._distance(swing) + self.depth, sub.h)
                self._forward()
                x = self.map.model_state(d, self.stance)[0]
                return grf, t0 + k * sub.h + (d.time - saved[3]), x, IMPACT
            if self._lifted_at is not None and dist > 0.0:
                self._swing_min = min(self._swing_min, dist)
        self._forward()
        x1 = self.map.model_state(d, self.stance)[0]
        falls = [ev.name for ev, g in zip(events, g0) if g > 0.0 >= ev.g(x1)]
        return grf, t0 + self.dt, x1, (falls[0] if falls else None)

    def _distance(self, side: str) -> float:
        mujoco.mj_kinematics(self.m, self.d)
        return self.map.foot_distance(self.d, side)

    def _model_axes(self, f: np.ndarray) -> np.ndarray:
        """A world force in the model's axes of the current stance (heading and mirror)."""
        yaw = self._heading()
        c, s = math.cos(yaw), math.sin(yaw)
        g = np.array([c * f[0] + s * f[1], -s * f[0] + c * f[1], f[2]])
        return g * np.array([1.0, -1.0, 1.0]) if self.stance == STANCE_LEFT else g

    def _swing_heights(self):
        z = list(self._zsw)
        if len(z) < len(self._xs):
            z.append(self.map.foot_distance(self.d, self.map.side(1 - self.stance)))
        return z

    def _measure(self, rec: StepRecord) -> None:
        _, yaw = self.map.model_state(self.d, self.stance)
        rec.measured = {C.NORMAL_FORCE: self._fn_min if math.isfinite(self._fn_min) else 0.0,
                        C.FRICTION: self._ratio_max,
                        C.SWING_FOOT: self._swing_min if math.isfinite(self._swing_min)
                        else math.nan,
                        C.LIFTOFF: self._liftoff_v, C.SLIP: self._slip,
                        C.STANCE_YAW: abs(math.remainder(yaw - self._yaw0, 2 * math.pi))}
        rec.info = {"impact_duration": self._lifted_at, "liftoff_velocity": self._liftoff_v,
                    "impact_impulse": self._impulse.tolist(),
                    "settled_state": None if self._settled is None else self._settled.tolist(),
                    "stance_slip": self._slip, "stance_yaw": rec.measured[C.STANCE_YAW]}

    # ---- the impact -------------------------------------------------------------------------
    def _touchdown_impact(self, x_minus: np.ndarray, new_stance: int) -> ImpactResult:
        """What is known of an impact at its touchdown: the geometry (step length, width, the
        new stance's heading) and the first state of the next step; MuJoCo resolves the rest
        during that step (reported with it)."""
        self._forward()
        x_plus = self.map.model_state(self.d, new_stance)[0]
        rigid = self.model.impact(x_minus)
        mujoco.mj_energyVel(self.m, self.d)
        energy = float(self.d.energy[1])
        return ImpactResult(x_plus=x_plus, dqe_plus=np.zeros(NQ + 4), impulse=np.zeros(4),
                            kinetic_energy_before=energy, kinetic_energy_after=math.nan,
                            liftoff_velocity=math.nan, swing_foot=rigid.swing_foot,
                            swing_yaw=rigid.swing_yaw)

    def _impact(self, x_minus: np.ndarray) -> ImpactResult:
        return self._touchdown_impact(x_minus, 1 - self.stance)
