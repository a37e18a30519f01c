"""JAX start-up settings applied before JAX creates its CPU backend.

* One host CPU device per core (`--xla_force_host_platform_device_count`), so a
  batch sharded over JAX's device mesh uses every core. Set `MJX_COMPOSE_HOST_DEVICES`
  to choose another count; an `XLA_FLAGS` that already names a count wins.
* The persistent compilation cache is on, in `MJX_COMPOSE_CACHE_DIR`
  (default `~/.cache/mjx-compose/jax`); set it to an empty string to turn it off.
* CPU computations run synchronously (`jax_cpu_enable_async_dispatch` off): our small
  per-step programs (the supervisor's tick, a learned pre-condition's query) took
  3-8x longer when handed to JAX's dispatch thread, and the large ones (a sampler
  chunk, an SVM fit) are waited for at once anyway.
"""

from __future__ import annotations

import os
import pathlib

DEVICE_FLAG = "--xla_force_host_platform_device_count"


def host_device_count() -> int:
    requested = os.environ.get("MJX_COMPOSE_HOST_DEVICES")
    return max(1, int(requested)) if requested else max(1, os.cpu_count() or 1)


def configure_environment() -> None:
    # XLA's C++ logs warn about CPU feature flags on every cache hit; Python errors still
    # raise. JAX sets this variable to "1" when it is imported first, and child processes
    # inherit that, so "1" is overridden too; MJX_COMPOSE_XLA_LOGS=1 keeps XLA's logs.
    if not os.environ.get("MJX_COMPOSE_XLA_LOGS") and os.environ.get("TF_CPP_MIN_LOG_LEVEL") in (None, "1"):
        os.environ["TF_CPP_MIN_LOG_LEVEL"] = "3"
    flags = os.environ.get("XLA_FLAGS", "")
    if DEVICE_FLAG not in flags:
        os.environ["XLA_FLAGS"] = f"{flags} {DEVICE_FLAG}={host_device_count()}".strip()


def cache_dir() -> str | None:
    value = os.environ.get("MJX_COMPOSE_CACHE_DIR")
    if value is None:
        return str(pathlib.Path.home() / ".cache" / "mjx-compose" / "jax")
    return value or None


def configure_jax() -> None:
    import jax

    jax.config.update("jax_cpu_enable_async_dispatch", False)
    folder = cache_dir()
    if folder:
        pathlib.Path(folder).mkdir(parents=True, exist_ok=True)
        jax.config.update("jax_compilation_cache_dir", folder)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


def quiet_mjx_import() -> None:
    """Imports `mujoco.mjx` without its print about the optional Warp backend,
    which would otherwise land in our `--json` output."""
    import contextlib
    import io

    with contextlib.redirect_stdout(io.StringIO()):
        import mujoco.mjx  # noqa: F401


configure_environment()
