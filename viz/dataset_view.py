"""A pre-condition dataset as a Rerun recording: success and failure starts in two chosen
features, and a learned pre-condition's margin over that slice.

Entities (2D, feature units):
  dataset/success, dataset/failure   the labelled starts (green, red)
  precondition/margin                a grid over the two features, the other features held
                                     at the dataset's median; coloured by the learned margin
                                     (blue: predicts success, orange: failure)
  precondition/boundary              grid cells where the margin changes sign
"""

from __future__ import annotations

import pathlib

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from mjx_compose.errors import UserError

SUCCESS_COLOR, FAILURE_COLOR = (60, 200, 90), (230, 60, 60)


def feature_indices(names: list[str], chosen: list[str]) -> list[int]:
    if len(chosen) != 2:
        raise UserError(f"--features takes two names, got {len(chosen)}")
    missing = [c for c in chosen if c not in names]
    if missing:
        raise UserError(f"unknown feature {missing[0]!r}; this dataset has: {', '.join(names)}")
    return [names.index(c) for c in chosen]


def margin_slice(precondition, x: np.ndarray, dims: list[int], resolution: int = 80):
    """The learned margin on a grid over two features (others at the data's median)."""
    lo, hi = np.percentile(x[:, dims], [1, 99], axis=0)
    a = np.linspace(lo[0], hi[0], resolution)
    b = np.linspace(lo[1], hi[1], resolution)
    grid = np.tile(np.median(x, axis=0), (resolution * resolution, 1)).astype(np.float32)
    ga, gb = np.meshgrid(a, b)
    grid[:, dims[0]], grid[:, dims[1]] = ga.ravel(), gb.ravel()
    margin = precondition.margin(grid).reshape(resolution, resolution)
    return ga, gb, margin


def _colors(margin: np.ndarray) -> np.ndarray:
    scale = np.maximum(np.abs(margin).max(), 1e-9)
    t = np.clip(margin / scale, -1, 1)[..., None]
    blue, orange, white = np.array([40, 110, 230]), np.array([240, 140, 30]), np.array([235] * 3)
    rgb = np.where(t > 0, white + t * (blue - white), white - t * (orange - white))
    return rgb.astype(np.uint8)


def log_dataset(x: np.ndarray, y: np.ndarray, meta: dict, features: list[str], path,
                precondition=None) -> pathlib.Path:
    names = list(meta["feature_names"])
    dims = feature_indices(names, features)
    if precondition is not None and list(precondition.feature_names) != names:
        raise UserError("the pre-condition's features differ from the dataset's")
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream("mjx-compose-dataset")
    title = f"{meta['model']} / {meta['controller']}: {features[0]} vs {features[1]}"
    rec.save(path, default_blueprint=rrb.Blueprint(rrb.Spatial2DView(origin="/", name=title)))
    span = np.ptp(x[:, dims], axis=0).max() or 1.0
    for label, mask, color in (("success", y > 0, SUCCESS_COLOR), ("failure", y < 0,
                                                                    FAILURE_COLOR)):
        rec.log(f"dataset/{label}", rr.Points2D(x[mask][:, dims], colors=[color],
                                                radii=span / 300, draw_order=10), static=True)
    if precondition is not None:
        ga, gb, margin = margin_slice(precondition, x, dims)
        cell = np.ptp(ga) / (len(ga) - 1)
        rec.log("precondition/margin", rr.Points2D(np.c_[ga.ravel(), gb.ravel()],
                                                   colors=_colors(margin).reshape(-1, 3),
                                                   radii=cell * 0.6, draw_order=0), static=True)
        flips = (np.diff(np.sign(margin), axis=1) != 0)
        edge = np.c_[ga[:, 1:][flips], gb[:, 1:][flips]]
        rec.log("precondition/boundary", rr.Points2D(edge, colors=[(20, 20, 20)],
                                                     radii=cell * 0.4, draw_order=5), static=True)
    rec.flush()
    rec.disconnect()
    return path
