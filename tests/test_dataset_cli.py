"""`mjx-compose sample` and `inspect` on disk: resumable, reproducible, careful with files."""

import dataclasses
import hashlib
import json
import pathlib
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import mjx_compose
from controllers import make_controller
from mjx_compose import dataset, sampler

pytestmark = pytest.mark.slow  # sampling and training in subprocesses

N, CHUNK = 160, 32
SAMPLE_ARGS = ["--model", "planar", "--controller", "balance", "--n", str(N), "--seed", "5",
               "--chunk-size", str(CHUNK), "--time-limit", "2.0", "--no-progress"]


def cli(*args, **kwargs):
    return subprocess.run([sys.executable, "-m", "mjx_compose.app.cli", *args],
                          capture_output=True, text=True, timeout=900, **kwargs)


def start_cli(*args):
    # A shell that starts pytest in the background (`cmd &` without job control) leaves
    # SIGINT ignored, the child inherits that and Python then never raises
    # KeyboardInterrupt: give the child the default disposition, as a terminal would.
    return subprocess.Popen([sys.executable, "-m", "mjx_compose.app.cli", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """A complete dataset written by the CLI in one go."""
    out = tmp_path_factory.mktemp("data") / "planar-balance"
    result = cli("sample", *SAMPLE_ARGS, "--out", str(out), "--json")
    assert result.returncode == 0, result.stderr
    return out, json.loads(result.stdout)


def wait_for_first_shard(proc, out, timeout=600):
    deadline = time.time() + timeout
    while not (out / "shard-00000.npz").exists() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.02)


def digest(folder: pathlib.Path) -> dict:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


def test_sample_writes_a_dataset_that_loads(reference):
    out, summary = reference
    x, y, meta = dataset.load(out)
    assert summary["n"] == N == meta["n"] == len(x) + meta["n_diverged"]
    assert summary["n_success"] == meta["n_success"] == int(np.sum(y == 1))
    assert set(np.unique(y)) == {-1, 1}
    assert x.dtype == np.float32 and x.shape[1] == len(meta["feature_names"])
    assert meta["model_sha256"] == mjx_compose.load_model("planar").xml_sha256
    assert meta["config"]["chunk_size"] == CHUNK and meta["complete"]
    assert len(list(out.glob("shard-*.npz"))) == N // CHUNK


def test_cli_dataset_equals_the_in_process_sampler(reference):
    out, _ = reference
    config = dataclasses.replace(sampler.SamplerConfig(), chunk_size=CHUNK, time_limit=2.0)
    batch = sampler.sample(mjx_compose.load_model("planar"), make_controller("planar", "balance"),
                           N, 5, config)
    x, y, _ = dataset.load(out)
    np.testing.assert_array_equal(x, batch.x[batch.outcome != sampler.DIVERGED])
    np.testing.assert_array_equal(y, dataset.labels(batch.outcome)[batch.outcome != sampler.DIVERGED])


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def test_two_processes_under_jax_distributed_give_the_one_process_dataset(reference, tmp_path):
    """Two processes with one host device each (as two hosts would run it) split every
    chunk between them; process 0 writes the same bits one process with two devices does."""
    out = tmp_path / "distributed"
    env = dict(__import__("os").environ, MJX_COMPOSE_HOST_DEVICES="1", XLA_FLAGS="")
    coordinator = ["--coordinator", f"localhost:{_free_port()}", "--num-processes", "2"]
    procs = [subprocess.Popen([sys.executable, "-m", "mjx_compose.app.cli", "sample", *SAMPLE_ARGS,
                               "--out", str(out), "--json", *coordinator, "--process-id", str(rank)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
             for rank in (0, 1)]
    outputs = [proc.communicate(timeout=600) for proc in procs]
    assert [proc.returncode for proc in procs] == [0, 0], outputs[0][1][-2000:] + outputs[1][1][-2000:]
    summary = json.loads(outputs[0][0])
    assert summary["n"] == N and summary["n_success"] == reference[1]["n_success"]
    assert len(dataset.read_meta(out)["devices"]) == 2
    ref_x, ref_y, _ = dataset.load(reference[0])
    x, y, _ = dataset.load(out)
    np.testing.assert_array_equal(x, ref_x)
    np.testing.assert_array_equal(y, ref_y)


def test_rerun_of_a_complete_dataset_changes_nothing(reference):
    out, _ = reference
    before = digest(out)
    result = cli("sample", *SAMPLE_ARGS, "--out", str(out))
    assert result.returncode == 0 and "already complete" in result.stdout
    assert digest(out) == before


def test_killed_run_resumes_to_the_uninterrupted_dataset(reference, tmp_path):
    out = tmp_path / "resumed"
    proc = start_cli("sample", *SAMPLE_ARGS, "--out", str(out))
    wait_for_first_shard(proc, out)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert dataset.read_meta(out)["complete"] is False or proc.returncode == 0
    if not dataset.read_meta(out)["complete"]:
        assert cli("inspect", "--data", str(out)).returncode == 2  # incomplete: refused
    result = cli("sample", *SAMPLE_ARGS, "--out", str(out), "--json")
    assert result.returncode == 0, result.stderr
    ref_x, ref_y, _ = dataset.load(reference[0])
    x, y, _ = dataset.load(out)
    np.testing.assert_array_equal(x, ref_x)
    np.testing.assert_array_equal(y, ref_y)


def test_ctrl_c_exits_130_and_keeps_whole_shards(tmp_path):
    out = tmp_path / "interrupted"
    # 100 chunks: far more than can finish between the first shard and the interrupt (with
    # N's 5 chunks the run sometimes ended first).
    args = [a if a != str(N) else str(100 * CHUNK) for a in SAMPLE_ARGS]
    proc = start_cli("sample", *args, "--out", str(out))
    wait_for_first_shard(proc, out)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1].startswith("error: interrupted")
    for shard in out.glob("shard-*.npz"):
        dataset.read_shard(out, int(shard.stem.split("-")[1]), 40)  # whole or absent


def corrupt(folder: pathlib.Path, how: str) -> None:
    meta = json.loads((folder / "meta.json").read_text())
    if how == "truncated shard":
        shard = folder / "shard-00001.npz"
        shard.write_bytes(shard.read_bytes()[:200])
    elif how == "missing keys":
        del meta["feature_names"], meta["n"]
    elif how == "another model":
        meta["model_sha256"] = "0" * 64
    elif how == "wrong feature dimension":
        meta["feature_names"] = meta["feature_names"][:-3]
    elif how == "malformed json":
        (folder / "meta.json").write_text("{not json")
        return
    (folder / "meta.json").write_text(json.dumps(meta))


@pytest.mark.parametrize("how", ["truncated shard", "missing keys", "another model",
                                 "wrong feature dimension", "malformed json"])
def test_bad_dataset_gives_exit_2_and_overwrites_nothing(reference, tmp_path, how):
    folder = tmp_path / "bad"
    shutil.copytree(reference[0], folder)
    corrupt(folder, how)
    before = digest(folder)
    with pytest.raises(mjx_compose.UserError):
        dataset.load(folder)
    for args in (("inspect", "--data", str(folder)),
                 ("sample", *SAMPLE_ARGS, "--out", str(folder))):
        result = cli(*args)
        assert result.returncode == 2, (args, result.stderr)
        assert len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr
    assert digest(folder) == before


def test_other_config_in_the_same_folder_is_refused_unless_overwrite(reference, tmp_path):
    folder = tmp_path / "other"
    shutil.copytree(reference[0], folder)
    before = digest(folder)
    result = cli("sample", *SAMPLE_ARGS, "--max-force", "100", "--out", str(folder))
    assert result.returncode == 2 and "different config" in result.stderr
    assert digest(folder) == before


def test_dataset_sampled_by_other_controller_code_is_not_resumed(reference, tmp_path):
    """A folder sampled before a controller changed (here: its recorded source digest
    differs) is refused, complete or not, rather than resumed or reported complete."""
    folder = tmp_path / "stale"
    shutil.copytree(reference[0], folder)
    meta = json.loads((folder / "meta.json").read_text())
    meta["controller_code"]["source_sha256"] = "0" * 64
    (folder / "meta.json").write_text(json.dumps(meta))
    before = digest(folder)
    result = cli("sample", *SAMPLE_ARGS, "--out", str(folder))
    assert result.returncode == 2 and "different controller_code" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert digest(folder) == before


@pytest.mark.parametrize("args", [
    ("--model", "nosuch", "--controller", "balance", "--n", "10"),
    ("--model", "planar", "--controller", "nosuch", "--n", "10"),
    ("--model", "planar", "--controller", "balance", "--n", "0"),
    ("--model", "planar", "--controller", "balance", "--n", "10", "--max-force", "-5"),
    ("--model", "planar", "--controller", "balance", "--n", "ten"),
])
def test_bad_sample_arguments_exit_2_with_one_line(tmp_path, args):
    result = cli("sample", *args, "--out", str(tmp_path / "x"))
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr
    assert not (tmp_path / "x").exists()
