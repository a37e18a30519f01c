"""The kip and its scenario: lying face up, on command the skeleton rolls back onto its
shoulders, kicks itself into the air and lands on its feet in the squat; crouch-to-stand
and balance take it from there."""

import mujoco
import numpy as np
import pytest

from controllers import make_controller, poses
from controllers.kip import FOLD, SQUAT, TUCK, KipMemory
from controllers.registry import automatic_names, controller_names, repertoire
from mjx_compose import sensors as sensing
from mjx_compose.app.scenarios import describe, run_scenario, scenario_repertoire
from mjx_compose.errors import UserError
from mjx_compose.physics import State, joint_angles


def _read(model, qpos, qvel):
    data = mujoco.MjData(model.mj_model)
    data.qpos[:], data.qvel[:] = qpos, qvel
    mujoco.mj_forward(model.mj_model, data)
    state = State(data.qpos.astype(np.float32), data.qvel.astype(np.float32), np.float32(0))
    return sensing.read(model, data), state


def _memory(kip, qpos, phase, flew):
    memory = kip.init_memory(joint_angles(kip.model, qpos))
    return KipMemory(memory.pose._replace(phase=np.int32(phase)), np.float32(0), np.bool_(flew))


def test_it_bids_lying_face_up_and_counts_the_squat_crouch_to_stand_starts_from(skeleton):
    kip = make_controller(skeleton, "kip")
    lying, lying_state = _read(skeleton, *poses.lying_state(skeleton, face_down=False))
    assert kip.pre(lying, lying_state) > 0 and not kip.post(lying, lying_state)
    face_down = _read(skeleton, *poses.lying_state(skeleton, face_down=True))
    assert kip.pre(*face_down) < 0
    standing = _read(skeleton, *poses.standing_state(skeleton))
    assert kip.pre(*standing) < 0 and not kip.post(*standing)
    assert kip.post(*_read(skeleton, *poses.held_squat_state(skeleton)))


def test_it_fails_where_it_lands_on_its_seat_or_never_leaves_the_ground(skeleton):
    kip = make_controller(skeleton, "kip")
    lying_q, lying_v = poses.lying_state(skeleton, face_down=False)
    squat_q, squat_v = poses.held_squat_state(skeleton)
    lying, squat = _read(skeleton, lying_q, lying_v), _read(skeleton, squat_q, squat_v)
    # Lying on the back: fine while it tucks, a failure once it has flown (it came down
    # on its seat and back) or reached the squat phase without a flight.
    assert kip.expected(*lying, _memory(kip, lying_q, TUCK, flew=False))
    assert not kip.expected(*lying, _memory(kip, lying_q, FOLD, flew=True))
    assert not kip.expected(*lying, _memory(kip, lying_q, SQUAT, flew=False))
    # Crouched on its feet after a flight: what it aims for.
    assert kip.expected(*squat, _memory(kip, squat_q, SQUAT, flew=True))


def test_it_joins_the_repertoire_only_where_the_kip_scenario_asks():
    assert "kip" not in controller_names("skeleton")
    equipped = repertoire("skeleton", ["kip"])
    assert set(equipped) == set(controller_names("skeleton")) | {"kip"}  # roll-over stays
    assert "kip" not in automatic_names("skeleton", ["kip"])  # it acts on command only
    assert scenario_repertoire("skeleton", "kip")[0] == equipped
    with pytest.raises(UserError, match="needs kip"):
        run_scenario("planar", "kip")


def _flew(model, qpos_steps) -> bool:
    """Whether any of these positions has no contact with the ground at all."""
    data = mujoco.MjData(model.mj_model)
    for qpos in qpos_steps:
        data.qpos[:] = qpos
        mujoco.mj_forward(model.mj_model, data)
        if data.ncon == 0:
            return True
    return False


@pytest.mark.slow
@pytest.mark.parametrize("seed", [9401, 9404])
def test_on_command_it_kips_onto_its_feet_and_ends_balanced(skeleton, seed):
    """Two lying starts no tuning used on which the kip lands (it does not always: of
    seeds 9400-9405, 9400, 9402 and 9405 it did not; benchmarks/kip.py has the rate)."""
    result, record = run_scenario("skeleton", "kip", seed, seconds=6.0, keep_record=True)
    chain = [link["controller"] for link in result["chain"]]
    assert chain[:3] == ["kip", "crouch-to-stand", "balance"]
    assert result["kip_landed"] and result["ended_balanced"]
    kip_end = int(round(result["chain"][0]["end"] / skeleton.dt))
    assert _flew(skeleton, record.arrays()["qpos"][:kip_end:5])
    assert "kip: landed on its feet" in describe(result)
