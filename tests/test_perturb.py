"""Perturbations (hmpc.loop.perturb): scenario parsing and its errors, pushes against momentum, model error
against the robot's mass, measurement noise statistics, injected faults in the schedule's records, and
determinism of a perturbed dance."""

from __future__ import annotations

from dataclasses import dataclass, replace
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest
from cli import assert_bad_input, hmpc

from hmpc.errors import InputError
from hmpc.loop import log_schema
from hmpc.loop.perturb import (
    Faults,
    Latency,
    Measurement,
    ModelError,
    Noise,
    Push,
    Scenario,
    SolveFaults,
    load_scenario,
    parse_push_option,
    robustness,
)
from hmpc.loop.sim import SimConfig, Simulation
from hmpc.mpc.schedule import HybridSchedule
from hmpc.robot.state import RobotState
from hmpc.rotations import quat_log, quat_multiply

SCENARIO = """\
seed: 7
push:
  - {time: 0.5, impulse: 15, direction: 90}
  - {time: random, impulse: 10, direction: -45, body: BODY, duration: 0.05}
model_error: {mass_scale: 1.1, com_offset: 0.03}
noise: {joint_angle: 0.05, joint_rate: 0.5, base_orientation: 0.03, base_angular_velocity: 0.1, seed: 3}
latency: {extra_ms: 10, jitter_ms: 5}
friction: 0.6
torque_scale: 0.8
faults: {wb_fail_fraction: 0.05, wb_late_fraction: 0.05, cd_fail_at: 1.0}
"""


def test_scenario_file_is_read_with_its_keys_and_units(tmp_path, robot):
    path = tmp_path / "s.yaml"
    path.write_text(SCENARIO.replace("BODY", robot.meta.base_link))
    s = load_scenario(path)
    assert s.seed == 7 and len(s.pushes) == 2 and s.pushes[1].time is None
    assert s.pushes[0].duration == 0.1 and s.pushes[1].duration == 0.05
    np.testing.assert_allclose(s.pushes[0].force, [0.0, 150.0, 0.0], atol=1e-12)  # 15 N s / 0.1 s along +y
    np.testing.assert_allclose(s.pushes[1].force, 200.0 * np.array([np.sqrt(0.5), -np.sqrt(0.5), 0.0]))
    assert s.model_error.mass_scale == 1.1 and s.model_error.com_offset == (0.03, 0.0, 0.0)
    assert s.noise == Noise(0.05, 0.5, 0.03, 0.1, 3) and s.latency == Latency(10.0, 5.0)
    assert (s.friction, s.torque_scale) == (0.6, 0.8) and s.faults == Faults(0.05, 0.05, 1.0)
    resolved = s.resolved(0.0, 2.0)
    assert 0.0 <= resolved.pushes[1].time <= 1.95 and resolved.pushes[0].time == 0.5
    assert resolved == s.resolved(0.0, 2.0)  # seeded: the same draw
    assert resolved.pushes[1].time != Scenario(seed=8, pushes=s.pushes).resolved(0.0, 2.0).pushes[1].time
    assert Scenario().empty and not s.empty


def test_a_random_direction_is_drawn_after_the_time_and_keeps_earlier_draws(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("seed: 4\npush: [{impulse: 15, direction: random}, {impulse: 5, time: 1.0, direction: 30}]\n")
    s = load_scenario(path)
    assert s.pushes[0].direction is None and s.pushes[1].direction == 30.0
    with pytest.raises(ValueError, match="random"):
        _ = s.pushes[0].force
    r = s.resolved(0.0, 10.0)
    assert 0.0 <= r.pushes[0].direction < 360.0 and r.pushes[1].direction == 30.0 and r == s.resolved(0.0, 10.0)
    a = np.radians(r.pushes[0].direction)  # the force points where the drawn angle says, horizontally
    np.testing.assert_allclose(r.pushes[0].force, 150.0 * np.array([np.cos(a), np.sin(a), 0.0]), atol=1e-12)
    fixed = Scenario(seed=4, pushes=(replace(s.pushes[0], direction=0.0),)).resolved(0.0, 10.0)
    assert fixed.pushes[0].time == r.pushes[0].time  # the time is drawn first: as with a fixed direction
    directions = [Scenario(seed=k, pushes=s.pushes[:1]).resolved(0.0, 10.0).pushes[0].direction for k in range(200)]
    assert np.histogram(directions, bins=4, range=(0, 360))[0].min() > 30  # uniform: 50 a quadrant expected


BAD = [
    ("pushy: 1", "pushy: unknown key"),
    ("push: {time: 1}", "push.impulse: missing"),
    ("push: {time: -1, impulse: 5}", "push.time: -1 must be >= 0"),
    ("push: [{impulse: 5}, {impulse: x}]", "push[1].impulse: expected a finite number"),
    ("push: {impulse: 5, duration: 0}", "push.duration: 0 must be > 0"),
    ("push: {impulse: 5, body: 3}", "push.body: expected a body name"),
    ("push: {impulse: 5, force: 3}", "push.force: unknown key"),
    ("push: {impulse: 5, direction: left}", "push.direction: expected a finite number"),
    ("model_error: {mass_scale: 0}", "model_error.mass_scale: 0 must be > 0"),
    ("model_error: {com_offset: [0, 1]}", "model_error.com_offset: expected 3 numbers"),
    ("model_error: {links: {x: {mass: 2}}}", "model_error.links.x.mass: unknown key"),
    ("noise: {joint_angle: -0.1}", "noise.joint_angle: -0.1 must be >= 0"),
    ("noise: {seed: 1.5}", "noise.seed: expected a non-negative integer"),
    ("latency: {extra_ms: .nan}", "latency.extra_ms: expected a finite number"),
    ("latency: 10", "latency: expected a mapping"),
    ("friction: 0", "friction: 0 must be > 0"),
    ("torque_scale: true", "torque_scale: expected a finite number"),
    ("faults: {wb_fail_fraction: 1.5}", "faults.wb_fail_fraction: 1.5 must be <= 1"),
    ("faults: {cd_fail_at: -2}", "faults.cd_fail_at: -2 must be >= 0"),
    ("seed: -1", "seed: expected a non-negative integer"),
    ("[1, 2]", "expected a mapping"),
]


@pytest.mark.parametrize("text, message", BAD)
def test_a_bad_scenario_names_the_file_and_the_key(tmp_path, text, message):
    path = tmp_path / "bad.yaml"
    path.write_text(text + "\n")
    with pytest.raises(InputError) as err:
        load_scenario(path)
    assert str(err.value).startswith(f"{path}: ") and message in str(err.value)
    assert "\n" not in str(err.value)


def test_push_option_and_its_errors():
    assert parse_push_option("3:15:90") == Push(3.0, 15.0, 90.0)
    assert parse_push_option("random:5:0").time is None
    assert parse_push_option("2:5:random") == Push(2.0, 5.0, None)
    for text, message in (("3:15", "expected TIME:IMPULSE:DIRECTION"), ("3:-1:0", "impulse: -1 must be >= 0"),
                          ("a:1:0", "time: 'a' is not a number")):
        with pytest.raises(InputError, match=message) as err:
            parse_push_option(text)
        assert str(err.value).startswith("--push: ")


def test_cli_rejects_a_bad_scenario_with_exit_2(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("latency: {extra_ms: -5}\n")
    assert_bad_input(hmpc("dance", "--scenario", path, "--out", tmp_path / "run"), str(path), "latency.extra_ms")
    assert_bad_input(hmpc("dance", "--mass-scale", "-1", "--out", tmp_path / "run"), "--mass-scale",
                     "model_error.mass_scale")


def _floating(robot, **kw) -> Simulation:
    """The robot without gravity, 3 m above the floor, at rest in its nominal posture."""
    sim = Simulation(robot, SimConfig(gravity=0.0), **kw)
    s = robot.nominal_state()
    sim.reset(RobotState(s.pos + [0.0, 0.0, 3.0], s.quat, s.theta))
    return sim


def _momentum(sim: Simulation) -> np.ndarray:
    """The whole robot's linear momentum [N s], from MuJoCo's subtree velocities (independent of the push code)."""
    mujoco.mj_subtreeVel(sim.model, sim.data)
    root = sim.model.body_rootid[sim.base_body]
    return sim.model.body_subtreemass[root] * sim.data.subtree_linvel[root]


def test_a_push_delivers_its_impulse_to_a_free_floating_robot(robot):
    # 12 N s at 30 deg over 50 ms on the base link, from t = 10.3 ms: not on a control-cycle boundary
    push = Push(0.0103, 12.0, 30.0, duration=0.05)
    sim = _floating(robot, pushes=(push,))
    applied, p0 = [], _momentum(sim)
    for _ in range(100):
        sim.step(np.zeros(robot.n_dof))
        applied.append(sim.push_force * sim.config.control_period)
    want = 12.0 * np.array([np.cos(np.pi / 6), np.sin(np.pi / 6), 0.0])
    step_impulse = np.linalg.norm(push.force) * sim.config.timestep  # one physics step of the push
    # the recorded force integrates to the impulse (within one physics step) ...
    assert np.linalg.norm(np.sum(applied, 0) - want) <= step_impulse + 1e-9
    # ... and the robot's momentum (MuJoCo's subtree velocity) jumped by it: dv = J / m
    dv = (_momentum(sim) - p0) / robot.mass
    np.testing.assert_allclose(dv, want / robot.mass, atol=step_impulse / robot.mass + 1e-9)
    assert np.abs(sim.data.xfrc_applied).max() == 0.0  # nothing left on after the push


def test_model_error_scales_the_simulated_mass_and_moves_the_com(robot):
    sim = _floating(robot, model_error=ModelError(1.2, (0.03, -0.01, 0.02)))
    plain = _floating(robot)
    # the MPCs' model (pinocchio, robot.mass) against MuJoCo's simulated total mass
    assert sim.model.body_subtreemass[0] == pytest.approx(1.2 * robot.mass, rel=1e-12)
    root = sim.model.body_rootid[sim.base_body]
    np.testing.assert_allclose(sim.data.subtree_com[root] - plain.data.subtree_com[root], [0.03, -0.01, 0.02],
                               atol=1e-9)  # at the nominal posture, world axes
    link = robot.meta.base_link
    one = _floating(robot, model_error=ModelError(links={link: SimpleNamespace(mass_scale=2.0,
                                                                               com_offset=(0.0, 0.0, 0.0))}))
    b = one.base_body
    assert one.model.body_mass[b] == pytest.approx(2.0 * plain.model.body_mass[b])
    assert one.model.body_subtreemass[0] == pytest.approx(robot.mass + plain.model.body_mass[b])


def test_torque_scale_and_friction_reach_the_simulation(robot):
    sim = Simulation(robot, SimConfig(friction=0.6), torque_scale=0.8)
    np.testing.assert_allclose(sim.torque_limit, 0.8 * robot.torque_limit)
    assert sim.model.geom_friction[sim.floor][0] == 0.6
    # the ground's parameters are the contacts' (MuJoCo would take the soles' larger friction of 1.0 and mix the
    # stiffnesses without the floor's priority)
    sim.reset(robot.nominal_state())
    for _ in range(40):
        sim.step(np.zeros(robot.n_dof))
    contacts = [sim.data.contact[i] for i in range(sim.data.ncon)]
    assert contacts and all(c.friction[0] == 0.6 and c.solref[0] == SimConfig().contact_timeconst for c in contacts)


def test_noise_has_the_stated_levels_and_leaves_the_true_state(robot):
    noise = Noise(joint_angle=0.05, joint_rate=0.5, base_orientation=0.03, base_angular_velocity=0.1)
    measure = Measurement(Scenario(noise=noise))
    true = robot.nominal_state()
    theta0 = true.theta.copy()
    draws = [measure(true) for _ in range(4000)]
    assert np.array_equal(true.theta, theta0)  # the simulation keeps the true state
    conj = true.quat * [1.0, -1.0, -1.0, -1.0]
    errors = {"joint_angle": [d.theta - true.theta for d in draws], "joint_rate": [d.dtheta - true.dtheta
                                                                                 for d in draws],
              "base_orientation": [quat_log(quat_multiply(d.quat, conj)) for d in draws],
              "base_angular_velocity": [d.omega - true.omega for d in draws]}
    for name, err in errors.items():
        err = np.asarray(err)
        assert np.std(err) == pytest.approx(getattr(noise, name), rel=0.1), name
        assert abs(np.mean(err)) < 0.1 * getattr(noise, name), name
    assert Measurement(Scenario())(true) is true  # no noise: nothing drawn, the state itself


@dataclass
class _Solution:
    ok: bool = True
    solve_ms: float = 1.0
    iterations: int = 3
    violation: float = 0.0


class _Clock:
    n_keyframes = 4

    def switch_time(self, plan, k: int) -> float:
        return (0.0, 0.5, 0.9, 1.5)[k]


def _run_schedule(faults) -> HybridSchedule:
    """Two seconds of a 5-thread schedule with fake solves that always succeed."""
    s = HybridSchedule(_Clock(), 5, 0.004, 0.02, faults=faults)
    for i in range(2000):
        s.advance(0.001 * i,
                  lambda k: SimpleNamespace(solve_ms=1.0, iterations=2, converged=True, violation=0.0, k=k),
                  lambda job: _Solution())
    return s


def test_the_stated_fraction_of_wb_solves_fail_or_arrive_late():
    faults = SolveFaults(Scenario(seed=5, faults=Faults(wb_fail_fraction=0.1, wb_late_fraction=0.05,
                                                        cd_fail_at=0.6)))
    s = _run_schedule(faults)
    wb = [r for r in s.records if r.kind == "wb"][1:]  # the start-up solve is never failed
    n, failed = len(wb), sum(not r.ok for r in wb)
    sigma = np.sqrt(n * 0.1 * 0.9)
    assert n == 499 and abs(failed - 0.1 * n) < 3 * sigma and s.failures == failed
    assert abs(s.deadline_misses - 0.05 * n) < 3 * np.sqrt(n * 0.05 * 0.95)  # the late ones
    cd = [r for r in s.records if r.kind == "cd"]
    assert [r.ok for r in cd] == [True, True, False] and s.plan.k == 1  # the failed plan (k = 2) discarded
    clean = _run_schedule(None)
    assert all(r.ok for r in clean.records) and clean.deadline_misses == 0


def test_extra_latency_delays_every_release():
    lat = SolveFaults(Scenario(latency=Latency(extra_ms=10.0, jitter_ms=4.0)))
    delays = np.array([lat.extra_delay() for _ in range(2000)])
    assert delays.min() >= 0.010 and delays.max() <= 0.014 and np.mean(delays) == pytest.approx(0.012, abs=2e-4)


def test_robustness_figures_of_a_synthetic_log():
    from run_logs import synthetic_log

    log = synthetic_log(n=400)
    log["com"] = log["cd_com"].copy()
    log["com"][100:150, 0] += 0.05  # off the plan by 5 cm from row 100 to 149
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    assert log_schema.signed_distance(np.array([0.2, 0.5]), square) == pytest.approx(0.2)
    assert log_schema.signed_distance(np.array([1.3, 1.4]), square) == pytest.approx(-0.5)
    soles = {"left": (-0.1, 0.15, -0.05, 0.05), "right": (-0.1, 0.15, -0.05, 0.05)}
    r = robustness(log, soles, (Push(0.08, 10.0), Push(0.3, 10.0)))
    assert r["com_peak_dev"] == pytest.approx(0.05, rel=1e-6)
    assert r["recovery_s"][0] == pytest.approx(0.150 - 0.08) and r["recovery_s"][1] == 0.0
    margins = log_schema.zmp_margins(log, soles)
    assert r["zmp_margin_min"] == pytest.approx(np.nanmin(margins))


def test_recovery_is_the_cog_back_on_the_plan_for_a_second_not_to_the_end():
    """A push puts the CoM 5 cm off the plan for 0.1 s; a moment off it 2 s later (the dance's own, 20 ms) does not
    count against that push's recovery, which needs `RECOVERY_HOLD` (1 s) back within the threshold; a push whose
    deviation is never back for that long before the run ends has none."""
    from run_logs import synthetic_log

    from hmpc.loop.perturb import RECOVERY_HOLD

    log = synthetic_log(n=3000)  # 3 s at 1 kHz
    log["com"] = log["cd_com"].copy()
    log["com"][600:700, 1] += 0.05  # the push's effect, 0.6 to 0.7 s
    log["com"][2500:2520, 1] += 0.04  # a moment off the plan later
    soles = {"left": (-0.1, 0.15, -0.05, 0.05), "right": (-0.1, 0.15, -0.05, 0.05)}
    t = log["t"]
    r = robustness(log, soles, (Push(float(t[500]), 10.0),))
    assert RECOVERY_HOLD == 1.0 and r["recovery_hold_s"] == 1.0
    assert r["recovery_s"][0] == pytest.approx(t[700] - t[500])  # not t[2520] - t[500]
    log["com"][1000:2800:300, 1] += 0.05  # off the plan again every 0.3 s, then from 2.8 s to the end: not back
    log["com"][2800:, 1] += 0.05
    assert robustness(log, soles, (Push(float(t[500]), 10.0),))["recovery_s"] == [None]


@pytest.mark.slow
def test_a_perturbed_dance_is_seeded_and_records_its_pushes(robot):
    from hmpc import choreography
    from hmpc.loop.dance import dance

    choreo = choreography.load(None, robot)
    scenario = Scenario(seed=1, pushes=(Push(choreo.times[0] + 0.3, 5.0, 90.0), Push(None, 3.0, 180.0)),
                        noise=Noise(joint_angle=0.002, joint_rate=0.02), latency=Latency(2.0, 2.0),
                        faults=Faults(wb_fail_fraction=0.1))
    runs = [dance(robot, choreo, duration=0.8, progress=False, scenario=s)
            for s in (scenario, scenario, Scenario(**{**scenario.__dict__, "seed": 2}))]
    a, b, c = (r.log for r in runs)
    same = [k for k in a if k != "solve_ms" and np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind == "f")]
    assert set(same) == set(a) - {"solve_ms"}  # bit for bit, the wall-clock solve times aside
    assert not np.array_equal(a["theta"], c["theta"])
    applied = runs[0].summary["perturbations"]
    assert applied["seed"] == 1 and [p["body"] for p in applied["push"]] == [robot.meta.base_link] * 2
    for p in applied["push"]:  # the log's force over each push window integrates to its impulse
        window = (a["t"] >= p["time"] - 0.001) & (a["t"] < p["time"] + p["duration"])
        j = 0.001 * a["push_force"][window].sum(0)
        np.testing.assert_allclose(j, p["impulse"] * np.array([np.cos(np.radians(p["direction"])),
                                                                np.sin(np.radians(p["direction"])), 0.0]),
                                   atol=p["impulse"] / p["duration"] * 0.00025 + 1e-9)
    assert log_schema.push_windows(a) == applied["push"]
    wb_ok = a["solve_ok"][a["solve_kind"] == "wb"][1:]
    assert 0 < np.sum(~wb_ok) and runs[0].summary["solve_failures"] == np.sum(~wb_ok)
    r = runs[0].summary["robustness"]
    assert r["com_peak_dev"] > 0 and len(r["recovery_s"]) == 2 and runs[0].summary["fall_time"] is None
