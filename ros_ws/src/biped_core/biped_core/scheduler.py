"""Algorithm 1: the step-by-step choice of the feedback gain K_{n_k} (section 3.2).

Gain policies: ``adaptive`` (Algorithm 1), a fixed gain ``K1``..``K4``, or ``none``
(beta = 0, no event-based feedback).
"""
from __future__ import annotations

import numpy as np

from .errors import InputError
from .model import NU, NX

ADAPTIVE = "adaptive"
NO_FEEDBACK = "none"
POLICIES = (ADAPTIVE, NO_FEEDBACK)


def check_policy(policy: str, gain_names: list[str]) -> str:
    if policy in POLICIES or policy in gain_names:
        return policy
    raise InputError(f"unknown gain policy {policy!r}; expected one of "
                     f"{', '.join(list(POLICIES) + list(gain_names))}")


class GainScheduler:
    """Chooses K_{n_k} step by step: Algorithm 1 (``adaptive``), a fixed K_m, or none. It
    switches only between stabilizing gains, and only forward (eq. 20).

    Reading of Algorithm 1 (as printed it would compute beta once and could only jump):
    after step k, with dx_k = x_k - x* and dx_{k-1} = x_{k-1} - x*, start at m = n_k and,
    while m < 4, compute the candidate beta = -K_{m+1} dx_k; if ||dx_k|| < ||dx_{k-1}|| and
    ||beta|| < epsilon, accept (m = m + 1) and try the next gain, otherwise stop. Then
    n_{k+1} = m and beta_{k+1} = -K_{n_{k+1}} dx_k. "||x_k|| < ||x_{k-1}||" is read as the
    error norms. The index starts at n_1 = 1, never decreases and never exceeds the number
    of gains. ``epsilon`` is the parameter file's ``feedback.algorithm_epsilon``.

    A dead band: once the walk has settled, ||dx_k|| or the step-to-step change
    ||x_k - x_{k-1}|| = ||dx_k - dx_{k-1}|| below ``dead_band`` (the walk's convergence
    tolerance), the gain is kept. There the comparison ||dx_k|| < ||dx_{k-1}|| compares
    rounding noise and would climb for no reason: ||dx|| ~ 1e-14 on an unperturbed walk;
    on a plant with an orbit of its own (MuJoCo's contact under a 1-tick torque delay settles
    0.069 from gait 1's reference under K2) ||dx|| stays put, and one rounding-level decrease
    after 38 steps moved the walk to K3, which that orbit does not stand.
    """

    def __init__(self, gains: dict[str, np.ndarray], policy: str, epsilon: float,
                 dead_band: float = 0.0):
        self.gains = gains
        self.names = list(gains)
        self.policy = check_policy(policy, self.names)
        self.epsilon = float(epsilon)
        self.dead_band = float(dead_band)
        self.index = self.names.index(policy) + 1 if policy in self.names else 1
        self._last_dx: np.ndarray | None = None     # dx of the step before (None: none yet)

    def gain(self, index: int) -> np.ndarray:
        return self.gains[self.names[index - 1]]

    def beta(self, dx: np.ndarray) -> tuple[np.ndarray, int]:
        """beta_k = -K_{n_k} dx of eq. (15) for the next step from dx = x_{k-1} - x*, the gain
        index n_k updated first by Algorithm 1; step after step this composes the maps of
        eq. (21).

        Returns (beta, n) where n is the gain index used (0 for no feedback).
        """
        dx = np.asarray(dx, dtype=float).reshape(NX)
        err = float(np.linalg.norm(dx))
        last, self._last_dx = self._last_dx, dx.copy()
        if self.policy == NO_FEEDBACK:
            return np.zeros(NU), 0
        if self.policy == ADAPTIVE and last is not None and err >= self.dead_band \
                and float(np.linalg.norm(dx - last)) >= self.dead_band:
            last_error = float(np.linalg.norm(last))
            m = self.index
            while m < len(self.names):
                cand = -self.gain(m + 1) @ dx
                if not (err < last_error and float(np.linalg.norm(cand)) < self.epsilon):
                    break
                m += 1
            self.index = m
        return -self.gain(self.index) @ dx, self.index
