"""Levenberg-Marquardt (damped Newton) on batches of sole pose errors: the `Evaluate` interface its
callers provide (numpy kinematics of the chain, `Chain.evaluator`; pinocchio, `Leg.evaluator`) and
the damped steps. No kinematics here."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

TOL = 1e-12  # [m | rad] Newton's target residual

# evaluate(theta (m, 6), rows (m,)) -> errors e (m, 6), residuals (m,), A (m, 6, 6) with
# e(theta + dq) ~ e - A dq, for those rows of a set of poses
Evaluate = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


def levenberg_marquardt(evaluate: Evaluate, theta: np.ndarray,
                        steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Damped Newton on n pose errors from angles theta (n, 6) [rad], each until its residual is
    <= TOL or it took `steps` steps (accepted or not): (theta, residuals (n,), steps taken (n,))."""
    theta = np.array(theta, dtype=float)
    e, res, a = evaluate(theta, np.arange(len(theta)))
    damping, taken = np.full(len(theta), 1e-6), np.zeros(len(theta), dtype=int)
    for _ in range(steps):
        act = np.flatnonzero(res > TOL)
        if not act.size:
            break
        taken[act] += 1
        at = a[act].transpose(0, 2, 1)
        step = np.linalg.solve(at @ a[act] + damping[act, None, None] * np.eye(6), at @ e[act, :, None])[..., 0]
        e_new, res_new, a_new = evaluate(theta[act] + step, act)
        better = np.einsum("ni,ni->n", e_new, e_new) < np.einsum("ni,ni->n", e[act], e[act])
        up = act[better]
        theta[up] += step[better]
        e[up], res[up], a[up] = e_new[better], res_new[better], a_new[better]
        damping[up] = np.maximum(damping[up] / 10.0, 1e-12)
        damping[act[~better]] *= 10.0
    return theta, res, taken
