"""Learned pre-conditions: a trained kernel SVM with its feature scaling and operating
threshold, saved as plain arrays (`arrays.npz`, no pickle) plus `precondition.json`.

    pre = learning.precondition.load("pre/planar-balance", model="planar")
    pre.margin(features)         # > 0: the controller is predicted to succeed
    pre.margin_fn                # the same, a pure jitted JAX function (one state or a batch)
"""

from __future__ import annotations

import json
import pathlib
import zipfile
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from learning.bank import SVMBank
from learning.kernels import KERNELS, KernelParams, kernel_matrix, kernel_row
from mjx_compose.errors import UserError

FORMAT = "mjx-compose-precondition/1"
ARRAYS = ("support_vectors", "dual_coef", "feature_mean", "feature_scale")
REQUIRED = ("format", "model", "model_sha256", "controller", "feature_names", "kernel",
            "gamma", "degree", "coef0", "intercept", "threshold")


@dataclass(frozen=True, eq=False)
class LearnedPrecondition:
    model: str
    model_sha256: str
    controller: str
    feature_names: list
    kernel: KernelParams
    support_vectors: np.ndarray  # in scaled feature space
    dual_coef: np.ndarray
    intercept: float
    threshold: float
    feature_mean: np.ndarray
    feature_scale: np.ndarray
    info: dict

    @property
    def n_features(self) -> int:
        return len(self.feature_names)

    @classmethod
    def margin_bank(cls, learned, domain_limit: float) -> SVMBank:
        """The supervisor's bank for these pre-conditions (`mjx_compose.supervisor.learned`)."""
        return SVMBank(learned, domain_limit)

    def raw_margin_fn(self):
        """Decision value minus threshold, as a pure JAX function of unscaled features."""
        points = jnp.asarray(self.support_vectors, jnp.float32)
        coef = jnp.asarray(self.dual_coef, jnp.float32)
        mean = jnp.asarray(self.feature_mean, jnp.float32)
        scale = jnp.asarray(self.feature_scale, jnp.float32)
        bias = jnp.float32(self.intercept - self.threshold)
        params = self.kernel
        points_sq = jnp.asarray(np.sum(self.support_vectors.astype(np.float32) ** 2, 1))

        def margin(x):
            x = (jnp.asarray(x, jnp.float32) - mean) / scale
            if x.ndim == 1:
                return kernel_row(params, points, x, points_sq) @ coef + bias
            return kernel_matrix(params, x, points) @ coef + bias

        return margin

    @property
    def margin_fn(self):
        if "_jit" not in self.__dict__:
            object.__setattr__(self, "_jit", jax.jit(self.raw_margin_fn()))
        return self.__dict__["_jit"]

    def margin(self, features) -> np.ndarray:
        x = np.asarray(features, np.float32)
        if x.shape[-1] != self.n_features or x.ndim not in (1, 2):
            raise UserError(f"features have shape {x.shape}; this pre-condition takes "
                            f"{self.n_features} features")
        if not np.all(np.isfinite(x)):
            raise UserError("features contain NaN or infinite values")
        return np.asarray(self.margin_fn(x))

    def save(self, folder) -> None:
        folder = pathlib.Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        arrays = {"support_vectors": self.support_vectors, "dual_coef": self.dual_coef,
                  "feature_mean": self.feature_mean, "feature_scale": self.feature_scale}
        tmp = folder / ".arrays.npz.tmp"
        with open(tmp, "wb") as f:
            np.savez(f, **{k: np.asarray(v, np.float32) for k, v in arrays.items()})
        tmp.replace(folder / "arrays.npz")
        meta = {"format": FORMAT, "model": self.model, "model_sha256": self.model_sha256,
                "controller": self.controller, "feature_names": list(self.feature_names),
                "kernel": self.kernel.kind, "gamma": float(self.kernel.gamma),
                "degree": int(self.kernel.degree), "coef0": float(self.kernel.coef0),
                "intercept": float(self.intercept), "threshold": float(self.threshold),
                "info": self.info}
        tmp = folder / ".precondition.json.tmp"
        tmp.write_text(json.dumps(meta, indent=2) + "\n")
        tmp.replace(folder / "precondition.json")


def load(folder, model: str | None = None, controller: str | None = None) -> LearnedPrecondition:
    """Loads a saved pre-condition; `UserError` (one line) when malformed or mismatched."""
    from mjx_compose.model import load_model

    folder = pathlib.Path(folder)
    path = folder / "precondition.json"
    try:
        meta = json.loads(path.read_text())
    except FileNotFoundError:
        raise UserError(f"{folder}: not a learned pre-condition (no precondition.json)") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise UserError(f"{path}: malformed JSON ({err})") from None
    missing = [k for k in REQUIRED if k not in meta] if isinstance(meta, dict) else list(REQUIRED)
    if missing:
        raise UserError(f"{path}: missing keys {', '.join(missing)}")
    if meta["format"] != FORMAT:
        raise UserError(f"{path}: format {meta['format']!r}, expected {FORMAT!r}")
    if meta["kernel"] not in KERNELS:
        raise UserError(f"{path}: unknown kernel {meta['kernel']!r}")
    if model is not None and meta["model"] != model:
        raise UserError(f"{folder}: pre-condition is for model {meta['model']!r}, not {model!r}")
    if controller is not None and meta["controller"] != controller:
        raise UserError(f"{folder}: pre-condition is for controller {meta['controller']!r}, "
                        f"not {controller!r}")
    installed = load_model(meta["model"]).xml_sha256
    if meta["model_sha256"] != installed:
        raise UserError(f"{folder}: learned on another version of model {meta['model']!r}")
    try:
        with np.load(folder / "arrays.npz", allow_pickle=False) as f:
            arrays = {k: np.asarray(f[k]) for k in ARRAYS}
    except FileNotFoundError:
        raise UserError(f"{folder}: arrays.npz missing") from None
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as err:
        raise UserError(f"{folder}/arrays.npz: unreadable ({type(err).__name__})") from None
    d = len(meta["feature_names"])
    sv = arrays["support_vectors"]
    if sv.ndim != 2 or sv.shape[1] != d or arrays["feature_mean"].shape != (d,) \
            or arrays["feature_scale"].shape != (d,) or arrays["dual_coef"].shape != (len(sv),):
        raise UserError(f"{folder}: array shapes do not match {d} feature names")
    return LearnedPrecondition(
        model=meta["model"], model_sha256=meta["model_sha256"], controller=meta["controller"],
        feature_names=meta["feature_names"],
        kernel=KernelParams(meta["kernel"], float(meta["gamma"]), int(meta["degree"]),
                            float(meta["coef0"])),
        support_vectors=sv, dual_coef=arrays["dual_coef"], intercept=float(meta["intercept"]),
        threshold=float(meta["threshold"]), feature_mean=arrays["feature_mean"],
        feature_scale=arrays["feature_scale"], info=meta.get("info", {}))
