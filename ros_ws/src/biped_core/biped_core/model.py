"""The five-link 3D biped: kinematics, dynamics (eq. 1), impact (eq. 3), relabeling and
symmetry (eqs. 4, 6, 7), built with Pinocchio from the parameter file.

Conventions are those of docs/model.md. In single support the stance foot is the world
origin and q = [q1..q8]; the stance leg is the one whose swing hip lies at +W along the
torso's y axis. The mirrored stance (``mirrored=True``) uses -W; the symmetry matrix Pi of
eq. (6) maps one onto the other, so the hybrid model (7) needs only the +W model and the
impact map Delta = Psi * Delta_1^2.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .errors import InputError
from .params import RobotParams

NQ = 8                      # generalized coordinates q1..q8
NX = 2 * NQ                 # state x = [q, dq]
NU = 6                      # actuated joints q3..q8
NQE = NQ + 4                # extended coordinates [x_st, y_st, z_st, q0, q1..q8] (eq. 3)

# The symmetry of eq. (6): MIRROR_Q is the paper's Pi (it mirrors q), MIRROR_X its Psi.
MIRROR_Q = np.diag([1.0, -1.0, 1.0, 1.0, -1.0, -1.0, 1.0, 1.0])
MIRROR_X = np.block([[MIRROR_Q, np.zeros((NQ, NQ))], [np.zeros((NQ, NQ)), MIRROR_Q]])
B = np.vstack([np.zeros((2, NU)), np.eye(NU)])                 # actuation matrix of eq. (1)
PHASE_ROW = np.array([-1.0, 0.0, -0.5, 0.0, 0.0, 0.0, 0.0, 0.0])  # theta = -q1 - q3/2
SWAP_ACTUATED = np.arange(7, 1, -1)   # new [q3..q8] = old [q8, q7, ..., q3] (indices 7..2)

POINT_MASSES = ("shin_st", "thigh_st", "torso", "thigh_sw", "shin_sw")
STANCE_RIGHT, STANCE_LEFT = 0, 1
# Physical joints of /joint_states, and which model coordinate drives each, by stance leg.
PHYSICAL_JOINTS = ("right_hip_roll", "right_hip_pitch", "right_knee", "left_hip_roll",
                   "left_hip_pitch", "left_knee", "stance_foot_pitch", "stance_foot_roll")
_PHYSICAL_INDEX = {STANCE_RIGHT: (4, 3, 2, 5, 6, 7, 0, 1), STANCE_LEFT: (5, 6, 7, 4, 3, 2, 0, 1)}
JOINT_NAMES = ("q1_stance_pitch", "q2_stance_roll", "q3_stance_knee", "q4_stance_hip_pitch",
               "q5_stance_hip_roll", "q6_swing_hip_roll", "q7_swing_hip_pitch", "q8_swing_knee")


def actuation(u: np.ndarray) -> np.ndarray:
    """B u of eq. (1): no torque on the two unactuated coordinates, u on the six others."""
    return np.concatenate(([0.0, 0.0], u))


def joint_torque(D: np.ndarray, H: np.ndarray, ddq: np.ndarray) -> np.ndarray:
    """The u that gives ddq: u = (D ddq + H)[2:], eq. (1) with B = [0; I]."""
    return D[2:] @ ddq + H[2:]


def theta(q: np.ndarray) -> float:
    """Phase variable theta = -q1 - q3/2 (section 2.2)."""
    return float(-q[0] - 0.5 * q[2])


def theta_dot(dq: np.ndarray) -> float:
    return float(-dq[0] - 0.5 * dq[2])


def as_state(x, name: str = "state", size: int = NX) -> np.ndarray:
    """Return ``x`` as a finite float vector of length ``size`` or raise InputError."""
    try:
        arr = np.asarray(x, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected {size} numbers, got {x!r}") from None
    if arr.size != size:
        raise InputError(f"{name}: expected {size} numbers, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name}: contains NaN or infinite values")
    return arr


def physical_joints(q: np.ndarray, dq: np.ndarray, u: np.ndarray | None, stance: int
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions, velocities and efforts of ``PHYSICAL_JOINTS`` from the model state.

    The model state is always in the right-stance convention (swing hip at +W); with the
    left leg in stance it is the mirror image (eq. 6), so the physical roll angles are the
    model's with the sign of MIRROR_Q. Feet carry no actuator: their effort is 0.
    """
    if stance not in _PHYSICAL_INDEX:
        raise InputError(f"stance leg must be {STANCE_RIGHT} (right) or {STANCE_LEFT} (left)")
    sign = np.diag(MIRROR_Q) if stance == STANCE_LEFT else np.ones(NQ)
    idx = list(_PHYSICAL_INDEX[stance])
    effort = np.zeros(NQ) if u is None else np.concatenate([[0.0, 0.0], u]) * sign
    return (q * sign)[idx], (dq * sign)[idx], effort[idx]


def relabel_torque(u: np.ndarray, old: int, new: int) -> np.ndarray:
    """The torque ``u`` of the model convention of stance ``old``, as the same torques of
    the physical joints in the convention of stance ``new``: what a drive that holds each
    joint's torque across an impact applies in the next step."""
    if old == new:
        return u
    _, _, phys = physical_joints(np.zeros(NQ), np.zeros(NQ), u, old)
    sign = np.diag(MIRROR_Q) if new == STANCE_LEFT else np.ones(NQ)
    effort = np.zeros(NQ)
    effort[list(_PHYSICAL_INDEX[new])] = phys
    return (effort * sign)[2:]


def to_model_axes(v: np.ndarray, stance: int) -> np.ndarray:
    """A world vector in the model's axes: with the left leg in stance, y is mirrored."""
    v = np.asarray(v, dtype=float)
    return v * np.array([1.0, -1.0, 1.0]) if stance == STANCE_LEFT else v.copy()


def shin_angles(R: np.ndarray) -> tuple[float, float, float]:
    """Decompose a shin orientation as Rz(yaw) Ry(-pitch) Rx(roll); returns (yaw, pitch, roll)."""
    yaw = np.arctan2(R[1, 0], R[0, 0])
    pitch = np.arcsin(np.clip(R[2, 0], -1.0, 1.0))
    roll = np.arctan2(R[2, 1], R[2, 2])
    return float(yaw), float(pitch), float(roll)


def shin_rate_map(R: np.ndarray) -> np.ndarray:
    """3x3 matrix G with [yaw_dot, pitch_dot, roll_dot] = G @ omega (omega in world axes).

    From omega = yaw_dot e_z + Rz(yaw)(-pitch_dot e_y) + Rz(yaw) Ry(-pitch)(roll_dot e_x).
    """
    yaw, pitch, _ = shin_angles(R)
    rz = pin.rpy.rotate("z", yaw)
    cols = np.column_stack([[0.0, 0.0, 1.0], -rz[:, 1], (rz @ pin.rpy.rotate("y", -pitch))[:, 0]])
    return np.linalg.inv(cols)


def _point(x=0.0, y=0.0, z=0.0) -> pin.SE3:
    return pin.SE3(np.eye(3), np.array([x, y, z], dtype=float))


def _add_chain(model: pin.Model, parent: int, p: RobotParams, w: float,
               inertia: float = 0.0) -> dict[str, int]:
    """Append the eight joints q1..q8 and the five point masses (each with the rotational
    inertia ``inertia`` I, 0 for true point masses); returns joint ids."""
    def _point_mass(m: float, x=0.0, y=0.0, z=0.0) -> pin.Inertia:
        return pin.Inertia(m, np.array([x, y, z], dtype=float), inertia * np.eye(3))

    neg_y = np.array([0.0, -1.0, 0.0])
    neg_x = np.array([-1.0, 0.0, 0.0])
    j = {}
    j["q1"] = model.addJoint(parent, pin.JointModelRevoluteUnaligned(neg_y), _point(), "q1")
    j["q2"] = model.addJoint(j["q1"], pin.JointModelRX(), _point(), "q2")
    model.appendBodyToJoint(j["q2"], _point_mass(p.m1, z=p.L1 / 2), pin.SE3.Identity())
    j["q3"] = model.addJoint(j["q2"], pin.JointModelRevoluteUnaligned(neg_y), _point(z=p.L1), "q3")
    model.appendBodyToJoint(j["q3"], _point_mass(p.m2, z=p.L2 / 2), pin.SE3.Identity())
    j["q4"] = model.addJoint(j["q3"], pin.JointModelRevoluteUnaligned(neg_y), _point(z=p.L2), "q4")
    j["q5"] = model.addJoint(j["q4"], pin.JointModelRX(), _point(), "q5")
    model.appendBodyToJoint(j["q5"], _point_mass(p.m3, y=w / 2, z=p.L3), pin.SE3.Identity())
    j["q6"] = model.addJoint(j["q5"], pin.JointModelRevoluteUnaligned(neg_x), _point(y=w), "q6")
    j["q7"] = model.addJoint(j["q6"], pin.JointModelRY(), _point(), "q7")
    model.appendBodyToJoint(j["q7"], _point_mass(p.m2, z=-p.L2 / 2), pin.SE3.Identity())
    j["q8"] = model.addJoint(j["q7"], pin.JointModelRY(), _point(z=-p.L2), "q8")
    model.appendBodyToJoint(j["q8"], _point_mass(p.m1, z=-p.L1 / 2), pin.SE3.Identity())
    frames = {
        "shin_st": (j["q2"], _point(z=p.L1 / 2)), "knee_st": (j["q3"], _point()),
        "thigh_st": (j["q3"], _point(z=p.L2 / 2)), "hip_st": (j["q5"], _point()),
        "torso": (j["q5"], _point(y=w / 2, z=p.L3)), "hip_sw": (j["q6"], _point()),
        "thigh_sw": (j["q7"], _point(z=-p.L2 / 2)), "knee_sw": (j["q8"], _point()),
        "shin_sw": (j["q8"], _point(z=-p.L1 / 2)), "foot_sw": (j["q8"], _point(z=-p.L1)),
    }
    for name, (joint, placement) in frames.items():
        model.addFrame(pin.Frame(name, joint, placement, pin.FrameType.OP_FRAME))
    return j


@dataclass(frozen=True)
class ImpactResult:
    """Outcome of the impact map (eq. 3) and the relabeling at a pre-impact state."""

    x_plus: np.ndarray          # Delta(x^-) = Psi * Delta_1^2(x^-): initial state of the next step
    dqe_plus: np.ndarray        # extended velocities after impact (before relabeling)
    impulse: np.ndarray         # [Fx, Fy, Fz, Mz] impulse on the swing foot [N s, N m s]
    kinetic_energy_before: float
    kinetic_energy_after: float
    liftoff_velocity: float     # vertical velocity of the old stance foot after impact [m/s]
    swing_foot: np.ndarray      # swing-foot position at impact [m]: step length x, width y
    swing_yaw: float = 0.0      # yaw of the swing shin at impact [rad]: the new stance's heading

    @property
    def kinetic_energy_ratio(self) -> float:
        return self.kinetic_energy_after / self.kinetic_energy_before

    @property
    def step_length(self) -> float:
        """The swing foot's x at the impact [m]."""
        return float(self.swing_foot[0])

    @property
    def step_width(self) -> float:
        """|the swing foot's y| at the impact [m]."""
        return float(abs(self.swing_foot[1]))


class BipedModel:
    """Pinocchio models of the single-support phase and of the extended impact model.

    Instances hold Pinocchio ``Data`` scratch buffers: use one per thread or process.
    ``point_inertia`` gives every point mass that rotational inertia (MuJoCo's conformance
    check, ``mjcf``); the model's masses have none.
    """

    def __init__(self, params: RobotParams, mirrored: bool = False, point_inertia: float = 0.0):
        self.params = params
        self.mirrored = mirrored
        w = -params.W if mirrored else params.W
        gravity = pin.Motion(np.array([0.0, 0.0, -params.g]), np.zeros(3))

        self.ss = pin.Model()
        self.ss.name = "biped_single_support"
        self._j = _add_chain(self.ss, 0, params, w, point_inertia)
        self.ss.gravity = gravity
        self.ss_data = self.ss.createData()

        self.ext = pin.Model()
        self.ext.name = "biped_extended"
        base = 0
        for k, jm in enumerate((pin.JointModelPX(), pin.JointModelPY(), pin.JointModelPZ(),
                                pin.JointModelRZ())):
            base = self.ext.addJoint(base, jm, _point(), ("x_st", "y_st", "z_st", "q0")[k])
        self._je = _add_chain(self.ext, base, params, w, point_inertia)
        self.ext.gravity = gravity
        self.ext_data = self.ext.createData()

        self._frame = {name: self.ss.getFrameId(name) for name in
                       ("foot_sw", "hip_st", "hip_sw", "knee_st", "knee_sw", *POINT_MASSES)}
        self._frame_ext = self.ext.getFrameId("foot_sw")

    # ---- dynamics, eq. (1) -------------------------------------------------------------
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """D(q) of eq. (1), 8x8, symmetric positive definite."""
        return pin.crba(self.ss, self.ss_data, q).copy()

    def nonlinear_effects(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """H(q, dq) = C(q, dq) dq + G(q) of eq. (1)."""
        return pin.nonLinearEffects(self.ss, self.ss_data, q, dq).copy()

    def dynamics_terms(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(D, H) of eq. (1) in one call; the arrays are Pinocchio's buffers, valid until the
        next call."""
        ss, data = self.ss, self.ss_data
        return pin.crba(ss, data, q), pin.nonLinearEffects(ss, data, q, dq)

    def forward_dynamics(self, q: np.ndarray, dq: np.ndarray, u: np.ndarray) -> np.ndarray:
        """ddq = D^-1 (B u - H), eq. (2)."""
        return pin.aba(self.ss, self.ss_data, q, dq, actuation(u)).copy()

    # ---- kinematics --------------------------------------------------------------------
    def points(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """World positions of the point masses, hips, knees and swing foot (stance foot = 0)."""
        pin.framesForwardKinematics(self.ss, self.ss_data, q)
        return {name: self.ss_data.oMf[fid].translation.copy() for name, fid in self._frame.items()}

    def swing_foot(self, q: np.ndarray) -> np.ndarray:
        return self.foot_and_hip(q)[0]

    def foot_and_hip(self, q: np.ndarray) -> tuple[np.ndarray, float]:
        """The swing foot's world position and the stance hip's height at q, from one forward
        kinematics."""
        pin.framesForwardKinematics(self.ss, self.ss_data, q)
        oMf = self.ss_data.oMf
        return (oMf[self._frame["foot_sw"]].translation.copy(),
                float(oMf[self._frame["hip_st"]].translation[2]))

    def swing_foot_velocity(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        J = pin.computeFrameJacobian(self.ss, self.ss_data, q, self._frame["foot_sw"],
                                     pin.LOCAL_WORLD_ALIGNED)
        return J[:3] @ dq

    def ground_reaction(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """Contact force on the stance foot in single support: m_tot (a_com - g) [N]."""
        pin.centerOfMass(self.ss, self.ss_data, q, dq, ddq)
        acc = self.ss_data.acom[0]
        return self.params.total_mass * (acc + np.array([0.0, 0.0, self.params.g]))

    def push(self, x: np.ndarray, impulse: np.ndarray) -> np.ndarray:
        """State after an impulsive force ``impulse`` [N s] (world axes) on the torso mass:
        D (dq+ - dq-) = J_torso' impulse, the stance foot staying on the ground."""
        x = as_state(x)
        p = as_state(impulse, "impulse", 3)
        q = x[:NQ]
        J = pin.computeFrameJacobian(self.ss, self.ss_data, q, self._frame["torso"],
                                     pin.LOCAL_WORLD_ALIGNED)[:3]
        dq = x[NQ:] + np.linalg.solve(self.mass_matrix(q), J.T @ p)
        return np.concatenate([q, dq])

    # ---- impact, eq. (3), relabeling and symmetry, eqs. (4), (6), (7) -------------------
    def swing_constraint_jacobian(self, qe: np.ndarray) -> np.ndarray:
        """E_sw = d[x_sw, y_sw, z_sw, q0_sw]/dq_e (4 x 12) of eq. (3)."""
        pin.computeJointJacobians(self.ext, self.ext_data, qe)
        pin.updateFramePlacements(self.ext, self.ext_data)
        J = pin.getFrameJacobian(self.ext, self.ext_data, self._frame_ext, pin.LOCAL_WORLD_ALIGNED)
        R = self.ext_data.oMf[self._frame_ext].rotation
        yaw_row = shin_rate_map(R)[0] @ J[3:]
        return np.vstack([J[:3], yaw_row])

    def impact(self, x_minus: np.ndarray) -> ImpactResult:
        """Impact (eq. 3) at x^-, then relabeling (eq. 4) and the symmetry Psi: x^+ =
        Delta(x^-), with the impulses, energies and lift-off velocity of the impact."""
        x_minus = as_state(x_minus, "pre-impact state")
        q, dq = x_minus[:NQ], x_minus[NQ:]
        qe = np.concatenate([np.zeros(4), q])
        dqe = np.concatenate([np.zeros(4), dq])
        De = pin.crba(self.ext, self.ext_data, qe).copy()
        E = self.swing_constraint_jacobian(qe)
        kkt = np.block([[De, -E.T], [E, np.zeros((4, 4))]])
        sol = np.linalg.solve(kkt, np.concatenate([De @ dqe, np.zeros(4)]))
        dqe_plus, impulse = sol[:NQE], sol[NQE:]

        # Relabeling: the old swing shin becomes the stance shin (same frame convention).
        pin.forwardKinematics(self.ext, self.ext_data, qe, dqe_plus)
        pin.updateFramePlacements(self.ext, self.ext_data)
        R = self.ext_data.oMf[self._frame_ext].rotation
        foot = self.ext_data.oMf[self._frame_ext].translation.copy()
        omega = pin.getFrameVelocity(self.ext, self.ext_data, self._frame_ext,
                                     pin.LOCAL_WORLD_ALIGNED).angular
        yaw, pitch, roll = shin_angles(R)
        _, dpitch, droll = shin_rate_map(R) @ omega
        q_new = np.concatenate([[pitch, roll], q[SWAP_ACTUATED]])
        dq_new = np.concatenate([[dpitch, droll], dqe_plus[4:][SWAP_ACTUATED]])
        # The relabeled robot is the mirror image of this model: Psi maps it back (eq. 7).
        x_plus = MIRROR_X @ np.concatenate([q_new, dq_new])
        return ImpactResult(
            x_plus=x_plus, dqe_plus=dqe_plus, impulse=impulse,
            kinetic_energy_before=float(0.5 * dqe @ De @ dqe),
            kinetic_energy_after=float(0.5 * dqe_plus @ De @ dqe_plus),
            liftoff_velocity=float(dqe_plus[2]), swing_foot=foot, swing_yaw=yaw)

    def impact_map(self, x_minus: np.ndarray) -> np.ndarray:
        """The impact map Delta = Psi * Delta_1^2 of eq. (7): x^+ = Delta(x^-)."""
        return self.impact(x_minus).x_plus
