"""GEE actor-critic: global entity encoders over the neighbour sets, then MLP heads.

For every observed neighbour the *expanded observation* ``neighbour ++ local`` goes through an encoder shared by
all neighbours of one entity type (teammates, opponents); masked max-pooling over each type gives a fixed-size,
permutation-invariant code that does not depend on how many neighbours are present. The two codes are
concatenated with the local observation and fed to an MLP.

* **Actor**: the MLP outputs ``(alpha, beta)`` for each action component (``ACTION_SIZE`` by default);
  ``alpha, beta = softplus(z) + 1``.
  This departs from the public code, which uses a plain softplus: with the ``+ 1`` every Beta is unimodal (or
  flat) with a bounded density, so log-probabilities and entropies stay finite at the action bounds and the
  policy cannot collapse onto an edge of [-1, 1] with an unbounded density. The price: the flat ``Beta(1, 1)``,
  the family's entropy maximum, lies at ``z -> -inf``, where softplus's gradient ``sigmoid(z)`` vanishes. Logits
  that drift there (pushed by the entropy bonus, or by advantages that give no direction) stop learning, and the
  mean action of a flat Beta is 0: in deterministic play the agent stands still. PPO's saturation penalty
  (``PPOConfig.saturation_coef``, ``logit_floor``) keeps ``z`` above a floor where the gradient lives.
* **Critic**: the same architecture with one output (the value) on the critic observation (CTDE: the critic
  sees the noise-free observation; the actor sees its own noisy one).
* **Encoders are not shared between actor and critic** (the public code shares one): the value loss, whose
  targets are in units of ``w_score * reward_scale`` per goal, would otherwise dominate the encoder's gradient
  and move the policy's features; separate networks also let a deployed actor carry only its own parameters.
  The compute is the same either way, since the actor and critic see different (noisy / noise-free) inputs.

Implementation detail (exact, not an approximation): the encoder's first layer ``W [n; l] + b`` on the
concatenation is computed as ``W_n n + (W_l l + b)``, the local part once per agent and broadcast over the
neighbours, which saves most of the first layer's work. When no neighbour of a type is present the pooled code
is a learned vector (``empty_code``), so no ``-inf`` or NaN ever enters the MLP.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Protocol

import flax.linen as nn
import jax
import jax.numpy as jnp

from marladona.config import check_int
from marladona.env.layout import ACTION_SIZE
from marladona.policy.distribution import Beta


class EntityObs(Protocol):
    """What the network reads from an observation (``marladona.env`` ``AgentObs``)."""

    local: jax.Array  # [..., L]
    mates: jax.Array  # [..., N, F]
    mates_mask: jax.Array  # [..., N] bool
    opps: jax.Array  # [..., N, F]
    opps_mask: jax.Array  # [..., N] bool


@dataclasses.dataclass(frozen=True)
class NetworkConfig:
    """Layer sizes of the GEE actor and critic (paper Table 2)."""

    encoder_hidden: tuple[int, ...] = (64, 32)
    """Hidden layer widths of each entity encoder (ELU after each)."""
    encoder_features: int = 16
    """Width of the encoder output, the pooled code per entity type (no activation)."""
    mlp_hidden: tuple[int, ...] = (128, 128, 128)
    """Hidden layer widths of the policy and of the value MLP (ELU after each)."""
    actor_output_scale: float = 0.01
    """Initial weight scale of the actor's output layer: small, so every action starts near
    ``Beta(softplus(0) + 1, softplus(0) + 1)``, broad and centred."""

    def __post_init__(self) -> None:
        if len(self.encoder_hidden) < 1:
            raise ValueError(f"NetworkConfig.encoder_hidden={self.encoder_hidden!r} needs at least one layer")
        for i, w in enumerate(self.encoder_hidden):
            check_int(f"NetworkConfig.encoder_hidden[{i}]", w, 1, 4096)
        check_int("NetworkConfig.encoder_features", self.encoder_features, 1, 4096)
        for i, w in enumerate(self.mlp_hidden):
            check_int(f"NetworkConfig.mlp_hidden[{i}]", w, 1, 4096)
        if not 0.0 < float(self.actor_output_scale) <= 10.0:
            raise ValueError(f"NetworkConfig.actor_output_scale={self.actor_output_scale!r} is outside the "
                             "allowed range (0, 10]")


def elu(x: jax.Array) -> jax.Array:
    """ELU (alpha = 1) as ``where(x > 0, x, exp(min(x, 0)) - 1)``: the same function as ``jax.nn.elu`` to within
    float32 rounding near 0, several times faster on CPU than its ``expm1`` form."""
    return jnp.where(x > 0, x, jnp.exp(jnp.minimum(x, 0.0)) - 1.0)


class EntityEncoder(nn.Module):
    """Shared encoder over ``neighbour ++ local`` and masked max-pooling over the neighbours of one type."""

    hidden: tuple[int, ...]
    features: int

    @nn.compact
    def __call__(self, neighbours: jax.Array, mask: jax.Array, local: jax.Array) -> jax.Array:
        """``neighbours [..., N, F]``, ``mask [..., N]`` (True = present), ``local [..., L]``
        -> pooled code ``[..., features]``."""
        neighbour_in = nn.Dense(self.hidden[0], use_bias=False, name="neighbour_in")
        layers = [nn.Dense(w, name=f"hidden_{i + 1}") for i, w in enumerate(self.hidden[1:])]
        out = nn.Dense(self.features, name="out")
        local_part = nn.Dense(self.hidden[0], name="local_in")(local)
        # The neighbour loop is unrolled (N is small and static): every layer is a plain 2-D matmul and the
        # pooling an element-wise maximum, which is markedly faster on CPU than [..., N, F] tensors.
        pooled = None
        for j in range(neighbours.shape[-2]):
            h = elu(neighbour_in(neighbours[..., j, :]) + local_part)
            for layer in layers:
                h = elu(layer(h))
            code = jnp.where(mask[..., j, None], out(h), jnp.finfo(h.dtype).min)
            pooled = code if pooled is None else jnp.maximum(pooled, code)
        empty = self.param("empty_code", nn.initializers.zeros, (self.features,), pooled.dtype)
        return jnp.where(jnp.any(mask, axis=-1, keepdims=True), pooled, empty)


class GEENetwork(nn.Module):
    """Teammate and opponent encoders, concatenated with the local observation, then an MLP."""

    config: NetworkConfig
    outputs: int
    output_scale: float = 1.0

    @nn.compact
    def __call__(self, local, mates, mates_mask, opps, opps_mask) -> jax.Array:
        cfg = self.config
        mate_code = EntityEncoder(cfg.encoder_hidden, cfg.encoder_features, name="mates_encoder")(
            mates, mates_mask, local)
        opp_code = EntityEncoder(cfg.encoder_hidden, cfg.encoder_features, name="opps_encoder")(
            opps, opps_mask, local)
        x = jnp.concatenate([local, mate_code, opp_code], axis=-1)
        for i, width in enumerate(cfg.mlp_hidden):
            x = elu(nn.Dense(width, name=f"mlp_{i}")(x))
        init = nn.initializers.variance_scaling(self.output_scale ** 2, "fan_in", "truncated_normal")
        return nn.Dense(self.outputs, kernel_init=init, name="head")(x)


def _fields(obs: EntityObs) -> tuple[jax.Array, ...]:
    return obs.local, obs.mates, obs.mates_mask, obs.opps, obs.opps_mask


class ActorCritic:
    """The GEE actor and critic with a functional interface over ``params = {"actor": ..., "critic": ...}``.

    All methods accept observations with any leading shape (e.g. ``[B, M]`` agents) and are jittable.
    """

    def __init__(self, config: NetworkConfig = NetworkConfig(), action_size: int = ACTION_SIZE):
        self.config = config
        self.action_size = action_size
        """Action components (the soccer action's ``ACTION_SIZE`` by default)."""
        self.actor_net = GEENetwork(config, 2 * action_size, config.actor_output_scale)
        self.critic_net = GEENetwork(config, 1)

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, ActorCritic) and other.config == self.config
                and other.action_size == self.action_size)

    def __hash__(self) -> int:  # usable as a static jit argument
        return hash((self.config, self.action_size))

    def init(self, key_init: jax.Array, obs: EntityObs) -> dict[str, Any]:
        """Fresh parameters for observations shaped like ``obs`` (only the trailing sizes matter)."""
        key_actor, key_critic = jax.random.split(key_init)
        return {"actor": self.actor_net.init(key_actor, *_fields(obs))["params"],
                "critic": self.critic_net.init(key_critic, *_fields(obs))["params"]}

    def logits(self, params: dict[str, Any], obs: EntityObs) -> jax.Array:
        """The actor's outputs ``z [..., 2 * action_size]`` before the link: ``alpha = softplus(z[..., :D]) + 1``,
        ``beta = softplus(z[..., D:]) + 1`` (``D = action_size``)."""
        return self.actor_net.apply({"params": params["actor"]}, *_fields(obs))

    def beta_from_logits(self, z: jax.Array) -> Beta:
        """``Beta(softplus(z) + 1)`` split into ``alpha`` and ``beta`` (see :meth:`logits`)."""
        conc = jax.nn.softplus(z) + 1.0
        return Beta(alpha=conc[..., :self.action_size], beta=conc[..., self.action_size:])

    def distribution(self, params: dict[str, Any], obs: EntityObs) -> Beta:
        """Action distribution ``Beta(alpha, beta)`` with ``alpha, beta >= 1``, each ``[..., action_size]``."""
        return self.beta_from_logits(self.logits(params, obs))

    def value(self, params: dict[str, Any], obs: EntityObs) -> jax.Array:
        """State value ``[...]`` from the critic observation."""
        return self.critic_net.apply({"params": params["critic"]}, *_fields(obs))[..., 0]

    def act(self, params: dict[str, Any], obs: EntityObs, key_action: jax.Array) -> tuple[jax.Array, jax.Array]:
        """Sampled actions ``[..., action_size]`` in [-1, 1] and their joint log-probability ``[...]``."""
        dist = self.distribution(params, obs)
        action = dist.sample(key_action)
        return action, dist.log_prob_sum(action)

    def deterministic_action(self, params: dict[str, Any], obs: EntityObs) -> jax.Array:
        """The distribution's mean ``[..., action_size]`` (as the public code's inference action)."""
        return self.distribution(params, obs).mean()
