"""One game as a PettingZoo ``ParallelEnv`` (needs ``pip install 'marladona[adapters]'``).

Agents ``blue_0 .. blue_{n-1}``, and ``red_0 ..`` when no scripted opponent drives red. Each observes its flat
actor observation (:mod:`marladona.adapters.common`, a ``Box`` whose masks are bounded in [0, 1]) and acts with
``Box(-1, 1, (5,))``: ``(v_x, v_y, v_theta, k_x, k_y)`` in its body frame. A goal terminates and the time limit
truncates every agent at once; then ``agents`` is empty until the next ``reset``. ``infos[agent]`` holds this
step's ``events`` (team counts, index 0 = blue: goal, ball_out, pass, ownership_loss, collision), the agent's
``reward_terms`` and the game's ``score``. The jitted step is compiled once per shape and opponent.

    from marladona.adapters.pettingzoo import parallel_env
    env = parallel_env(team_size=3, opponent="bot")
    obs, infos = env.reset(seed=0)
    obs, rewards, terminations, truncations, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
"""

from __future__ import annotations

from typing import Any

from marladona._extras import require

require("pettingzoo", "adapters", "marladona.adapters.pettingzoo")
require("gymnasium", "adapters", "marladona.adapters.pettingzoo")

import jax  # noqa: E402
import numpy as np  # noqa: E402
from gymnasium import spaces  # noqa: E402
from pettingzoo import ParallelEnv  # noqa: E402

from marladona.adapters.common import (  # noqa: E402
    AdapterConfig,
    check_actions,
    observation_bounds,
    reset_games,
    step_games,
)
from marladona.env.layout import ACTION_SIZE  # noqa: E402
from marladona.env.params import EnvParams  # noqa: E402


class SoccerParallelEnv(ParallelEnv):
    """One marladona game; see the module docstring."""

    metadata = {"name": "marladona_soccer_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(self, config: AdapterConfig = AdapterConfig(), env_params: EnvParams | None = None,
                 render_mode: str | None = None, seed: int = 0):
        if render_mode is not None:
            raise ValueError(f"render_mode={render_mode!r} is not supported; allowed: None")
        self.render_mode = None
        self.config = config
        self.env = config.env(auto_reset=False)
        self.env_params = config.params(self.env, env_params)
        m = config.team_size
        self.possible_agents = [f"blue_{i}" for i in range(m)]
        if config.opponent is None:
            self.possible_agents += [f"red_{i}" for i in range(m)]
        self._slot = {agent: i for i, agent in enumerate(self.possible_agents)}  # blue [0, M), red [M, 2M)
        low, high = observation_bounds(self.env.config)
        self._obs_space = {a: spaces.Box(low, high, dtype=np.float32) for a in self.possible_agents}
        self._act_space = {a: spaces.Box(-1.0, 1.0, (ACTION_SIZE,), np.float32) for a in self.possible_agents}
        self._key = jax.random.key(seed)
        self._game = None
        self.agents: list[str] = []

    def observation_space(self, agent: str) -> spaces.Box:
        return self._obs_space[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self._act_space[agent]

    def _observations(self, flat: np.ndarray) -> dict[str, np.ndarray]:
        return {a: flat[0, self._slot[a]] for a in self.agents}

    def reset(self, seed: int | None = None, options: dict | None = None):
        """A fresh game (drawn from ``seed``, else from the adapter's key stream); ``options`` is unused."""
        del options
        if seed is not None:
            self._key = jax.random.key(seed)
        self._key, key = jax.random.split(self._key)
        state, actor, flat = reset_games(key[None], self.env_params, env=self.env)
        self._game = (state, actor)
        self.agents = list(self.possible_agents)
        return self._observations(np.asarray(flat)), {a: {} for a in self.agents}

    def step(self, actions: dict[str, Any]):
        """Advance the game one control step; agents missing from ``actions`` stand still (all zeros)."""
        if not self.agents:
            raise RuntimeError("the game is over (no agents left); call reset() to start a new one")
        unknown = set(actions) - set(self.agents)
        if unknown:
            raise ValueError(f"actions given for agents not in the game: {sorted(unknown)}; agents: {self.agents}")
        joint = np.zeros((1, len(self.possible_agents), ACTION_SIZE), np.float32)
        for agent, act in actions.items():
            joint[0, self._slot[agent]] = check_actions(act, (ACTION_SIZE,), f"actions[{agent!r}]")
        self._key, key = jax.random.split(self._key)
        state, actor, out = step_games(key, *self._game, joint, self.env_params, env=self.env,
                                       opponent=self.config.opponent)
        self._game = (state, actor)
        out = jax.device_get(out)
        agents = self.agents
        obs = self._observations(out["obs"])
        m = self.config.team_size
        rewards = {a: float(out["reward"][0, self._slot[a]]) for a in agents}
        terminated, truncated = bool(out["terminated"][0]), bool(out["truncated"][0])
        events = {k: np.asarray(v[0]).tolist() for k, v in out["events"].items()}
        score = out["score"][0].tolist()
        infos = {a: {"events": events, "score": score,
                     "reward_terms": {k: float(v[0, self._slot[a]]) for k, v in out["reward_terms"].items()},
                     "team": "blue" if self._slot[a] < m else "red"} for a in agents}
        terminations = dict.fromkeys(agents, terminated)
        truncations = dict.fromkeys(agents, truncated)
        if terminated or truncated:
            self.agents = []
        return obs, rewards, terminations, truncations, infos

    def render(self) -> None:
        return None

    def close(self) -> None:
        self._game = None


def parallel_env(team_size: int = 3, opponent: str | None = "bot", *, num_neighbours: int = 3, history: int = 2,
                 env_params: EnvParams | None = None, render_mode: str | None = None,
                 seed: int = 0) -> SoccerParallelEnv:
    """One game of ``team_size`` a side as a PettingZoo ``ParallelEnv``; ``opponent`` drives red (``"bot"``,
    ``"static"``) or None (red's agents are controlled too). ``seed`` starts the key stream used by resets
    without a seed."""
    return SoccerParallelEnv(AdapterConfig(team_size=team_size, opponent=opponent, num_neighbours=num_neighbours,
                                           history=history), env_params=env_params, render_mode=render_mode,
                             seed=seed)
