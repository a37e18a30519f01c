"""Pre-condition datasets on disk: a folder with `meta.json` and `shard-NNNNN.npz` files.

Each shard holds the samples of one chunk (`index`, `x`, `outcome`, `steps`, `force`)
and is written under a temporary name, then renamed, so a folder never holds half a
shard. `meta.json` is written first (with `complete: false`) and rewritten with the
counts when the last shard lands; `load` refuses an incomplete dataset.

    x, y, meta = mjx_compose.dataset.load("data/planar-balance")

`x` is float32 (n, d) and `y` int8 (+1 success, -1 failure); diverged samples are
counted in `meta["n_diverged"]` and left out of `x`, `y` (`load(..., diverged=True)`
also returns their mask).
"""

from __future__ import annotations

import json
import os
import pathlib
import zipfile
from typing import NamedTuple

import numpy as np

from mjx_compose.errors import UserError
from mjx_compose.sampler import DIVERGED, SUCCESS, Batch

FORMAT = "mjx-compose-dataset/1"
REQUIRED_META = ("format", "model", "model_sha256", "controller", "seed", "n", "n_success",
                 "n_failure", "n_diverged", "feature_names", "config", "chunk_size",
                 "n_shards", "complete")
SHARD_KEYS = ("index", "x", "outcome", "steps", "force")


class Dataset(NamedTuple):
    x: np.ndarray
    y: np.ndarray
    meta: dict


def shard_path(folder: pathlib.Path, i: int) -> pathlib.Path:
    return folder / f"shard-{i:05d}.npz"


def _atomic_write_bytes(path: pathlib.Path, write) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "wb") as f:
        write(f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def write_meta(folder: pathlib.Path, meta: dict) -> None:
    _atomic_write_bytes(folder / "meta.json",
                        lambda f: f.write((json.dumps(meta, indent=2) + "\n").encode()))


def write_shard(folder: pathlib.Path, i: int, batch: Batch) -> None:
    arrays = dict(zip(SHARD_KEYS, (batch.index, batch.x, batch.outcome, batch.steps,
                                   batch.force)))
    _atomic_write_bytes(shard_path(folder, i), lambda f: np.savez(f, **arrays))


def read_meta(folder: pathlib.Path) -> dict:
    path = folder / "meta.json"
    if not path.is_file():
        raise UserError(f"{folder}: not a dataset (no meta.json)")
    try:
        meta = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise UserError(f"{path}: malformed JSON ({err.msg})") from None
    if not isinstance(meta, dict):
        raise UserError(f"{path}: expected a JSON object")
    missing = [k for k in REQUIRED_META if k not in meta]
    if missing:
        raise UserError(f"{path}: missing keys {', '.join(missing)}")
    if meta["format"] != FORMAT:
        raise UserError(f"{path}: format {meta['format']!r}, expected {FORMAT!r}")
    return meta


def read_shard(folder: pathlib.Path, i: int, n_features: int) -> Batch:
    path = shard_path(folder, i)
    try:
        with np.load(path) as f:
            arrays = [np.asarray(f[k]) for k in SHARD_KEYS]
    except FileNotFoundError:
        raise UserError(f"{path}: shard missing") from None
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as err:
        raise UserError(f"{path}: unreadable or truncated shard ({type(err).__name__})") from None
    batch = Batch(*arrays)
    n = len(batch.index)
    if batch.x.ndim != 2 or batch.x.shape[1] != n_features:
        raise UserError(f"{path}: features have shape {batch.x.shape}, meta.json names "
                        f"{n_features} features")
    if any(len(a) != n for a in arrays):
        raise UserError(f"{path}: arrays of different lengths")
    return batch


def labels(outcome: np.ndarray) -> np.ndarray:
    """+1 for success, -1 for failure, 0 for diverged (never a success label)."""
    y = np.where(outcome == SUCCESS, 1, -1)
    return np.where(outcome == DIVERGED, 0, y).astype(np.int8)


def load(path, diverged: bool = False, model: str | None = None,
         controller: str | None = None):
    """Loads a complete dataset. Raises `UserError` (one line) on anything malformed.

    `model`/`controller`, when given, must match the dataset's. The model's sha256 must
    match the model file installed now, so a dataset from another model version is refused.
    """
    from mjx_compose.model import load_model

    folder = pathlib.Path(path)
    meta = read_meta(folder)
    if not meta["complete"]:
        raise UserError(f"{folder}: incomplete dataset (an interrupted run?); rerun the same "
                        f"`mjx-compose sample` command to finish it")
    for key, want in (("model", model), ("controller", controller)):
        if want is not None and meta[key] != want:
            raise UserError(f"{folder}: dataset is for {key} {meta[key]!r}, not {want!r}")
    current = load_model(meta["model"]).xml_sha256
    if meta["model_sha256"] != current:
        raise UserError(f"{folder}: sampled from another version of model {meta['model']!r} "
                        f"(sha256 {meta['model_sha256'][:12]}..., installed {current[:12]}...)")
    d = len(meta["feature_names"])
    batches = [read_shard(folder, i, d) for i in range(meta["n_shards"])]
    outcome = np.concatenate([b.outcome for b in batches]) if batches else np.zeros(0, np.int8)
    x = np.concatenate([b.x for b in batches]) if batches else np.zeros((0, d), np.float32)
    if len(outcome) != meta["n"]:
        raise UserError(f"{folder}: shards hold {len(outcome)} samples, meta.json says {meta['n']}")
    bad = outcome == DIVERGED
    y = labels(outcome)
    data = Dataset(x[~bad].astype(np.float32), y[~bad], meta)
    return (data, bad) if diverged else data
