"""The two models: what a user checks before trusting them."""

import mujoco
import numpy as np
import pytest
from mujoco import mjx

import mjx_compose
from mjx_compose.models import generate

PAPER_LIMITS_DEG = {  # docs/paper.md's skeleton table, (lower, upper) per joint axis
    "head_x": (-45, 45), "neck_x": (-50, 90), "neck_z": (-60, 60), "neck_y": (-80, 80),
    "shoulder_z": (-90, 90), "shoulder_y": (-80, 160), "elbow_y": (0, 120),
    "elbow_x": (-90, 40), "wrist_z": (-90, 90), "wrist_y": (-45, 45),
    "waist_x": (-45, 90), "waist_z": (-55, 55), "waist_y": (-50, 50),
    "hip_x": (-165, 45), "hip_y": (-120, 20), "hip_z": (-20, 20), "knee_x": (0, 165),
    "ankle_x": (-45, 50), "ankle_z": (-2, 35),
}


@pytest.mark.parametrize("name, dof", [("planar", 16), ("skeleton", 37)])
def test_model_compiles_in_c_and_mjx_with_paper_dof_and_mass(name, dof):
    model = mjx_compose.load_model(name)
    assert model.mj_model.nv == dof
    assert len(model.dof_names) == dof
    assert abs(model.total_mass - 89.57) < 0.01
    assert isinstance(model.mjx_model, mjx.Model)
    # The shipped file opens on its own, as MuJoCo's viewer would load it.
    path = mjx_compose.model.model_path(name)
    assert mujoco.MjModel.from_xml_path(str(path)).nv == dof


def test_skeleton_joint_ranges_are_the_papers_table(skeleton):
    seen = set()
    for name, (lo, hi) in zip(skeleton.actuator_names, np.rad2deg(skeleton.joint_range)):
        base = name.rsplit("_", 1)[0] if name.endswith(("_l", "_r")) else name
        assert np.allclose((lo, hi), PAPER_LIMITS_DEG[base], atol=1e-5), name
        seen.add(base)
    assert seen == set(PAPER_LIMITS_DEG)


def test_planar_robot_moves_only_in_the_sagittal_plane(planar):
    mj = planar.mj_model
    assert [planar.dof_names[i] for i in range(3)] == ["root_x", "root_z", "root_pitch"]
    hinge_axes = mj.jnt_axis[mj.jnt_type == mujoco.mjtJoint.mjJNT_HINGE]
    assert np.allclose(np.abs(hinge_axes), [0, 1, 0])


@pytest.mark.parametrize("name", ["planar", "skeleton"])
def test_ground_friction_and_explicit_floor_pairs_only(name):
    mj = mjx_compose.load_model(name).mj_model
    assert np.all(mj.geom_contype == 0) and np.all(mj.geom_conaffinity == 0)
    assert np.allclose(mj.pair_friction[:, :2], 0.6)
    floor = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    assert np.all(mj.pair_geom1 == floor)
    touched = {mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_GEOM, g) for g in mj.pair_geom2}
    for part in ("heel_l_c", "toe_l_c", "heel_r_c", "toe_r_c", "hand_l_c", "hand_r_c",
                 "knee_l_c", "knee_r_c", "head_c", "pelvis_c", "torso_c", "thigh_l_c"):
        assert part in touched


@pytest.mark.parametrize("name", ["planar", "skeleton"])
def test_committed_xml_matches_its_generator(name):
    path = mjx_compose.model.model_path(name)
    assert path.read_text() == generate.build(name == "planar")


def test_unknown_model_name_lists_known_names():
    with pytest.raises(mjx_compose.UserError, match="known: planar, skeleton"):
        mjx_compose.load_model("nosuch")
