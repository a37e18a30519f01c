"""The humanoid models, loaded once for MuJoCo C and for MJX.

A model is data in `models/`: `NAME.xml` (the MJCF) and `NAME.json` beside it (a
description and the table naming each model's sagittal flexion joints, which the pose
helpers use so one pose description drives every figure). Whether a model is planar
comes from the MJCF (a free root joint moves in 3D). `load_model(NAME)` returns a
`Model`: the compiled `mujoco.MjModel`, its MJX copy, and the static index tables
(actuated DOFs, joint ranges, torque limits, contact geoms per body part) that physics,
sensors and controllers share.
"""

from __future__ import annotations

import copy
import functools
import hashlib
import importlib.resources
import json
from dataclasses import dataclass, field

import jax
import mujoco
import numpy as np
from mujoco import mjx

from mjx_compose.errors import unknown_name



def _model_files():
    return importlib.resources.files("mjx_compose.models")


MODEL_NAMES = tuple(sorted(p.name[:-5] for p in _model_files().iterdir()
                           if p.name.endswith(".json")
                           and _model_files().joinpath(p.name[:-5] + ".xml").is_file()))

# Body parts whose ground contact the sensors report, and the contact geoms of each.
CONTACT_PARTS = ("foot_l", "foot_r", "hand_l", "hand_r", "knee_l", "knee_r",
                 "head", "pelvis", "torso", "thigh_l", "thigh_r")
PART_GEOMS = {
    "foot_l": ("heel_l_c", "toe_l_c"), "foot_r": ("heel_r_c", "toe_r_c"),
    "hand_l": ("hand_l_c",), "hand_r": ("hand_r_c",),
    "knee_l": ("knee_l_c",), "knee_r": ("knee_r_c",),
    "head": ("head_c",), "pelvis": ("pelvis_c",), "torso": ("torso_c",),
    "thigh_l": ("thigh_l_c",), "thigh_r": ("thigh_r_c",),
}
# Support polygon vertices, in this order.
SUPPORT_GEOMS = ("heel_l_c", "toe_l_c", "heel_r_c", "toe_r_c")

@dataclass(frozen=True, eq=False)
class Model:
    """A humanoid model and its static tables. Hashes by identity (one per name)."""

    name: str
    mj_model: mujoco.MjModel
    mjx_model: mjx.Model
    xml_sha256: str
    dof_names: list[str]
    actuator_names: list[str]
    actuated_qpos: np.ndarray  # qpos address of each actuated joint
    actuated_dofs: np.ndarray  # qvel address of each actuated joint
    joint_range: np.ndarray  # (nu, 2) radians, the paper's limits
    torque_limit: np.ndarray  # (nu,) N m
    pelvis_body: int
    contact_geoms: dict[str, np.ndarray] = field(repr=False)
    support_geoms: np.ndarray = field(repr=False)
    # sensordata addresses (k, 3) and radii (k,) of each part's contact-geom end points
    contact_points: dict[str, tuple[np.ndarray, np.ndarray]] = field(repr=False)
    # named flexion joint (`waist`, `hip`, ...) -> this model's joint (`hip_x`; sided
    # joints get `_l` / `_r`), from NAME.json
    flexion_joints: dict[str, str] = field(repr=False)
    sided_joints: tuple[str, ...] = field(repr=False)
    # The props (`mjx_compose.scene`), and their surfaces (k, 3: x0, x1, top), which the
    # sensors measure heights against; none on a model as loaded.
    scene: object = field(default=None, repr=False)  # a mjx_compose.scene.Scene, or None
    terrain: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.float32),
                                repr=False)

    @property
    def total_mass(self) -> float:
        return float(np.sum(self.mj_model.body_mass))

    @property
    def planar(self) -> bool:
        """True for a figure that moves in the sagittal plane (its root is not free)."""
        return self.mj_model.jnt_type[0] != mujoco.mjtJoint.mjJNT_FREE

    @property
    def nu(self) -> int:
        return self.mj_model.nu

    @property
    def dt(self) -> float:
        return float(self.mj_model.opt.timestep)

    def actuator_index(self, joint: str) -> int:
        return self.actuator_names.index(joint)

    def flexion_indices(self, joint: str) -> list[int]:
        """Actuator indices of a named flexion joint (both sides for limbs)."""
        base = self.flexion_joints[joint]
        if joint in self.sided_joints:
            return [self.actuator_index(f"{base}_{s}") for s in ("l", "r")]
        return [self.actuator_index(base)]

    def pose(self, degrees: dict[str, float] | None = None, **overrides: float) -> np.ndarray:
        """Actuated joint angles (radians) from flexion angles in degrees.

        Keys are `waist`, `neck`, `head`, `shoulder`, `elbow`, `hip`, `knee`, `ankle`
        (both sides) or a model's own actuator name (one joint). Unnamed joints are 0.
        """
        angles = np.zeros(self.nu)
        for key, value in {**(degrees or {}), **overrides}.items():
            if key in self.flexion_joints:
                angles[self.flexion_indices(key)] = np.deg2rad(value)
            else:
                angles[self.actuator_index(key)] = np.deg2rad(value)
        return angles

    def per_joint(self, values: dict[str, float], default: float = 0.0) -> np.ndarray:
        """One value per actuator from values per joint group (`hip`, `knee`, ...,
        matched on the actuator name's first word; `wrist` exists on the skeleton only)."""
        groups = [name.split("_")[0] for name in self.actuator_names]
        return np.array([values.get(g, default) for g in groups], np.float32)

    def summary(self) -> dict:
        return {"name": self.name, "dof": int(self.mj_model.nv),
                "total_mass_kg": round(self.total_mass, 4), "actuators": int(self.nu),
                "contact_pairs": int(self.mj_model.npair), "timestep_s": self.dt,
                "xml_sha256": self.xml_sha256}


def model_path(name: str):
    if name not in MODEL_NAMES:
        raise unknown_name("model", name, MODEL_NAMES)
    return _model_files() / f"{name}.xml"


def model_table(name: str) -> dict:
    """NAME.json: the model's description and joint tables."""
    model_path(name)  # checks the name
    return json.loads((_model_files() / f"{name}.json").read_text())


@functools.cache
def load_model(name: str) -> Model:
    """Loads a model of `MODEL_NAMES` (cached: one object per name)."""
    xml = model_path(name).read_text()
    return _build(name, mujoco.MjModel.from_xml_string(xml),
                  hashlib.sha256(xml.encode()).hexdigest())


@functools.cache
def with_scene(name: str, scene) -> Model:
    """The model `name` with the props of `scene` (a `mjx_compose.scene.Scene`) added:
    static boxes, each paired with every contact geom of the figure (cached per scene).
    The figure's bodies, joints, actuators and sensors keep their indices."""
    from mjx_compose.scene import HALF_WIDTH, PROP_RGBA

    if not scene.boxes:
        return load_model(name)
    xml = model_path(name).read_text()
    spec = mujoco.MjSpec.from_string(xml)
    friction = [0.6, 0.6, 0.005, 0.0001, 0.0001]  # the floor pairs' (models/generate.py)
    for box in scene.boxes:
        spec.worldbody.add_geom(
            name=box.name, type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[(box.x1 - box.x0) / 2, HALF_WIDTH, (box.z1 - box.z0) / 2],
            pos=[(box.x0 + box.x1) / 2, 0.0, (box.z0 + box.z1) / 2],
            contype=0, conaffinity=0, rgba=list(PROP_RGBA))
        for geoms in PART_GEOMS.values():
            for g in geoms:
                spec.add_pair(geomname1=box.name, geomname2=g, condim=3, friction=friction)
    identity = hashlib.sha256((xml + repr(tuple(scene))).encode()).hexdigest()
    return _build(name, spec.compile(), identity, scene)


@functools.cache
def with_contacts(model: Model, geoms: tuple[str, ...]) -> Model:
    """The model with only the contact pairs in which one of the figure's `geoms` takes
    part (cached). MJX works every pair's constraint rows each step, touching or not, so a
    controller whose figure stays on its feet while it is sampled alone runs faster with
    the feet's pairs only (`Controller.sampled_contacts`). Sensors read geometry, not
    contacts, and read the same. A model with props keeps every pair."""
    if model.scene is not None:
        return model
    unknown = set(geoms) - {g for gs in PART_GEOMS.values() for g in gs}
    if unknown:
        raise ValueError(f"not contact geoms of the figure: {sorted(unknown)}")
    xml = model_path(model.name).read_text()
    spec = mujoco.MjSpec.from_string(xml)
    for pair in list(spec.pairs):
        if pair.geomname1 not in geoms and pair.geomname2 not in geoms:
            spec.delete(pair)
    identity = hashlib.sha256((xml + repr(sorted(geoms))).encode()).hexdigest()
    return _build(model.name, spec.compile(), identity)


def _build(name: str, mj_model: mujoco.MjModel, sha256: str, scene=None) -> Model:
    table = model_table(name)
    names = lambda obj, i: mujoco.mj_id2name(mj_model, obj, i)  # noqa: E731
    actuated_joints = mj_model.actuator_trnid[:, 0]
    geom_id = lambda g: mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_GEOM, g)  # noqa: E731
    return Model(
        name=name,
        mj_model=mj_model,
        # MJX's default, jax.devices()[0], belongs to process 0 under jax.distributed.
        mjx_model=mjx.put_model(_for_mjx(table, mj_model), device=jax.local_devices()[0]),
        xml_sha256=_with_mjx_options(sha256, table),
        dof_names=_dof_names(mj_model),
        actuator_names=[names(mujoco.mjtObj.mjOBJ_ACTUATOR, i) for i in range(mj_model.nu)],
        actuated_qpos=mj_model.jnt_qposadr[actuated_joints].copy(),
        actuated_dofs=mj_model.jnt_dofadr[actuated_joints].copy(),
        joint_range=mj_model.jnt_range[actuated_joints].copy(),
        torque_limit=mj_model.actuator_ctrlrange[:, 1].copy(),
        pelvis_body=mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, "pelvis"),
        contact_geoms={p: np.array([geom_id(g) for g in gs]) for p, gs in PART_GEOMS.items()},
        support_geoms=np.array([geom_id(g) for g in SUPPORT_GEOMS]),
        contact_points={**{p: _points(mj_model, gs) for p, gs in PART_GEOMS.items()},
                        "support": _points(mj_model, SUPPORT_GEOMS)},
        flexion_joints=dict(table["flexion_joints"]),
        sided_joints=tuple(table["sided_joints"]),
        scene=scene,
        terrain=(scene.surfaces() if scene is not None
                 else np.zeros((0, 3), np.float32)),
    )


def _for_mjx(table: dict, mj_model: mujoco.MjModel) -> mujoco.MjModel:
    """The MuJoCo model MJX simulates: the same, but for the solver options NAME.json's
    `mjx_options` sets. The skeleton's: 6 line-search steps where MuJoCo C needs 12 with the
    elliptic cone (models/generate.py); MJX's labels are the same with 6 (balance, 1,024
    perturbed starts: all equal) and it samples 1.14x as fast (docs/design.md)."""
    options = table.get("mjx_options", {})
    if not options:
        return mj_model
    mjx_model = copy.deepcopy(mj_model)
    for key, value in options.items():
        setattr(mjx_model.opt, key, value)
    return mjx_model


def _with_mjx_options(sha256: str, table: dict) -> str:
    """The model's identity (datasets, learned pre-conditions, cached programs) covers what
    MJX simulates too: NAME.json's `mjx_options`, where it has any."""
    options = table.get("mjx_options")
    if not options:
        return sha256
    return hashlib.sha256((sha256 + json.dumps(options, sort_keys=True)).encode()).hexdigest()


def _points(mj_model: mujoco.MjModel, geoms) -> tuple[np.ndarray, np.ndarray]:
    """Sensordata addresses and radii of the end-point sensors of the given geoms."""
    addresses, radii = [], []
    for g in geoms:
        gid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_GEOM, g)
        for end in range(2 if mj_model.geom_type[gid] == mujoco.mjtGeom.mjGEOM_CAPSULE else 1):
            sid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SENSOR, f"{g}{end}")
            addresses.append(mj_model.sensor_adr[sid] + np.arange(3))
            radii.append(mj_model.geom_size[gid, 0])
    return np.array(addresses), np.array(radii, np.float32)


def _dof_names(mj_model: mujoco.MjModel) -> list[str]:
    """One name per DOF: the joint's, and `root_x` ... `root_rz` for a free root's six."""
    joint = lambda j: mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_JOINT, j)  # noqa: E731
    if mj_model.jnt_type[0] != mujoco.mjtJoint.mjJNT_FREE:
        return [joint(j) for j in mj_model.dof_jntid]
    root = ["root_x", "root_y", "root_z", "root_rx", "root_ry", "root_rz"]
    return root + [joint(j) for j in mj_model.dof_jntid[6:]]
