"""State estimation: a steady-state Kalman filter between the sensors and the controller.

Each joint, and each axis of the base rotation, is a double integrator driven by the acceleration the
controller commanded in the previous cycle (the WB-MPC's joint accelerations and the inverse dynamics' base
angular acceleration), with a white acceleration error of standard deviation `process_*` per cycle:

    q⁺ = q + T q̇ + T²/2 (a + w),   q̇⁺ = q̇ + T (a + w),   w ~ N(0, σ_a²);
    measured: (q, q̇) + (n_q, n_q̇),  n ~ N(0, diag(σ_q², σ_q̇²)).

The gain K (2 x 2, the same for every joint, another for the base rotation) is the steady state of the
discrete Riccati recursion, computed once. The base rotation is filtered on SO(3): the innovation is the
rotation vector Log(R_measured R̂⁻ᵀ) (world), applied as R̂ = Exp(K e) R̂⁻. The base position and linear
velocity pass through (no sensor model here measures them with noise).

The first call starts from the measurement as it is. A robot settles its estimator before it moves: `settle`
feeds the filter a resting robot's measurements for `settling_cycles`, five time constants of its slowest
position gain (1.5 s at 1 kHz for the noise levels of issue 15, the base rotation's), so the first plans start from a
filtered state.

Units SI (m, s, rad); the base angular velocity and acceleration are in the world frame (`RobotState`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hmpc.robot.state import RobotState
from hmpc.rotations import quat_exp, quat_log, quat_multiply


@dataclass(frozen=True)
class EstimatorOptions:
    """The filter's sensor model (standard deviations of the measurement noise: joint angles [rad], joint rates
    [rad/s], base orientation [rad per axis], base angular velocity [rad/s]) and process model (standard
    deviation of the acceleration error per control cycle: joints [rad/s²], base rotation [rad/s²])."""

    joint_angle: float
    joint_rate: float
    base_orientation: float
    base_angular_velocity: float
    process_joint: float = 20.0
    process_base: float = 5.0


def steady_state_gain(period: float, sigma_pos: float, sigma_vel: float, sigma_acc: float,
                      tol: float = 1e-13, max_iter: int = 100_000) -> np.ndarray:
    """The steady-state Kalman gain (2 x 2) of a double integrator sampled every `period` [s] with a white
    acceleration error `sigma_acc` and measurements of position and rate of noise `sigma_pos`, `sigma_vel`.
    Exact measurements (both noises zero) are trusted fully: the identity."""
    if sigma_pos == 0.0 and sigma_vel == 0.0:
        return np.eye(2)
    a = np.array([[1.0, period], [0.0, 1.0]])
    g = np.array([0.5 * period**2, period])
    q = sigma_acc**2 * np.outer(g, g)
    r = np.diag([sigma_pos**2, sigma_vel**2])
    p = r + q  # the prior covariance (any positive definite start converges)
    for _ in range(max_iter):
        gain = np.linalg.solve((p + r).T, p.T).T  # p (p + r)⁻¹
        posterior = (np.eye(2) - gain) @ p
        prior = a @ posterior @ a.T + q
        if np.max(np.abs(prior - p)) <= tol * max(np.max(np.abs(p)), 1e-300):
            return gain
        p = prior
    raise RuntimeError("the Riccati recursion did not converge")


class StateEstimator:
    """The filter of the module docstring, one step per control cycle: `__call__(measured, joint_acc,
    base_angular_acc)` with the accelerations commanded in the previous cycle (None on the first call, which
    starts from the measurement)."""

    def __init__(self, options: EstimatorOptions, period: float):
        self.options, self.period = options, period
        o = options
        self.joint_gain = steady_state_gain(period, o.joint_angle, o.joint_rate, o.process_joint)
        self.base_gain = steady_state_gain(period, o.base_orientation, o.base_angular_velocity, o.process_base)
        self.estimate: RobotState | None = None

    @property
    def settling_cycles(self) -> int:
        """Cycles for an initial error to decay to e⁻⁵ (< 1 %) through the slower of the two position gains."""
        return int(math.ceil(5.0 / min(self.joint_gain[0, 0], self.base_gain[0, 0])))

    def settle(self, measure, state: RobotState) -> RobotState:
        """Filter `settling_cycles` measurements `measure(state)` of a robot at rest in `state`; the estimate."""
        rest = (np.zeros_like(state.theta), np.zeros(3))
        est = self(measure(state))
        for _ in range(self.settling_cycles - 1):
            est = self(measure(state), *rest)
        return est

    def __call__(self, measured: RobotState, joint_acc: np.ndarray | None = None,
                 base_angular_acc: np.ndarray | None = None) -> RobotState:
        """The estimated state after `measured` (a new RobotState)."""
        prev = self.estimate
        if prev is None:
            self.estimate = est = RobotState(measured.pos, measured.quat.copy(), measured.theta.copy(),
                                             measured.vel, measured.omega.copy(), measured.dtheta.copy())
            return est
        T = self.period
        acc = np.zeros_like(prev.theta) if joint_acc is None else np.asarray(joint_acc, dtype=float)
        alpha = np.zeros(3) if base_angular_acc is None else np.asarray(base_angular_acc, dtype=float)
        theta, dtheta = _correct(self.joint_gain, prev.theta + T * prev.dtheta + 0.5 * T * T * acc,
                                 prev.dtheta + T * acc, measured.theta, measured.dtheta)
        quat_prior = quat_multiply(quat_exp(T * prev.omega + 0.5 * T * T * alpha), prev.quat)
        omega_prior = prev.omega + T * alpha
        e = quat_log(quat_multiply(measured.quat, _conjugate(quat_prior)))  # world rotation vector, prior -> meas.
        k = self.base_gain
        quat = quat_multiply(quat_exp(k[0, 0] * e + k[0, 1] * (measured.omega - omega_prior)), quat_prior)
        omega = omega_prior + k[1, 0] * e + k[1, 1] * (measured.omega - omega_prior)
        quat = quat / np.linalg.norm(quat)
        self.estimate = est = RobotState(measured.pos, quat, theta, measured.vel, omega, dtheta)
        return est


def _correct(gain: np.ndarray, pos: np.ndarray, vel: np.ndarray, pos_meas: np.ndarray, vel_meas: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """The Kalman update of priors (pos, vel) with measurements, componentwise, by the 2 x 2 gain."""
    dp, dv = pos_meas - pos, vel_meas - vel
    return pos + gain[0, 0] * dp + gain[0, 1] * dv, vel + gain[1, 0] * dp + gain[1, 1] * dv


def _conjugate(quat: np.ndarray) -> np.ndarray:
    return np.array([quat[0], -quat[1], -quat[2], -quat[3]])


def make_estimator(setting: EstimatorOptions | str | None, noise, period: float) -> StateEstimator | None:
    """The estimator of a run: `setting` (`HybridOptions.estimator`) is its options, None for none (the controller
    takes the measurement as it is), or "auto": a filter whose sensor model is the run's sensor noise (`noise`, a
    `hmpc.loop.perturb.Noise`: the sensors' data sheet), none when the sensors are exact (noise None or zero)."""
    if setting is None:
        return None
    if setting == "auto":
        levels = None if noise is None else (noise.joint_angle, noise.joint_rate, noise.base_orientation,
                                             noise.base_angular_velocity)
        if levels is None or not any(levels):
            return None
        setting = EstimatorOptions(*levels)
    if not isinstance(setting, EstimatorOptions):
        raise ValueError(f"estimator: expected 'auto', None or EstimatorOptions, not {setting!r}")
    return StateEstimator(setting, period)
