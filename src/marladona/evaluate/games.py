"""Deterministic games of a trained blue team against an adversary, at any team size and in any scenario.

Blue plays the Beta means of its policy. Red plays a scripted adversary (``bot``, ``static``) or a checkpoint
(``self``: the same parameters; any other checkpoint directory), also deterministically. Each of the ``games``
parallel games counts once: its first game from a fresh reset (start positions drawn from the seed), played
until a goal or the time limit. The same seed gives the same games.

:func:`play_games` returns the games as a :class:`~marladona.evaluate.metrics.GameResults`;
:func:`record_games` also returns every step's poses, ball, owner and score (:class:`Recording`) for the
pictures and replays of :mod:`marladona.viz`.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from marladona.env.soccer import SoccerEnv
from marladona.evaluate.metrics import GameResults, outcome_counts
from marladona.evaluate.scenarios import PlayConfig, Scenario, play_env
from marladona.policy.gee import ActorCritic
from marladona.policy.interface import join_teams
from marladona.train.adversary import ADVERSARIES, get_adversary, is_adversary
from marladona.train.config import TrainConfig


@dataclasses.dataclass(frozen=True)
class Opponent:
    """The red team of a game: a scripted adversary, a checkpoint or an external Sim2D team."""

    name: str
    """Label in tables and figures (``bot``, ``static``, ``self``, ``sim2d`` or the checkpoint's path)."""
    kind: str
    """``scripted``, ``checkpoint`` or ``sim2d``."""
    checkpoint: str = ""
    """``kind == "checkpoint"``: the checkpoint (or run) directory; empty for ``self``."""


def parse_opponents(text: str) -> list[Opponent]:
    """``"bot,self,sim2d,runs/x/checkpoint_000100"`` -> opponents. A name that is neither a registered
    adversary, ``self`` nor ``sim2d`` must be an existing checkpoint or run directory."""
    out = []
    for name in dict.fromkeys(n.strip() for n in text.split(",") if n.strip()):
        if is_adversary(name):
            out.append(Opponent(name, "scripted"))
        elif name == "self":
            out.append(Opponent("self", "checkpoint"))
        elif name == "sim2d":
            out.append(Opponent("sim2d", "sim2d"))
        elif Path(name).is_dir():
            out.append(Opponent(name, "checkpoint", name))
        else:
            raise ValueError(f"opponents: {name!r} is not an adversary ({sorted(ADVERSARIES)}), 'self', 'sim2d' "
                             f"or a checkpoint directory")
    if not out:
        raise ValueError(f"opponents={text!r} is empty")
    return out


@dataclasses.dataclass(frozen=True)
class Recording:
    """Every step of ``B`` recorded games (world frame, SI units); frame 0 is the reset state."""

    pose: np.ndarray        # [T, B, A, 3]
    ball: np.ndarray        # [T, B, 2]
    owner: np.ndarray       # [T, B] agent slot owning the ball, -1 if none
    score: np.ndarray       # [T, B, 2]
    active: np.ndarray      # [B, A]
    length: np.ndarray      # [B] control steps until the game ended (frames 0..length are the game)
    field: np.ndarray       # [B, 3] half length, half width, half goal width (m)
    control_dt: float


def _red_actions(key, obs, red_params, env_params, red_network, adversary):
    """Red's policy on every slot (``join_teams`` keeps the red rows)."""
    if red_network is not None:
        return red_network.deterministic_action(red_params, obs.actor)
    return adversary(key, obs.actor, env_params)


Probe = Callable[[Any, Any, jax.Array], Any]
"""``probe(dist, state, finished) -> pytree``: what :func:`probe_games` reads at every step, from blue's action
distribution (``[B, blue agents, action_size]``), the state before the step and the ``[B]`` games already over."""


@functools.partial(jax.jit, static_argnames=("env", "network", "red_network", "adversary", "num_steps", "record",
                                             "probe"))
def _play(key_games: jax.Array, params: Any, red_params: Any, env_params: Any, team_size: jax.Array,
          field_level: jax.Array, *, env: SoccerEnv, network: ActorCritic, red_network: ActorCritic | None,
          adversary: Any, num_steps: int, record: bool, probe: Probe | None = None):
    num_games = team_size.shape[0]
    num_blue = env.num_agents // 2
    key_reset, key_run = jax.random.split(key_games)
    state, obs = env.reset(jax.random.split(key_reset, num_games), env_params, field_level=field_level,
                           ball_level=jnp.full((num_games,), env_params.ball_level_max, jnp.int32),
                           team_size=team_size)

    def frame(state):
        return (state.pose, state.ball_pos, state.owner, state.stats.score)

    def step(carry, key_step):
        state, obs, finished, stats = carry
        key_adversary, key_env = jax.random.split(key_step)
        dist = network.distribution(params, jax.tree.map(lambda x: x[:, :num_blue], obs.actor))
        probed = None if probe is None else probe(dist, state, finished)
        blue = dist.mean()  # ActorCritic.deterministic_action
        red = _red_actions(key_adversary, obs, red_params, env_params, red_network, adversary)
        state, obs, _, terminated, truncated, info = env.step(
            jax.random.split(key_env, num_games), state, join_teams(blue, red), env_params)
        first = (terminated | truncated) & ~finished
        stats = jax.tree.map(lambda new, old: jnp.where(first.reshape((-1,) + (1,) * (new.ndim - 1)), new, old),
                             info["episode"], stats)
        return (state, obs, finished | first, stats), (frame(state) if record else None, probed)

    init = (state, obs, jnp.zeros((num_games,), bool), state.stats)
    (_, _, finished, stats), (frames, probed) = jax.lax.scan(step, init, jax.random.split(key_run, num_steps))
    if record:
        frames = jax.tree.map(lambda f, x: jnp.concatenate([f[None], x]), frame(state), frames)
    return finished, stats, frames, state.active, jnp.stack(env.geometry(field_level, env_params), -1), probed


def _setup(config: TrainConfig, team_size: int | None, scenario: Scenario | None, field_level: int | None,
           play: PlayConfig):
    size = config.env.max_team_size if team_size is None else team_size
    env_cfg, env_params = play_env(config.env, config.env_params, size, scenario, play)
    level = env_params.field_level_max if field_level is None else field_level
    if not 0 <= level < env_params.num_levels:
        raise ValueError(f"field_level={level} is out of range; allowed 0..{env_params.num_levels - 1}")
    return SoccerEnv(env_cfg), env_params, size, level


def _run(params: Any, config: TrainConfig, opponent: str | Opponent, games: int, seed: int,
         field_level: int | None, team_size: int | None, scenario: Scenario | None, play: PlayConfig,
         record: bool, red_params: Any = None, red_config: TrainConfig | None = None, probe: Probe | None = None):
    if games < 1:
        raise ValueError(f"games={games} is out of range; allowed >= 1")
    opp = opponent if isinstance(opponent, Opponent) else parse_opponents(opponent)[0]
    env, env_params, size, level = _setup(config, team_size, scenario, field_level, play)
    red_network, adversary = None, None
    if opp.kind == "sim2d":
        raise ValueError("a Sim2D opponent plays through marladona.sim2d.evaluate.run_sim2d_games")
    if opp.kind == "scripted":
        adversary = get_adversary(opp.name)
    elif opp.checkpoint and red_params is None:
        from marladona.train.checkpoint import load_checkpoint

        red_params, red_config = load_checkpoint(opp.checkpoint)
    if opp.kind == "checkpoint":
        red_params = params if red_params is None else red_params
        red_network = ActorCritic((red_config or config).network)
    finished, stats, frames, active, field, probed = _play(
        jax.random.PRNGKey(seed), params, red_params, env_params, jnp.full((games, 2), size, jnp.int32),
        jnp.full((games,), level, jnp.int32), env=env, network=ActorCritic(config.network),
        red_network=red_network, adversary=adversary, num_steps=env.max_steps(env_params) + 1, record=record,
        probe=probe)
    if not bool(jax.device_get(finished).all()):
        raise RuntimeError("some games did not finish within the time limit; this is a bug")
    dt = float(env.control_dt(env_params))
    results = GameResults.from_stats(stats, dt).to_numpy()
    if probe is not None:
        return results, jax.device_get(probed)
    if not record:
        return results, None
    pose, ball, owner, score = (np.asarray(x) for x in jax.device_get(frames))
    rec = Recording(pose=pose, ball=ball, owner=owner, score=score, active=np.asarray(active),
                    length=np.asarray(stats.length), field=np.asarray(field), control_dt=dt)
    return results, rec


def play_games(params: Any, config: TrainConfig, *, opponent: str | Opponent = "bot", games: int = 100,
               seed: int = 0, field_level: int | None = None, team_size: int | None = None,
               scenario: Scenario | None = None, play: PlayConfig = PlayConfig(), red_params: Any = None,
               red_config: TrainConfig | None = None) -> GameResults:
    """Play ``games`` games of ``params`` (blue) against ``opponent`` and return them.

    ``team_size`` (players per team, both teams, 1..11) defaults to the trained maximum, ``field_level`` to the
    highest level of the training params; ``scenario`` sets the ball's spawn (``None``: the checkpoint's top
    ball-spawn level, the centre by default). ``red_params`` / ``red_config`` give a checkpoint opponent's
    parameters directly (instead of loading ``opponent.checkpoint``).
    """
    return _run(params, config, opponent, games, seed, field_level, team_size, scenario, play, False,
                red_params, red_config)[0]


def record_games(params: Any, config: TrainConfig, *, opponent: str | Opponent = "bot", games: int = 1,
                 seed: int = 0, field_level: int | None = None, team_size: int | None = None,
                 scenario: Scenario | None = None, play: PlayConfig = PlayConfig()
                 ) -> tuple[GameResults, Recording]:
    """:func:`play_games` that also returns every step of the games."""
    return _run(params, config, opponent, games, seed, field_level, team_size, scenario, play, True)


def probe_games(params: Any, config: TrainConfig, probe: Probe, *, opponent: str | Opponent = "bot",
                games: int = 100, seed: int = 0, field_level: int | None = None, team_size: int | None = None,
                scenario: Scenario | None = None, play: PlayConfig = PlayConfig()) -> tuple[GameResults, Any]:
    """:func:`play_games` that also applies ``probe`` (:data:`Probe`, hashable: it is a static argument of the
    compiled game loop, so pass the same function object to reuse the compilation) at every step and returns
    its outputs stacked over the steps (leading axis ``T``, host arrays). The games are the same as
    :func:`play_games`'s for the same arguments."""
    return _run(params, config, opponent, games, seed, field_level, team_size, scenario, play, False,
                probe=probe)


def evaluate_policy(params: Any, config: TrainConfig, *, opponent: str = "bot", games: int = 100, seed: int = 0,
                    field_level: int | None = None, team_size: int | None = None) -> dict[str, Any]:
    """:func:`play_games` summarised as ``{"games", "win", "draw", "loss", "win_rate", "goals_for",
    "goals_against", "duration_s", "opponent", "field_level", "team_size"}`` (counts, totals and the mean game
    duration, from blue's point of view), the ball spawned at the checkpoint's top ball-spawn level."""
    results = play_games(params, config, opponent=opponent, games=games, seed=seed, field_level=field_level,
                         team_size=team_size)
    out: dict[str, Any] = outcome_counts(results)
    level = config.env_params.field_level_max if field_level is None else field_level
    out.update(win_rate=out["win"] / out["games"], duration_s=float(np.mean(results.duration_s)),
               opponent=opponent, field_level=int(level),
               team_size=int(config.env.max_team_size if team_size is None else team_size))
    return out
