"""Event-based feedback gains: DLQR for the (Q, R) pairs of Table 1, and Algorithm 1.

The step-to-step law is beta_k = -K_{n_k} (x_{k-1} - x*) (eq. 15). Policies:
``adaptive`` (Algorithm 1), a fixed gain ``K1``..``K4``, or ``none`` (beta = 0).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import solve_discrete_are

from .errors import InputError
from .model import NU, NX
from .params import FeedbackParams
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
    """DLQR gain K (6 x 16) minimizing sum(dx' Q dx + beta' R beta), dx_k = A dx + F beta.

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


def dlqr_gains(lin: Linearization, feedback: FeedbackParams) -> dict[str, np.ndarray]:
    """K_1..K_4 for the (Q, R) pairs of Table 1 (read from the parameter file)."""
    V = reduced_basis(lin)
    return {w.name: dlqr_gain(lin, w.Q, w.R, V) for w in feedback.dlqr}


def closed_loop_eigenvalues(lin: Linearization, K: np.ndarray | None) -> np.ndarray:
    """Eigenvalues of A - F K (the linearization of P_m, eq. 16), by decreasing magnitude."""
    M = lin.A if K is None else lin.A - lin.F @ K
    ev = np.linalg.eigvals(M)
    return ev[np.argsort(-np.abs(ev))]


POLICIES = ("adaptive", "none")


def check_policy(policy: str, gain_names: list[str]) -> str:
    if policy in POLICIES or policy in gain_names:
        return policy
    raise InputError(f"unknown gain policy {policy!r}; expected one of "
                     f"{', '.join(list(POLICIES) + list(gain_names))}")


@dataclass
class GainScheduler:
    """Chooses K_{n_k} step by step: Algorithm 1 (``adaptive``), a fixed K_m, or none.

    Reading of Algorithm 1 (as printed it would compute beta once and could only jump):
    after step k, with dx_k = x_k - x* and dx_{k-1} = x_{k-1} - x*, start at m = n_k and,
    while m < 4, compute the candidate beta = -K_{m+1} dx_k; if ||dx_k|| < ||dx_{k-1}|| and
    ||beta|| < epsilon, accept (m = m + 1) and try the next gain, otherwise stop. Then
    n_{k+1} = m and beta_{k+1} = -K_{n_{k+1}} dx_k. "||x_k|| < ||x_{k-1}||" is read as the
    error norms. The index starts at n_1 = 1, never decreases and never exceeds the number
    of gains.
    """

    gains: dict[str, np.ndarray]
    policy: str = "adaptive"
    epsilon: float = 5e-2
    index: int = 1
    last_error: float | None = None
    trace: list[dict] = field(default_factory=list)

    def __post_init__(self):
        self.names = list(self.gains)
        check_policy(self.policy, self.names)
        if self.policy in self.names:
            self.index = self.names.index(self.policy) + 1

    def gain(self, index: int) -> np.ndarray:
        return self.gains[self.names[index - 1]]

    def reset(self) -> None:
        """Restart at n = 1 (a new target gait)."""
        self.index = 1 if self.policy == "adaptive" else self.index
        self.last_error = None

    def beta(self, dx: np.ndarray) -> tuple[np.ndarray, int]:
        """beta for the next step from dx = x_{k-1} - x*, updating the gain index first.

        Returns (beta, n) where n is the gain index used (0 for no feedback).
        """
        dx = np.asarray(dx, dtype=float).reshape(NX)
        err = float(np.linalg.norm(dx))
        if self.policy == "none":
            self.last_error = err
            return np.zeros(NU), 0
        if self.policy == "adaptive" and self.last_error is not None:
            m = self.index
            while m < len(self.names):
                cand = -self.gain(m + 1) @ dx
                ok = err < self.last_error and float(np.linalg.norm(cand)) < self.epsilon
                self.trace.append({"from": m, "error": err, "previous_error": self.last_error,
                                   "candidate_beta_norm": float(np.linalg.norm(cand)),
                                   "accepted": ok})
                if not ok:
                    break
                m += 1
            self.index = m
        self.last_error = err
        return -self.gain(self.index) @ dx, self.index
