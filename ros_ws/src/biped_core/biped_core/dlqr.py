"""Event-based feedback gains: the DLQR of section 3.2 for the (Q, R) pairs of Table 1.

The step-to-step law is beta_k = -K_{n_k} (x_{k-1} - x*) (eq. 15), with each K_m the gain
that minimizes sum(dx' Q dx + beta' R beta) subject to dx_k = A dx_{k-1} + F beta_k, the
linearization of eq. (14).
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import solve_discrete_are

from .model import NU
from .poincare import Linearization

RANK_RTOL = 1e-5


def reduced_basis(lin: Linearization, rtol: float = RANK_RTOL) -> np.ndarray:
    """Orthonormal basis V (16 x r) of the range of [A F] on the switching surface.

    Because h_e is rebuilt from the actual x^+ at every step and h_s vanishes before the
    impact, every pre-impact state is x^- = (q_a, dq_a) fixed by theta through h_e, plus
    the zero-dynamics values (q2, theta_dot, dq2), with theta fixed by z_sw = 0. To first
    order the map therefore only reaches an r = 3 dimensional subspace: A and F have
    rank 3 and thirteen singular values at the level of the finite-difference noise
    (1e-7 relative to the largest here). V spans the directions above ``rtol``.
    """
    U, s, _ = np.linalg.svd(np.hstack([lin.A, lin.F]))
    r = int(np.sum(s > rtol * s[0]))
    return U[:, :r]


def dlqr_gain(lin: Linearization, Q: float, R: float, V: np.ndarray | None = None) -> np.ndarray:
    """The DLQR of section 3.2: the gain K (6 x 16) minimizing sum(dx' Q dx + beta' R beta),
    dx_k = A dx + F beta.

    The Riccati equation is solved by scipy (``solve_discrete_are``) in the coordinates
    z = V' dx of ``reduced_basis``: A_z = V'AV, F_z = V'F, Q_z = Q I_r. The full 16-state
    problem has the same solution, because A = V V' A and F = V V' F: its Riccati matrix
    restricted to range(V) is P_z, and its gain is K = (R + F_z' P_z F_z)^-1 F_z' P_z V' A.
    That is the gain used here; it responds to the predicted next state V'A dx, so a
    perturbation off the reachable subspace (such as the initial one of section 4) is
    handled too, while the closed-loop map A - F K has the r eigenvalues of
    A_z - F_z K_z and zeros. Solving the 16-state equation directly is ill-posed in
    floating point (thirteen near-zero, noise-level directions of A).
    """
    V = reduced_basis(lin) if V is None else V
    r = V.shape[1]
    Az, Fz = V.T @ lin.A @ V, V.T @ lin.F
    Rm = R * np.eye(NU)
    Pz = solve_discrete_are(Az, Fz, Q * np.eye(r), Rm)
    G = np.linalg.solve(Rm + Fz.T @ Pz @ Fz, Fz.T @ Pz)
    return G @ V.T @ lin.A


REDUCED, FULL = "reduced", "full"
READINGS = (REDUCED, FULL)


def dlqr_gain_full(lin: Linearization, Q: float, R: float) -> np.ndarray:
    """The paper's literal reading: the 16-state DARE on A, F solved directly by scipy.

    In this model it needs no regularisation: A's thirteen noise-level directions are
    mapped to (nearly) zero, so the optimal gain gives them (nearly) nothing, and the result
    equals ``dlqr_gain`` to the finite-difference noise (1e-5 relative)."""
    Rm = R * np.eye(NU)
    P = solve_discrete_are(lin.A, lin.F, Q * np.eye(lin.A.shape[0]), Rm)
    return np.linalg.solve(Rm + lin.F.T @ P @ lin.F, lin.F.T @ P @ lin.A)


def dlqr_gains(lin: Linearization, feedback, reading: str = REDUCED) -> dict[str, np.ndarray]:
    """K_1..K_4 for the (Q, R) pairs of Table 1 (``feedback.dlqr`` of the parameter file),
    in the ``reduced`` reading (the default, ``dlqr_gain``) or the ``full`` one
    (``dlqr_gain_full``)."""
    if reading == FULL:
        return {w.name: dlqr_gain_full(lin, w.Q, w.R) for w in feedback.dlqr}
    V = reduced_basis(lin)
    return {w.name: dlqr_gain(lin, w.Q, w.R, V) for w in feedback.dlqr}


def closed_loop_eigenvalues(lin: Linearization, K: np.ndarray | None) -> np.ndarray:
    """Eigenvalues of A - F K (the linearization of P_m, eq. 16), by decreasing magnitude: all
    inside the unit circle, the stability of eq. (19)."""
    M = lin.A if K is None else lin.A - lin.F @ K
    ev = np.linalg.eigvals(M)
    return ev[np.argsort(-np.abs(ev))]
