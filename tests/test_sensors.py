"""Sensors against MuJoCo C's own numbers on random states."""

import functools

import jax
import mujoco
import numpy as np
import pytest

import mjx_compose
from controllers import make_controller
from mjx_compose import physics, sensors
from mjx_compose.model import CONTACT_PARTS, PART_GEOMS

N_STATES = 24


def random_states(model, seed=0):
    """Near-standing states: random joint angles, tilts and heights, so contacts vary."""
    rng = np.random.default_rng(seed)
    base = make_controller(model.name, "balance").nominal_state(model)[0]
    qpos = np.repeat(base[None], N_STATES, 0)
    qpos[:, model.actuated_qpos] += rng.uniform(-0.4, 0.4, (N_STATES, model.nu))
    qvel = rng.normal(0.0, 0.5, (N_STATES, model.mj_model.nv))
    height = rng.uniform(-0.01, 0.04, N_STATES)
    if model.planar:
        qpos[:, 1] += height
        qpos[:, 2] += rng.uniform(-0.3, 0.3, N_STATES)
    else:
        qpos[:, 2] += height
        axis = rng.normal(size=(N_STATES, 3))
        angle = rng.uniform(0, 0.3, N_STATES)
        for i in range(N_STATES):
            quat = np.zeros(4)
            mujoco.mju_axisAngle2Quat(quat, axis[i] / np.linalg.norm(axis[i]), angle[i])
            qpos[i, 3:7] = quat
    return qpos.astype(np.float32), qvel.astype(np.float32)


@functools.cache
def jax_sensors(name):
    model = mjx_compose.load_model(name)
    qpos, qvel = random_states(model)

    def one(q, v):
        return sensors.read(model, physics.make_data(model, q, v))

    return qpos, qvel, jax.device_get(jax.jit(jax.vmap(one))(qpos, qvel))


def c_data(model, qpos, qvel, margin=0.0):
    mj = model.mj_model
    if margin:
        mj = mujoco.MjModel.from_xml_path(str(mjx_compose.model.model_path(model.name)))
        mj.pair_margin[:] = margin
        mj.pair_gap[:] = margin  # reported, but no force: same physics
    data = mujoco.MjData(mj)
    data.qpos[:], data.qvel[:] = qpos, qvel
    mujoco.mj_forward(mj, data)
    mujoco.mj_subtreeVel(mj, data)
    return mj, data


def within_margin(d):
    # MuJoCo's capsule-plane test also reports points a hair past the margin.
    return [c for c in d.contact[:d.ncon] if c.dist < sensors.CONTACT_DISTANCE]


@pytest.mark.parametrize("name", ["planar", pytest.param("skeleton", marks=pytest.mark.slow)])
def test_com_position_and_velocity_match_mujoco_c(name):
    model = mjx_compose.load_model(name)
    qpos, qvel, obs = jax_sensors(name)
    for i in range(N_STATES):
        _, d = c_data(model, qpos[i], qvel[i])
        np.testing.assert_allclose(obs.com_pos[i], d.subtree_com[model.pelvis_body], atol=1e-4)
        np.testing.assert_allclose(obs.com_vel[i], d.subtree_linvel[model.pelvis_body], atol=2e-3)
        np.testing.assert_allclose(obs.pelvis_pos[i], d.xipos[model.pelvis_body], atol=1e-4)


@pytest.mark.parametrize("name", ["planar", "skeleton"])
def test_up_and_facing_are_the_pelvis_frame_axes(name):
    model = mjx_compose.load_model(name)
    qpos, qvel, obs = jax_sensors(name)
    for i in range(N_STATES):
        _, d = c_data(model, qpos[i], qvel[i])
        frame = d.xmat[model.pelvis_body].reshape(3, 3)
        np.testing.assert_allclose(obs.facing[i], frame[:, 0], atol=1e-5)
        np.testing.assert_allclose(obs.up[i], frame[:, 2], atol=1e-5)


@pytest.mark.parametrize("name", ["planar", "skeleton"])
def test_contact_flags_match_mujoco_c_contacts(name):
    model = mjx_compose.load_model(name)
    qpos, qvel, obs = jax_sensors(name)
    seen = {part: set() for part in CONTACT_PARTS}
    for i in range(N_STATES):
        mj, d = c_data(model, qpos[i], qvel[i], margin=sensors.CONTACT_DISTANCE)
        touching = {mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_GEOM, c.geom2)
                    for c in within_margin(d)}
        for part in CONTACT_PARTS:
            expected = bool(touching & set(PART_GEOMS[part]))
            assert bool(getattr(obs.contacts, part)[i]) == expected, (i, part)
            seen[part].add(expected)
    assert seen["foot_l"] == {True, False}  # the random states exercised both cases


@pytest.mark.parametrize("name", ["planar", "skeleton"])
def test_support_polygon_vertices_are_the_touching_heel_and_toe_points(name):
    model = mjx_compose.load_model(name)
    qpos, qvel, obs = jax_sensors(name)
    support = {"heel_l_c", "toe_l_c", "heel_r_c", "toe_r_c"}
    for i in range(N_STATES):
        mj, d = c_data(model, qpos[i], qvel[i], margin=sensors.CONTACT_DISTANCE)
        points = [c.pos[:2] for c in within_margin(d)
                  if mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_GEOM, c.geom2) in support]
        vertices = obs.support_vertices[i][obs.support_valid[i]][:, :2]
        assert len(points) == len(vertices), i
        for p in points:
            assert np.min(np.linalg.norm(vertices - p, axis=1)) < 2e-3


def test_polygon_margin_is_signed_distance_to_the_convex_hull():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32)
    valid = np.ones(4, bool)
    margin = lambda p, v=valid: float(sensors.polygon_margin(np.float32(p), square, v))  # noqa: E731
    assert np.isclose(margin([0.5, 0.5]), 0.5)
    assert np.isclose(margin([0.9, 0.5]), 0.1)
    assert np.isclose(margin([2.0, 0.5]), -1.0)
    assert np.isclose(margin([2.0, 2.0]), -np.sqrt(2))
    triangle = np.array([True, True, True, False])
    assert np.isclose(margin([0.3, 0.8], triangle), -0.5 / np.sqrt(2))  # above the diagonal
    assert margin([0.9, 0.5], triangle) > 0
    assert np.isclose(margin([0.5, 0.5], np.zeros(4, bool)), sensors.NO_SUPPORT_MARGIN)


@pytest.mark.slow
def test_com_acceleration_is_zero_standing_and_gravity_in_free_fall(planar):
    ctrl = make_controller("planar", "balance")
    qpos, qvel = ctrl.nominal_state(planar)
    airborne = qpos.copy()
    airborne[1] += 1.0
    cmd = ctrl.act(sensors.read(planar, physics.make_data(planar, qpos, qvel)), None, None, 0.0)[0]

    @jax.jit
    def settle(q):
        data = physics.make_data(planar, q, qvel)
        data = jax.lax.fori_loop(0, 100, lambda _, d: physics.control_step(planar, d, cmd), data)
        return sensors.read(planar, data)

    standing, falling = settle(qpos), settle(airborne)
    assert np.linalg.norm(standing.com_acc) < 0.5
    np.testing.assert_allclose(falling.com_acc, [0.0, 0.0, -9.81], atol=1e-3)
    assert not bool(falling.contacts.foot_l)


@pytest.mark.parametrize("name", ["planar", pytest.param("skeleton", marks=pytest.mark.slow)])
def test_a_figure_that_turned_over_once_has_the_features_of_one_that_did_not(name):
    """The root's orientation in the features: one value per orientation (a planar pitch
    2 pi further, a quaternion of the other sign, is the same pose)."""
    from mjx_compose.features import features

    model = mjx_compose.load_model(name)
    qpos, qvel = random_states(model, seed=3)
    turned = qpos.copy()
    if model.planar:
        turned[:, 2] += 2 * np.pi * np.where(np.arange(N_STATES) % 2, 1, -1)
    else:
        turned[:, 3:7] *= -1

    def one(q, v):
        data = physics.make_data(model, q, v)
        return features(model, data, sensors.read(model, data))

    batch = jax.jit(jax.vmap(one))
    np.testing.assert_allclose(batch(turned, qvel), batch(qpos, qvel), atol=2e-5)
