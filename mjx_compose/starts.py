"""Start sets: the states a sampler perturbs from, instead of a controller's nominal state.

A start set is a file (`.npz`, no pickle) of generalized positions and velocities, one row
a state, with the model it belongs to and where its states came from:

    starts = StartSet.nominal(model, controller)        # the paper's: one nominal state
    starts = mjx_compose.starts.load("runs/x/starts/balance.npz", model)
    starts.qpos, starts.qvel                            # (k, nq), (k, nv) float32

Sample `i` starts from state `i % k`, so `k` samples with no perturbation label each
state exactly once (how `evaluate` labels captured states).
"""

from __future__ import annotations

import hashlib
import json
import os
import pathlib
import zipfile
from typing import NamedTuple

import numpy as np

from mjx_compose.errors import UserError
from mjx_compose.model import Model

FORMAT = "mjx-compose-starts/1"
# One compiled sampler takes at most this many start states (a fixed shape, so every start
# set of a controller shares one program); `capped` thins a larger set evenly.
START_CAPACITY = 4096


class StartSet(NamedTuple):
    qpos: np.ndarray  # (k, nq) float32
    qvel: np.ndarray  # (k, nv) float32
    model: str
    source: dict  # where the states came from ({"kind": "nominal"}, a harvest's settings...)

    @property
    def count(self) -> int:
        return len(self.qpos)

    @staticmethod
    def nominal(model: Model, controller) -> "StartSet":
        state = controller.nominal_state(model)
        if state is None:
            raise UserError(f"controller {controller.name!r} has no nominal state to sample "
                            f"from; give it a start set (--starts)")
        qpos, qvel = (np.asarray(a, np.float32)[None] for a in state)
        return StartSet(qpos, qvel, model.name, {"kind": "nominal",
                                                 "controller": controller.name})

    def sha256(self) -> str:
        digest = hashlib.sha256()
        for array in (self.qpos, self.qvel):
            digest.update(np.ascontiguousarray(array, np.float32).tobytes())
        return digest.hexdigest()

    def describe(self) -> dict:
        """What a dataset records of its starts."""
        return {"count": self.count, "sha256": self.sha256(), "source": self.source}

    def capped(self, limit: int = START_CAPACITY) -> "StartSet":
        """At most `limit` states, taken evenly over the set (deterministic)."""
        if self.count <= limit:
            return self
        keep = np.linspace(0, self.count - 1, limit).round().astype(np.int64)
        return self._replace(qpos=self.qpos[keep], qvel=self.qvel[keep],
                             source={**self.source, "thinned_from": self.count})

    def joined(self, other: "StartSet") -> "StartSet":
        return StartSet(np.concatenate([self.qpos, other.qpos]),
                        np.concatenate([self.qvel, other.qvel]), self.model,
                        {"kind": "joined", "parts": [self.source, other.source]})

    def save(self, path) -> None:
        path = pathlib.Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
        with open(tmp, "wb") as f:
            np.savez(f, qpos=self.qpos, qvel=self.qvel,
                     meta=np.frombuffer(json.dumps({"format": FORMAT, "model": self.model,
                                                    "source": self.source}).encode(), np.uint8))
        os.replace(tmp, path)


def check(starts: StartSet, model: Model, capacity: int | None = START_CAPACITY) -> StartSet:
    """`starts` as float32 arrays that fit `model` (and, but for `capacity` None, a
    sampler: at most `capacity` states); `UserError` (one line) otherwise."""
    mj = model.mj_model
    qpos, qvel = np.asarray(starts.qpos, np.float32), np.asarray(starts.qvel, np.float32)
    if starts.model != model.name:
        raise UserError(f"the start set is for model {starts.model!r}, not {model.name!r}")
    if qpos.ndim != 2 or qvel.ndim != 2 or qpos.shape[1] != mj.nq or qvel.shape[1] != mj.nv \
            or len(qpos) != len(qvel):
        raise UserError(f"start states have shapes {qpos.shape} and {qvel.shape}; model "
                        f"{model.name!r} needs (k, {mj.nq}) positions and (k, {mj.nv}) velocities")
    if len(qpos) == 0:
        raise UserError("the start set holds no states")
    if capacity is not None and len(qpos) > capacity:
        raise UserError(f"the start set holds {len(qpos)} states; a sampler takes at most "
                        f"{START_CAPACITY}")
    if not (np.all(np.isfinite(qpos)) and np.all(np.isfinite(qvel))):
        raise UserError("the start set holds NaN or infinite values")
    return starts._replace(qpos=qpos, qvel=qvel)


def load(path, model: Model, capacity: int | None = START_CAPACITY) -> StartSet:
    """A saved start set, checked against `model` (`check`); `UserError` (one line) when
    it is not."""
    path = pathlib.Path(path)
    try:
        with np.load(path, allow_pickle=False) as f:
            qpos, qvel = np.asarray(f["qpos"]), np.asarray(f["qvel"])
            meta = json.loads(bytes(np.asarray(f["meta"], np.uint8)).decode())
    except FileNotFoundError:
        raise UserError(f"{path}: no such start set") from None
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError,
            UnicodeDecodeError) as err:
        raise UserError(f"{path}: not a start set ({type(err).__name__})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise UserError(f"{path}: not a start set (format {FORMAT!r} expected)")
    starts = StartSet(qpos, qvel, str(meta.get("model")), dict(meta.get("source") or {}))
    try:
        return check(starts, model, capacity)
    except UserError as err:
        raise UserError(f"{path}: {err}") from None
