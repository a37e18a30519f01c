import jax
import jax.numpy as jnp
import numpy as np

from mjx_compose import fused


def test_static_indexing_matches_jnp_indexing_exactly_under_jit_and_vmap():
    x = jnp.asarray(np.random.default_rng(0).normal(size=(3, 16)), jnp.float32)
    v = jnp.asarray([1.5, -2.0, 4.0], jnp.float32)
    contiguous, scattered = np.arange(3, 16), np.array([11, 4, 12])
    table = np.array([[0, 1], [5, 9]])

    @jax.jit
    @jax.vmap
    def both(row):
        return (fused.take(row, contiguous), row[contiguous], fused.take(row, table), row[table],
                fused.place(v, scattered, 16), jnp.zeros(16).at[scattered].set(v),
                fused.add_at(row, scattered, v), row.at[scattered].add(v),
                fused.set_at(row, scattered, v), row.at[scattered].set(v))

    results = both(x)
    for ours, reference in zip(results[0::2], results[1::2]):
        assert ours.shape == reference.shape
        np.testing.assert_array_equal(np.asarray(ours), np.asarray(reference))


def test_small_reductions_match_jnps_exactly_under_jit_and_vmap():
    rng = np.random.default_rng(1)
    x = jnp.asarray(rng.normal(size=(2000, 8)) * rng.uniform(0.01, 10, (2000, 1)), jnp.float32)
    mask = jnp.asarray(rng.uniform(size=(2000, 8)) < 0.5)

    @jax.jit
    @jax.vmap
    def both(row, valid):
        return (fused.sum(row), jnp.sum(row), fused.amin(row), jnp.min(row),
                fused.amax(row), jnp.max(row), fused.any(valid), jnp.any(valid),
                fused.all(valid), jnp.all(valid))

    results = both(x, mask)
    for ours, reference in zip(results[0::2], results[1::2]):
        np.testing.assert_array_equal(np.asarray(ours), np.asarray(reference))
    single = jax.jit(lambda row: (fused.sum(row), jnp.sum(row)))  # the supervisor's case
    for row in x[:200]:
        ours, reference = single(row)
        assert float(ours) == float(reference)
