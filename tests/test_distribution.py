"""Beta on [-1, 1] against scipy.stats.beta(a, b, loc=-1, scale=2)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate, stats

from marladona.policy.distribution import Beta

PAIRS = [(1.0, 1.0), (1.0, 3.0), (2.5, 1.2), (1.7, 1.7), (5.0, 20.0), (40.0, 3.0), (0.5, 0.8), (0.3, 2.0)]


def _ref(a, b):
    return stats.beta(a, b, loc=-1.0, scale=2.0)


@pytest.mark.parametrize("a,b", PAIRS)
def test_log_prob_matches_scipy(a, b):
    x = np.linspace(-0.99, 0.99, 41)
    d = Beta(jnp.full(x.shape, a), jnp.full(x.shape, b))
    np.testing.assert_allclose(np.asarray(d.log_prob(jnp.asarray(x))), _ref(a, b).logpdf(x), rtol=2e-5, atol=2e-5)


@pytest.mark.parametrize("a,b", PAIRS)
def test_entropy_mean_match_scipy(a, b):
    d = Beta(jnp.asarray(a), jnp.asarray(b))
    np.testing.assert_allclose(float(d.entropy()), _ref(a, b).entropy(), rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(float(d.mean()), _ref(a, b).mean(), rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("p,q", [((1.5, 2.0), (3.0, 1.2)), ((1.0, 1.0), (2.0, 2.0)), ((8.0, 3.0), (7.0, 3.5))])
def test_kl_matches_numerical_integral(p, q):
    rp, rq = _ref(*p), _ref(*q)
    expected, _ = integrate.quad(lambda x: rp.pdf(x) * (rp.logpdf(x) - rq.logpdf(x)), -1, 1, limit=200)
    d = Beta(jnp.asarray(p[0]), jnp.asarray(p[1]))
    o = Beta(jnp.asarray(q[0]), jnp.asarray(q[1]))
    np.testing.assert_allclose(float(d.kl(o)), expected, rtol=1e-4, atol=1e-6)
    assert abs(float(d.kl(d))) < 1e-6


@settings(max_examples=40, deadline=None)
@given(a=st.floats(1.0, 60.0), b=st.floats(1.0, 60.0), x=st.floats(-0.999, 0.999))
def test_log_prob_property(a, b, x):
    d = Beta(jnp.asarray(a, jnp.float32), jnp.asarray(b, jnp.float32))
    got = float(d.log_prob(jnp.asarray(x, jnp.float32)))
    # float32 inputs: compare against scipy at the float32-rounded values.
    a32, b32, x32 = (float(np.float32(v)) for v in (a, b, x))
    want = _ref(a32, b32).logpdf(x32)
    assert abs(got - want) <= 1e-3 * max(1.0, abs(want))


def test_mode():
    a, b = jnp.asarray([3.0, 1.0, 2.0, 1.0, 1.0]), jnp.asarray([2.0, 1.0, 1.0, 4.0, 1.0 + 1e-7])
    mode = np.asarray(Beta(a, b).mode())
    grid = np.linspace(-1, 1, 200001)
    np.testing.assert_allclose(mode[0], grid[np.argmax(_ref(3.0, 2.0).pdf(grid))], atol=1e-4)
    assert mode[1] == 0.0  # flat: the mean
    assert mode[2] == 1.0 and mode[3] == -1.0  # density grows toward the edge
    assert np.all(np.isfinite(mode)) and np.all(np.abs(mode) <= 1.0)


@pytest.mark.parametrize("a,b", [(1.3, 4.0), (6.0, 2.0)])
def test_samples_follow_scipy(a, b):
    n = 20000
    d = Beta(jnp.full((n,), a), jnp.full((n,), b))
    x = np.asarray(d.sample(jax.random.PRNGKey(3)))
    assert x.min() >= -1.0 and x.max() <= 1.0
    assert stats.kstest(x, _ref(a, b).cdf).pvalue > 1e-3


def test_edges_are_finite_with_finite_gradients():
    x = jnp.asarray([-1.0, 1.0, -1.0 + 1e-9, 1.0 - 1e-9, 0.0])

    def f(a, b):
        return jnp.sum(Beta(jnp.full(x.shape, a), jnp.full(x.shape, b)).log_prob(x))

    for a, b in [(1.0, 1.0), (1.0, 30.0), (30.0, 1.0), (2.0, 2.0)]:
        val = f(a, b)
        ga, gb = jax.grad(f, argnums=(0, 1))(a, b)
        assert np.isfinite(float(val)) and np.isfinite(float(ga)) and np.isfinite(float(gb))
    # Flat Beta(1, 1) on [-1, 1] has density 1/2 everywhere, the edges included.
    flat = Beta(jnp.ones(x.shape), jnp.ones(x.shape)).log_prob(x)
    np.testing.assert_allclose(np.asarray(flat), np.full(x.shape, -np.log(2.0)), rtol=1e-5)


def test_sums_over_last_axis():
    a = jnp.asarray([[1.5, 2.0, 3.0], [1.1, 1.2, 1.3]])
    b = jnp.asarray([[2.5, 1.0, 1.5], [4.0, 1.0, 9.0]])
    x = jnp.asarray([[0.1, -0.3, 0.9], [-0.9, 0.0, 0.2]])
    d = Beta(a, b)
    np.testing.assert_allclose(np.asarray(d.log_prob_sum(x)), np.asarray(d.log_prob(x)).sum(-1), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(d.entropy_sum()), np.asarray(d.entropy()).sum(-1), rtol=1e-6)
    o = Beta(b, a)
    np.testing.assert_allclose(np.asarray(d.kl_sum(o)), np.asarray(d.kl(o)).sum(-1), rtol=1e-6)


def test_trigamma_and_digamma_gradient():
    from scipy import special

    from marladona.policy.distribution import digamma, trigamma

    x = np.array([0.05, 0.3, 1.0, 1.7, 3.0, 12.0, 80.0, 500.0])
    np.testing.assert_allclose(np.asarray(trigamma(jnp.asarray(x, jnp.float32))), special.polygamma(1, x), rtol=2e-6)
    np.testing.assert_allclose(np.asarray(jax.vmap(jax.grad(digamma))(jnp.asarray(x, jnp.float32))),
                               special.polygamma(1, x), rtol=2e-6)
    np.testing.assert_allclose(np.asarray(digamma(jnp.asarray(x, jnp.float32))), special.digamma(x), rtol=1e-5)


def test_entropy_gradient_matches_finite_differences():
    def entropy(a, b):
        return Beta(a, b).entropy()

    for a, b in [(1.0, 1.0), (2.5, 7.0), (30.0, 1.5)]:
        ga, gb = jax.grad(entropy, argnums=(0, 1))(jnp.float32(a), jnp.float32(b))
        h = 1e-4
        fa = (_ref(a + h, b).entropy() - _ref(a - h, b).entropy()) / (2 * h)
        fb = (_ref(a, b + h).entropy() - _ref(a, b - h).entropy()) / (2 * h)
        assert float(ga) == pytest.approx(fa, rel=1e-3, abs=1e-4)
        assert float(gb) == pytest.approx(fb, rel=1e-3, abs=1e-4)
