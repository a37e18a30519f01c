"""The dataset view: labelled starts and a learned margin over two features, read back."""

import numpy as np
import pytest
import rerun.chunk

from learning.kernels import KernelParams
from learning.precondition import LearnedPrecondition
from mjx_compose.errors import UserError
from viz.dataset_view import log_dataset, margin_slice

NAMES = ["com_offset_x", "com_vel_x", "up_z"]


def linear_precondition():
    """margin = -(com_offset_x) - 0.5 com_vel_x: success when the COM is behind and slow."""
    return LearnedPrecondition("planar", "sha", "balance", NAMES,
                               KernelParams("linear", 1.0, 3, 0.0),
                               np.array([[-1.0, -0.5, 0.0]], np.float32), np.ones(1, np.float32),
                               0.0, 0.0, np.zeros(3, np.float32), np.ones(3, np.float32), {})


def test_margin_slice_follows_the_learned_boundary():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(400, 3)).astype(np.float32)
    a, b, margin = margin_slice(linear_precondition(), x, [0, 1], resolution=20)
    np.testing.assert_allclose(margin, -a - 0.5 * b, atol=1e-5)


def test_dataset_view_reads_back_with_both_classes_and_the_margin(tmp_path):
    rng = np.random.default_rng(1)
    x = rng.normal(size=(300, 3)).astype(np.float32)
    y = np.where(x[:, 0] < 0, 1, -1)
    meta = {"model": "planar", "controller": "balance", "feature_names": NAMES}
    path = log_dataset(x, y, meta, ["com_offset_x", "com_vel_x"], tmp_path / "d.rrd",
                       linear_precondition())
    entities = set(rerun.chunk.RrdReader(path).store().schema().entity_paths())
    assert {"/dataset/success", "/dataset/failure", "/precondition/margin",
            "/precondition/boundary"} <= entities
    with pytest.raises(UserError, match="unknown feature 'nope'"):
        log_dataset(x, y, meta, ["com_offset_x", "nope"], tmp_path / "e.rrd")
    assert not (tmp_path / "e.rrd").exists()


def test_the_handover_graph_counts_hand_overs_and_whether_they_held(tmp_path):
    from PIL import Image

    from viz.repertoire_graph import HandoverGraph, draw_png

    run = [{"time": t, "kind": "transition", "text": text} for t, text in enumerate([
        "default -> balance (bid)", "balance -> fall (failure)", "fall -> default (success)",
        "default -> prone-to-kneel (bid)", "prone-to-kneel -> default (failure)"])]
    graph = HandoverGraph()
    graph.add_run(run, ended_balanced=False)
    graph.add_run(run[:2], ended_balanced=False)
    edges = {(e["from"], e["to"]): (e["count"], e["succeeded"]) for e in graph.to_dict()["edges"]}
    assert edges[("default", "balance")] == (2, 0)  # balance failed after both
    assert edges[("balance", "fall")] == (2, 1)  # fall succeeded once; the second run ended
    assert edges[("default", "prone-to-kneel")] == (1, 0)
    assert HandoverGraph.from_dict(graph.to_dict()).to_dict() == graph.to_dict()
    path = draw_png(graph, tmp_path / "graph.png")
    assert Image.open(path).size == (1400, 1000)


def test_a_run_recording_holds_its_hand_over_graph(tmp_path):
    from test_cli import mjx_compose

    rrd = tmp_path / "run.rrd"
    out = mjx_compose("run", "--scenario", "push-recovery", "--push-force", "300",
                      "--seconds", "2.5", "--rrd", str(rrd))
    assert out.returncode == 0, out.stderr[-2000:]
    entities = set(rerun.chunk.RrdReader(str(rrd)).store().schema().entity_paths())
    assert {"/repertoire/graph", "/repertoire/hand-overs", "/world/floor"} <= entities


def test_a_strobe_picture_draws_each_pose_in_its_controllers_colour_over_the_props(tmp_path):
    from PIL import Image

    from controllers import poses
    from mjx_compose.model import load_model, with_scene
    from mjx_compose.scene import Scene, stairs
    from viz.strobe import PALETTE, PROP_COLOUR, draw_strobe, key_poses

    planar = load_model("planar")
    model = with_scene("planar", Scene(stairs(1.0, 3, 0.15)))
    standing, _ = poses.standing_state(planar)
    lying, _ = poses.lying_state(planar, face_down=False)
    lying = lying.copy()
    lying[0] += 2.0  # beyond the stairs
    qpos = np.stack([standing, standing, lying])
    picked = key_poses(qpos, np.array([1, 1, 2]), ["default", "balance", "supine-to-kneel"])
    assert [name for _, name in picked] == ["balance", "supine-to-kneel"]  # a repeat skipped
    path = draw_strobe(model, picked, tmp_path / "strobe.png", width=800)
    pixels = np.asarray(Image.open(path).convert("RGB")).reshape(-1, 3).astype(int)
    near = lambda colour: np.sum(np.all(np.abs(pixels - colour) <= 2, axis=1))  # noqa: E731
    assert near(PROP_COLOUR) > 1000  # the stairs
    for colour in PALETTE[:2]:  # each figure, half transparent over white
        assert near(np.array(colour) * 150 / 255 + 255 * (1 - 150 / 255)) > 200


def test_a_filmstrip_lays_poses_side_by_side_and_turns_the_skeleton_side_on():
    import mujoco

    from controllers import poses
    from mjx_compose.model import load_model
    from mjx_compose.physics import turned
    from viz.strobe import filmstrip

    skeleton = load_model("skeleton")
    lying, _ = poses.lying_state(skeleton, face_down=False)
    facing_away = turned(skeleton, lying, 1.2)
    strip = filmstrip(skeleton, [(facing_away, "kip"), (facing_away, "kip")], 1.5, -1.2)
    data = mujoco.MjData(skeleton.mj_model)
    for i, (qpos, name) in enumerate(strip):
        assert name == "kip" and qpos[0] == 1.5 * i and qpos[1] == 0.0
        data.qpos[:] = qpos
        mujoco.mj_kinematics(skeleton.mj_model, data)
        head_to_feet = data.xpos[skeleton.pelvis_body] - data.xpos[-1]
        assert abs(head_to_feet[1]) < 0.15  # lying along x again, seen side on
    np.testing.assert_allclose(strip[0][0][2:], turned(skeleton, facing_away, -1.2)[2:])


def test_the_skeletons_support_polygon_is_a_closed_hull_around_its_standing_com():
    import mujoco

    from controllers import poses
    from mjx_compose import sensors as sensing
    from mjx_compose.model import load_model
    from mjx_compose.sensors import polygon_margin
    from viz.run_view import _support_strip

    skeleton = load_model("skeleton")
    data = mujoco.MjData(skeleton.mj_model)
    data.qpos[:], data.qvel[:] = poses.standing_state(skeleton)
    mujoco.mj_forward(skeleton.mj_model, data)
    sensed = sensing.read(skeleton, data)
    valid = np.asarray(sensed.support_valid)
    ring = _support_strip(skeleton, np.asarray(sensed.support_vertices), valid)
    assert valid.sum() == 8  # both ends of both heels and toes
    np.testing.assert_allclose(ring[0], ring[-1])  # closed
    assert 4 <= len(ring) - 1 <= 8
    inside = polygon_margin(np.asarray(sensed.com_pos[:2]), ring[:-1, :2],
                            np.ones(len(ring) - 1, bool))
    assert float(inside) > 0.02  # the COM's ground projection lies well inside
    np.testing.assert_allclose(float(inside), float(sensed.com_margin), atol=1e-4)
