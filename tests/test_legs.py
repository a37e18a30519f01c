"""The planar leg kinematics the stepping controllers place feet with, against MuJoCo's."""

import mujoco
import numpy as np
import pytest

import mjx_compose  # noqa: F401  (JAX set-up before jax is used)
from controllers.legs import PlanarLegs
from mjx_compose.model import load_model


@pytest.fixture(scope="module")
def planar():
    return load_model("planar")


def _posed(model, root, angles):
    data = mujoco.MjData(model.mj_model)
    data.qpos[:3] = root
    data.qpos[model.actuated_qpos] = angles
    mujoco.mj_kinematics(model.mj_model, data)
    return data


def _body_xz(model, data, name):
    return data.xpos[mujoco.mj_name2id(model.mj_model, mujoco.mjtObj.mjOBJ_BODY, name)][[0, 2]]


def test_hip_and_ankle_positions_match_mujoco(planar):
    legs = PlanarLegs(planar)
    rng = np.random.default_rng(0)
    for _ in range(5):
        root = rng.uniform([-1, -0.3, -0.6], [1, 0.1, 0.6])
        angles = rng.uniform(-0.8, 0.8, planar.nu)
        data = _posed(planar, root, angles)
        np.testing.assert_allclose(legs.hip_position(data.qpos), _body_xz(planar, data, "thigh_l"),
                                   atol=1e-5)
        for side in "lr":
            np.testing.assert_allclose(legs.ankle_position(data.qpos, angles, side),
                                       _body_xz(planar, data, f"foot_{side}"), atol=1e-5)


@pytest.mark.parametrize("dx, dz, pitch", [(0.3, -0.75, 0.2), (-0.35, -0.7, -0.1),
                                           (0.0, -0.6, 0.0)])
def test_reach_puts_the_ankle_there_with_the_sole_level(planar, dx, dz, pitch):
    legs = PlanarLegs(planar)
    angles = np.zeros(planar.nu)
    hip, knee, ankle = (float(v) for v in legs.reach(pitch, dx, dz))
    angles[[legs.hip["r"], legs.knee["r"], legs.ankle["r"]]] = hip, knee, ankle
    data = _posed(planar, [0.0, 0.0, pitch], angles)
    reached = _body_xz(planar, data, "foot_r") - _body_xz(planar, data, "thigh_r")
    np.testing.assert_allclose(reached, [dx, dz], atol=1e-4)
    assert knee > 0  # the knee bends forward, as a knee does
    foot = data.xmat[mujoco.mj_name2id(planar.mj_model, mujoco.mjtObj.mjOBJ_BODY, "foot_r")]
    assert abs(foot.reshape(3, 3)[2, 0]) < 1e-4  # the sole is level


def test_out_of_reach_the_leg_straightens_toward_the_point(planar):
    legs = PlanarLegs(planar)
    hip, knee, _ = (float(v) for v in legs.reach(0.0, 0.5, -1.5))
    assert knee < 0.1
    assert np.isclose(hip, np.arctan2(-0.5, 1.5), atol=0.05)  # thigh along the line
