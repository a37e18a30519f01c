"""A supervisor run as a Rerun recording (`.rrd`).

Entities (timeline `sim_time`, seconds of simulated time):
  world/floor, world/figure/<geom>   the figure's geoms following their bodies
  world/com, world/com_ground        the centre of mass and its ground projection
  world/support                      the support polygon (the heel/toe interval, planar)
  world/contacts                     contact points with the floor
  bids/margin/<controller>           every controller's pre-condition margin
  bids/manual_margin/<controller>    for a learned pre-condition, the manual one beside it
  bids/priority/<controller>         its priority, logged only while it is eligible (bidding)
  supervisor/active                  the active controller (a state timeline)
  supervisor/events                  user commands, transitions and the loop guard (text log)
The blueprint puts the 3D view left, the margins, bids, active controller and log right.
"""

from __future__ import annotations

import pathlib

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from mjx_compose.model import Model
from mjx_compose.supervisor import Record

TIMELINE = "sim_time"
FIGURE_COLOR = (200, 170, 140)
CONTACT_COLOR = (230, 60, 60)


def blueprint(learned: bool = False) -> rrb.Blueprint:
    """The layout; `learned` adds a plot of the learned pre-conditions' manual margins."""
    manual = [rrb.TimeSeriesView(origin="bids/manual_margin",
                                 name="manual margins of the learned pre-conditions")
              ] if learned else []
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name="figure"),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="bids/margin", name="pre-condition margins (> 0: holds)"),
                *manual,
                rrb.TimeSeriesView(origin="bids/priority", name="bids (priority while eligible)"),
                rrb.StateTimelineView(origin="supervisor/active", name="active controller"),
                rrb.TextLogView(origin="supervisor/events", name="commands and transitions"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def _geom_shapes(model: Model) -> dict[int, tuple[str, np.ndarray]]:
    mj = model.mj_model
    shapes = {}
    kinds = (int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_SPHERE))
    for g in range(1, mj.ngeom):  # 0 is the floor
        name = mj.geom(g).name or f"geom{g}"
        if int(mj.geom_type[g]) in kinds:
            shapes[g] = (name, mj.geom_size[g])
    return shapes


def _log_static(rec: rr.RecordingStream, model: Model) -> None:
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log("world/floor", rr.Boxes3D(half_sizes=[[3.0, 1.0, 0.005]], centers=[[0, 0, -0.005]],
                                      colors=[(90, 90, 100)]), static=True)
    mj = model.mj_model
    for g, (name, size) in _geom_shapes(model).items():
        path = f"world/figure/{name}"
        if int(mj.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_SPHERE):
            rec.log(path, rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=[FIGURE_COLOR],
                                          fill_mode="solid"), static=True)
        else:  # capsule along its local z, centred on the geom frame
            rec.log(path, rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]],
                                        translations=[[0, 0, -size[1]]], colors=[FIGURE_COLOR]),
                    static=True)


def _poses(model: Model, qpos: np.ndarray):
    """Geom positions/orientations (xyzw quaternions) and floor contacts for each frame."""
    mj = model.mj_model
    data = mujoco.MjData(mj)
    geoms = sorted(_geom_shapes(model))
    pos = np.zeros((len(qpos), len(geoms), 3))
    quat = np.zeros((len(qpos), len(geoms), 4))
    contacts = []
    q = np.zeros(4)
    for k, qp in enumerate(qpos):
        data.qpos[:] = qp
        mujoco.mj_kinematics(mj, data)
        mujoco.mj_collision(mj, data)
        for j, g in enumerate(geoms):
            pos[k, j] = data.geom_xpos[g]
            mujoco.mju_mat2Quat(q, data.geom_xmat[g])
            quat[k, j] = [q[1], q[2], q[3], q[0]]
        touching = [data.contact.pos[i].copy() for i in range(data.ncon)
                    if data.contact.dist[i] < 0.005]
        contacts.append(np.array(touching).reshape(-1, 3))
    return geoms, pos, quat, contacts


def _support_strip(model: Model, points: np.ndarray, valid: np.ndarray) -> np.ndarray:
    touching = points[valid]
    if len(touching) == 0:
        return np.zeros((0, 3))
    if model.planar:
        xs = touching[:, 0]
        return np.array([[xs.min(), 0, 0.002], [xs.max(), 0, 0.002]])
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(touching[:, :2])
        ring = touching[np.r_[hull.vertices, hull.vertices[0]], :2]
    except (QhullError, ValueError):
        ring = touching[:, :2]
    return np.c_[ring, np.full(len(ring), 0.002)]


def log_run(record: Record, model: Model, path, fps: float = 50.0, title: str = "") -> pathlib.Path:
    """Writes the run to `path` (.rrd) and returns the path."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream("mjx-compose", recording_id=title or None)
    rec.save(path, default_blueprint=blueprint(bool(record.learned)))
    arrays = record.arrays()
    time = arrays["time"]
    _log_bids(rec, record, arrays)
    _log_active(rec, record, arrays)
    for event in record.events:
        rec.set_time(TIMELINE, duration=event.time)
        level = "WARN" if event.kind in ("guard", "diverged", "request-expired") else "INFO"
        rec.log("supervisor/events", rr.TextLog(f"[{event.kind}] {event.text}", level=level))
    _log_static(rec, model)
    stride = max(1, int(round(1.0 / (fps * model.dt))))
    frames = np.arange(0, len(time), stride)
    _log_figure(rec, model, arrays, frames)
    rec.flush()
    rec.disconnect()
    return path


def _log_bids(rec, record: Record, arrays) -> None:
    time = arrays["time"]
    for i, name in enumerate(record.names):
        rec.send_columns(f"bids/margin/{name}", indexes=[rr.TimeColumn(TIMELINE, duration=time)],
                         columns=rr.Scalars.columns(scalars=arrays["margin"][:, i]))
        if name in record.learned:  # what the hand-written test says beside the learned one
            rec.send_columns(f"bids/manual_margin/{name}",
                             indexes=[rr.TimeColumn(TIMELINE, duration=time)],
                             columns=rr.Scalars.columns(scalars=arrays["manual_margin"][:, i]))
        bidding = arrays["eligible"][:, i]
        if bidding.any():
            rec.send_columns(f"bids/priority/{name}",
                             indexes=[rr.TimeColumn(TIMELINE, duration=time[bidding])],
                             columns=rr.Scalars.columns(
                                 scalars=np.full(bidding.sum(), record.priorities[i])))
            rec.log(f"bids/priority/{name}", rr.SeriesPoints(marker_sizes=2.0), static=True)


def _log_active(rec, record: Record, arrays) -> None:
    active, time = arrays["active"], arrays["time"]
    if len(active) == 0:
        return
    changes = np.flatnonzero(np.r_[True, active[1:] != active[:-1]])
    rec.send_columns("supervisor/active", indexes=[rr.TimeColumn(TIMELINE, duration=time[changes])],
                     columns=rr.StateChange.columns(
                         state=[record.names[a] for a in active[changes]]))


def _log_figure(rec, model: Model, arrays, frames: np.ndarray) -> None:
    time = arrays["time"][frames]
    geoms, pos, quat, contacts = _poses(model, arrays["qpos"][frames])
    names = _geom_shapes(model)
    index = [rr.TimeColumn(TIMELINE, duration=time)]
    for j, g in enumerate(geoms):
        rec.send_columns(f"world/figure/{names[g][0]}", indexes=index,
                         columns=rr.Transform3D.columns(translation=pos[:, j],
                                                        quaternion=quat[:, j]))
    com = arrays["com_pos"][frames]
    rec.send_columns("world/com", indexes=index,
                     columns=rr.Points3D.columns(positions=com).partition([1] * len(frames)))
    ground = com * np.array([1.0, 1.0, 0.0])
    rec.send_columns("world/com_ground", indexes=index,
                     columns=rr.Points3D.columns(positions=ground).partition([1] * len(frames)))
    rec.log("world/com", rr.Points3D.from_fields(radii=0.03, colors=[(40, 120, 255)]), static=True)
    rec.log("world/com_ground", rr.Points3D.from_fields(radii=0.02, colors=[(40, 120, 255)]),
            static=True)
    for k, frame in enumerate(frames):
        rec.set_time(TIMELINE, duration=float(time[k]))
        strip = _support_strip(model, arrays["support"][frame], arrays["support_valid"][frame])
        rec.log("world/support", rr.LineStrips3D([strip] if len(strip) else [],
                                                 colors=[(60, 200, 90)], radii=0.01))
        rec.log("world/contacts", rr.Points3D(contacts[k], colors=[CONTACT_COLOR], radii=0.02))
