"""Beta distribution on [-1, 1], one independent Beta per action dimension.

An action ``x`` in [-1, 1] is ``x = 2 y - 1`` with ``y ~ Beta(alpha, beta)`` on [0, 1]. Densities and entropies
include the change of variables (``p_x(x) = p_y(y) / 2``); the KL divergence is invariant under the affine map.
All quantities are per action dimension unless the name says ``_sum`` (sum over the last axis, the joint of the
independent dimensions).

Numerical safety at the edges: ``log_prob`` clips ``y`` to ``[EPS, 1 - EPS]`` so that a sample that rounded to
exactly 0 or 1 in float32 (possible for small ``alpha`` or ``beta``) gives a finite log-density and finite
gradients. The policy keeps ``alpha, beta >= 1`` (see :mod:`marladona.policy.gee`), where the density is bounded.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from flax import struct
from jax.scipy.special import digamma as _digamma
from jax.scipy.special import gammaln

EPS = 1e-6
"""Distance from 0 and 1 to which ``y = (x + 1) / 2`` is clipped inside :meth:`Beta.log_prob`."""

_LOG2 = math.log(2.0)


def trigamma(x: jax.Array) -> jax.Array:
    """``psi'(x)`` for ``x > 0``: six steps of the recurrence ``psi'(x) = 1 / x^2 + psi'(x + 1)``, then the
    asymptotic series at ``x + 6`` (absolute error below 1e-10); far cheaper than ``polygamma(1, x)``."""
    head = sum(1.0 / jnp.square(x + k) for k in range(6))
    z = x + 6.0
    r = 1.0 / z
    r2 = r * r
    tail = r + 0.5 * r2 + r * r2 * (1.0 / 6.0 + r2 * (-1.0 / 30.0 + r2 * (1.0 / 42.0 + r2 * (-1.0 / 30.0))))
    return head + tail


@jax.custom_jvp
def digamma(x: jax.Array) -> jax.Array:
    """``jax.scipy.special.digamma`` whose derivative is the cheap :func:`trigamma` (the entropy's gradient)."""
    return _digamma(x)


@digamma.defjvp
def _digamma_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    return digamma(x), trigamma(x) * dx


def betaln(a: jax.Array, b: jax.Array) -> jax.Array:
    """``log B(a, b)`` as ``lgamma(a) + lgamma(b) - lgamma(a + b)``: several times cheaper (forward and gradient)
    than ``jax.scipy.special.betaln`` and, for the concentrations a policy produces (about 1 to 100), accurate to
    a few 1e-5 in float32."""
    return gammaln(a) + gammaln(b) - gammaln(a + b)


@struct.dataclass
class Beta:
    """Independent Beta distributions on [-1, 1]; ``alpha`` and ``beta`` have the same shape ``[..., D]``."""

    alpha: jax.Array
    """First concentration (> 0), ``[..., D]``."""
    beta: jax.Array
    """Second concentration (> 0), ``[..., D]``."""

    def sample(self, key: jax.Array) -> jax.Array:
        """Draw ``x`` in [-1, 1] with the shape of ``alpha``."""
        y = jax.random.beta(key, self.alpha, self.beta, dtype=self.alpha.dtype)
        return 2.0 * y - 1.0

    def log_prob(self, x: jax.Array) -> jax.Array:
        """Log-density of ``x`` in [-1, 1] (per dimension), including the ``-log 2`` of the change of variables."""
        y = jnp.clip((x + 1.0) * 0.5, EPS, 1.0 - EPS)
        return ((self.alpha - 1.0) * jnp.log(y) + (self.beta - 1.0) * jnp.log1p(-y)
                - betaln(self.alpha, self.beta) - _LOG2)

    def entropy(self) -> jax.Array:
        """Differential entropy on [-1, 1] (nats, per dimension): the [0, 1] entropy plus ``log 2``."""
        a, b = self.alpha, self.beta
        return (betaln(a, b) - (a - 1.0) * digamma(a) - (b - 1.0) * digamma(b)
                + (a + b - 2.0) * digamma(a + b) + _LOG2)

    def kl(self, other: Beta) -> jax.Array:
        """Closed-form ``KL(self || other)`` (nats, per dimension)."""
        a1, b1, a2, b2 = self.alpha, self.beta, other.alpha, other.beta
        return (betaln(a2, b2) - betaln(a1, b1) + (a1 - a2) * digamma(a1) + (b1 - b2) * digamma(b1)
                + (a2 - a1 + b2 - b1) * digamma(a1 + b1))

    def mean(self) -> jax.Array:
        """Mean on [-1, 1]: ``2 alpha / (alpha + beta) - 1``."""
        return 2.0 * self.alpha / (self.alpha + self.beta) - 1.0

    def mode(self) -> jax.Array:
        """Mode on [-1, 1]: ``2 (alpha - 1) / (alpha + beta - 2) - 1`` where ``alpha, beta > 1``.

        Where the mode is not unique or not interior (``alpha <= 1`` or ``beta <= 1``, e.g. the flat
        ``Beta(1, 1)``) this returns the mean for ``alpha == beta`` and otherwise the edge the density grows
        toward, so the result is always finite and in [-1, 1].
        """
        a, b = self.alpha, self.beta
        interior = (a > 1.0) & (b > 1.0)
        denom = jnp.where(interior, a + b - 2.0, 1.0)
        interior_mode = 2.0 * (a - 1.0) / denom - 1.0
        edge = jnp.where(a > b, 1.0, jnp.where(a < b, -1.0, self.mean()))
        return jnp.where(interior, interior_mode, edge)

    def log_prob_sum(self, x: jax.Array) -> jax.Array:
        """Joint log-density over the last axis, ``[...]``."""
        return jnp.sum(self.log_prob(x), axis=-1)

    def entropy_sum(self) -> jax.Array:
        """Joint entropy over the last axis, ``[...]``."""
        return jnp.sum(self.entropy(), axis=-1)

    def kl_sum(self, other: Beta) -> jax.Array:
        """Joint KL over the last axis, ``[...]``."""
        return jnp.sum(self.kl(other), axis=-1)
