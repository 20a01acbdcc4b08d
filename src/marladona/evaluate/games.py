"""Deterministic games of a trained blue team against a scripted adversary: win / draw / loss and goals.

Blue plays the Beta means of its policy; red plays a registered adversary (``bot``, ``static``). Each of the
``games`` parallel games counts once: its first game from a fresh reset (start positions drawn from the seed),
played until a goal or the time limit.
"""

from __future__ import annotations

import functools
from typing import Any

import jax
import jax.numpy as jnp

from marladona.env.soccer import SoccerEnv
from marladona.policy.gee import ActorCritic
from marladona.policy.interface import join_teams
from marladona.train.adversary import get_adversary
from marladona.train.config import TrainConfig


@functools.partial(jax.jit, static_argnames=("env", "network", "adversary", "num_steps"))
def _play(key_games: jax.Array, params: Any, env_params: Any, field_level: jax.Array, team_size: jax.Array, *,
          env: SoccerEnv, network: ActorCritic, adversary: Any, num_steps: int) -> dict[str, jax.Array]:
    num_games = field_level.shape[0]
    num_blue = env.num_agents // 2
    key_reset, key_run = jax.random.split(key_games)
    state, obs = env.reset(jax.random.split(key_reset, num_games), env_params, field_level=field_level,
                           ball_level=jnp.full((num_games,), env_params.ball_level_max, jnp.int32),
                           team_size=team_size)

    def step(carry, key_step):
        state, obs, finished, score, length = carry
        key_adversary, key_env = jax.random.split(key_step)
        blue = network.deterministic_action(params, jax.tree.map(lambda x: x[:, :num_blue], obs.actor))
        red = adversary(key_adversary, obs.actor, env_params)
        state, obs, _, terminated, truncated, info = env.step(
            jax.random.split(key_env, num_games), state, join_teams(blue, red), env_params)
        first = (terminated | truncated) & ~finished
        score = jnp.where(first[:, None], info["episode"].score, score)
        length = jnp.where(first, info["episode"].length, length)
        return (state, obs, finished | first, score, length), None

    init = (state, obs, jnp.zeros((num_games,), bool), jnp.zeros((num_games, 2), jnp.int32),
            jnp.zeros((num_games,), jnp.int32))
    (_, _, finished, score, length), _ = jax.lax.scan(step, init, jax.random.split(key_run, num_steps))
    return {"finished": finished, "score": score, "length": length}


def evaluate_policy(params: Any, config: TrainConfig, *, opponent: str = "bot", games: int = 100, seed: int = 0,
                    field_level: int | None = None, team_size: int | None = None) -> dict[str, Any]:
    """Play ``games`` games and return ``{"games", "win", "draw", "loss", "win_rate", "goals_for",
    "goals_against", "duration_s", "opponent", "field_level", "team_size"}`` (counts, totals and the mean game
    duration, from blue's point of view).

    ``field_level`` defaults to the highest level of the training params, ``team_size`` (players per team, both
    teams) to ``config.env.max_team_size``; the ball spawns at the top ball-spawn level (``ball_level_max``, the
    centre by default: the paper's "equal" scenario).
    """
    if games < 1:
        raise ValueError(f"games={games} is out of range; allowed >= 1")
    env = SoccerEnv(config.env)
    env_params = config.env_params
    level = env_params.field_level_max if field_level is None else field_level
    size = config.env.max_team_size if team_size is None else team_size
    if not 0 <= level < env_params.num_levels:
        raise ValueError(f"field_level={level} is out of range; allowed 0..{env_params.num_levels - 1}")
    if not 1 <= size <= config.env.max_team_size:
        raise ValueError(f"team_size={size} is out of range; allowed 1..{config.env.max_team_size}")
    out = _play(jax.random.PRNGKey(seed), params, env_params, jnp.full((games,), level, jnp.int32),
                jnp.full((games, 2), size, jnp.int32), env=env, network=ActorCritic(config.network),
                adversary=get_adversary(opponent), num_steps=env.max_steps(env_params) + 1)
    out = jax.device_get(out)
    if not out["finished"].all():
        raise RuntimeError("some games did not finish within the time limit; this is a bug")
    score = out["score"]
    control_dt = env.control_dt(env_params)
    return {
        "games": int(games),
        "win": int((score[:, 0] > score[:, 1]).sum()),
        "draw": int((score[:, 0] == score[:, 1]).sum()),
        "loss": int((score[:, 0] < score[:, 1]).sum()),
        "win_rate": float((score[:, 0] > score[:, 1]).mean()),
        "goals_for": int(score[:, 0].sum()),
        "goals_against": int(score[:, 1].sum()),
        "duration_s": float(out["length"].mean() * control_dt),
        "opponent": opponent,
        "field_level": int(level),
        "team_size": int(size),
    }
