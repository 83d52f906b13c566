"""Between MuJoCo's free-floating robot (``mjcf.free_xml``) and the model's 16 states.

The model's state x = [q1..q8, dq1..dq8] (docs/model.md) describes the robot from its
stance foot, in the right-stance convention: with the left leg in stance it is the mirror
image (y -> -y) of the physical robot (eq. 6). Here:

* ``model_state``: MuJoCo's state -> x for a given stance leg. q1, q2 (and their rates) are
  the stance shin's orientation R = Rz(q0) Ry(-q1) Rx(q2) and its angular velocity
  (``model.shin_angles``, ``model.shin_rate_map``), q3..q8 the joint angles
  (``model.physical_joints``, inverted). The yaw q0 and the foot's position are not part of
  x: the walk does not depend on them.
* ``set_state``: x -> MuJoCo's state, the stance foot's point placed at ``foot`` with heading
  ``yaw``. The stance foot is at rest as the model assumes, with one difference the model
  cannot express: a foot held by friction does not spin about the ground's normal, while the
  model holds the yaw q0 itself. Their angular velocities differ by a yaw rate
  -sin(q1) dq2-like term (0.17 rad/s at a touchdown of gait 1), which this placement gives
  the robot: the torso's velocity is that of the model's tree with q0's rate chosen so that
  the stance shin's angular velocity has no vertical component. It also rolls the sphere
  foot without slipping: its lowest point, not the foot point, is at rest.
"""
from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin

from .mjcf import SIDES
from .model import (
    NQ,
    STANCE_LEFT,
    BipedModel,
    physical_joints,
    shin_angles,
    shin_rate_map,
)

MIRROR = np.diag([1.0, -1.0, 1.0])              # y -> -y
FREE_POS, FREE_VEL = 7, 6                       # the free joint's qpos and qvel entries


def _inverse_index(stance: int) -> tuple[np.ndarray, np.ndarray]:
    """(model index, sign) of each actuated physical joint: q[idx[j]] = sign * joint j."""
    probe = np.arange(1.0, NQ + 1.0)
    pos, _, _ = physical_joints(probe, probe, None, stance)
    idx = np.abs(pos[:6]).astype(int) - 1
    sign = np.sign(pos[:6])
    return idx, sign


class StateMap:
    """Model states <-> the state of a MuJoCo free-floating robot (``mjcf.free_xml``)."""

    def __init__(self, m: mujoco.MjModel, model: BipedModel, foot_radius: float):
        self.m = m
        self.model = model
        self.radius = foot_radius
        self.shin = {s: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{s}_shin")
                     for s in SIDES}
        self.foot = {s: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{s}_foot")
                     for s in SIDES}
        self.site = {s: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{s}_foot")
                     for s in SIDES}
        self.floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        self.index = {st: _inverse_index(st) for st in (0, 1)}
        self._torso = model.ext.getFrameId("torso")
        self._shin = model.ext.getFrameId("shin_st")
        self._v6 = np.zeros(6)

    @staticmethod
    def side(stance: int) -> str:
        return SIDES[stance]

    # ---- MuJoCo -> model -------------------------------------------------------------------
    def shin_frame(self, d: mujoco.MjData, stance: int) -> tuple[np.ndarray, np.ndarray]:
        """The stance shin's orientation and angular velocity (world), in the model's
        convention (mirrored when the left leg stands). Needs d's kinematics."""
        b = self.shin[self.side(stance)]
        R = d.xmat[b].reshape(3, 3)
        mujoco.mj_objectVelocity(self.m, d, mujoco.mjtObj.mjOBJ_BODY, b, self._v6, 0)
        w = self._v6[:3]
        if stance == STANCE_LEFT:
            return MIRROR @ R @ MIRROR, -MIRROR @ w
        return R.copy(), w.copy()

    def model_state(self, d: mujoco.MjData, stance: int) -> tuple[np.ndarray, float]:
        """(x, q0): the model state of the robot standing on ``stance`` and the stance shin's
        yaw q0 (in the model's convention). Needs d's kinematics and velocities
        (``mj_kinematics``, ``mj_comPos`` and ``mj_comVel``, or a forward pass)."""
        R, w = self.shin_frame(d, stance)
        yaw, pitch, roll = shin_angles(R)
        rates = shin_rate_map(R) @ w
        idx, sign = self.index[stance]
        x = np.empty(2 * NQ)
        x[0], x[1], x[NQ], x[NQ + 1] = pitch, roll, rates[1], rates[2]
        x[idx] = sign * d.qpos[FREE_POS:FREE_POS + 6]
        x[NQ + idx] = sign * d.qvel[FREE_VEL:FREE_VEL + 6]
        return x, float(yaw)

    def foot_distance(self, d: mujoco.MjData, side: str) -> float:
        """Height of the lowest point of ``side``'s sphere foot above the ground [m] (< 0:
        inside it). Needs d's kinematics."""
        return float(d.geom_xpos[self.foot[side]][2] - self.radius)

    # ---- model -> MuJoCo -------------------------------------------------------------------
    def set_state(self, d: mujoco.MjData, x: np.ndarray, stance: int, yaw: float = 0.0,
                  foot=(0.0, 0.0, 0.0)) -> None:
        """Put the robot at the model state x, standing on ``stance`` with its stance foot's
        point at ``foot`` (world) and heading ``yaw``; the foot rolls and does not spin."""
        q, dq = x[:NQ], x[NQ:]
        ext, data = self.model.ext, self.model.ext_data
        qe = np.concatenate([np.zeros(4), q])
        dqe = np.concatenate([np.zeros(4), dq])
        pin.computeJointJacobians(ext, data, qe)
        pin.updateFramePlacements(ext, data)
        J = pin.getFrameJacobian(ext, data, self._shin, pin.LOCAL_WORLD_ALIGNED)
        dqe[3] = -(J[5] @ dqe) / J[5, 3]            # no spin of the stance shin about z
        pin.forwardKinematics(ext, data, qe, dqe)
        pin.updateFramePlacements(ext, data)
        R = data.oMf[self._torso].rotation.copy()
        p = data.oMf[self._torso].translation.copy()
        v = pin.getFrameVelocity(ext, data, self._torso, pin.LOCAL_WORLD_ALIGNED)
        lin, ang = v.linear.copy(), v.angular.copy()
        Rs = data.oMf[self._shin].rotation
        ws = pin.getFrameVelocity(ext, data, self._shin, pin.LOCAL_WORLD_ALIGNED).angular
        ez = np.array([0.0, 0.0, 1.0])
        lin += np.cross(ws, self.radius * (ez - Rs @ ez))     # the sphere rolls
        if stance == STANCE_LEFT:
            R, p, lin, ang = MIRROR @ R @ MIRROR, MIRROR @ p, MIRROR @ lin, -MIRROR @ ang
        Rz = pin.rpy.rotate("z", yaw)
        R, p, lin, ang = Rz @ R, Rz @ p + np.asarray(foot, float), Rz @ lin, Rz @ ang
        mujoco.mju_mat2Quat(d.qpos[3:7], R.reshape(-1))
        d.qpos[:3] = p
        pos, vel, _ = physical_joints(q, dq, None, stance)
        d.qpos[FREE_POS:FREE_POS + 6] = pos[:6]
        d.qvel[:3] = lin
        d.qvel[3:6] = R.T @ ang                     # the free joint's rate: local axes
        d.qvel[FREE_VEL:FREE_VEL + 6] = vel[:6]
        mujoco.mj_forward(self.m, d)

    def torque(self, u: np.ndarray, x: np.ndarray, stance: int) -> np.ndarray:
        """The actuators' torques (``mjcf.ACTUATED``) of the model's u on q3..q8."""
        return physical_joints(x[:NQ], x[NQ:], u, stance)[2][:6]

