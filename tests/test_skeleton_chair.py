"""The skeleton sits on a chair and rises from it with the planar robot's chair controllers,
read in its heading frame."""

import mujoco
import numpy as np
import pytest

from controllers import make_controller, poses
from controllers.registry import REGISTRY, controller_names
from controllers.stand_to_sit import chair_scene, seated_state
from mjx_compose import sensors as sensing
from mjx_compose.model import with_scene
from mjx_compose.physics import turned
from mjx_compose.supervisor import Supervisor
from mjx_compose.supervisor.commands import UserCommand
from mjx_compose.app.scenarios import ended_balanced


def _at(model, qpos, qvel=None):
    data = mujoco.MjData(model.mj_model)
    data.qpos[:] = qpos
    if qvel is not None:
        data.qvel[:] = qvel
    mujoco.mj_forward(model.mj_model, data)
    return sensing.read(model, data), data


@pytest.fixture(scope="module")
def scene():
    return with_scene("skeleton", chair_scene())


def test_the_skeletons_chair_controllers_act_only_on_command():
    for name in ("stand-to-sit", "sit-to-crouch"):
        assert name in controller_names("skeleton")
        assert REGISTRY["skeleton"][name].voluntary


def test_it_sits_only_with_its_back_to_the_chair(scene):
    """The props lie along x (the ground profile too): turned a quarter, the seat is not
    behind it."""
    sit = make_controller("skeleton", "stand-to-sit")
    qpos, qvel = poses.standing_state(scene)
    assert float(sit.pre(*_at(scene, qpos, qvel))) > 0
    for yaw in (np.pi / 2, -np.pi / 2, np.pi):
        assert float(sit.pre(*_at(scene, turned(scene, qpos, yaw), qvel))) < 0


def test_seated_it_may_rise_but_not_while_its_pelvis_still_pitches(scene):
    """The settled check reads the skeleton's pitch rate about the pelvis's lateral axis."""
    rise = make_controller("skeleton", "sit-to-crouch")
    sit = make_controller("skeleton", "stand-to-sit")
    qpos, qvel = seated_state(scene)
    sensors, data = _at(scene, qpos, qvel)
    assert bool(sit.post(sensors, data)) and float(rise.pre(sensors, data)) > 0
    pitching = qvel.copy()
    pitching[4] = 0.2  # rad/s about the pelvis's y axis
    assert float(rise.pre(*_at(scene, qpos, pitching))) < 0


@pytest.mark.slow
def test_it_sits_on_command_rises_on_command_and_ends_balanced(scene):
    names = controller_names("skeleton")
    supervisor = Supervisor(scene, [make_controller("skeleton", n) for n in names])
    supervisor.reset(*poses.standing_state(scene), [UserCommand(0.5, "stand-to-sit"),
                                                    UserCommand(4.5, "sit-to-crouch")])
    while supervisor.data.time < 4.45:
        supervisor.step()
    assert names[supervisor.active] == "stand-to-sit" and supervisor.post_holds  # seated
    record = supervisor.run(10.0 - supervisor.data.time)
    chain = [link["controller"] for link in supervisor.record.chain()]
    assert chain == ["balance", "stand-to-sit", "sit-to-crouch", "crouch-to-stand", "balance"]
    assert ended_balanced(record)
