"""What the trainee plays: the interface between PPO and soccer, and the soccer task behind it.

PPO (:mod:`marladona.train.ppo`) knows an environment (``reset`` / ``step``, ``num_agents``; the trainee
drives slots ``[0, num_agents // 2)``), a network and a :class:`Task`. The task owns everything else that
changes during a run: the parameters the games play, the opponents in the other slots, what is counted of
the games and how those counts move the run on. Its state is a pytree carried in ``TrainState.task`` (so it
is jitted with the epoch, checkpointed and resumed exactly); the task object itself is static and hashable.

:class:`SoccerTask` is the soccer training task: the staged curriculum (:mod:`marladona.train.curriculum`),
the mixture of red teams (standing teams, the scripted adversary, frozen past policies of the self-play buffer,
:mod:`marladona.train.selfplay`) and the removal of the dense rewards.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Protocol

import jax
import jax.numpy as jnp
from flax import struct

from marladona.evaluate.metrics import GameResults
from marladona.policy.interface import Policy
from marladona.train import curriculum, selfplay
from marladona.train.config import SelfPlayConfig, StageConfig


class Task(Protocol):
    """The calls PPO makes; every method is pure and jittable (``state`` is the task's pytree)."""

    def init_state(self, params: Any, num_games: int) -> Any:
        """The state of a fresh run (``params``: the trainee's initial parameters)."""

    def env_params(self, state: Any, env_params: Any) -> Any:
        """The parameters this iteration's games play, from the run's ``env_params``."""

    def act_opponents(self, state: Any, key: jax.Array, obs: Any, env_params: Any) -> jax.Array:
        """Actions ``[B, A, K]`` of which PPO uses the opponent rows ``[A // 2, A)``."""

    def observe_step(self, state: Any, key: jax.Array, info: dict, done: jax.Array, mask: jax.Array
                     ) -> tuple[Any, dict[str, jax.Array]]:
        """After one control step (``info`` of ``env.step``, ``done [B]``, trainee ``mask [B, M]``): the new
        state and this step's statistics, summed by PPO over the rollout (and over the devices)."""

    def update(self, state: Any, stats: dict[str, jax.Array], params: Any, env_state: Any, env_params: Any
               ) -> tuple[Any, dict[str, jax.Array]]:
        """After the iteration's update: the next state (``stats``: the rollout's sums, with PPO's
        ``agent_steps`` and ``reward``; ``params``: the updated trainee) and the task's metrics."""

    def minibatch_choice(self, state: Any) -> jax.Array:
        """Index into the minibatch sizes PPO was given (e.g. the current stage), int32 scalar."""

    def desired_kl(self, state: Any, kl: float) -> jax.Array | float:
        """This iteration's KL target of the adaptive learning rate (``kl``: PPOConfig.desired_kl)."""

    def shard_spec(self, split: Any, whole: Any) -> Any:
        """How ``state`` is laid out over the devices of a data-parallel run: a pytree of the state's structure
        (or one spec for all of it) holding ``split`` for per-game arrays, cut along the games with them, and
        ``whole`` for replicated ones. A task without per-game arrays returns ``whole``."""


@struct.dataclass
class SoccerTaskState:
    """:class:`SoccerTask`'s state, ``TrainState.task``."""

    stage: curriculum.StageState
    """The staged curriculum's trigger state."""
    selfplay: selfplay.SelfPlayState
    """The self-play buffer, the games' draws from it, its trigger's window and the dense-reward switch."""


@dataclasses.dataclass(frozen=True)
class SoccerTask:
    """Blue trains against red in soccer games (see the module docstring).

    The first ``ceil(static_share * B)`` games of the batch have a standing red team, the next
    ``ceil(selfplay.share * B)`` play the self-play buffer (each game one drawn entry; the scripted adversary
    while the buffer is empty) and the others play ``adversary``. Game slots never move, so each kind's games
    keep their own curriculum levels; the shares are those of the current stage.
    """

    adversary: Policy
    """The scripted red team (a registered adversary)."""
    stages: StageConfig = StageConfig.off()
    """The staged curriculum."""
    static_share: float = 0.0
    """Share of standing red teams in stage 0 (``stages.static_share`` sets the later stages')."""
    selfplay: SelfPlayConfig = SelfPlayConfig.off()
    """The self-play buffer and its trigger (also the removal of the dense rewards)."""
    network: Any = None
    """The trainee's network (:class:`~marladona.policy.gee.ActorCritic`), which the buffer's entries run."""
    initial_stage: int = 0
    """Curriculum stage a fresh run starts in (0 to ``stages.num_stages``)."""

    @property
    def tracking(self) -> bool:
        """The self-play trigger runs (for the buffer or for the dense-reward removal)."""
        return self.selfplay.buffer_size > 0 or self.selfplay.remove_dense

    @property
    def buffer_on(self) -> bool:
        """Some stage plays games against the buffer."""
        return self.selfplay.buffer_size > 0 and any(s > 0 for s in self._buffer_shares())

    def shard_spec(self, split: Any, whole: Any) -> SoccerTaskState:
        """How the state is laid out over the devices of a data-parallel run: the games' draws are split with
        the games, the rest is replicated."""
        sp = jax.tree.map(lambda _: whole, selfplay.SelfPlayState(
            params=whole, count=0, added=0, opponent=0, iterations=0, wins=0, games=0, dense_off=0))
        return SoccerTaskState(stage=jax.tree.map(lambda _: whole, curriculum.init_stage_state(self.stages)),
                               selfplay=sp.replace(opponent=split))

    def init_state(self, params: Any, num_games: int) -> SoccerTaskState:
        actor = {} if params is None else params["actor"]
        return SoccerTaskState(stage=curriculum.init_stage_state(self.stages, self.initial_stage),
                               selfplay=selfplay.init_selfplay_state(self.selfplay, actor, num_games))

    def env_params(self, state: SoccerTaskState, env_params: Any) -> Any:
        params = curriculum.stage_params(env_params, state.stage.stage, self.stages)
        if self.tracking and self.selfplay.remove_dense:
            params = params.replace(dense_scale=jnp.where(state.selfplay.dense_off, 0.0, params.dense_scale))
        return params

    def desired_kl(self, state: SoccerTaskState, kl: float) -> jax.Array | float:
        """``kl``, or ``selfplay.sparse_desired_kl`` once the dense rewards are removed."""
        sparse = self.selfplay.sparse_desired_kl
        if not (self.tracking and self.selfplay.remove_dense) or sparse is None:
            return kl
        return jnp.where(state.selfplay.dense_off, sparse, kl)

    def static_share_of(self, state: SoccerTaskState) -> float | jax.Array:
        """The current stage's share of standing red teams."""
        return curriculum.stage_static_share(self.static_share, state.stage.stage, self.stages)

    def _buffer_shares(self) -> tuple[float, ...]:
        return tuple(self.selfplay.share_of(k) for k in range(self.stages.num_stages + 1))

    def buffer_share_of(self, state: SoccerTaskState) -> jax.Array:
        """The current stage's share of games against the buffer (``SelfPlayConfig.share``)."""
        stage = jnp.clip(state.stage.stage, 0, self.stages.num_stages)
        return jnp.asarray(self._buffer_shares(), jnp.float32)[stage]

    def _kinds(self, state: SoccerTaskState, games: int) -> tuple[jax.Array, jax.Array]:
        """``(static [B], buffer [B])``: the games whose red team stands still / plays the buffer."""
        g = jnp.arange(games)
        share = self.static_share_of(state)
        n_static = math.ceil(share * games) if isinstance(share, (int, float)) else jnp.ceil(share * games)
        if not self.buffer_on:
            return g < n_static, jnp.zeros((games,), bool)
        n_buffer = jnp.ceil(self.buffer_share_of(state) * games)
        return g < n_static, (g >= n_static) & (g < n_static + n_buffer)

    def act_opponents(self, state: SoccerTaskState, key: jax.Array, obs: Any, env_params: Any) -> jax.Array:
        actions = self.adversary(key, obs, env_params)
        share = self.static_share_of(state)
        if isinstance(share, (int, float)) and share == 0 and not self.buffer_on:
            return actions
        games = actions.shape[0]
        static, buffer = self._kinds(state, games)
        if self.buffer_on:
            actions = jnp.where((buffer & (state.selfplay.opponent > 0))[:, None, None],
                                self._buffer_actions(state, obs, static, games), actions)
        return jnp.where(static[:, None, None], 0.0, actions)

    def _buffer_actions(self, state: SoccerTaskState, obs: Any, static: jax.Array, games: int) -> jax.Array:
        """The buffer entries' actions for the block of games that can play the buffer in any stage (a static
        count of games starting after the standing ones), placed into ``[B, A, K]``."""
        width = min(games, max(math.ceil(s * games) for s in self._buffer_shares()))
        start = jnp.clip(jnp.sum(static.astype(jnp.int32)), 0, games - width)
        block = lambda x: jax.lax.dynamic_slice_in_dim(x, start, width, axis=0)  # noqa: E731
        sp = state.selfplay.replace(opponent=block(state.selfplay.opponent))
        acts = selfplay.buffer_actions(sp, jax.tree.map(block, obs), self.network)
        out = jnp.zeros((games,) + acts.shape[1:], acts.dtype)
        return jax.lax.dynamic_update_slice_in_dim(out, acts, start, axis=0)

    def observe_step(self, state: SoccerTaskState, key: jax.Array, info: dict, done: jax.Array, mask: jax.Array
                     ) -> tuple[SoccerTaskState, dict[str, jax.Array]]:
        stats = game_outcomes(info, done, mask)
        if not self.tracking:
            return state, stats
        games = done.shape[0]
        static, buffer = self._kinds(state, games)
        sp = state.selfplay
        played = buffer & (sp.opponent > 0)
        column = jnp.where(static, selfplay.STATIC, jnp.where(played, 1 + sp.opponent, selfplay.BOT))
        score = info["episode"].score
        columns = 2 + self.selfplay.buffer_size
        stats["selfplay/wins_by"] = jnp.zeros((columns,), jnp.float32).at[column].add(
            (done & (score[:, 0] > score[:, 1])).astype(jnp.float32))
        stats["selfplay/games_by"] = jnp.zeros((columns,), jnp.float32).at[column].add(done.astype(jnp.float32))
        if self.buffer_on:
            sp = selfplay.draw_opponents(sp, key, done & buffer)
        return state.replace(selfplay=sp), stats

    def update(self, state: SoccerTaskState, stats: dict[str, jax.Array], params: Any, env_state: Any,
               env_params: Any) -> tuple[SoccerTaskState, dict[str, jax.Array]]:
        metrics = curriculum_metrics(env_state, env_params)
        metrics["curriculum/stage"] = state.stage.stage.astype(jnp.float32)
        metrics["curriculum/static_share"] = jnp.asarray(self.static_share_of(state), jnp.float32)
        stage, by_limit = curriculum.advance_with_reason(state.stage, stats["wins"], stats["games"], self.stages)
        metrics["curriculum/stage_win_rate"] = curriculum.window_win_rate(stage)
        metrics["curriculum/stage_limit"] = by_limit.astype(jnp.float32)
        sp = state.selfplay
        if self.tracking:
            cfg = self.selfplay
            wins, games = stats["selfplay/wins_by"], stats["selfplay/games_by"]
            sp = selfplay.record(sp, wins, games, cfg.window)
            fire = selfplay.trigger(sp, cfg, state.stage.stage >= cfg.start_stage)
            metrics["selfplay/win_rate"] = selfplay.window_win_rate(sp, cfg.count_static)
            rate = lambda w, g: jnp.where(g > 0, w / jnp.maximum(g, 1.0), jnp.nan)  # noqa: E731
            metrics["selfplay/win_rate_static"] = rate(wins[selfplay.STATIC], games[selfplay.STATIC])
            metrics["selfplay/win_rate_bot"] = rate(wins[selfplay.BOT], games[selfplay.BOT])
            metrics["selfplay/win_rate_buffer"] = rate(jnp.sum(wins[2:]), jnp.sum(games[2:]))
            if cfg.buffer_size > 0:
                sp = selfplay.add_policy(sp, params["actor"], fire, cfg)
            metrics["selfplay/dense_removed_now"] = (fire & ~sp.dense_off & cfg.remove_dense).astype(jnp.float32)
            if cfg.remove_dense:
                sp = sp.replace(dense_off=sp.dense_off | fire)
            metrics["selfplay/added"] = (fire & (cfg.buffer_size > 0)).astype(jnp.float32)
            metrics["selfplay/buffer_size"] = sp.count.astype(jnp.float32)
            # share of the games whose red team plays the buffer in this stage (0 while it is empty)
            metrics["selfplay/share"] = jnp.where(self.buffer_on & (sp.count > 0), self.buffer_share_of(state), 0.0)
            metrics["selfplay/dense_removed"] = sp.dense_off.astype(jnp.float32)
        return state.replace(stage=stage, selfplay=sp), metrics

    def minibatch_choice(self, state: SoccerTaskState) -> jax.Array:
        return jnp.clip(state.stage.stage, 0, self.stages.num_stages)


def game_outcomes(info: dict, done: jax.Array, mask: jax.Array) -> dict[str, jax.Array]:
    """One step's soccer statistics: the outcomes of the games that finished (``info["episode"]``, the pre-reset
    game, counted by :class:`~marladona.evaluate.metrics.GameResults`; sums over games, the duration in control
    steps as ``game_steps``) and the reward terms of the active blue agents (``reward/<term>``)."""
    totals = GameResults.from_stats(info["episode"], 1.0).totals(done)
    stats = {k: totals[k] for k in ("games", "wins", "draws", "losses", "goals_for", "goals_against", "ownership",
                                    "passes", "ownership_losses")}
    stats["game_steps"] = totals["duration_s"]  # control period 1: the duration in control steps
    caught = info["episode"].catches.astype(jnp.float32) * done[:, None].astype(jnp.float32)
    stats["catches_for"], stats["catches_against"] = jnp.sum(caught[:, 0]), jnp.sum(caught[:, 1])
    maskf = mask.astype(jnp.float32)
    num_blue = mask.shape[1]
    for name, term in info["reward_terms"].items():
        stats[f"reward/{name}"] = jnp.sum(term[:, :num_blue] * maskf)
    return stats


def curriculum_metrics(env_state: Any, env_params: Any) -> dict[str, jax.Array]:
    """Where the games stand in the field and ball curricula (means over the games; every device of a
    data-parallel run holds as many games, so the mean of the devices' means is the mean)."""
    field = env_state.field_level
    ball = env_state.ball_level
    top = (field == env_params.field_level_max) & (ball == env_params.ball_level_max)
    return {"curriculum/field_level": jnp.mean(field.astype(jnp.float32)),
            "curriculum/ball_level": jnp.mean(ball.astype(jnp.float32)),
            "curriculum/top_share": jnp.mean(top.astype(jnp.float32))}
