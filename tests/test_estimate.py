"""The state estimator (hmpc.loop.estimate): its steady-state gain is the optimal one (a Monte Carlo of the
double integrator it models), it is exact where its model is, and it filters the noise it was told of."""

from __future__ import annotations

import numpy as np
import pytest

from hmpc.loop.estimate import EstimatorOptions, StateEstimator, make_estimator, steady_state_gain
from hmpc.loop.perturb import Noise
from hmpc.robot.state import RobotState
from hmpc.rotations import quat_exp, quat_log, quat_multiply

T = 1e-3


def _filter_errors(gain: np.ndarray, sigma_pos: float, sigma_vel: float, sigma_acc: float, n_chains: int = 4000,
                   n_steps: int = 1500, seed: int = 0) -> np.ndarray:
    """Posterior errors (position, rate) after n_steps of the filter with `gain` on simulated double integrators
    (n_chains of them, driven by white acceleration errors, measured with white noise)."""
    rng = np.random.default_rng(seed)
    truth, est = np.zeros((2, n_chains)), np.zeros((2, n_chains))
    for _ in range(n_steps):
        w = sigma_acc * rng.standard_normal(n_chains)
        truth = np.array([truth[0] + T * truth[1] + 0.5 * T * T * w, truth[1] + T * w])
        prior = np.array([est[0] + T * est[1], est[1]])
        z = truth + np.array([[sigma_pos], [sigma_vel]]) * rng.standard_normal((2, n_chains))
        est = prior + gain @ (z - prior)
    return est - truth


def test_the_steady_state_gain_minimizes_the_estimation_error():
    sig = (0.05, 0.5, 20.0)
    gain = steady_state_gain(T, *sig)
    err = _filter_errors(gain, *sig)
    # the optimal gain: perturbing any entry by 30 % raises the mean square error of both estimates' sum
    base = np.mean(err[0] ** 2) / sig[0] ** 2 + np.mean(err[1] ** 2) / sig[1] ** 2
    for i in range(2):
        for j in range(2):
            for f in (0.7, 1.3):
                other = gain.copy()
                other[i, j] *= f
                e = _filter_errors(other, *sig)  # the same draws (seed)
                assert np.mean(e[0] ** 2) / sig[0] ** 2 + np.mean(e[1] ** 2) / sig[1] ** 2 > base
    # and it filters: a tenth of the angle noise, a fifth of the rate noise (statistical: 4000 chains)
    assert np.std(err[0]) < 0.12 * sig[0] and np.std(err[1]) < 0.25 * sig[1]


def test_zero_measurement_noise_trusts_the_measurement():
    np.testing.assert_allclose(steady_state_gain(T, 0.0, 0.0, 10.0), np.eye(2), atol=1e-12)


def _state(theta, dtheta, angle, rate, axis) -> RobotState:
    return RobotState(np.zeros(3), quat_exp(angle * axis), theta, np.zeros(3), rate * axis, dtheta)


def test_the_estimate_is_exact_where_the_model_is():
    """Constant commanded accelerations (joints, and the base about a fixed axis), exact measurements."""
    est = StateEstimator(EstimatorOptions(0.05, 0.5, 0.03, 0.1), T)
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    acc, alpha = np.array([3.0, -1.0, 0.5]), 2.0
    theta0, dtheta0 = np.array([0.1, 0.2, -0.3]), np.array([0.5, 0.0, -1.0])
    for k in range(500):
        t = k * T
        true = _state(theta0 + dtheta0 * t + 0.5 * acc * t * t, dtheta0 + acc * t, 0.2 + 0.4 * t + 0.5 * alpha * t * t,
                      0.4 + alpha * t, axis)
        out = est(true, acc if k else None, alpha * axis if k else None)
    np.testing.assert_allclose(out.theta, true.theta, atol=1e-12)
    np.testing.assert_allclose(out.dtheta, true.dtheta, atol=1e-11)
    np.testing.assert_allclose(quat_log(quat_multiply(out.quat, true.quat * [1, -1, -1, -1])), 0.0, atol=1e-12)
    np.testing.assert_allclose(out.omega, true.omega, atol=1e-11)


def test_it_filters_the_noise_of_a_resting_robot():
    o = EstimatorOptions(0.05, 0.5, 0.03, 0.1)
    est, rng = StateEstimator(o, T), np.random.default_rng(1)
    rest = _state(np.zeros(20), np.zeros(20), 0.0, 0.0, np.array([0.0, 0.0, 1.0]))
    thetas, omegas, tilts = [], [], []
    for k in range(3000):
        seen = RobotState(rest.pos, quat_multiply(quat_exp(o.base_orientation * rng.standard_normal(3)), rest.quat),
                          o.joint_angle * rng.standard_normal(20), rest.vel,
                          o.base_angular_velocity * rng.standard_normal(3), o.joint_rate * rng.standard_normal(20))
        out = est(seen, np.zeros(20) if k else None, np.zeros(3) if k else None)
        if k >= 1000:
            thetas.append(out.theta)
            omegas.append(out.omega)
            tilts.append(quat_log(out.quat))
    assert np.std(thetas) < 0.15 * o.joint_angle and np.std(tilts) < 0.3 * o.base_orientation
    assert np.std(omegas) < 0.5 * o.base_angular_velocity


def test_auto_filters_only_noisy_sensors():
    assert make_estimator("auto", None, T) is None and make_estimator(None, Noise(0.05), T) is None
    assert make_estimator("auto", Noise(), T) is None  # zero noise: the measurement as it is, bit for bit
    est = make_estimator("auto", Noise(0.05, 0.5, 0.03, 0.1), T)
    assert est.options == EstimatorOptions(0.05, 0.5, 0.03, 0.1)
    with pytest.raises(ValueError, match="estimator"):
        make_estimator("kalman", None, T)


def test_settling_on_a_resting_robot_filters_the_first_estimate():
    o = EstimatorOptions(0.05, 0.5, 0.03, 0.1)
    est, rng = StateEstimator(o, T), np.random.default_rng(2)
    rest = _state(np.zeros(32), np.zeros(32), 0.0, 0.0, np.array([0.0, 0.0, 1.0]))

    def measure(s: RobotState) -> RobotState:
        return RobotState(s.pos, quat_multiply(quat_exp(o.base_orientation * rng.standard_normal(3)), s.quat),
                          s.theta + o.joint_angle * rng.standard_normal(32), s.vel,
                          s.omega + o.base_angular_velocity * rng.standard_normal(3),
                          s.dtheta + o.joint_rate * rng.standard_normal(32))

    assert 1000 < est.settling_cycles < 2000  # 1.5 s at 1 kHz (the base rotation filter, the slower)
    settled = est.settle(measure, rest)
    assert np.std(settled.theta) < 0.15 * o.joint_angle and np.std(settled.dtheta) < 0.3 * o.joint_rate
    assert np.linalg.norm(quat_log(settled.quat)) < 0.5 * o.base_orientation * np.sqrt(3)
    assert np.std(measure(rest).theta) > 0.8 * o.joint_angle  # what the first estimate was without settling


def test_a_noisy_dance_runs_the_estimator_and_says_so(robot):
    from hmpc import choreography
    from hmpc.loop.dance import dance
    from hmpc.loop.perturb import Scenario

    choreo = choreography.load("part1", robot)
    noisy = dance(robot, choreo, duration=0.3, progress=False, scenario=Scenario(noise=Noise(0.05, 0.5, 0.03, 0.1)))
    est = noisy.summary["estimator"]
    assert est["joint_angle"] == 0.05 and est["base_angular_velocity"] == 0.1 and 1000 < est["settling_cycles"] < 2000
    assert not noisy.summary["fell"]
    assert dance(robot, choreo, duration=0.05, progress=False).summary["estimator"] is None
