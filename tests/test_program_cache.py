"""The program cache: a warm start loads the traced program instead of tracing it again."""

from __future__ import annotations

import mjx_compose  # noqa: F401  (sets up JAX first)

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from mjx_compose import program_cache


@pytest.fixture
def cache_folder(tmp_path, monkeypatch):
    monkeypatch.setenv("MJX_COMPOSE_CACHE_DIR", str(tmp_path))
    return tmp_path / "programs"


def _program():
    mesh = Mesh(np.array(jax.devices()), ("batch",))
    batch = NamedSharding(mesh, PartitionSpec("batch"))
    n = 4 * len(jax.devices())
    specs = [jax.ShapeDtypeStruct((n,), np.float32, sharding=batch),
             jax.ShapeDtypeStruct((), np.float32, sharding=NamedSharding(mesh, PartitionSpec()))]
    jitted = jax.jit(lambda x, scale: (jnp.linalg.cholesky(jnp.eye(2) * scale)[0, 0] * x, x.sum()))
    x = jax.device_put(np.arange(n, dtype=np.float32), batch)
    return jitted, specs, x


def test_second_load_reads_the_entry_and_matches(cache_folder, monkeypatch):
    jitted, specs, x = _program()
    first = program_cache.load_or_export(jitted, specs, "k1")
    assert len(list(cache_folder.glob("k1.*"))) == 1
    expected = [np.asarray(a) for a in jitted(x, np.float32(4.0))]

    def no_tracing(*args, **kwargs):
        raise AssertionError("a cached program was traced again")

    monkeypatch.setattr(jax.export, "export", no_tracing)
    second = program_cache.load_or_export(jitted, specs, "k1")
    for fn in (first, second):
        got = [np.asarray(a) for a in fn(x, np.float32(4.0))]
        assert all(np.array_equal(g, e) for g, e in zip(got, expected))


def test_damaged_entry_is_traced_again_and_replaced(cache_folder):
    jitted, specs, x = _program()
    program_cache.load_or_export(jitted, specs, "k2")
    entry = next(cache_folder.glob("k2.*"))
    entry.write_bytes(b"not a program")
    fn = program_cache.load_or_export(jitted, specs, "k2")
    assert np.array_equal(np.asarray(fn(x, np.float32(1.0))[0]), np.asarray(x))
    assert entry.read_bytes() != b"not a program"


def test_empty_cache_dir_turns_the_cache_off(tmp_path, monkeypatch):
    monkeypatch.setenv("MJX_COMPOSE_CACHE_DIR", "")
    jitted, specs, x = _program()
    fn = program_cache.load_or_export(jitted, specs, "k3")
    assert np.array_equal(np.asarray(fn(x, np.float32(1.0))[1]), np.asarray(x).sum())
    assert not list(tmp_path.rglob("k3.*"))


def test_key_names_what_determines_the_program():
    devices = jax.devices()
    key = program_cache.program_key("sampler", devices, "s", model="a", chunk=64)
    assert key == program_cache.program_key("sampler", devices, "s", model="a", chunk=64)
    assert key != program_cache.program_key("sampler", devices, "s", model="b", chunk=64)
    assert key != program_cache.program_key("sampler", devices, "t", model="a", chunk=64)
    if len(devices) > 1:
        assert key != program_cache.program_key("sampler", devices[:1], "s", model="a", chunk=64)
    assert key != program_cache.program_key("supervisor", devices, "s", model="a", chunk=64)


def test_a_programs_source_is_the_code_it_runs_across_packages():
    """Editing one controller re-traces only the programs that run it; editing the
    sensors, which every controller and the sampler read, re-traces all of them."""
    balance = program_cache.module_closure("controllers.balance", program_cache._SOURCE_PACKAGES)
    assert "mjx_compose.sensors" in balance and "controllers.poses" in balance
    assert not {"controllers.fall", "controllers.registry", "mjx_compose.app.cli"} & set(balance)
    sampler = program_cache.module_closure("mjx_compose.sampler", program_cache._SOURCE_PACKAGES)
    assert not any(m.startswith("mjx_compose.app") for m in sampler)
    both = program_cache.program_digest("mjx_compose.sampler", "controllers.balance")
    assert both == program_cache.program_digest("controllers.balance", "mjx_compose.sampler")
    assert both != program_cache.program_digest("mjx_compose.sampler", "controllers.fall")


def test_fresh_process_runs_a_loaded_program(cache_folder, tmp_path):
    """A fresh process that loads a program without lowering anything first still has
    its CPU LAPACK kernels bound (jaxlib binds them lazily; unbound, the call segfaults)."""
    import json
    import os
    import pathlib
    import subprocess
    import sys

    jitted, specs, x = _program()
    program_cache.load_or_export(jitted, specs, "k4")
    script = (
        "import sys; sys.path.insert(0, sys.argv[1]); import jax, numpy as np\n"
        "import test_program_cache as t\n"
        "from mjx_compose import program_cache\n"
        "jitted, specs, x = t._program()\n"
        "jax.export.export = None  # tracing again would fail\n"
        "fn = program_cache.load_or_export(jitted, specs, 'k4')\n"
        "print(np.asarray(fn(x, np.float32(4.0))[0]).tolist())\n")
    out = subprocess.run([sys.executable, "-c", script, str(pathlib.Path(__file__).parent)],
                         env=dict(os.environ), capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert json.loads(out.stdout.splitlines()[-1]) == (2.0 * np.asarray(x)).tolist()
