"""The `mjx-compose sample` job: sample chunk by chunk into a dataset folder, resumably."""

from __future__ import annotations

import concurrent.futures
import pathlib
import time

import jax
import mujoco
import numpy as np

from mjx_compose import dataset, program_cache
from mjx_compose.errors import UserError
from mjx_compose.model import load_model, with_scene
from mjx_compose.sampler import DIVERGED, SUCCESS, SamplerConfig, feature_names, sampler_for
from mjx_compose.starts import StartSet, check as check_starts, load as load_starts

DEFAULT_CHUNK_TIMEOUT = 1800.0  # s; docs/design.md records XLA runs that hung forever


class DatasetMismatch(UserError):
    """The output folder holds a dataset sampled with another identity (config, code...)."""


class ChunkTimeout(RuntimeError):
    """A compiled chunk did not return in time (a hung XLA run)."""


def _identity(meta: dict) -> dict:
    keys = ("format", "model", "model_sha256", "controller", "controller_code", "seed", "n",
            "config", "chunk_size", "feature_names", "starts", "scene")
    return {k: meta.get(k) for k in keys}


def controller_code(controller) -> dict:
    """What the labels depend on besides the model and the sampler's config: the
    controller's class and parameters and the source of its own module and of the modules
    of its package that it imports, so a dataset sampled before its controller changed is
    never resumed with the new one, and editing another controller leaves it valid."""
    module = type(controller).__module__
    return {"class": type(controller).__name__, "config": repr(controller.config),
            "modules": list(program_cache.module_closure(module)),
            "source_sha256": program_cache.module_digest(module)}


def _prepare_folder(folder: pathlib.Path, meta: dict, overwrite: bool) -> int:
    """Returns how many shards are already done. Never deletes anything but our own
    files, and only with `overwrite`. The folder exists (`FolderLock` made it)."""
    ours = list(folder.glob("shard-*.npz")) + list(folder.glob(".shard-*.tmp-*"))
    meta_file = folder / "meta.json"
    if overwrite:
        for path in ours + ([meta_file] if meta_file.exists() else []):
            path.unlink()
        return 0
    if not meta_file.exists():
        if ours:
            raise UserError(f"{folder}: holds shards but no meta.json; use --overwrite to replace")
        return 0
    old = dataset.read_meta(folder)
    if _identity(old) != _identity(meta):
        changed = [k for k, v in _identity(meta).items() if _identity(old)[k] != v]
        raise DatasetMismatch(f"{folder}: holds a dataset with a different {', '.join(changed)}; "
                              f"use --overwrite to replace it or choose another --out")
    done = 0
    while dataset.shard_path(folder, done).exists() and done < meta["n_shards"]:
        try:
            dataset.read_shard(folder, done, len(meta["feature_names"]))  # whole, or an error
        except UserError as err:
            raise UserError(f"{err}; delete that shard to sample it again, or use --overwrite "
                            f"to start the dataset over") from None
        done += 1
    return done


class FolderLock:
    """One `sample` at a time per dataset folder: a second one is refused at once instead
    of doing the same work beside it. The lock is on the folder itself (`flock`), so it
    leaves no file behind and ends with the process however it ends."""

    def __init__(self, folder: pathlib.Path):
        self.folder = folder
        self.fd = None

    def __enter__(self):
        import fcntl
        import os

        self.folder.mkdir(parents=True, exist_ok=True)
        self.fd = os.open(self.folder, os.O_RDONLY)
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(self.fd)
            raise UserError(f"{self.folder}: another `sample` is writing this dataset; wait "
                            f"for it to finish, then rerun to check it") from None
        return self

    def __exit__(self, *exc):
        import os

        os.close(self.fd)  # closing releases the lock


def _read_outcomes(folder: pathlib.Path, meta: dict, shards: int) -> list[np.ndarray]:
    return [dataset.read_shard(folder, i, len(meta["feature_names"])).outcome
            for i in range(shards)]


def _counts(outcomes: list[np.ndarray]) -> dict:
    outcome = np.concatenate(outcomes) if outcomes else np.zeros(0)
    return {"n_success": int(np.sum(outcome == SUCCESS)),
            "n_failure": int(np.sum((outcome != SUCCESS) & (outcome != DIVERGED))),
            "n_diverged": int(np.sum(outcome == DIVERGED))}


def run(model_name: str, controller_name: str, n: int, seed: int, out,
        config: SamplerConfig, overwrite: bool = False, progress: bool = True,
        chunk_timeout: float = DEFAULT_CHUNK_TIMEOUT, starts=None, scene=None) -> dict:
    """`starts`: a `StartSet` (or the path of one) to perturb from; default the
    controller's nominal state. A controller whose nominal state needs props (a chair) is
    sampled among them (`Controller.nominal_scene`), or among `scene`'s."""
    from controllers import make_controller

    base = load_model(model_name)
    controller = make_controller(model_name, controller_name)
    scene = controller.nominal_scene() if scene is None else scene
    model = base if scene is None else with_scene(model_name, scene)
    if n < 1:
        raise UserError(f"--n must be at least 1, got {n}")
    config.validate()
    if starts is None:
        starts = StartSet.nominal(model, controller)
    elif not isinstance(starts, StartSet):
        starts = load_starts(starts, model)
    starts = check_starts(starts, model)
    folder = pathlib.Path(out)
    n_shards = -(-n // config.chunk_size)
    meta = {
        "format": dataset.FORMAT, "model": model_name, "model_sha256": base.xml_sha256,
        "scene": None if scene is None else [box._asdict() for box in scene.boxes],
        "controller": controller_name, "controller_code": controller_code(controller),
        # the contact geoms whose pairs were simulated (`Controller.sampled_contacts`)
        "sampled_contacts": (None if controller.sampled_contacts is None
                             or model.scene is not None else list(controller.sampled_contacts)),
        "seed": seed, "n": n,
        "feature_names": feature_names(model), "config": config.to_dict(),
        "chunk_size": config.chunk_size, "n_shards": n_shards, "complete": False,
        "starts": starts.describe(),
        "n_success": 0, "n_failure": 0, "n_diverged": 0,
        "devices": [str(d) for d in jax.devices()],
        "versions": {"jax": jax.__version__, "mujoco": mujoco.__version__},
    }
    writer = jax.process_index() == 0  # under jax.distributed only process 0 writes
    if not writer:
        return _sample(model, controller, n, seed, folder, config, meta, writer, 0, progress,
                       chunk_timeout, starts)
    if folder.exists() and not folder.is_dir():
        raise UserError(f"{folder}: exists and is not a folder")
    with FolderLock(folder):
        done = _prepare_folder(folder, meta, overwrite)
        return _sample(model, controller, n, seed, folder, config, meta, writer, done, progress,
                       chunk_timeout, starts)


def _sample(model, controller, n: int, seed: int, folder: pathlib.Path, config, meta: dict,
            writer: bool, done: int, progress: bool, chunk_timeout: float, starts) -> dict:
    n_shards = meta["n_shards"]
    if jax.process_count() > 1:  # every process must walk the same chunks
        from jax.experimental import multihost_utils

        done = int(multihost_utils.broadcast_one_to_all(np.int32(done)))
    if (writer and done == n_shards and (folder / "meta.json").exists()
            and dataset.read_meta(folder)["complete"]):
        summary = dict(_counts(_read_outcomes(folder, meta, n_shards)), n=n, wall_s=0.0,
                       samples_per_s=None,
                       resumed_shards=done, out=str(folder), already_complete=True)
        return summary
    if writer:
        dataset.write_meta(folder, meta)

    start = time.perf_counter()
    sampler = sampler_for(model, controller, config.chunk_size)
    bar = _progress_bar(n, done * config.chunk_size, progress)
    pool = concurrent.futures.ThreadPoolExecutor(max_workers=1)
    outcomes = _read_outcomes(folder, meta, done) if writer else []
    successes = _counts(outcomes)["n_success"]
    sampled = 0
    try:
        _wait(pool.submit(sampler.prepare), bar, "compiling (cached for later runs)",
              chunk_timeout, "compiling the sampler")
        for i in range(done, n_shards):
            lo, hi = i * config.chunk_size, min((i + 1) * config.chunk_size, n)
            ended = [0]  # samples of this chunk that have ended, as the sampler reports
            future = pool.submit(sampler.run, np.arange(lo, hi), config, seed, starts,
                                 lambda count: ended.__setitem__(0, count))
            batch = _wait(future, bar, f"sampling chunk {i + 1}/{n_shards}", chunk_timeout,
                          f"chunk {i} (samples {lo}-{hi - 1})",
                          f"shards 0-{i - 1} are valid; " if i else "",
                          position=lambda: lo + ended[0])
            if writer:
                dataset.write_shard(folder, i, batch)
            sampled += hi - lo
            outcomes.append(batch.outcome)
            successes += int(np.sum(batch.outcome == SUCCESS))
            if bar is not None:
                _move(bar, hi)
                bar.set_postfix(success=f"{successes / max(hi - done * config.chunk_size, 1):.2f}")
    finally:
        pool.shutdown(wait=False)
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - start
    if not writer:
        return {"n": n, "process": jax.process_index(), "wall_s": round(wall, 2),
                "already_complete": False, "out": str(folder)}
    meta.update(_counts(outcomes), complete=True, wall_s=round(wall, 2))
    dataset.write_meta(folder, meta)
    return {"n": n, "n_success": meta["n_success"], "n_failure": meta["n_failure"],
            "n_diverged": meta["n_diverged"], "wall_s": round(wall, 2),
            "samples_per_s": round(sampled / wall, 2) if sampled else None,
            "resumed_shards": done, "out": str(folder), "already_complete": False}


def _wait(future, bar, phase: str, timeout: float, what: str, valid: str = "",
          position=None):
    """The future's result, refreshing the bar each second with the phase, the time it
    has taken and, given `position()`, the samples done so far; `ChunkTimeout` after
    `timeout` s."""
    start = time.perf_counter()
    while True:
        left = timeout - (time.perf_counter() - start)
        try:
            return future.result(timeout=max(0.0, min(1.0, left)))
        except concurrent.futures.TimeoutError:
            if left <= 1.0:
                raise ChunkTimeout(f"{what} did not finish within {timeout:.0f} s; {valid}"
                                   f"rerun the same command to resume") from None
        if bar is not None:
            if position is not None:
                _move(bar, position())
            bar.set_description(f"{phase}, {time.perf_counter() - start:.0f} s")


def _move(bar, position: int) -> None:
    if position > bar.n:
        bar.update(position - bar.n)


def _progress_bar(total: int, initial: int, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="sample", dynamic_ncols=True,
                desc="starting", smoothing=0.3)
