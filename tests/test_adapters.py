"""PettingZoo and Gymnasium adapters: the libraries' own API checkers, a 1,000-step random rollout, the flat
observation, same-step autoreset of the vector environment, and the optional-extra packaging."""

from __future__ import annotations

import importlib
import subprocess
import sys
import warnings

import jax
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode
from pettingzoo.test import parallel_api_test, parallel_seed_test

from marladona.adapters.common import (
    AdapterConfig,
    flat_observation,
    observation_size,
    reset_games,
    split_observation,
)
from marladona.adapters.gymnasium import SoccerEnvGym, SoccerVectorEnv
from marladona.adapters.pettingzoo import parallel_env

EXTRAS = ("onnx", "onnxruntime", "pettingzoo", "gymnasium", "marladona.export", "marladona.adapters")


def test_import_marladona_imports_no_extra():
    code = ("import sys, marladona; bad = [m for m in sys.modules if m.split('.')[0] in {extras!r} or "
            "m.startswith(('marladona.export', 'marladona.adapters'))]; assert not bad, bad").format(
        extras=("onnx", "onnxruntime", "pettingzoo", "gymnasium"))
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr


@pytest.mark.parametrize("module, blocked, extra", [("marladona.adapters.pettingzoo", "pettingzoo", "adapters"),
                                                    ("marladona.adapters.gymnasium", "gymnasium", "adapters")])
def test_missing_extra_names_the_install(module, blocked, extra, monkeypatch):
    monkeypatch.setitem(sys.modules, blocked, None)  # makes "import <blocked>" fail
    monkeypatch.delitem(sys.modules, module)
    with pytest.raises(ImportError, match=rf"pip install 'marladona\[{extra}\]'"):
        importlib.import_module(module)


def test_missing_onnx_names_the_install(monkeypatch):
    from marladona.export import build_actor_model

    monkeypatch.setitem(sys.modules, "onnx", None)
    with pytest.raises(ImportError, match=r"pip install 'marladona\[onnx\]'"):
        build_actor_model({})


def test_parallel_api():
    env = parallel_env(team_size=3, opponent="bot")
    assert env.possible_agents == ["blue_0", "blue_1", "blue_2"]
    assert env.observation_space("blue_0").shape == (observation_size(env.env.config),)
    assert env.action_space("blue_1").shape == (5,)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the API test reports its findings as warnings
        parallel_api_test(env, num_cycles=1000)


def test_parallel_seed_both_teams():
    env = parallel_env(team_size=3, opponent=None)
    assert env.possible_agents == [f"{t}_{i}" for t in ("blue", "red") for i in range(3)]
    parallel_seed_test(lambda: parallel_env(team_size=3, opponent=None))
    a, _ = env.reset(seed=5)
    b, _ = env.reset(seed=6)
    assert not np.array_equal(a["blue_0"], b["blue_0"])


def test_random_rollout_1000_steps():
    env = parallel_env(team_size=3, opponent="bot")
    obs, _ = env.reset(seed=0)
    for agent in env.possible_agents:
        env.action_space(agent).seed(1)
    games, goals, total = 0, 0, 0.0
    for _ in range(1000):
        if not env.agents:
            obs, _ = env.reset()
        obs, rewards, terminations, truncations, infos = env.step(
            {a: env.action_space(a).sample() for a in env.agents})
        assert all(np.isfinite(r) for r in rewards.values())
        assert all(env.observation_space(a).contains(o) for a, o in obs.items())
        total += sum(rewards.values())
        info = infos["blue_0"]
        assert set(info["events"]) == {"goal", "ball_out", "pass", "ownership_loss", "collision"}
        assert np.isclose(sum(info["reward_terms"].values()), rewards["blue_0"], rtol=1e-5, atol=1e-6)
        goals += sum(info["events"]["goal"])
        if terminations["blue_0"] or truncations["blue_0"]:
            games += 1
            assert terminations["blue_0"] == (sum(info["score"]) > 0)
            assert env.agents == []
    assert games >= 2 and np.isfinite(total)
    with pytest.raises(ValueError, match=r"actions\['blue_0'\] has shape \(4,\)"):
        if not env.agents:
            env.reset()
        env.step({"blue_0": np.zeros(4)})


def test_flat_observation_round_trip():
    config = AdapterConfig(team_size=3)
    env = config.env(auto_reset=False)
    _, actor, flat = reset_games(jax.random.split(jax.random.key(0), 1), config.params(env, None), env=env)
    assert flat.shape == (1, 6, observation_size(env.config))
    back = split_observation(flat, env.config)
    for name in ("local", "mates", "mates_mask", "opps", "opps_mask"):
        np.testing.assert_array_equal(np.asarray(getattr(back, name)), np.asarray(getattr(actor, name)))
    np.testing.assert_array_equal(np.asarray(flat_observation(back)), np.asarray(flat))


def test_gymnasium_check_env():
    env = SoccerEnvGym(AdapterConfig(team_size=3, opponent="bot"))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    # The only findings allowed: the unbounded observation entries (positions, velocities) are unbounded.
    assert all("infinity" in str(w.message) for w in caught), [str(w.message) for w in caught]
    obs, _ = env.reset(seed=3)
    assert obs.shape == env.observation_space.shape == (3, observation_size(env.soccer.config))
    obs2, reward, terminated, truncated, info = env.step(np.zeros((3, 5), np.float32))
    assert np.isclose(reward, info["agent_rewards"].mean()) and not (terminated or truncated)
    with pytest.raises(ValueError, match="opponent=None"):
        SoccerEnvGym(AdapterConfig(opponent=None))


def test_vector_env_same_step_autoreset():
    short = AdapterConfig(team_size=3).env(True).default_params.replace(episode_length_s=0.8)  # 10 steps
    envs = SoccerVectorEnv(4, AdapterConfig(team_size=3, opponent="bot"), env_params=short)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    obs, _ = envs.reset(seed=0)
    again, _ = envs.reset(seed=0)
    np.testing.assert_array_equal(obs, again)
    assert obs.shape == envs.observation_space.shape == (4, 3, observation_size(envs.soccer.config))
    assert envs.observation_space.contains(obs)
    ended = np.zeros(4, bool)
    for _ in range(10):
        obs, rewards, terminated, truncated, infos = envs.step(np.zeros(envs.action_space.shape, np.float32))
        assert rewards.shape == (4,) and np.all(np.isfinite(rewards))
        np.testing.assert_allclose(rewards, infos["agent_rewards"].mean(axis=1), rtol=1e-6)
        done = terminated | truncated
        if done.any():
            np.testing.assert_array_equal(infos["_final_obs"], done)
            for i in np.flatnonzero(done):
                final = infos["final_obs"][i]
                assert final.shape == obs.shape[1:]
                assert not np.allclose(final, obs[i])  # the returned observation is the next game's first
            assert infos["final_obs"][~done].tolist() == [None] * int((~done).sum())
        ended |= done
    assert ended.all()  # every game reached the time limit (or a goal) within 10 steps
    per_game, _ = envs.reset(seed=[1, 2, 3, 4])
    assert not np.array_equal(per_game[0], per_game[1])
    with pytest.raises(ValueError, match="expected num_envs=4"):
        envs.reset(seed=[1, 2])
