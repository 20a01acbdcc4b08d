"""Self-play: a buffer of frozen past policies that drive red teams, and the win-rate trigger that fills it.

The buffer holds up to ``SelfPlayConfig.buffer_size`` actor parameter sets, stacked along a leading axis, in
``TrainState.task.selfplay`` (one compiled program whatever the number of entries). A share of the games
(``SelfPlayConfig.share`` of the current stage) is played against the buffer: each such game draws one
filled entry when it starts and its whole red team plays that entry's deterministic actions (the Beta means)
until the game ends; a team never mixes policies. While the buffer is empty those games play the scripted
adversary.

The trigger is the paper's "average win rate against all of its adversaries": the trainee's win rate over the
last ``window`` iterations against each adversary it met (the scripted bot, every buffer entry, and the standing
teams only with ``count_static``), averaged over those adversaries. When it reaches ``trigger_win_rate`` (after
at least ``min_iterations`` iterations since the last addition, from stage ``start_stage`` on), the current actor
is added (a full buffer drops its oldest entry, or the one the trainee beats most often) and the window starts
afresh. The first time it fires, the dense reward terms are switched off for the rest of the run
(``remove_dense``). The public code's
trigger reads a score that is always zero and never fires; here it is fed by the finished games' outcomes.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from marladona.train.config import SelfPlayConfig

STATIC, BOT = 0, 1
"""Adversary columns of the win-rate window: standing teams, the scripted adversary; buffer entry k is 2 + k."""


@struct.dataclass
class SelfPlayState:
    """The buffer, the games' draws and the trigger's window (all zeros in a fresh run)."""

    params: Any
    """Actor parameters of the entries, every leaf ``[buffer_size, ...]`` (unfilled entries are zeros)."""
    count: jax.Array
    """Filled entries, int32 scalar."""
    added: jax.Array
    """Policies added so far, int32 scalar (the oldest entry is ``added % buffer_size`` once full)."""
    opponent: jax.Array
    """Per game, int32 ``[B]``: 1 + the buffer entry its red team plays, 0 for none (the scripted adversary)."""
    iterations: jax.Array
    """Iterations recorded in the window since the last addition, int32 scalar."""
    wins: jax.Array
    """Won games per adversary column (:data:`STATIC`, :data:`BOT`, 2 + entry) of the last ``window``
    iterations, float32 ``[window, 2 + buffer_size]`` (a ring indexed by ``iterations % window``)."""
    games: jax.Array
    """Finished games of the same iterations and columns."""
    dense_off: jax.Array
    """The dense reward terms have been removed (bool scalar; never switched back on)."""


def init_selfplay_state(config: SelfPlayConfig, actor_params: Any, num_games: int) -> SelfPlayState:
    """An empty buffer shaped for ``actor_params``."""
    k = config.buffer_size
    window = jnp.zeros((config.window, 2 + k), jnp.float32)
    return SelfPlayState(params=jax.tree.map(lambda x: jnp.zeros((k,) + x.shape, x.dtype), actor_params),
                         count=jnp.asarray(0, jnp.int32), added=jnp.asarray(0, jnp.int32),
                         opponent=jnp.zeros((num_games,), jnp.int32), iterations=jnp.asarray(0, jnp.int32),
                         wins=window, games=window, dense_off=jnp.asarray(False))


def fill_buffer(state: SelfPlayState, actors: list[Any]) -> SelfPlayState:
    """``state`` with ``actors`` (actor parameter trees shaped like the buffer's entries) in its first entries,
    counted as added policies (``SelfPlayConfig.initial_policies``)."""
    if not actors:
        return state
    stacked = jax.tree.map(lambda *leaves: jnp.stack(leaves), *actors)
    params = jax.tree.map(lambda buf, new: buf.at[:len(actors)].set(new.astype(buf.dtype)), state.params, stacked)
    n = jnp.asarray(len(actors), jnp.int32)
    return state.replace(params=params, count=n, added=n)


def draw_opponents(state: SelfPlayState, key: jax.Array, starting: jax.Array) -> SelfPlayState:
    """Games flagged in ``starting [B]`` draw a filled entry uniformly (0, the scripted adversary, when empty)."""
    entry = jax.random.randint(key, starting.shape, 0, jnp.maximum(state.count, 1))
    fresh = jnp.where(state.count > 0, entry + 1, 0)
    return state.replace(opponent=jnp.where(starting, fresh, state.opponent))


def buffer_actions(state: SelfPlayState, obs: Any, network: Any) -> jax.Array:
    """Deterministic actions ``[G, A, K]`` of each game's drawn entry, for the games of ``obs`` (``[G, A, ...]``)
    and ``state.opponent`` sliced to the same ``G`` games."""
    size = jax.tree.leaves(state.params)[0].shape[0]
    entry = jnp.clip(state.opponent - 1, 0, size - 1)
    per_game = jax.tree.map(lambda x: x[entry], state.params)
    return jax.vmap(lambda p, o: network.deterministic_action({"actor": p}, o))(per_game, obs)


def window_win_rate(state: SelfPlayState, count_static: bool) -> jax.Array:
    """Mean over the adversaries met in the window of the trainee's win rate against each (0 before any game);
    the standing teams (column :data:`STATIC`) are one of them only if ``count_static``."""
    wins, games = jnp.sum(state.wins, axis=0), jnp.sum(state.games, axis=0)
    met = (games > 0) & ((jnp.arange(games.shape[0]) != STATIC) | count_static)
    rates = jnp.where(met, wins / jnp.maximum(games, 1.0), 0.0)
    return jnp.where(jnp.any(met), jnp.sum(rates) / jnp.maximum(jnp.sum(met), 1), 0.0)


def record(state: SelfPlayState, wins: jax.Array, games: jax.Array, window: int) -> SelfPlayState:
    """One iteration's finished games per adversary column into the window."""
    slot = state.iterations % window
    return state.replace(iterations=state.iterations + 1, wins=state.wins.at[slot].set(wins),
                         games=state.games.at[slot].set(games))


def trigger(state: SelfPlayState, config: SelfPlayConfig, active: jax.Array) -> jax.Array:
    """The trigger holds: ``active`` (the stage allows it), a full window of at least ``min_iterations``
    iterations since the last addition, and the average win rate at ``trigger_win_rate`` or above."""
    return (active & (state.iterations >= max(config.window, config.min_iterations))
            & (window_win_rate(state, config.count_static) >= config.trigger_win_rate))


def add_policy(state: SelfPlayState, actor_params: Any, fire: jax.Array, config: SelfPlayConfig) -> SelfPlayState:
    """Where ``fire``: ``actor_params`` into the buffer (a free entry, else the one the replacement rule names)
    and a fresh window. Games already playing keep their draw until they end."""
    k = config.buffer_size
    if config.replacement == "oldest":
        full_slot = state.added % k
    else:  # "easiest": the entry the trainee beat at the highest rate in the window
        wins, games = jnp.sum(state.wins, axis=0)[2:], jnp.sum(state.games, axis=0)[2:]
        full_slot = jnp.argmax(jnp.where(games > 0, wins / jnp.maximum(games, 1.0), -1.0)).astype(jnp.int32)
    slot = jnp.where(state.count < k, state.count, full_slot)
    params = jax.tree.map(lambda buf, new: jnp.where(fire, buf.at[slot].set(new), buf), state.params, actor_params)
    zeros = jnp.zeros_like(state.wins)
    return state.replace(
        params=params, count=jnp.where(fire, jnp.minimum(state.count + 1, k), state.count),
        added=state.added + fire.astype(jnp.int32), iterations=jnp.where(fire, 0, state.iterations),
        wins=jnp.where(fire, zeros, state.wins), games=jnp.where(fire, zeros, state.games))
