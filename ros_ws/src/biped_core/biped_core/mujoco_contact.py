"""The ``mujoco`` engine: a free-floating robot on MuJoCo's soft contact
(``mjcf.free_xml``), whose impacts MuJoCo resolves (``mujoco_engine`` locates its events,
``mujoco_map`` maps its state to the model's). The impact protocol:

* touchdown is the instant the swing foot, in front of the stance foot and after it left
  the ground, first reaches ``touchdown_depth`` inside the ground, located in its substep;
  x^- is the state there, before MuJoCo has applied any contact force to that foot;
* the step ends there and the next starts at once, its tick grid from the touchdown: its
  first state is the touchdown state seen from the new stance foot (the pre-impact
  velocities), from which the controller builds an output of eq. (12) for the first tick;
* the controller keeps running while MuJoCo resolves the impact (its torque is never
  zeroed); the impact ends when the old stance foot leaves the ground (lift-off), and at
  the first tick after it (``impact_settled``) the controller builds the output of eq. (12)
  again, from the actual post-impact state, the x+ that eq. (12) asks for. (Built only from
  the touchdown state, with the pre-impact velocities, the output's first error drives a
  21.6 N m spike on gait 2 and its stance foot hops 26 ms later);
* the impact's duration, the lift-off velocity, the impulse on the new stance foot and the
  settled state are reported with the step the impact began (``StepRecord.info``), and the
  lift-off velocity is that step's lift-off constraint.

The physical verdict uses MuJoCo's own contact forces: the stance foot's lowest normal
force, as the mean over each control tick (the sampling of the force in the design model's
verdict; the soft contact lets a loaded foot creep out of the ground by nanometres and drop
its contact for a single 0.2 ms substep, which is counted, ``stance_contact_gaps``, but is
no lift-off of the foot), its highest friction ratio over every substep after the touchdown
instant, the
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

# The carry: what MuJoCo's state holds at a touchdown beyond the model's x^- (``_carry``),
# and its sign on a left stance (the model's axes are mirrored there).
CARRY = 4
CARRY_MIRROR = np.array([1.0, -1.0, 1.0, -1.0])


class ContactPlant(TickPlant):
    """A free-floating robot on MuJoCo's soft contact (the impact protocol above)."""

    engine = "mujoco"
    carry_size = CARRY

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
        """Positions, frames and velocities of the current qpos, qvel (what ``model_state``
        and the Jacobians read; ``mj_comPos`` gives the latter their cdof)."""
        mujoco.mj_kinematics(self.m, self.d)
        mujoco.mj_comPos(self.m, self.d)
        mujoco.mj_comVel(self.m, self.d)

    def _clear(self) -> None:
        """MuJoCo's data as new: above all the contact solver's warm start, which otherwise
        carries the last run's forces into the first solve of the next, so that a step from
        a reset would depend on what was simulated before it."""
        mujoco.mj_resetData(self.m, self.d)

    def place_at_touchdown(self, x_minus: np.ndarray, stance: int) -> None:
        """The robot at the pre-impact state x^- of a step on ``stance``, its swing foot
        touching the ground (``touchdown_depth`` inside it), its stance foot at rest. Nothing
        of an earlier run is kept (``_clear``)."""
        self._clear()
        self.map.set_state(self.d, x_minus, stance)
        self.d.qpos[2] -= self.map.foot_distance(self.d, self.map.side(1 - stance)) + self.depth
        mujoco.mj_forward(self.m, self.d)

    def _start(self, x0: np.ndarray) -> ImpactResult:
        self.place_at_touchdown(x0, STANCE_LEFT)     # step 0 stands on the left leg
        carry, self.start_carry = self.start_carry, None
        if carry is not None:
            self._apply_carry(STANCE_LEFT, carry)
        if not np.all(np.isfinite(self.d.qpos)):
            raise InputError("this initial state cannot be placed on the ground")
        return self._touchdown_impact(x0, STANCE_RIGHT)

    # ---- what MuJoCo's state holds beyond the model's ----------------------------------------
    def _carry(self, stance: int) -> np.ndarray:
        """The old stance foot's motion at a touchdown that the model's x^- does not hold (it
        pins that foot): its sphere's velocity and its spin rate about the vertical, in the
        model's axes of ``stance`` (its heading; mirrored on the left)."""
        side = self.map.side(stance)
        J, Jr = np.zeros((3, self.m.nv)), np.zeros((3, self.m.nv))
        mujoco.mj_jacGeom(self.m, self.d, J, Jr, self.map.foot[side])
        v, w = J @ self.d.qvel, Jr @ self.d.qvel
        yaw = self._shin_yaw(side)
        c, s = math.cos(yaw), math.sin(yaw)
        e = np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2], w[2]])
        return e * CARRY_MIRROR if stance == STANCE_LEFT else e

    def _apply_carry(self, stance: int, carry: np.ndarray) -> None:
        """Give the robot placed at a touchdown the old stance foot's motion ``carry``
        (``_carry``'s axes) as a rigid motion of the whole robot: a velocity and a spin about
        the vertical through that foot. The model's state does not change."""
        de = np.asarray(carry, float) - self._carry(stance)
        if stance == STANCE_LEFT:
            de = de * CARRY_MIRROR
        side = self.map.side(stance)
        yaw = self._shin_yaw(side)
        c, s = math.cos(yaw), math.sin(yaw)
        d = self.d
        arm = d.qpos[:3] - d.geom_xpos[self.map.foot[side]]
        spin = np.array([0.0, 0.0, de[3]])
        d.qvel[:3] += np.array([c * de[0] - s * de[1], s * de[0] + c * de[1], de[2]]) + \
            np.cross(spin, arm)
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, d.qpos[3:7])
        d.qvel[3:6] += R.reshape(3, 3).T @ spin        # the free joint's rate: local axes
        mujoco.mj_forward(self.m, d)

    def _set_state(self, x: np.ndarray) -> None:
        """The robot standing on its stance foot at the post-impact state x, the foot just
        touching the ground (MuJoCo settles its contact in the first ms), the swing foot
        wherever x puts it."""
        self._clear()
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
        self._fn_tick = self._tick_time = 0.0       # the normal impulse and time of the tick
        self._gaps = 0                              # substeps with no stance contact force
        self._slip = 0.0
        self._lifted_at: float | None = None
        self._liftoff_v = math.nan
        self._impulse = np.zeros(3)
        self._settled: np.ndarray | None = None
        self._swing_min = math.inf
        self._zsw: list[float] = []
        self._elapsed = 0.0
        self._settled_tick = -1                 # until the old stance foot lifts off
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
            self._fn_tick += float(fs[2]) * h
            self._tick_time += h
            self._gaps += fs[2] <= 0.0
            if fs[2] > 0.0:
                self._ratio_max = max(self._ratio_max, math.hypot(fs[0], fs[1]) / fs[2])
        self._slip += self._slip_speed(stance, saved[1]) * h
        if self._lifted_at is None:
            if swing in forces:
                self._impulse += fs * h
            else:
                self._lifted_at = self._elapsed
                self._settled_tick = self._tick + 1     # the next tick's state is x+
                J = np.zeros((3, self.m.nv))
                mujoco.mj_jacSite(self.m, self.d, J, None, self.map.site[swing])
                self._liftoff_v = float((J @ saved[1])[2])
                self._settled = self._saved_state(saved)
        self._elapsed += h

    def _close_tick(self) -> None:
        """The tick's mean normal force of the stance foot joins the step's lowest."""
        if self._tick_time > 0.0:
            self._fn_min = min(self._fn_min, self._fn_tick / self._tick_time)
        self._fn_tick = self._tick_time = 0.0

    def _saved_state(self, saved) -> np.ndarray:
        here = self.sub.save()
        self.sub.restore(saved)
        self._forward()
        x = self.map.model_state(self.d, self.stance)[0]
        self.sub.restore(here)
        return x

    def _heading(self) -> float:
        """The physical stance shin's yaw in the world [rad]."""
        return self._shin_yaw(self.map.side(self.stance))

    def _shin_yaw(self, side: str) -> float:
        R = self.d.xmat[self.map.shin[side]].reshape(3, 3)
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
                self._close_tick()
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
                self._close_tick()
                x = self.map.model_state(d, self.stance)[0]
                self.touchdown_carry = self._carry(self.stance)
                return grf, t0 + k * sub.h + (d.time - saved[3]), x, IMPACT
            if self._lifted_at is not None and dist > 0.0:
                self._swing_min = min(self._swing_min, dist)
        self._forward()
        self._close_tick()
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
                    "stance_slip": self._slip, "stance_yaw": rec.measured[C.STANCE_YAW],
                    "stance_contact_gaps": int(self._gaps)}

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
