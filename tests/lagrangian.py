"""An independent point-mass Lagrangian formulation of the biped, for cross-checks.

It shares no code with ``biped_core.model`` (no Pinocchio): the forward kinematics are
the formulas of docs/model.md written out with plain rotation matrices, evaluated on
second-order Taylor jets. For q(t) = q + t v, the jet of a point p(q(t)) has the
coefficients [p, J v, (1/2) d2p[v, v]], all exact to rounding, so

    D = sum_i m_i J_i' J_i,
    H = sum_i m_i J_i' (d2p_i[dq, dq] + g e_z)

are the mass matrix and the Coriolis/gravity vector of eq. (1) without any finite
difference.
"""
from __future__ import annotations

import numpy as np

# A jet is an array whose first axis holds the Taylor coefficients c0, c1, c2.


def jet_const(value) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    return np.stack([v, np.zeros_like(v), np.zeros_like(v)])


def jet_var(value: float, rate: float) -> np.ndarray:
    return np.array([value, rate, 0.0])


def jet_sin(a):
    return np.array([np.sin(a[0]), np.cos(a[0]) * a[1],
                     np.cos(a[0]) * a[2] - 0.5 * np.sin(a[0]) * a[1] ** 2])


def jet_cos(a):
    return np.array([np.cos(a[0]), -np.sin(a[0]) * a[1],
                     -np.sin(a[0]) * a[2] - 0.5 * np.cos(a[0]) * a[1] ** 2])


def jet_matmul(A, B):
    """Product of matrix/vector jets: (AB)_k = sum_{i+j=k} A_i B_j."""
    return np.stack([A[0] @ B[0], A[0] @ B[1] + A[1] @ B[0],
                     A[0] @ B[2] + A[1] @ B[1] + A[2] @ B[0]])


def _rot(axis: str, a):
    c, s = jet_cos(a), jet_sin(a)
    one, zero = np.array([1.0, 0.0, 0.0]), np.zeros(3)
    if axis == "x":
        rows = [[one, zero, zero], [zero, c, -s], [zero, s, c]]
    elif axis == "y":
        rows = [[c, zero, s], [zero, one, zero], [-s, zero, c]]
    else:
        rows = [[c, -s, zero], [s, c, zero], [zero, zero, one]]
    return np.transpose(np.array(rows), (2, 0, 1))


def Rx(a):
    return _rot("x", a)


def Ry(a):
    return _rot("y", a)


def Rz(a):
    return _rot("z", a)


def neg(a):
    return -a


def vec(*xs):
    return jet_const(np.array(xs, dtype=float))


def forward_kinematics(qj: list, p: dict, w_sign: float = 1.0, base=None) -> dict:
    """The kinematics of docs/model.md on jets. qj = [q0, q1..q8] jets; base = stance-foot jet."""
    L1, L2, W, L3 = p["L1"], p["L2"], w_sign * p["W"], p["L3"]
    q0, q1, q2, q3, q4, q5, q6, q7, q8 = qj
    foot = base if base is not None else vec(0, 0, 0)
    R_shin_st = jet_matmul(jet_matmul(Rz(q0), Ry(neg(q1))), Rx(q2))
    knee_st = foot + jet_matmul(R_shin_st, vec(0, 0, L1))
    R_thigh_st = jet_matmul(R_shin_st, Ry(neg(q3)))
    hip_st = knee_st + jet_matmul(R_thigh_st, vec(0, 0, L2))
    R_torso = jet_matmul(jet_matmul(R_thigh_st, Ry(neg(q4))), Rx(q5))
    hip_sw = hip_st + jet_matmul(R_torso, vec(0, W, 0))
    torso = 0.5 * (hip_st + hip_sw) + jet_matmul(R_torso, vec(0, 0, L3))
    R_thigh_sw = jet_matmul(jet_matmul(R_torso, Rx(neg(q6))), Ry(q7))
    knee_sw = hip_sw + jet_matmul(R_thigh_sw, vec(0, 0, -L2))
    R_shin_sw = jet_matmul(R_thigh_sw, Ry(q8))
    foot_sw = knee_sw + jet_matmul(R_shin_sw, vec(0, 0, -L1))
    return {
        "masses": [(p["m1"], 0.5 * (foot + knee_st)), (p["m2"], 0.5 * (knee_st + hip_st)),
                   (p["m3"], torso), (p["m2"], 0.5 * (hip_sw + knee_sw)),
                   (p["m1"], 0.5 * (knee_sw + foot_sw))],
        "foot_sw": foot_sw, "R_shin_sw": R_shin_sw, "hip_st": hip_st,
    }


def _jets_ss(q, v):
    return [jet_const(0.0)] + [jet_var(q[i], v[i]) for i in range(8)]


def mass_matrix(q, p, w_sign=1.0) -> np.ndarray:
    cols = [forward_kinematics(_jets_ss(q, np.eye(8)[j]), p, w_sign)["masses"] for j in range(8)]
    D = np.zeros((8, 8))
    for i in range(5):
        m = cols[0][i][0]
        J = np.column_stack([cols[j][i][1][1] for j in range(8)])
        D += m * J.T @ J
    return D


def nonlinear_effects(q, dq, p, w_sign=1.0) -> np.ndarray:
    cols = [forward_kinematics(_jets_ss(q, np.eye(8)[j]), p, w_sign)["masses"] for j in range(8)]
    along = forward_kinematics(_jets_ss(q, dq), p, w_sign)["masses"]
    H = np.zeros(8)
    for i in range(5):
        m = along[i][0]
        J = np.column_stack([cols[j][i][1][1] for j in range(8)])
        acc = 2.0 * along[i][1][2] + np.array([0.0, 0.0, p["g"]])
        H += m * J.T @ acc
    return H


def _jets_ext(qe, v):
    base = np.stack([qe[:3], v[:3], np.zeros(3)])
    return base, [jet_var(qe[3 + i], v[3 + i]) for i in range(9)]


def impact(x_minus, p) -> dict:
    """Eq. (3) with an independent D_e and E_sw (yaw of the swing shin by atan2)."""
    q, dq = x_minus[:8], x_minus[8:]
    qe = np.concatenate([np.zeros(4), q])
    dqe = np.concatenate([np.zeros(4), dq])
    n = 12
    fk = []
    for j in range(n):
        base, qj = _jets_ext(qe, np.eye(n)[j])
        fk.append(forward_kinematics(qj, p, 1.0, base))
    De = np.zeros((n, n))
    for i in range(5):
        m = fk[0]["masses"][i][0]
        J = np.column_stack([fk[j]["masses"][i][1][1] for j in range(n)])
        De += m * J.T @ J
    Jf = np.column_stack([fk[j]["foot_sw"][1] for j in range(n)])
    R0 = fk[0]["R_shin_sw"][0]
    dyaw = []
    for j in range(n):
        dR = fk[j]["R_shin_sw"][1]
        dyaw.append((R0[0, 0] * dR[1, 0] - R0[1, 0] * dR[0, 0]) / (R0[0, 0] ** 2 + R0[1, 0] ** 2))
    E = np.vstack([Jf, dyaw])
    kkt = np.block([[De, -E.T], [E, np.zeros((4, 4))]])
    sol = np.linalg.solve(kkt, np.concatenate([De @ dqe, np.zeros(4)]))
    return {"dqe_plus": sol[:n], "impulse": sol[n:], "De": De, "E": E,
            "foot_sw": fk[0]["foot_sw"][0]}
