"""What the PettingZoo and Gymnasium adapters share: the flat observation vector, the environment they build and
the jitted reset / step (compiled once per environment shape and opponent, shared by every adapter instance).

The flat observation of one agent is ``local (18) ++ mates (N * 4H) ++ mates_mask (N) ++ opps (N * 4H) ++
opps_mask (N)`` (masks as 0 / 1), the actor observation of docs/architecture.md in the agent's team frame;
:func:`split_observation` turns it back into an :class:`~marladona.env.state.AgentObs` for the GEE policy.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from marladona.config import EnvConfig, check_int
from marladona.env.layout import ACTION_SIZE, LOCAL_SIZE
from marladona.env.params import EnvParams
from marladona.env.soccer import SoccerEnv
from marladona.env.state import AgentObs
from marladona.policy.interface import join_teams
from marladona.train.adversary import ADVERSARIES, get_adversary, is_adversary


@dataclasses.dataclass(frozen=True)
class AdapterConfig:
    """Shape and opponent of the games an adapter plays."""

    team_size: int = 3
    """Players per team (1..11); every game is played at this size."""
    opponent: str | None = "bot"
    """Scripted adversary that drives red (a registered name: ``bot``, ``static``), or None: red is controlled too."""
    num_neighbours: int = 3
    """Closest teammates and opponents each agent observes (1..11)."""
    history: int = 2
    """Time steps of neighbour poses in the observation (1..16)."""

    def __post_init__(self) -> None:
        check_int("AdapterConfig.team_size", self.team_size, 1, 11)
        check_int("AdapterConfig.num_neighbours", self.num_neighbours, 1, 11)
        check_int("AdapterConfig.history", self.history, 1, 16)
        if self.opponent is not None and not is_adversary(self.opponent):
            raise ValueError(f"AdapterConfig.opponent={self.opponent!r} is not a registered adversary; allowed: "
                             f"{sorted(ADVERSARIES)}, several of them joined with '+', or None")

    def env(self, auto_reset: bool) -> SoccerEnv:
        return SoccerEnv(EnvConfig(max_team_size=self.team_size, num_neighbours=self.num_neighbours,
                                   history=self.history, auto_reset=auto_reset))

    def params(self, env: SoccerEnv, env_params: EnvParams | None) -> EnvParams:
        """``env_params`` (default: the environment's defaults) with both teams at ``team_size``, validated."""
        base = env.default_params if env_params is None else env_params
        return base.replace(team_size_min=self.team_size, team_size_max=self.team_size).validate(env.config)

    @property
    def controlled(self) -> int:
        """Agent slots whose actions the caller gives (blue only with an opponent, else both teams)."""
        return self.team_size if self.opponent is not None else 2 * self.team_size


def observation_size(config: EnvConfig) -> int:
    """Length of the flat observation vector of one agent."""
    n, f = config.num_neighbours, 4 * config.history
    return LOCAL_SIZE + 2 * (n * f + n)


def observation_bounds(config: EnvConfig) -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)`` of the flat observation: the masks in [0, 1], everything else unbounded."""
    n, f = config.num_neighbours, 4 * config.history
    low = np.full(observation_size(config), -np.inf, np.float32)
    for start in (LOCAL_SIZE + n * f, LOCAL_SIZE + 2 * n * f + n):
        low[start:start + n] = 0.0
    high = np.where(low == 0.0, 1.0, np.inf).astype(np.float32)
    return low, high


def flat_observation(obs: AgentObs) -> jax.Array:
    """``[..., D]`` flat observation vectors of an ``AgentObs`` (see the module docstring)."""
    lead = obs.local.shape[:-1]
    return jnp.concatenate([obs.local, obs.mates.reshape(lead + (-1,)), obs.mates_mask.astype(jnp.float32),
                            obs.opps.reshape(lead + (-1,)), obs.opps_mask.astype(jnp.float32)], axis=-1)


def split_observation(flat: Any, config: EnvConfig) -> AgentObs:
    """The ``AgentObs`` of flat observation vectors ``[..., D]`` (inverse of :func:`flat_observation`)."""
    flat = jnp.asarray(flat, jnp.float32)
    n, f = config.num_neighbours, 4 * config.history
    if flat.shape[-1] != observation_size(config):
        raise ValueError(f"flat observation has {flat.shape[-1]} entries; this configuration needs "
                         f"{observation_size(config)}")
    lead = flat.shape[:-1]
    cuts = np.cumsum([LOCAL_SIZE, n * f, n, n * f])
    local, mates, mates_mask, opps, opps_mask = jnp.split(flat, cuts, axis=-1)
    return AgentObs(local=local, mates=mates.reshape(lead + (n, f)), mates_mask=mates_mask > 0.5,
                    opps=opps.reshape(lead + (n, f)), opps_mask=opps_mask > 0.5)


@functools.partial(jax.jit, static_argnames=("env",))
def reset_games(keys: jax.Array, params: EnvParams, *, env: SoccerEnv):
    """Fresh games, one per key ``[B]``: ``(state, actor AgentObs, flat observations [B, A, D])``."""
    state, obs = env.reset(keys, params)
    return state, obs.actor, flat_observation(obs.actor)


@functools.partial(jax.jit, static_argnames=("env", "opponent"))
def step_games(key: jax.Array, state: Any, actor_obs: AgentObs, actions: jax.Array, params: EnvParams, *,
               env: SoccerEnv, opponent: str | None):
    """One control step. ``actions [B, C, 5]`` for the controlled slots (blue with an opponent, else all); the
    opponent plays red from the previous actor observation. Returns ``(state, actor AgentObs, out)`` with ``out``
    holding ``obs`` (flat ``[B, A, D]``), ``reward [B, A]``, ``terminated`` / ``truncated [B]``, ``events``,
    ``reward_terms``, ``final_obs`` (flat noise-free observation of the pre-reset state) and ``score [B, 2]``."""
    batch = state.batch_size
    k_adversary, k_env = jax.random.split(key)
    actions = jnp.clip(jnp.asarray(actions, jnp.float32), -1.0, 1.0)
    if opponent is not None:
        actions = join_teams(actions, get_adversary(opponent)(k_adversary, actor_obs, params))
    state_next, obs, reward, terminated, truncated, info = env.step(
        jax.random.split(k_env, batch), state, actions, params)
    out = {"obs": flat_observation(obs.actor), "reward": reward, "terminated": terminated, "truncated": truncated,
           "events": info["events"], "reward_terms": info["reward_terms"],
           "final_obs": flat_observation(info["final_obs"]), "score": info["episode"].score}
    return state_next, obs.actor, out


def check_actions(actions: Any, shape: tuple[int, ...], name: str) -> np.ndarray:
    """``actions`` as float32 of ``shape``, or a ``ValueError`` naming ``name``, the shape and the allowed one."""
    arr = np.asarray(actions, np.float32)
    if arr.shape != shape:
        raise ValueError(f"{name} has shape {arr.shape}; expected {shape} (actions (v_x, v_y, v_theta, k_x, k_y) "
                         f"in [-1, 1], {ACTION_SIZE} per agent)")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains non-finite values; actions must be finite, in [-1, 1]")
    return arr
