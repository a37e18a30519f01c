"""A supervisor run as a Rerun recording (`.rrd`).

Entities (timeline `sim_time`, seconds of simulated time):
  world/floor, world/figure/<geom>   the figure's geoms following their bodies
  world/props/<box>                  the scene's props (chair, stairs), static
  world/com, world/com_ground        the centre of mass and its ground projection
  world/support                      the support polygon (the heel/toe interval, planar)
  world/contacts                     contact points with the floor and the props
  bids/margin/<controller>           every controller's pre-condition margin
  bids/manual_margin/<controller>    for a learned pre-condition, the manual one beside it
  bids/priority/<controller>         its priority, logged only while it is eligible (bidding)
  supervisor/active                  the active controller (a state timeline)
  supervisor/events                  user commands, transitions, the loop guard, refusals
  repertoire/graph, /hand-overs      the run's hand-overs as a graph, and their counts
The blueprint puts the 3D view left, the margins, bids, active controller and log right.
"""

from __future__ import annotations

import pathlib

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from mjx_compose.model import Model
from mjx_compose.scene import HALF_WIDTH
from mjx_compose.sensors import ground_height
from mjx_compose.supervisor import Record
from viz.repertoire_graph import HandoverGraph, log_graph

TIMELINE = "sim_time"
FIGURE_COLOR = (200, 170, 140)
CONTACT_COLOR = (230, 60, 60)
PROP_COLOR = (140, 115, 90)


def blueprint(learned: bool = False) -> rrb.Blueprint:
    """The layout; `learned` adds a plot of the learned pre-conditions' manual margins."""
    manual = [rrb.TimeSeriesView(origin="bids/manual_margin",
                                 name="manual margins of the learned pre-conditions")
              ] if learned else []
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Tabs(rrb.Spatial3DView(origin="world", name="figure"),
                     rrb.GraphView(origin="repertoire/graph", name="hand-overs"),
                     rrb.TextDocumentView(origin="repertoire/hand-overs",
                                          name="hand-over counts")),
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
    rec.log("world/floor", rr.Boxes3D(half_sizes=[[15.0, 1.0, 0.005]], centers=[[10, 0, -0.005]],
                                      colors=[(90, 90, 100)]), static=True)
    for box in (model.scene.boxes if model.scene is not None else ()):
        rec.log(f"world/props/{box.name}", rr.Boxes3D(
            half_sizes=[[(box.x1 - box.x0) / 2, HALF_WIDTH, (box.z1 - box.z0) / 2]],
            centers=[[(box.x0 + box.x1) / 2, 0.0, (box.z0 + box.z1) / 2]],
            colors=[PROP_COLOR], fill_mode="solid"), static=True)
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


class RunLogger:
    """Streams a supervisor run into a `.rrd` file as it goes: hand `log_steps` to
    `Supervisor.reset(on_flush=...)` and the recording grows on disk while the run's memory
    stays bounded; `close` logs what is still held and the events."""

    def __init__(self, model: Model, path, names, priorities, learned=(), title: str = "",
                 fps: float = 50.0):
        self.path = pathlib.Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.model, self.names, self.priorities = model, list(names), np.asarray(priorities)
        self.learned = tuple(learned)
        self.rec = rr.RecordingStream("mjx-compose", recording_id=title or None)
        self.rec.save(self.path, default_blueprint=blueprint(bool(self.learned)))
        _log_static(self.rec, model)
        self.stride = max(1, int(round(1.0 / (fps * model.dt))))
        self._last_active = None
        self._events_logged = 0

    def log_steps(self, arrays: dict, first_step: int) -> None:
        """Steps `first_step`, `first_step + 1`, ... (`Record.arrays()` of them)."""
        if len(arrays["time"]) == 0:
            return
        _log_bids(self.rec, self, arrays)
        self._last_active = _log_active(self.rec, self.names, arrays, self._last_active)
        steps = first_step + np.arange(len(arrays["time"]))
        _log_figure(self.rec, self.model, arrays, np.flatnonzero(steps % self.stride == 0))

    def log_events(self, events) -> None:
        for event in events[self._events_logged:]:
            self.rec.set_time(TIMELINE, duration=event.time)
            level = "WARN" if event.kind in ("guard", "diverged", "refused") else "INFO"
            self.rec.log("supervisor/events", rr.TextLog(f"[{event.kind}] {event.text}",
                                                         level=level))
        self._events_logged = len(events)

    def close(self, record: Record, ended_balanced: bool = False) -> pathlib.Path:
        """Logs the steps `record` still holds, its events and the graph of its hand-overs,
        and closes the file."""
        self.log_steps(record.arrays(), record.flushed)
        self.log_events(record.events)
        graph = HandoverGraph()
        graph.add_run(record.events, ended_balanced)
        log_graph(self.rec, graph)
        self.rec.flush()
        self.rec.disconnect()
        return self.path


def log_run(record: Record, model: Model, path, fps: float = 50.0, title: str = "") -> pathlib.Path:
    """Writes the steps `record` holds to `path` (.rrd) and returns the path."""
    logger = RunLogger(model, path, record.names, record.priorities, record.learned, title, fps)
    return logger.close(record)


def _log_bids(rec, run, arrays) -> None:
    """`run`: anything with the run's `names`, `priorities` and `learned` controllers."""
    time = arrays["time"]
    for i, name in enumerate(run.names):
        rec.send_columns(f"bids/margin/{name}", indexes=[rr.TimeColumn(TIMELINE, duration=time)],
                         columns=rr.Scalars.columns(scalars=arrays["margin"][:, i]))
        if name in run.learned:  # what the hand-written test says beside the learned one
            rec.send_columns(f"bids/manual_margin/{name}",
                             indexes=[rr.TimeColumn(TIMELINE, duration=time)],
                             columns=rr.Scalars.columns(scalars=arrays["manual_margin"][:, i]))
        bidding = arrays["eligible"][:, i]
        if bidding.any():
            rec.send_columns(f"bids/priority/{name}",
                             indexes=[rr.TimeColumn(TIMELINE, duration=time[bidding])],
                             columns=rr.Scalars.columns(
                                 scalars=np.full(bidding.sum(), run.priorities[i])))
            rec.log(f"bids/priority/{name}", rr.SeriesPoints(marker_sizes=2.0), static=True)


def _log_active(rec, names, arrays, last: int | None = None) -> int:
    """Logs each change of the active controller (`last`: the one active before these
    steps); returns the last one active."""
    active, time = arrays["active"], arrays["time"]
    changes = np.flatnonzero(np.r_[active[0] != last, active[1:] != active[:-1]])
    if len(changes):
        rec.send_columns("supervisor/active",
                         indexes=[rr.TimeColumn(TIMELINE, duration=time[changes])],
                         columns=rr.StateChange.columns(state=[names[a] for a in active[changes]]))
    return int(active[-1])


def _log_figure(rec, model: Model, arrays, frames: np.ndarray) -> None:
    time = arrays["time"][frames]
    geoms, pos, quat, contacts = _poses(model, arrays["qpos"][frames])
    names = _geom_shapes(model)
    index = [rr.TimeColumn(TIMELINE, duration=time)]
    for j, g in enumerate(geoms):
        rec.send_columns(f"world/figure/{names[g][0]}", indexes=index,
                         columns=rr.Transform3D.columns(translation=pos[:, j],
                                                        quaternion=quat[:, j]))
    com = arrays["com_pos"][frames].copy()
    if len(model.terrain):  # the sensors give its height above the ground under it
        com[:, 2] += np.asarray(ground_height(model, com[:, 0], np.full(len(com), 1e9)))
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
