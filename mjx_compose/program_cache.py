"""Traced programs kept on disk, so a warm start skips tracing and lowering.

JAX's persistent compilation cache is keyed by a program's lowered HLO, so every new
process still traces and lowers the MJX step before it can look the compiled program up
(about 5 s for the planar sampler, more for the skeleton). This cache stores the traced
program itself (`jax.export`, StableHLO), keyed by what determines it: the program's
name and parameters, a digest of the source it runs (`program_digest`: the modules
it imports from this project, so editing one controller re-traces only its programs),
library versions and the devices. A hit deserializes it and only lowers a thin wrapper, whose compiled form JAX's
compilation cache then supplies; a miss or an unreadable entry traces as usual and
rewrites the entry. Entries live in `<cache dir>/programs` (`_jax_setup.cache_dir`; an
empty `MJX_COMPOSE_CACHE_DIR` turns both caches off).
"""

from __future__ import annotations

import ast
import functools
import hashlib
import importlib.util
import json
import os
import pathlib
from collections.abc import Callable, Sequence

import jax
import mujoco

from mjx_compose import _jax_setup

_SOURCE_PACKAGES = ("mjx_compose", "controllers")


def _module_file(name: str) -> pathlib.Path | None:
    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        return None
    return pathlib.Path(spec.origin) if spec and spec.origin and spec.origin.endswith(".py") \
        else None


def _imports_within(path: pathlib.Path, packages: tuple[str, ...]) -> set[str]:
    """Modules of `packages` that the file imports (`from package import mod` names the
    module `package.mod` where it exists, else the package itself)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] in packages}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module \
                and node.module.split(".")[0] in packages:
            for alias in node.names:
                sub = f"{node.module}.{alias.name}"
                found.add(sub if _module_file(sub) else node.module)
    return found


@functools.cache
def module_closure(name: str, packages: tuple[str, ...] | None = None) -> tuple[str, ...]:
    """`name` and every module of `packages` (default: its own top-level package) that it
    imports, transitively."""
    packages = packages or (name.split(".")[0],)
    seen, todo = set(), [name]
    while todo:
        module = todo.pop()
        path = _module_file(module)
        if module in seen or path is None:
            continue
        seen.add(module)
        todo += sorted(_imports_within(path, packages) - seen)
    return tuple(sorted(seen))


def _digest_of(modules) -> str:
    digest = hashlib.sha256()
    for module in sorted(modules):
        digest.update(module.encode())
        digest.update(_module_file(module).read_bytes())
    return digest.hexdigest()


def module_digest(name: str) -> str:
    """sha256 over the source of `module_closure(name)`: the code a module runs from its
    own package, so editing another module of that package leaves it unchanged."""
    return _digest_of(module_closure(name))


def program_digest(*modules: str) -> str:
    """sha256 over the simulation source these modules run: each of them and every module
    of this project they import, transitively, across its packages."""
    closure = set()
    for name in modules:
        closure |= set(module_closure(name, _SOURCE_PACKAGES))
    return _digest_of(closure)


def program_key(name: str, devices: Sequence, source: str, **parts) -> str:
    """The cache key of program `name` on `devices`; `source` is the digest of the code it
    runs (`program_digest`)."""
    import jaxlib

    identity = dict(parts, program=name, source=source, jax=jax.__version__,
                    jaxlib=jaxlib.__version__, mujoco=mujoco.__version__,
                    devices=[(d.platform, d.device_kind, d.id) for d in devices])
    text = json.dumps(identity, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def _folder() -> pathlib.Path | None:
    root = _jax_setup.cache_dir()
    if root is None or jax.process_count() > 1:
        return None
    return pathlib.Path(root) / "programs"


def _initialize_cpu_kernels() -> None:
    # jaxlib binds its LAPACK kernels to scipy's on the first lowering that needs them;
    # an executable loaded without any lowering would call null pointers (segfault).
    try:
        from jaxlib import lapack

        lapack._lapack.initialize()
    except (ImportError, AttributeError):
        pass


def load_or_export(jitted, specs: Sequence[jax.ShapeDtypeStruct], key: str,
                   donate_argnums: tuple[int, ...] = (),
                   compiler_options: dict | None = None) -> Callable:
    """`jitted` (flat arrays in, a flat tuple out) compiled for arguments shaped and
    sharded as `specs`, traced once per `key` on this machine. The arguments at
    `donate_argnums` are consumed by the call (their buffers may hold its outputs);
    `compiler_options` go to XLA for this program only."""
    folder = _folder()
    path = folder / f"{key}.jax-exported" if folder else None
    exported = None
    if path is not None and path.exists():
        try:
            _initialize_cpu_kernels()
            exported = jax.export.deserialize(bytearray(path.read_bytes()))
        except Exception:  # noqa: BLE001  - a stale or damaged entry: trace afresh
            exported = None
    if exported is None:
        exported = jax.export.export(jitted)(*specs)
        if path is not None:
            try:
                folder.mkdir(parents=True, exist_ok=True)
                _write_atomic(path, exported.serialize())
            except OSError:
                pass  # a cache that cannot be written only costs the next start its tracing
    lowered = jax.jit(exported.call, donate_argnums=donate_argnums).lower(*specs)
    return lowered.compile(compiler_options) if compiler_options else lowered.compile()


def _write_atomic(path: pathlib.Path, payload: bytes) -> None:
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    temporary.write_bytes(payload)
    os.replace(temporary, path)
