"""The blue team against a scripted adversary as Gymnasium environments (needs ``pip install
'marladona[adapters]'``).

* :class:`SoccerEnvGym`: one game, a ``gymnasium.Env`` (passes ``gymnasium.utils.env_checker.check_env``).
* :class:`SoccerVectorEnv`: ``num_envs`` games in one jitted batch, a ``gymnasium.vector.VectorEnv``.

The agent is the whole blue team: observation ``Box [team_size, D]`` (each row one player's flat actor
observation, :mod:`marladona.adapters.common`), action ``Box(-1, 1, [team_size, 5])``, reward the mean of the
players' rewards (each player's own is in ``info["agent_rewards"]``). Red is driven by ``opponent``.

The vector environment resets finished games inside ``step`` (``metadata["autoreset_mode"]`` is
``AutoresetMode.SAME_STEP``): the returned observation of a game that ended is the first of its next game;
``info["final_obs"]`` (an object array, set where ``info["_final_obs"]``) holds the noise-free observation of
its final state, and ``info["final_info"]["score"]`` its final score.
"""

from __future__ import annotations

from typing import Any

from marladona._extras import require

require("gymnasium", "adapters", "marladona.adapters.gymnasium")

import gymnasium  # noqa: E402
import jax  # noqa: E402
import numpy as np  # noqa: E402
from gymnasium import spaces  # noqa: E402
from gymnasium.vector import AutoresetMode, VectorEnv  # noqa: E402
from gymnasium.vector.utils import batch_space  # noqa: E402

from marladona.adapters.common import (  # noqa: E402
    AdapterConfig,
    check_actions,
    observation_bounds,
    reset_games,
    step_games,
)
from marladona.config import check_int  # noqa: E402
from marladona.env.layout import ACTION_SIZE  # noqa: E402
from marladona.env.params import EnvParams  # noqa: E402


class _BlueTeam:
    """The state shared by both environments: the games, the key stream and the jitted reset / step."""

    def _setup(self, config: AdapterConfig, env_params: EnvParams | None, auto_reset: bool, seed: int) -> None:
        if config.opponent is None:
            raise ValueError("AdapterConfig.opponent=None is not allowed here: red needs a scripted opponent "
                             "(use the PettingZoo adapter to control both teams)")
        self.config = config
        self.soccer = config.env(auto_reset=auto_reset)
        self.env_params = config.params(self.soccer, env_params)
        low, high = observation_bounds(self.soccer.config)
        n = config.team_size
        self._team_obs_space = spaces.Box(np.tile(low, (n, 1)), np.tile(high, (n, 1)), dtype=np.float32)
        self._team_act_space = spaces.Box(-1.0, 1.0, (n, ACTION_SIZE), np.float32)
        self._key = jax.random.key(seed)
        self._game: tuple[Any, Any] | None = None

    def _reset_games(self, keys: jax.Array) -> np.ndarray:
        state, actor, flat = reset_games(keys, self.env_params, env=self.soccer)
        self._game = (state, actor)
        return np.asarray(flat)[:, : self.config.team_size]

    def _step_games(self, actions: np.ndarray) -> dict[str, Any]:
        if self._game is None:
            raise RuntimeError("call reset() before step()")
        self._key, key = jax.random.split(self._key)
        state, actor, out = step_games(key, *self._game, actions, self.env_params, env=self.soccer,
                                       opponent=self.config.opponent)
        self._game = (state, actor)
        out = jax.device_get(out)
        n = self.config.team_size
        out["obs"], out["final_obs"] = out["obs"][:, :n], out["final_obs"][:, :n]
        out["agent_rewards"] = out["reward"][:, :n]
        return out


class SoccerEnvGym(_BlueTeam, gymnasium.Env):
    """One game, the blue team as one agent against ``config.opponent``; see the module docstring."""

    metadata = {"render_modes": []}

    def __init__(self, config: AdapterConfig = AdapterConfig(), env_params: EnvParams | None = None,
                 render_mode: str | None = None, seed: int = 0):
        if render_mode is not None:
            raise ValueError(f"render_mode={render_mode!r} is not supported; allowed: None")
        self._setup(config, env_params, auto_reset=False, seed=seed)
        self.observation_space = self._team_obs_space
        self.action_space = self._team_act_space

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """A fresh game (drawn from ``seed``, else from the environment's key stream); ``options`` is unused."""
        super().reset(seed=seed)
        if seed is not None:
            self._key = jax.random.key(seed)
        self._key, key = jax.random.split(self._key)
        return self._reset_games(key[None])[0], {}

    def step(self, action: Any):
        act = check_actions(action, self.action_space.shape, "action")
        out = self._step_games(act[None])
        info = {"agent_rewards": out["agent_rewards"][0], "score": out["score"][0],
                "events": {k: np.asarray(v[0]) for k, v in out["events"].items()}}
        return (out["obs"][0], float(out["agent_rewards"][0].mean()), bool(out["terminated"][0]),
                bool(out["truncated"][0]), info)


class SoccerVectorEnv(_BlueTeam, VectorEnv):
    """``num_envs`` games in one batch (same-step autoreset); see the module docstring."""

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int, config: AdapterConfig = AdapterConfig(), env_params: EnvParams | None = None,
                 seed: int = 0):
        check_int("SoccerVectorEnv.num_envs", num_envs, 1, 1 << 20)
        self.num_envs = num_envs
        self._setup(config, env_params, auto_reset=True, seed=seed)
        self.single_observation_space = self._team_obs_space
        self.single_action_space = self._team_act_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        """Fresh games: ``seed`` an int (one key stream for all), a list of ``num_envs`` ints (one per game) or
        None (continue the key stream); ``options`` is unused."""
        if isinstance(seed, (list, tuple)):
            if len(seed) != self.num_envs:
                raise ValueError(f"reset(seed=...) got {len(seed)} seeds; expected num_envs={self.num_envs}")
            keys = jax.vmap(jax.random.key)(np.asarray(seed, np.uint32))
            self._key = jax.random.fold_in(keys[0], len(seed))
        else:
            if seed is not None:
                self._key = jax.random.key(seed)
            self._key, key = jax.random.split(self._key)
            keys = jax.random.split(key, self.num_envs)
        return self._reset_games(keys), {}

    def step(self, actions: Any):
        act = check_actions(actions, self.action_space.shape, "actions")
        out = self._step_games(act)
        done = out["terminated"] | out["truncated"]
        infos: dict[str, Any] = {"agent_rewards": out["agent_rewards"], "score": out["score"],
                                 "events": out["events"]}
        if done.any():
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(done):
                final_obs[i] = out["final_obs"][i]
            infos.update({"final_obs": final_obs, "_final_obs": done,
                          "final_info": {"score": out["score"], "_score": done}, "_final_info": done})
        return (out["obs"], out["agent_rewards"].mean(axis=1).astype(np.float32), out["terminated"],
                out["truncated"], infos)
