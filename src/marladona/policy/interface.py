"""The one calling convention of a policy, and the one place where the two teams' actions are put together.

A *policy* is a pure, jittable function ``policy(key, obs, env_params) -> actions [B, A, ACTION_SIZE]``: a PRNG
key (unused by deterministic policies), the actor :class:`~marladona.env.state.AgentObs` of every slot (each
in its own team frame) and the :class:`~marladona.env.params.EnvParams` the game plays. It returns an action
for every slot; a caller keeps the rows of the team it drives. The heuristic bot
(:func:`marladona.policy.bot.bot_policy`), the training adversaries (:mod:`marladona.train.adversary`), a
checkpoint's :meth:`~marladona.train.checkpoint.Checkpoint.policy`, the demo and the Sim2D bridge all use it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from marladona.env.layout import ACTION_SIZE

Policy = Callable[[jax.Array | None, Any, Any], jax.Array]
"""``(key, obs, env_params) -> actions [B, A, ACTION_SIZE]``."""


def static_policy(key: jax.Array | None, obs: Any, env_params: Any) -> jax.Array:
    """Stand still and never kick: all-zero commands."""
    del key, env_params
    return jnp.zeros(obs.local.shape[:-1] + (ACTION_SIZE,), obs.local.dtype)


def random_policy(key: jax.Array, obs: Any, env_params: Any) -> jax.Array:
    """Uniform random commands in [-1, 1]."""
    del env_params
    return jax.random.uniform(key, obs.local.shape[:-1] + (ACTION_SIZE,), minval=-1.0, maxval=1.0)


def join_teams(blue: jax.Array, red: jax.Array) -> jax.Array:
    """The joint action ``[B, A, K]`` of blue's rows ``[0, M)`` and red's rows ``[M, 2M)``.

    ``red`` holds every slot ``[B, A, K]`` (a policy's output); ``blue`` holds every slot too, or only the blue
    ones ``[B, M, K]`` (e.g. actions sampled for the blue slots alone)."""
    num_blue = red.shape[1] // 2
    if blue.shape[1] not in (num_blue, red.shape[1]):
        raise ValueError(f"join_teams: blue has {blue.shape[1]} rows; expected {num_blue} (blue slots) or "
                         f"{red.shape[1]} (every slot)")
    return jnp.concatenate([blue[:, :num_blue], red[:, num_blue:]], axis=1)


def team_actions(key_blue: jax.Array | None, key_red: jax.Array | None, obs: Any, env_params: Any,
                 blue: Policy, red: Policy) -> jax.Array:
    """The joint action of policy ``blue`` driving the blue team and ``red`` the red one."""
    return join_teams(blue(key_blue, obs, env_params), red(key_red, obs, env_params))
