"""The batched sampler: labels that mean what they say, bit-for-bit reproducibility."""

import dataclasses

import numpy as np
import pytest

import mjx_compose
from controllers import make_controller
from controllers.registry import controller_names
from mjx_compose import dataset, sampler
from mjx_compose.sampler import DIVERGED, FAILURE, SUCCESS

# One compiled program serves every test here: only the chunk size is static.
CONFIG = sampler.SamplerConfig(chunk_size=64, time_limit=2.0)
N = 64


def run(seed=0, **changes):
    model = mjx_compose.load_model("planar")
    ctrl = make_controller("planar", "balance")
    return sampler.sample(model, ctrl, N, seed, dataclasses.replace(CONFIG, **changes))


@pytest.mark.slow
def test_same_seed_same_bits_and_another_seed_differs():
    a, b, c = run(seed=0), run(seed=0), run(seed=1)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.outcome, b.outcome)
    np.testing.assert_array_equal(a.force, b.force)
    assert not np.array_equal(a.x, c.x)
    assert not np.array_equal(a.force, c.force)


def test_default_bounds_give_both_classes():
    outcome = run().outcome
    assert np.sum(outcome == SUCCESS) >= N // 10
    assert np.sum(outcome == FAILURE) >= N // 10


def test_unperturbed_nominal_start_succeeds():
    batch = run(max_force=0.0, max_target_offset=0.0)
    assert np.all(batch.outcome == SUCCESS)
    assert np.all(batch.force == 0)
    np.testing.assert_allclose(batch.x, batch.x[:1].repeat(N, 0))  # all the same start


def test_push_far_past_the_bound_fails():
    batch = run(min_force=1500.0, max_force=1500.0)
    np.testing.assert_allclose(np.linalg.norm(batch.force, axis=1), 1500.0, rtol=1e-5)
    sideways = np.abs(batch.force[:, 0]) > 1000.0  # a mostly vertical push may not topple it
    assert np.sum(sideways) > N // 3
    assert np.all(batch.outcome[sideways] == FAILURE)


def test_exploding_rollout_is_diverged_and_never_labelled():
    batch = run(min_force=1e30, max_force=1e30)
    assert np.all(batch.outcome == DIVERGED)
    assert not np.any(dataset.labels(batch.outcome) == 1)
    assert np.all(dataset.labels(batch.outcome) == 0)


def test_larger_pushes_succeed_less_often():
    batch = run(seed=3)
    force = np.linalg.norm(batch.force, axis=1)
    small = batch.outcome[force < 80] == SUCCESS
    large = batch.outcome[force > 170] == SUCCESS
    assert small.mean() > large.mean()


def test_feature_names_match_the_feature_vector():
    model = mjx_compose.load_model("planar")
    names = sampler.feature_names(model)
    assert run().x.shape == (N, len(names))
    assert "qpos:root_x" not in names and "qpos:root_z" in names


@pytest.mark.parametrize("changes", [dict(max_force=-1.0), dict(time_limit=0.0),
                                     dict(min_force=10.0, max_force=5.0),
                                     dict(max_target_offset=float("nan"))])
def test_bad_config_is_a_user_error(changes):
    with pytest.raises(mjx_compose.UserError):
        dataclasses.replace(CONFIG, **changes).validate()


def test_a_chunk_split_into_many_calls_gives_the_same_bits_and_reports_progress(monkeypatch):
    model = mjx_compose.load_model("planar")
    ctrl = make_controller("planar", "balance")
    compiled = sampler.sampler_for(model, ctrl, CONFIG.chunk_size)
    whole = compiled.run(np.arange(N), CONFIG, 5)
    monkeypatch.setattr(sampler, "FIRST_BUDGET", 7)
    monkeypatch.setattr(sampler, "PROGRESS_SECONDS", 1e-4)  # every next call 7 steps or fewer
    reports = []
    split = compiled.run(np.arange(N), CONFIG, 5, on_progress=reports.append)
    for field in sampler.Batch._fields:
        np.testing.assert_array_equal(getattr(whole, field), getattr(split, field))
    assert len(reports) > 20
    assert reports == sorted(reports) and reports[-1] == N
    assert len(set(reports)) > 5  # the count moves while the chunk runs


def test_a_3d_figures_cpu_programs_compile_without_the_fusion_emitters_that_slow_them():
    """On one host device the skeleton's sampler ran 5x slower with XLA:CPU's fusion
    emitters (docs/design.md); the planar robot keeps XLA's defaults."""
    import types

    import jax

    def options(name):
        stand_in = types.SimpleNamespace(model=mjx_compose.load_model(name),
                                         devices=jax.devices())
        return sampler.Sampler._compiler_options(stand_in)

    assert options("skeleton") == {"xla_cpu_use_fusion_emitters": False}
    assert options("planar") is None


def _declaring_contacts(model_name: str) -> list[str]:
    return [n for n in controller_names(model_name)
            if make_controller(model_name, n).sampled_contacts is not None]


@pytest.mark.slow
@pytest.mark.parametrize("name", _declaring_contacts("planar"))
def test_a_controller_sampled_with_its_declared_pairs_only_labels_as_with_every_pair(name):
    """A controller that declares the geoms its samples end on (`sampled_contacts`: the
    feet, and for double-stance-to-crouch the hands) is sampled with their pairs only;
    the labels must say so: every pair's and those pairs' agree."""
    model = mjx_compose.load_model("planar")
    ctrl = make_controller("planar", name)
    declared = sampler.Sampler(model, ctrl, CONFIG.chunk_size)
    assert declared.model.mj_model.npair < model.mj_model.npair
    every = sampler.Sampler(model, ctrl, CONFIG.chunk_size, every_contact=True)
    assert every.model is model
    indices = np.arange(N)
    config = dataclasses.replace(CONFIG, time_limit=4.0)  # a crouch takes about 3 s
    a, b = declared.run(indices, config, 3), every.run(indices, config, 3)
    np.testing.assert_array_equal(a.force, b.force)  # the same perturbations
    labels_a, labels_b = dataset.labels(a.outcome), dataset.labels(b.outcome)
    assert 0 < np.sum(labels_b == 1) < N  # both classes: the agreement means something
    assert np.mean(labels_a == labels_b) >= 0.97
