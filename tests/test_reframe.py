"""Moving hand-over states captured among one layout's props into a controller's own
scene (`mjx_compose.reframe`), as `learn` does with the stunt's states."""

import numpy as np

from controllers.plunge_and_roll import standing_on, stairs_scene
from controllers.stand_to_sit import chair_scene, seated_state
from mjx_compose.model import load_model, with_scene
from mjx_compose.reframe import reframe
from mjx_compose.scene import Scene, stairs


def test_a_figure_on_a_landing_keeps_its_place_before_the_edge_and_its_height_on_it():
    planar = load_model("planar")
    layout = Scene(stairs(0.4, 5, 0.13))  # five 0.13 m steps, the top edge 0.4 m ahead
    source = with_scene("planar", layout)
    target = with_scene("planar", stairs_scene())
    qpos, qvel = standing_on(planar, layout)
    qvel = np.asarray(qvel) + 0.1
    moved_qpos, moved_qvel = reframe(source, target, qpos, qvel)
    edge = {s: m.scene.boxes[0].x1 for s, m in (("source", source), ("target", target))}
    height = {s: m.scene.boxes[0].z1 for s, m in (("source", source), ("target", target))}
    assert np.isclose(moved_qpos[0] - edge["target"], qpos[0] - edge["source"], atol=1e-6)
    assert np.isclose(moved_qpos[1] - height["target"], qpos[1] - height["source"], atol=1e-6)
    np.testing.assert_array_equal(moved_qpos[2:], qpos[2:])
    np.testing.assert_array_equal(moved_qvel, qvel)  # velocities travel unchanged


def test_a_seated_figure_has_no_place_on_the_flat_floor_but_moves_to_another_chair():
    planar = load_model("planar")
    qpos, qvel = seated_state(planar)
    source = with_scene("planar", chair_scene())
    assert reframe(source, planar, qpos, qvel) is None  # it would sink to the floor
    higher = with_scene("planar", chair_scene(ankle_x=0.3, seat_height=0.44))
    moved, _ = reframe(source, higher, qpos, qvel)
    assert np.isclose(moved[0], qpos[0] + 0.3)
    assert 0.0 <= moved[1] - qpos[1] <= 0.02 + 1e-6  # lifted onto the higher seat


def test_a_standing_figure_in_front_of_a_chair_moves_to_the_floor_unchanged():
    from controllers import poses

    planar = load_model("planar")
    qpos, qvel = poses.standing_state(planar)
    moved, _ = reframe(with_scene("planar", chair_scene()), planar, qpos, qvel)
    np.testing.assert_array_equal(moved, qpos)


def test_a_state_captured_on_a_stunt_chair_goes_to_the_sampled_chair_of_nearest_height():
    from controllers.stand_to_sit import SAMPLED_SEATS, chair_scenes
    from mjx_compose.app.scenarios import scenario_layout, scenario_scene
    from mjx_compose.reframe import nearest_scene

    targets = [with_scene("planar", scene) for scene in chair_scenes()]
    for seat, nearest in ((0.403, 0.40), (0.4293, 0.43), (0.418, 0.42), (0.412, 0.41)):
        # The stunt's chair stands on the stairs' landing, its seat `seat` m above it.
        layout = scenario_scene(scenario_layout("stunt", 0, seat_height=seat))
        k = nearest_scene(with_scene("planar", layout), targets)
        assert SAMPLED_SEATS[k] == nearest, seat
    assert nearest_scene(load_model("planar"), targets) == 0  # no chair: the nominal one
