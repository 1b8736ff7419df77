"""MuJoCo's contacts as the controller assumes them: a sole on its toe edge, and the feet's wrenches."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from hmpc.loop.sim import SimConfig, Simulation, add_floor
from hmpc.robot.meta import SIDES


def _toe_scene(robot, pitch: float, y_load: float, mass: float, push: np.ndarray, seconds: float = 1.0):
    """A free body carrying the left foot's geoms (robots/humanoid32.xml: the sole box), its sole frame pitched
    toe down by `pitch` [rad] with the toe edge on the floor (the simulation's floor and contact settings), and
    its load: `mass` [kg] at the point (x_max, `y_load`, 0) of the toe line (sole frame), plus the force `push`
    [N, world] there. The load acts on the edge line, so the body is in equilibrium on the edge (neutral in
    pitch). Stepped `seconds`; (model, data)."""
    config, foot = SimConfig(), robot.meta.feet["left"]
    source = mujoco.MjSpec.from_file(str(robot.mjcf_path))
    site = source.site(foot.frame)
    spec = mujoco.MjSpec()
    spec.option.timestep, spec.option.integrator = config.timestep, mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.gravity = [0.0, 0.0, -config.gravity]
    add_floor(spec, config)
    body = spec.worldbody.add_body()
    x_max = foot.sole[1]
    c, s = np.cos(pitch), np.sin(pitch)
    body.pos = -np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]) @ [x_max, 0.0, 0.0]  # the toe line's centre at 0
    body.quat = [np.cos(pitch / 2), 0.0, np.sin(pitch / 2), 0.0]
    body.add_freejoint()
    body.explicitinertial, body.mass, body.ipos, body.inertia = True, mass, [x_max, y_load, 0.0], [0.02, 0.1, 0.1]
    geoms = [g for g in source.geoms if g.parent.name == foot.link]
    assert geoms and np.allclose(site.quat, [1, 0, 0, 0])  # the sole frame: the link's, moved to the site
    for g in geoms:
        copy = body.add_geom()
        copy.type, copy.size, copy.pos = g.type, g.size, np.asarray(g.pos) - site.pos
        copy.friction, copy.condim, copy.contype, copy.conaffinity = g.friction, g.condim, g.contype, g.conaffinity
    model = spec.compile()
    data = mujoco.MjData(model)
    data.xfrc_applied[1, :3] = push  # at the body's CoM: on the toe line
    mujoco.mj_step(model, data, nstep=int(round(seconds / config.timestep)))
    return model, data


@pytest.mark.parametrize("pitch, y_load, push", [(0.3, 0.0, (0.0, 0.0)), (0.3, 0.03, (0.0, 0.0)),
                                                 (0.05, -0.045, (0.0, 0.0)), (0.2, 0.02, (0.0, -0.3))])
def test_a_sole_on_its_toe_edge_gives_the_load_at_the_toe_line(robot, pitch, y_load, push):
    # half the robot's weight on the toe edge, at a lateral offset, and a lateral push (fractions of the weight,
    # within the sole's friction 1.0); not along the sole: the body is neutral in pitch on its edge, and a force
    # along the sole, half a penetration above the contact points, turns it slowly about the edge (a property
    # of this free body, which no ankle holds, not of the contact)
    mass = robot.mass / 2
    weight = mass * SimConfig().gravity
    load = np.array([push[0] * weight, push[1] * weight, -weight])
    model, data = _toe_scene(robot, pitch, y_load, mass, load - [0.0, 0.0, -weight])
    assert data.ncon == 2  # the toe edge's two corners, nothing else
    force, moment, fn, dist = np.zeros(3), np.zeros(3), 0.0, []
    f6 = np.zeros(6)
    for i in range(data.ncon):
        con = data.contact[i]
        mujoco.mj_contactForce(model, data, i, f6)
        f = con.frame.reshape(3, 3).T @ f6[:3]  # floor (geom1) on the sole (geom2), world
        force, moment, fn = force + f, moment + f6[0] * con.pos, fn + f6[0]
        dist.append(con.dist)
    # the contact carries the load (equilibrium; MuJoCo's solver tolerance 1e-8)
    assert force == pytest.approx(-load, abs=1e-6 * weight)
    rot, origin = data.xmat[1].reshape(3, 3), data.xpos[1]
    cop = rot.T @ (moment / fn - origin)  # in the sole frame
    # on the toe line: MuJoCo puts each contact point half the penetration (-dist / 2, about 0.1 mm at this load
    # with the floor's 4 ms time constant) below the corner along the normal, which moves the CoP by at most that
    # much in the sole frame; laterally the moment balance puts it under the load (solver tolerance), but for a
    # tangential load, which acts at the corner's height, half a penetration above the contact points
    penetration = -min(dist)
    assert 0.0 < penetration < 3e-4
    assert abs(cop[0] - robot.meta.feet["left"].sole[1]) <= penetration / 2 + 1e-9
    assert cop[1] == pytest.approx(y_load, abs=1e-6 + np.hypot(*push) * penetration / 2)
    assert abs(cop[2]) <= penetration / 2 + 1e-9
    # the sole stays on its edge: pitch unchanged, nothing moves but the creep of the soft friction
    assert np.arctan2(rot[0, 2], rot[0, 0]) == pytest.approx(pitch, abs=1e-4)
    assert np.abs(data.qvel[3:]).max() < 1e-4 and np.linalg.norm(data.qvel[:3]) < 2e-3


def _loop_wrenches(sim: Simulation) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The feet's floor wrenches as `Simulation.foot_wrenches` computed them before it was vectorized: contact by
    contact, mj_contactForce, the CoP weighted by the vertical force (the reference for the vectorized one)."""
    m, d = sim.model, sim.data
    totals = {side: [np.zeros(3), np.zeros(3), 0.0] for side in SIDES}
    force6 = np.zeros(6)
    for i in range(d.ncon):
        con = d.contact[i]
        if sim.floor not in (con.geom1, con.geom2):
            continue
        other = con.geom2 if con.geom1 == sim.floor else con.geom1
        for side, foot in sim.foot_bodies.items():
            if m.geom_bodyid[other] == foot:
                mujoco.mj_contactForce(m, d, i, force6)
                f = con.frame.reshape(3, 3).T @ force6[:3]
                f = f if con.geom2 == other else -f
                totals[side][0] += f
                totals[side][1] += f[2] * con.pos
                totals[side][2] += f[2]
    return {side: (force, moment / fz if fz > 1e-9 else np.full(3, np.nan))
            for side, (force, moment, fz) in totals.items()}


@pytest.mark.parametrize("cone", ["pyramidal", "elliptic"])
def test_the_vectorized_foot_wrenches_are_the_contact_by_contact_ones(robot, cone):
    # a limp robot landing and falling: double support, one foot, knees and hands on the floor (many contacts);
    # elliptic cones take mj_contactForce's own path
    sim = Simulation(robot)
    if cone == "elliptic":
        sim.model.opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    sim.reset(robot.nominal_state())
    seen, contacts = 0, set()
    for k in range(1500):
        sim.step(np.zeros(robot.n_dof))
        if k % 25:
            continue
        now, ref = sim.foot_wrenches(), _loop_wrenches(sim)
        forces, cops = sim.foot_wrench_arrays()  # the loop's record: the same values, as arrays
        contacts.add(sim.data.ncon)
        for j, side in enumerate(SIDES):
            force, cop = ref[side]
            assert np.array_equal(forces[j], now[side].force) and np.array_equal(cops[j], now[side].cop, equal_nan=True)
            scale = max(1.0, np.abs(force).max())
            assert np.abs(now[side].force - force).max() <= 1e-12 * scale
            assert np.array_equal(np.isnan(now[side].cop), np.isnan(cop))
            assert np.nan_to_num(np.abs(now[side].cop - cop)).max() <= 1e-12
            seen += bool(np.isfinite(cop).all())
    assert seen > 20 and max(contacts) >= 12 and 0 in contacts
