"""Terrain in the simulation: contact surfaces off the floor as static boxes, what rests on them, and falls."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import pytest

from hmpc.errors import InputError
from hmpc.loop import terrain
from hmpc.loop.sim import SimConfig, Simulation
from hmpc.rotations import quat_to_matrix


@dataclass(frozen=True)
class Surface:
    """A contact surface as the choreography gives it (`hmpc.loop.terrain.Surface`)."""

    point: np.ndarray
    normal: np.ndarray
    friction: float = 2.0


FLOOR = Surface(np.array([0.3, -0.1, 0.0]), np.array([0.0, 0.0, 1.0]))


def _incline(roll: float, pitch: float) -> np.ndarray:
    """The unit normal of a plane rolled about world x, then pitched about world y [rad]."""
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    pitched, rolled = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]]), np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return pitched @ rolled @ [0.0, 0.0, 1.0]


def _arrays(model: mujoco.MjModel) -> dict[str, np.ndarray]:
    """Every numeric array and size of a compiled model, by name."""
    out = {}
    for name in dir(model):
        if name.startswith("_"):
            continue
        value = getattr(model, name)
        if isinstance(value, (np.ndarray, int, float)):
            out[name] = np.asarray(value)
    return out


def test_without_terrain_the_scene_is_the_flat_ground_one(robot):
    # the flat-ground scene as hmpc.loop.sim builds it (an independent copy of those lines)
    config = SimConfig()
    spec = mujoco.MjSpec.from_file(str(robot.mjcf_path))
    floor = spec.worldbody.add_geom()
    floor.name, floor.type, floor.size = "floor", mujoco.mjtGeom.mjGEOM_PLANE, [0.0, 0.0, 0.05]
    floor.contype, floor.conaffinity, floor.priority = 1, 1, 1
    floor.friction = [config.friction, 0.005, 0.0001]
    floor.solref = [config.contact_timeconst, 1.0]
    spec.option.timestep = config.timestep
    spec.option.gravity = [0.0, 0.0, -config.gravity]
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    before = _arrays(spec.compile())
    assert len(before) > 100
    near_floor = Surface(np.array([1.0, 2.0, 5e-7]), np.array([0.0, 5e-7, 1.0]))  # within FLOOR_TOL
    for scene in (Simulation(robot), Simulation(robot, terrain=[FLOOR, near_floor])):
        now = _arrays(scene.model)
        assert now.keys() == before.keys() and not scene.terrain
        for name, value in before.items():
            assert np.array_equal(now[name], value, equal_nan=True), name


@pytest.mark.parametrize("roll, pitch, height", [(0.0, 0.0, 0.05), (0.25, 0.0, 0.04), (0.1, -0.2, 0.0),
                                                 (0.0, 0.5, 0.3)])
def test_a_box_has_the_surface_as_its_top_face_and_stands_in_the_floor(roll, pitch, height):
    normal = _incline(roll, pitch)
    surface = Surface(np.array([0.4, 0.08, height]), normal, friction=1.3)
    (box,) = terrain.terrain_boxes([FLOOR, surface], foot_extent=(0.15, 0.05))
    rot, half = box.rot, box.half_size
    assert np.allclose(rot.T @ rot, np.eye(3), atol=1e-14) and np.linalg.det(rot) == pytest.approx(1.0)
    assert np.allclose(rot[:, 2], normal, atol=1e-14)
    ahead = np.array([1.0, 0.0, 0.0]) - normal[0] * normal  # world x projected onto the face
    assert np.allclose(np.cross(rot[:, 0], ahead), 0.0, atol=1e-14) and rot[:, 0] @ ahead > 0
    assert np.allclose(box.pos + half[2] * rot[:, 2], surface.point, atol=1e-14)  # the top face's centre
    assert half[:2] == pytest.approx([0.15 + terrain.MARGIN, 0.05 + terrain.MARGIN])
    bottom = box.pos + (np.array([[sx, sy, -1] for sx in (-1, 1) for sy in (-1, 1)]) * half) @ rot.T
    assert bottom[:, 2].max() == pytest.approx(-terrain.DEPTH, abs=1e-12)  # all of the bottom face in the floor
    assert box.friction == 1.3
    # MuJoCo's orientation of the geom is the same rotation
    assert np.allclose(quat_to_matrix(box.quat()), rot, atol=1e-12)


def test_bad_surfaces_are_refused_with_the_reason():
    for normal, why in (([0.0, 0.0, 0.0], "not a direction"), ([1.0, 0.0, 0.1], "does not point up"),
                        ([np.nan, 0.0, 1.0], "not a direction")):
        with pytest.raises(InputError, match=why):
            terrain.terrain_boxes([Surface(np.array([0.0, 0.0, 0.1]), np.array(normal))])
    with pytest.raises(InputError, match="friction"):
        terrain.terrain_boxes([Surface(np.array([0.0, 0.0, 0.1]), np.array([0.0, 0.0, 1.0]), friction=0.0)])


def test_the_sole_extent_is_its_farthest_reach():
    assert terrain.sole_extent([(-0.1, 0.15, -0.05, 0.05), (-0.12, 0.1, -0.06, 0.04)]) == (0.15, 0.06)


def test_a_box_dropped_on_an_inclined_foothold_rests_on_its_face():
    # the robot's sole box (robots/humanoid32.xml: half sizes 0.125 x 0.05 x 0.015 m), 10 kg, dropped level from
    # 2 cm above a slope of about 15 deg (rolled and pitched), with the floor's contact settings; friction 2 holds it
    slope = np.radians(15.0)
    normal = _incline(slope * np.sin(0.6), slope * np.cos(0.6))
    surface = Surface(np.array([0.0, 0.0, 0.06]), normal, friction=2.0)
    config = SimConfig()
    spec = mujoco.MjSpec()
    spec.option.timestep, spec.option.integrator = config.timestep, mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    (box,) = terrain.terrain_boxes([surface])
    terrain.add_terrain(spec, [box], [config.contact_timeconst, 1.0])
    body = spec.worldbody.add_body()
    body.pos = surface.point + [0.0, 0.0, 0.015 + 0.02 + 0.13 * np.tan(slope)]
    body.add_freejoint()
    half = np.array([0.125, 0.05, 0.015])
    sole = body.add_geom()
    sole.type, sole.size, sole.mass, sole.friction = mujoco.mjtGeom.mjGEOM_BOX, half, 10.0, [1.0, 0.02, 0.001]
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_step(model, data, nstep=int(1.0 / config.timestep))
    v1 = data.qvel[:3].copy()
    mujoco.mj_step(model, data, nstep=int(0.5 / config.timestep))
    # at rest, but for the steady creep of MuJoCo's soft friction (0.67 mm/s at a time constant of 4 ms,
    # proportional to it: 2 mm/s at the ground's 12 ms), which does not accelerate; no rotation
    tau = config.contact_timeconst
    assert np.linalg.norm(data.qvel[:3]) < 0.25 * tau and np.abs(data.qvel[:3] - v1).max() < 1e-7
    assert np.abs(data.qvel[3:]).max() < 1e-6
    z = data.xmat[1].reshape(3, 3)[:, 2]
    assert np.degrees(np.arccos(min(1.0, z @ normal))) < 0.05  # flat on the face
    # its bottom face on the top face: the sole centre's height over the plane is its half thickness less the
    # contact's penetration, the static deflection of a soft contact of time constant tau: about g tau^2 (1.4 mm)
    gap = (data.xpos[1] - surface.point) @ normal - half[2]
    assert -2.0 * 9.81 * tau**2 < gap < 0.0
    # every contact is on the face with the face's normal (from the terrain box to the sole: geom1 -> geom2)
    terrain_geom = model.geom("terrain0").id
    assert data.ncon >= 3
    force = np.zeros(3)
    for i in range(data.ncon):
        con = data.contact[i]
        assert con.geom1 == terrain_geom and np.allclose(con.frame[:3], normal, atol=1e-12)
        assert con.friction[0] == 2.0  # the surface's (the box has priority over the sole's 1.0)
        f6 = np.zeros(6)
        mujoco.mj_contactForce(model, data, i, f6)
        force += con.frame.reshape(3, 3).T @ f6[:3]
    weight = 10.0 * np.linalg.norm(model.opt.gravity)
    # the contacts carry the weight: normal force m g cos(tilt), the rest friction up the slope
    assert force == pytest.approx([0.0, 0.0, weight], abs=1e-6 * weight)
    assert force @ normal == pytest.approx(weight * normal[2], rel=1e-9)


def _stand(sim: Simulation, seconds: float) -> None:
    """Hold the nominal posture with a joint PD servo (test scaffolding, not the controller)."""
    robot = sim.robot
    theta0 = robot.nominal_theta()
    kp, kd = np.full(robot.n_dof, 300.0), np.full(robot.n_dof, 10.0)
    legs = [robot.index[j] for side in ("left", "right") for j in robot.meta.legs[side]]
    kp[legs], kd[legs] = 3000.0, 60.0
    for _ in range(int(round(seconds / sim.config.control_period))):
        s = sim.state()
        sim.step(kp * (theta0 - s.theta) - kd * s.dtheta)
        assert sim.fall() is None


def test_feet_may_stand_on_terrain_and_a_knee_on_it_is_a_fall(robot):
    lift = 0.04  # m: both feet on a flat platform of their own, 4 cm high
    start = robot.nominal_state()
    sim = Simulation(robot)
    sim.reset(start)
    feet = {side: sim.data.xpos[b].copy() for side, b in sim.foot_bodies.items()}
    up = [Surface(feet[side] * [1, 1, 0] + [0, 0, lift], np.array([0.0, 0.0, 1.0])) for side in feet]
    sim = Simulation(robot, terrain=up)
    assert len(sim.terrain) == 2 and len(sim.terrain_geoms) == 2
    start.pos[2] += lift
    sim.reset(start)
    _stand(sim, 0.5)
    w = sim.foot_wrenches()
    total = w["left"].force + w["right"].force
    assert total[2] == pytest.approx(robot.mass * sim.config.gravity, rel=0.05)
    for side in w:  # the centre of pressure is on the platform, under the foot
        # on the platform, less the contact's static deflection (about g tau^2 = 1.4 mm, tau = 12 ms)
        assert w[side].cop[2] == pytest.approx(lift, abs=2.0 * 9.81 * sim.config.contact_timeconst**2)
        assert np.abs(w[side].cop[:2] - feet[side][:2]).max() < 0.1
    # a platform under the left knee: the shank (and the foot) inside it
    sim = Simulation(robot)
    sim.reset(robot.nominal_state())
    knee = sim.data.xpos[sim.model.body("l_knee_link").id].copy()
    sim = Simulation(robot, terrain=[Surface(knee, np.array([0.0, 0.0, 1.0]))])
    sim.reset(robot.nominal_state())
    why = sim.fall()
    assert why is not None and "touches the terrain (terrain0)" in why


def test_a_run_takes_its_terrain_from_the_choreography(robot):
    from pathlib import Path

    from hmpc.choreography import loading

    built_in = terrain.choreography_surfaces(loading.load(None, robot))
    assert len(built_in) == 1 and terrain.is_floor(built_in[0]) and not terrain.terrain_boxes(built_in)
    stone = loading.load(Path(__file__).parent / "data" / "choreo" / "inclined_step.yaml", robot)
    surfaces = terrain.choreography_surfaces(stone)
    boxes = terrain.terrain_boxes(surfaces)
    assert len(surfaces) == 2 and len(boxes) == 1
    np.testing.assert_allclose(boxes[0].normal, surfaces[1].normal, atol=1e-12)
    sim = Simulation(robot, terrain=surfaces)
    assert len(sim.terrain_geoms) == 1
