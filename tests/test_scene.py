"""Scene props: the chair and the stairs in the model, what the sensors read of them, and
the sit-and-rise scenario."""

import json

import numpy as np
import pytest

import mjx_compose  # noqa: F401  (JAX set-up before jax is used)
from controllers import poses
from controllers.stand_to_sit import chair_scene, seated_state
from mjx_compose import sensors as sensing
from mjx_compose.errors import UserError
from mjx_compose.model import load_model, with_scene
from mjx_compose.scene import Scene, chair, stairs
from test_cli import mjx_compose as cli


def _data(model, qpos):
    import mujoco

    data = mujoco.MjData(model.mj_model)
    data.qpos[:] = qpos
    mujoco.mj_forward(model.mj_model, data)
    return data


def _read(model, qpos):
    return sensing.read(model, _data(model, qpos))


def test_props_add_boxes_and_pairs_and_keep_the_figures_indices():
    base, scene = load_model("planar"), with_scene("planar", chair_scene())
    assert scene.mj_model.ngeom == base.mj_model.ngeom + 2
    assert scene.mj_model.npair == base.mj_model.npair * 3  # floor, seat, back
    assert scene.mj_model.nsensordata == base.mj_model.nsensordata
    assert scene.actuator_names == base.actuator_names and scene.mj_model.nq == base.mj_model.nq
    assert with_scene("planar", chair_scene()) is scene  # built once per scene
    assert with_scene("planar", Scene()) is base


def test_standing_in_front_of_a_chair_reads_as_standing_on_the_floor():
    base, scene = load_model("planar"), with_scene("planar", chair_scene())
    qpos, _ = poses.standing_state(base)
    flat, near = _read(base, qpos), _read(scene, qpos)
    for field in ("com_pos", "pelvis_pos", "com_margin", "support_valid"):
        np.testing.assert_allclose(np.asarray(getattr(flat, field), np.float32),
                                   np.asarray(getattr(near, field), np.float32), atol=1e-6)
    assert not np.any(np.asarray(flat.ground_profile))
    profile, offsets = np.asarray(near.ground_profile), sensing.PROFILE_OFFSETS
    seat = (offsets >= -0.5) & (offsets <= -0.3)  # the COM is 6.5 cm ahead of the ankles
    np.testing.assert_allclose(profile[seat], 0.42, atol=1e-6)
    assert np.all(profile[offsets >= -0.1] == 0.0)  # the floor under and ahead of the feet


def test_seated_the_thighs_touch_the_seat_and_heights_are_above_it():
    scene = with_scene("planar", chair_scene())
    seated = _read(scene, seated_state(scene)[0])
    assert bool(seated.contacts.thigh_l) and bool(seated.contacts.thigh_r)
    assert bool(seated.contacts.foot_l) and bool(seated.contacts.foot_r)
    assert float(seated.pelvis_pos[2]) < 0.3  # above the seat under the COM, not the floor


def test_on_a_landing_the_figure_stands_as_on_the_floor():
    base = load_model("planar")
    scene = with_scene("planar", Scene(stairs(top_edge=0.5, steps=3, rise=0.15)))
    qpos, _ = poses.standing_state(base)
    raised = qpos.copy()
    raised[1] += 0.45
    flat, up = _read(base, qpos), _read(scene, raised)
    np.testing.assert_allclose(np.asarray(up.pelvis_pos), np.asarray(flat.pelvis_pos), atol=1e-6)
    assert bool(up.contacts.foot_l) and bool(up.contacts.foot_r)
    beyond = sensing.PROFILE_OFFSETS > 0.51 - float(flat.com_pos[0])
    profile = np.asarray(up.ground_profile)
    assert beyond.sum() >= 3 and np.all(profile[beyond] < -0.1)  # the stairs go down ahead
    assert np.all(profile[~beyond] == 0.0)  # the landing it stands on


@pytest.mark.parametrize("pose", ["standing", "crouched"])
def test_on_a_landing_the_features_read_as_on_the_floor(pose):
    """A pre-condition learned on the floor judges a figure on a landing as on the floor:
    crouched as well as standing (the root sinks below the landing's top minus a margin)."""
    from mjx_compose.features import features

    base = load_model("planar")
    scene = with_scene("planar", Scene(stairs(top_edge=0.5, steps=4, rise=0.15)))
    qpos, _ = (poses.standing_state if pose == "standing" else poses.crouch_state)(base)
    raised = qpos.copy()
    raised[1] += 0.6
    flat, up = (np.asarray(features(m, _data(m, q), _read(m, q)))
                for m, q in ((base, qpos), (scene, raised)))
    np.testing.assert_allclose(up, flat, atol=1e-5)


@pytest.mark.parametrize("make, message", [
    (lambda: chair(0.0, seat_height=-0.4), "seat height must be 0.3-0.7 m"),
    (lambda: stairs(1.0, steps=3, rise=-0.1), "stair height must be"),
    (lambda: stairs(1.0, steps=0, rise=0.1), "1-12 steps"),
    (lambda: chair(float("nan")), "must be numbers"),
])
def test_bad_prop_parameters_are_refused(make, message):
    with pytest.raises(UserError, match=message):
        make()


def test_sit_and_rise_sits_rises_and_ends_balanced():
    out = cli("run", "--scenario", "sit-and-rise", "--json")
    assert out.returncode == 0, out.stderr[-2000:]
    result = json.loads(out.stdout)
    chain = [link["controller"] for link in result["chain"]]
    assert chain == ["balance", "stand-to-sit", "sit-to-crouch", "crouch-to-stand", "balance"]
    assert result["ended_balanced"]
    assert [b["name"] for b in result["scene"]] == ["chair_seat", "chair_back"]


@pytest.mark.parametrize("args, message", [
    (["--seat-height", "-1"], "seat height must be 0.3-0.7 m"),
    (["--chair-gap", "0.9"], "--chair-gap must be 0-0.5 m"),
    (["--chair-gap", "0.0"], "inside the figure's space"),
    (["--seat-height", "nan"], "--seat-height"),
])
def test_bad_chair_input_exits_2_with_one_line(args, message):
    out = cli("run", "--scenario", "sit-and-rise", *args)
    assert out.returncode == 2, out.stderr
    assert message in out.stderr and len(out.stderr.strip().splitlines()) == 1


def test_the_chair_scenario_draws_its_chair_from_the_seed_within_the_sampled_ranges():
    from mjx_compose.app.scenarios import STUNT_RANGES, scenario_layout

    chairs = {scenario_layout("chair", seed)[:2] for seed in range(20)}
    assert len(chairs) == 20
    for seat, gap in chairs:
        assert STUNT_RANGES["seat_height"][0] <= seat <= STUNT_RANGES["seat_height"][1]
        assert STUNT_RANGES["chair_gap"][0] <= gap <= STUNT_RANGES["chair_gap"][1]
    assert scenario_layout("chair", 3) == scenario_layout("chair", 3)
    assert scenario_layout("chair", 3, seat_height=0.5).seat_height == 0.5


def test_stand_to_sit_is_refused_without_a_chair():
    out = cli("run", "--scenario", "push-recovery", "--push-force", "0", "--seconds", "4",
              "--command", "0.5:stand-to-sit", "--json")
    assert out.returncode == 0, out.stderr[-2000:]
    result = json.loads(out.stdout)
    assert [e["kind"] for e in result["events"]].count("refused") == 1
    assert [link["controller"] for link in result["chain"]] == ["balance"]


def test_supervisors_in_different_scenes_share_compiled_ticks_and_see_their_own_props():
    """The props reach the tick as input: a second scene with as many boxes reuses the
    first one's compiled ticks, and runs exactly as a supervisor compiled for it alone."""
    from controllers import make_controller
    from controllers.registry import controller_names
    from mjx_compose.supervisor import Supervisor, UserCommand, host

    base = load_model("planar")
    controllers = [make_controller(base, n) for n in controller_names("planar")]
    low, high = (Scene(stairs(0.3, 4, rise)) for rise in (0.12, 0.18))

    def run(scene):
        supervisor = Supervisor(with_scene("planar", scene), controllers)
        qpos, qvel = poses.standing_state(base)
        qpos = qpos.copy()
        qpos[1] += scene.boxes[0].z1  # on the landing
        supervisor.reset(qpos, qvel, [UserCommand(0.2, "plunge-and-roll")])
        return supervisor, supervisor.run(1.5).arrays()

    first, _ = run(low)
    shared, arrays = run(high)
    assert shared._ticks is first._ticks
    host._SHARED.clear()
    alone, alone_arrays = run(high)
    assert alone._ticks is not first._ticks
    for key in ("active", "manual_margin", "com_pos", "contacts"):
        np.testing.assert_array_equal(arrays[key], alone_arrays[key])
    # the figure fell farther down the higher stairs: the props were not the first scene's
    _, low_arrays = run(low)
    assert not np.array_equal(low_arrays["com_pos"], arrays["com_pos"])
