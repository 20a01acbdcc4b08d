"""The staged curriculum: training settings that change when the trainee's win rate passes a threshold.

Stage 0 plays the run's ``EnvParams`` as configured. Every time the win rate of the training games over the
last ``StageConfig.window`` iterations reaches ``StageConfig.trigger_win_rate`` (and the current stage has run
at least ``StageConfig.min_iterations`` iterations), or when the stage has run ``StageConfig.max_iterations``
iterations without it, the run moves to the next stage, whose team-size range and
dense-reward multiplier replace those of ``EnvParams`` (and, if given, its share of games against a standing red
team replaces ``TrainConfig.static_share``). This is the paper's "adapt the maximum number of players
according to the policy performance" and its removal of the dense rewards at a win rate, as one mechanism; the
public code's trigger never fires (its logged scores are always zero), so the tests here drive it with real
game outcomes.

The trigger runs inside the jitted training epoch: its state (:class:`StageState`) is part of
``TrainState``, so a resumed run continues it exactly and nothing waits for the host. Games already running
when a stage begins keep their team sizes until their next reset.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from marladona.config import check_int
from marladona.train.config import StageConfig


@struct.dataclass
class StageState:
    """The trigger's state, carried in ``TrainState.stage``."""

    stage: jax.Array
    """Current stage, int32 scalar (0 = the run's ``EnvParams`` as configured)."""
    iterations: jax.Array
    """Iterations played in the current stage, int32 scalar."""
    wins: jax.Array
    """Won training games of the last ``window`` iterations of this stage, float32 ``[window]`` (a ring
    indexed by ``iterations % window``)."""
    games: jax.Array
    """Finished training games of the same iterations, float32 ``[window]``."""


def init_stage_state(config: StageConfig, stage: int = 0) -> StageState:
    """``stage`` (0 to ``config.num_stages``), nothing played."""
    check_int("initial_stage", stage, 0, config.num_stages)
    zeros = jnp.zeros((config.window,), jnp.float32)
    return StageState(stage=jnp.asarray(stage, jnp.int32), iterations=jnp.asarray(0, jnp.int32), wins=zeros,
                      games=zeros)


def stage_params(env_params: Any, stage: jax.Array, config: StageConfig) -> Any:
    """``env_params`` with the team-size range and ``dense_scale`` of ``stage`` (stage 0: unchanged)."""
    if config.num_stages == 0:
        return env_params
    return env_params.replace(
        team_size_min=_pick(env_params.team_size_min, config.team_size_min, stage, config, jnp.int32),
        team_size_max=_pick(env_params.team_size_max, config.team_size_max, stage, config, jnp.int32),
        dense_scale=_pick(env_params.dense_scale, config.dense_scale, stage, config, jnp.float32))


def _pick(base: Any, values: tuple, stage: jax.Array, config: StageConfig, dtype: Any) -> jax.Array:
    """``base`` in stage 0, ``values[k - 1]`` in stage k (looked up by the traced stage index)."""
    return jnp.asarray((base, *values), dtype)[jnp.clip(stage, 0, config.num_stages)]


def stage_static_share(base: float, stage: jax.Array, config: StageConfig) -> float | jax.Array:
    """The share of static-red games in ``stage`` (:meth:`StageConfig.static_shares`); the Python ``base`` when
    every stage has it."""
    shares = config.static_shares(base)
    if len(set(shares)) == 1:
        return base
    return _pick(base, shares[1:], stage, config, jnp.float32)


def window_win_rate(state: StageState) -> jax.Array:
    """Win rate of the training games in the trigger's window (0 before any game finished)."""
    games = jnp.sum(state.games)
    return jnp.where(games > 0, jnp.sum(state.wins) / jnp.maximum(games, 1.0), 0.0)


def advance(state: StageState, wins: jax.Array, games: jax.Array, config: StageConfig) -> StageState:
    """Record one iteration's finished training games and move to the next stage when the trigger holds:
    a full window of this stage's iterations, at least ``min_iterations`` of them, a win rate of at least
    ``trigger_win_rate``, and a stage left to move to; or ``max_iterations`` (when not 0) of this stage played
    without it, and a stage left. A new stage starts with an empty window."""
    return advance_with_reason(state, wins, games, config)[0]


def advance_with_reason(state: StageState, wins: jax.Array, games: jax.Array,
                        config: StageConfig) -> tuple[StageState, jax.Array]:
    """:func:`advance`, and a bool scalar: the run moved on by the stage limit, without the trigger."""
    slot = state.iterations % config.window
    recorded = StageState(stage=state.stage, iterations=state.iterations + 1,
                          wins=state.wins.at[slot].set(wins.astype(jnp.float32)),
                          games=state.games.at[slot].set(games.astype(jnp.float32)))
    won = ((recorded.iterations >= max(config.window, config.min_iterations))
           & (window_win_rate(recorded) >= config.trigger_win_rate))
    timed_out = (recorded.iterations >= config.max_iterations) if config.max_iterations else False
    left = recorded.stage < config.num_stages
    fire = (won | timed_out) & left
    fresh = init_stage_state(config)
    moved = jax.tree.map(lambda new, cont: jnp.where(fire, new, cont), fresh.replace(stage=recorded.stage + 1),
                         recorded)
    return moved, jnp.asarray(timed_out & ~won & left)
