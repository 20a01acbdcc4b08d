"""bench/flat_policy.py: the share of agent-steps in which a policy's movement is flat (its agents stand still in
deterministic play), in our games and on recorded ones."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import jax
import jax.numpy as jnp
import pytest

from marladona.env.params import EnvConfig, EnvParams
from marladona.evaluate.games import record_games
from marladona.policy.gee import ActorCritic
from marladona.train.config import StageConfig, TrainConfig
from marladona.viz.replay import replay_from_recording, save_replay

_spec = importlib.util.spec_from_file_location("flat_policy", Path(__file__).parents[1] / "bench" / "flat_policy.py")
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)

CONFIG = TrainConfig(env=EnvConfig(max_team_size=2), stages=StageConfig.off(),
                     env_params=EnvParams(team_size_min=2, team_size_max=2, episode_length_s=2.0))


def _params(bias: jax.Array):
    """A policy whose logits are ``bias`` in every state (alpha = softplus(bias[:5]) + 1, beta from the rest)."""
    net = ActorCritic(CONFIG.network)
    from obs_factory import synthetic_obs

    params = net.init(jax.random.PRNGKey(0), synthetic_obs(jax.random.PRNGKey(1), (2,)))
    head = params["actor"]["head"]
    head = {"kernel": jnp.zeros_like(head["kernel"]), "bias": jnp.broadcast_to(bias, head["bias"].shape)}
    return {**params, "actor": {**params["actor"], "head": head}}


def test_flat_share_counts_steps_whose_every_movement_component_is_flat(tmp_path):
    flat = _params(jnp.full((10,), -12.0))
    assert bench.env_share(flat, CONFIG, "bot", "equal", 2, 0, 1.1) == pytest.approx(1.0)
    assert bench.env_share(_params(jnp.full((10,), 3.0)), CONFIG, "self", "equal", 2, 0, 1.1) == 0.0
    # one movement component (the yaw rate's alpha) decided: the agent turns, so it is not standing still
    yaw = int(bench.MOVEMENT[-1])
    assert bench.env_share(_params(jnp.full((10,), -12.0).at[yaw].set(3.0)), CONFIG, "bot", "equal", 2, 0,
                           1.1) == 0.0
    # the kick components do not count: a flat movement with a decided kick is still flat
    kick = [i for i in range(5) if i not in set(bench.MOVEMENT.tolist())]
    assert kick and bench.env_share(_params(jnp.full((10,), -12.0).at[kick[0]].set(3.0)), CONFIG, "bot",
                                    "defensive", 2, 0, 1.1) == pytest.approx(1.0)
    # recorded games: the same policy is flat on every frame of its replay
    _, rec = record_games(flat, CONFIG, games=1)
    path = save_replay(tmp_path / "game.json", replay_from_recording(rec, CONFIG.env_params))
    share, counted = bench.replay_share(flat, CONFIG, [path], 1.1)
    assert share == pytest.approx(1.0) and counted == 2 * (int(rec.length[0]) + 1)  # frames 0..length
    assert bench.replay_share(_params(jnp.full((10,), 3.0)), CONFIG, [path], 1.1)[0] == 0.0


def test_flat_policy_refuses_bad_arguments(capsys):
    for argv, needle in ((["--games", "0"], "--games 0"), (["--threshold", "1.0"], "--threshold 1.0"),
                         (["--opponents", "helios"], "'helios'")):
        with pytest.raises(SystemExit) as e:
            bench.main(argv)
        assert e.value.code == 2 and needle in capsys.readouterr().err
