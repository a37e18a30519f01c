"""`mjx-compose train` / `compare` and learned pre-conditions, on a real sampled dataset."""

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

import mjx_compose
from controllers import make_controller
from learning import precondition
from mjx_compose import dataset, sampler

pytestmark = pytest.mark.slow  # sampling and training in subprocesses

N, CHUNK = 640, 128


def cli(*args):
    return subprocess.run([sys.executable, "-m", "mjx_compose.app.cli", *args],
                          capture_output=True, text=True, timeout=900)


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("train") / "planar-balance"
    result = cli("sample", "--model", "planar", "--controller", "balance", "--n", str(N),
                 "--seed", "11", "--chunk-size", str(CHUNK), "--time-limit", "2.0",
                 "--no-progress", "--out", str(out))
    assert result.returncode == 0, result.stderr
    return out


@pytest.fixture(scope="module")
def trained(data_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("pre") / "planar-balance"
    result = cli("train", "--data", str(data_dir), "--kernel", "rbf", "--backend", "jax",
                 "--out", str(out), "--json")
    assert result.returncode == 0, result.stderr
    return out, json.loads(result.stdout)


def test_train_saves_a_precondition_that_loads_without_the_data(trained, data_dir):
    out, summary = trained
    assert sorted(p.name for p in out.iterdir()) == ["arrays.npz", "precondition.json"]
    pre = precondition.load(out, model="planar", controller="balance")
    x, y, meta = dataset.load(data_dir)
    assert pre.feature_names == meta["feature_names"]
    margins = pre.margin(x)
    assert margins.shape == (len(x),)
    predicted = margins > 0
    assert np.mean(y[predicted] == 1) > 0.9  # precision-targeted threshold
    assert summary["validation"]["precision"] >= 0.9
    one = pre.margin(x[0])
    assert np.ndim(one) == 0 and np.isclose(one, margins[0], atol=1e-4)


def test_learned_precondition_separates_easy_from_hopeless_starts(trained):
    pre = precondition.load(trained[0])
    model = mjx_compose.load_model("planar")
    ctrl = make_controller("planar", "balance")
    config = sampler.SamplerConfig(chunk_size=CHUNK, time_limit=2.0)
    import dataclasses

    calm = sampler.sample(model, ctrl, 32, 1, dataclasses.replace(config, max_force=0.0,
                                                                  max_target_offset=0.0))
    assert np.all(pre.margin(calm.x) > 0)


def test_compare_prints_both_backends_per_kernel(data_dir):
    result = cli("compare", "--data", str(data_dir), "--kernels", "linear,rbf", "--json")
    assert result.returncode == 0, result.stderr
    rows = json.loads(result.stdout)["rows"]
    assert [(r["kernel"], r["backend"]) for r in rows] == [
        ("linear", "jax"), ("linear", "sklearn"), ("rbf", "jax"), ("rbf", "sklearn")]
    for r in rows:
        for key in ("accuracy", "balanced_accuracy", "precision", "recall",
                    "false_positive_rate", "n_support", "query_us", "train_seconds"):
            assert key in r
    rbf = {r["backend"]: r for r in rows if r["kernel"] == "rbf"}
    assert abs(rbf["jax"]["accuracy"] - rbf["sklearn"]["accuracy"]) <= 0.01
    assert rbf["sklearn"]["agreement_with_jax"] >= 0.98


def test_wrong_feature_dimension_and_nan_are_refused(trained):
    pre = precondition.load(trained[0])
    with pytest.raises(mjx_compose.UserError, match="features"):
        pre.margin(np.zeros(pre.n_features + 1))
    with pytest.raises(mjx_compose.UserError, match="NaN"):
        pre.margin(np.full(pre.n_features, np.nan))


def test_precondition_for_another_model_is_refused(trained, tmp_path):
    folder = tmp_path / "other"
    shutil.copytree(trained[0], folder)
    meta = json.loads((folder / "precondition.json").read_text())
    meta["model_sha256"] = "f" * 64
    (folder / "precondition.json").write_text(json.dumps(meta))
    with pytest.raises(mjx_compose.UserError, match="another version"):
        precondition.load(folder)
    with pytest.raises(mjx_compose.UserError, match="for model 'planar', not 'skeleton'"):
        precondition.load(trained[0], model="skeleton")


@pytest.mark.parametrize("args", [
    ("train", "--kernel", "sigmoid"), ("train", "--backend", "torch"), ("train", "--C", "-1"),
    ("train", "--gamma", "zero"), ("compare", "--kernels", "linear,nosuch"),
])
def test_bad_training_arguments_exit_2_and_write_nothing(data_dir, tmp_path, args):
    out = tmp_path / "pre"
    extra = ("--out", str(out)) if args[0] == "train" else ()
    result = cli(*args, "--data", str(data_dir), *extra)
    assert result.returncode == 2, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr
    assert not out.exists()


def _all_ended(data_dir, folder, outcome):
    """A copy of the dataset in which every sample ended with `outcome`."""
    shutil.copytree(data_dir, folder)
    for shard in folder.glob("shard-*.npz"):
        with np.load(shard) as f:
            arrays = {k: f[k] for k in f.files}
        arrays["outcome"] = np.full_like(arrays["outcome"], outcome)
        np.savez(shard, **arrays)
    return folder


def test_single_class_dataset_is_refused(data_dir, tmp_path):
    folder = _all_ended(data_dir, tmp_path / "one-class", sampler.FAILURE)
    result = cli("train", "--data", str(folder), "--out", str(tmp_path / "pre"))
    assert result.returncode == 2 and "single class" in result.stderr


def test_a_dataset_whose_samples_all_ended_alike_gets_a_constant_precondition(data_dir,
                                                                           tmp_path):
    """What `learn` saves for a controller that never failed (or never succeeded) however
    its starts were perturbed: the data's answer wherever the pre-condition is asked."""
    from learning import train

    folder = _all_ended(data_dir, tmp_path / "one-class", sampler.SUCCESS)
    result = train.train_constant(folder, tmp_path / "pre")
    assert result["constant"] == "every sample succeeded" and result["n_support"] == 0
    assert result["validation"]["recall"] == 1.0
    pre = precondition.load(tmp_path / "pre", model="planar", controller="balance")
    x, _, _ = dataset.load(folder)
    assert np.all(pre.margin(x[:50]) == 1.0)
    with pytest.raises(mjx_compose.UserError, match="both classes"):
        train.train_constant(data_dir, tmp_path / "other")


def test_a_dataset_with_too_few_of_one_class_to_split_gets_a_constant_precondition(
        data_dir, tmp_path):
    """`train` cannot hold out fewer than `MIN_CLASS` failures; the constant says what
    all the others said and reports the exceptions on the held-out part."""
    from learning import train

    folder = _all_ended(data_dir, tmp_path / "almost", sampler.SUCCESS)
    shard = sorted(folder.glob("shard-*.npz"))[0]
    with np.load(shard) as f:
        arrays = {k: f[k] for k in f.files}
    arrays["outcome"][:train.MIN_CLASS - 1] = sampler.FAILURE
    np.savez(shard, **arrays)
    n = len(dataset.load(folder)[1])
    result = train.train_constant(folder, tmp_path / "pre")
    assert result["constant"] == f"every sample succeeded but {train.MIN_CLASS - 1} of {n}"
    assert result["base_rate"] == (n - train.MIN_CLASS + 1) / n
    assert result["validation"]["recall"] == 1.0


def test_without_a_C_train_keeps_the_candidate_with_the_best_cross_validated_recall(
        data_dir, tmp_path):
    from learning import train

    result = train.train(data_dir, tmp_path / "pre", C=None, target_precision=0.95)
    table = result["search"]["candidates"]
    assert len(table) == len(train.SEARCH_C) * len(train.SEARCH_GAMMA_SCALE)
    best = max(table, key=lambda row: row["recall"])
    assert (result["C"], float(result["gamma"])) == (best["C"], best["gamma"])
    pre = precondition.load(tmp_path / "pre")
    assert np.isclose(pre.kernel.gamma, best["gamma"])
    # The held-out threshold is still chosen, and reaches the target, on the other quarter.
    assert result["validation"]["precision"] >= 0.95
