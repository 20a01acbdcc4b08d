"""Registry of the scripted adversaries that can drive the red team.

An adversary is a pure, jittable function ``(key_adversary, obs, env_params) -> actions [B, A, 5]`` over the
actor observation of *all* slots (each slot in its own team frame); training and evaluation use the red rows
``[M, 2M)``. Adding one is one :func:`register_adversary` call.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

Adversary = Callable[[jax.Array, Any, Any], jax.Array]

ADVERSARIES: dict[str, Adversary] = {}
"""Name -> adversary function."""


def register_adversary(name: str, fn: Adversary) -> Adversary:
    """Add ``fn`` under ``name`` (names are unique)."""
    if name in ADVERSARIES:
        raise ValueError(f"adversary {name!r} is already registered")
    ADVERSARIES[name] = fn
    return fn


def get_adversary(name: str) -> Adversary:
    """The adversary registered under ``name``; the error lists the known names."""
    try:
        return ADVERSARIES[name]
    except KeyError:
        raise ValueError(f"unknown adversary {name!r}; known: {sorted(ADVERSARIES)}") from None


def static_adversary(key_adversary: jax.Array, obs: Any, env_params: Any) -> jax.Array:
    """Stand still and never kick: all-zero commands."""
    del key_adversary, env_params
    return jnp.zeros(obs.local.shape[:-1] + (5,), obs.local.dtype)


def bot_adversary(key_adversary: jax.Array, obs: Any, env_params: Any) -> jax.Array:
    """The role-based heuristic bot (:func:`marladona.policy.bot.bot_policy`)."""
    del key_adversary, env_params
    from marladona.policy.bot import bot_policy

    return bot_policy(obs)


register_adversary("static", static_adversary)
register_adversary("bot", bot_adversary)


@dataclasses.dataclass(frozen=True)
class StaticShare:
    """``adversary`` in all games but the first ``ceil(share * B)`` of the batch, whose red team stands still.

    Game slots never move in a batch, so those games are static for the whole run (each with its own
    curriculum levels). This mirrors what the public MARLadona code trains against in practice: its red team
    plays the untrained initial policy, whose deterministic Beta means are close to all-zero commands.
    """

    adversary: Adversary
    share: float | jax.Array
    """A Python float, or a traced scalar (the share of the current stage, :mod:`marladona.train.curriculum`)."""

    def __call__(self, key_adversary: jax.Array, obs: Any, env_params: Any) -> jax.Array:
        actions = self.adversary(key_adversary, obs, env_params)
        games = actions.shape[0]
        count = (math.ceil(self.share * games) if isinstance(self.share, (int, float))
                 else jnp.ceil(self.share * games))
        static = jnp.arange(games) < count
        return jnp.where(static[:, None, None], 0.0, actions)
