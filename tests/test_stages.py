"""The staged curriculum: a win-rate trigger fed by the real game outcomes moves the run to its next stage,
whose team sizes and dense-reward multiplier then reach the games."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import marladona
from marladona.config import EnvConfig
from marladona.env.params import EnvParams
from marladona.policy.gee import ActorCritic
from marladona.train import checkpoint as ckpt_lib
from marladona.train import curriculum, ppo
from marladona.train.adversary import get_adversary
from marladona.train.config import PPOConfig, StageConfig, TrainConfig
from marladona.train.task import SoccerTask

DENSE = ("ball_to_goal", "base_to_ball", "ball_direction")


def _feed(config: StageConfig, outcomes) -> list[int]:
    """Stage after each of the iterations' (wins, games)."""
    state, stages = curriculum.init_stage_state(config), []
    step = jax.jit(lambda s, w, g: curriculum.advance(s, w, g, config))
    for wins, games in outcomes:
        state = step(state, jnp.float32(wins), jnp.float32(games))
        stages.append(int(state.stage))
    return stages


def test_trigger_needs_a_full_window_of_the_stage_at_the_win_rate():
    config = StageConfig(trigger_win_rate=0.5, window=3, min_iterations=4, team_size_min=(2, 3),
                         team_size_max=(2, 3), dense_scale=(1.0, 0.0), max_iterations=0)
    # Won from the start: the first trigger waits for min_iterations (4), the second for 4 more of stage 1,
    # and there is no stage 3 to move to.
    assert _feed(config, [(10, 10)] * 12) == [0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2, 2]
    # Just under the rate (window of 3: 4 / 9 wins) never fires; exactly at it (5 / 10 over the window) does.
    assert _feed(config, [(4, 9)] * 8) == [0] * 8
    assert _feed(config, [(1, 2)] * 5) == [0, 0, 0, 1, 1]
    # The window holds only the last 3 iterations: old losses drop out of it.
    assert _feed(config, [(0, 10)] * 5 + [(9, 10)] * 2) == [0] * 6 + [1]  # 9 / 30, then 18 / 30
    # No finished game is not a win rate of 1 (nor a division by zero).
    assert _feed(config, [(0, 0)] * 6) == [0] * 6
    # With no stages the trigger never moves the run.
    assert _feed(StageConfig.off(), [(10, 10)] * 60) == [0] * 60


def test_a_stage_ends_after_max_iterations_without_its_trigger():
    config = StageConfig(trigger_win_rate=0.5, window=3, min_iterations=4, max_iterations=6, team_size_min=(2, 3),
                         team_size_max=(2, 3), dense_scale=(1.0, 0.0))
    # Never won: each stage but the last runs 6 iterations; the last stays.
    assert _feed(config, [(0, 10)] * 16) == [0] * 5 + [1] * 6 + [2] * 5
    # Won: the trigger still moves the run at min_iterations, and the limit counts each stage anew.
    assert _feed(config, [(10, 10)] * 4 + [(0, 10)] * 7) == [0] * 3 + [1] * 6 + [2] * 2
    # No finished games at all: the limit still ends the stage (a stage in which no game ends holds no run).
    assert _feed(config, [(0, 0)] * 7) == [0] * 5 + [1] * 2
    # 0 waits forever.
    assert _feed(dataclasses.replace(config, max_iterations=0), [(0, 10)] * 40) == [0] * 40
    # The reason is reported: the limit, not the trigger, and nothing in the last stage.
    step = jax.jit(lambda st, w, g: curriculum.advance_with_reason(st, w, g, config))
    state, reasons = curriculum.init_stage_state(config), []
    for wins, games in [(0, 10)] * 6 + [(10, 10)] * 4 + [(0, 10)] * 8:
        state, by_limit = step(state, jnp.float32(wins), jnp.float32(games))
        reasons.append((int(state.stage), bool(by_limit)))
    assert [r for r in reasons if r[1]] == [(1, True)]  # stage 0 by the limit; stage 1 by the trigger
    assert reasons[5] == (1, True) and reasons[9] == (2, False) and reasons[-1] == (2, False)
    from marladona.train.runner import trigger_events

    line, = trigger_events(7, {"curriculum/stage": 1.0}, {"curriculum/stage": 0.0, "curriculum/stage_limit": 1.0})
    assert line.startswith("iteration 7: curriculum stage 1 begins (the stage limit")
    line, = trigger_events(7, {"curriculum/stage": 1.0}, {"curriculum/stage": 0.0, "curriculum/stage_limit": 0.0})
    assert line == "iteration 7: curriculum stage 1 begins"
    for bad, match in ((3, r"max_iterations=3 must be 0 \(no limit\) or at least 4.*min_iterations=4"),
                       (-1, r"StageConfig.max_iterations=-1")):
        with pytest.raises(ValueError, match=match):
            dataclasses.replace(config, max_iterations=bad)


def test_stage_params_replace_team_sizes_and_dense_scale():
    config = StageConfig(team_size_min=(2, 3), team_size_max=(3, 3), dense_scale=(0.5, 0.0))
    base = EnvParams(team_size_min=1, team_size_max=1, dense_scale=1.0)
    for stage, want in ((0, (1, 1, 1.0)), (1, (2, 3, 0.5)), (2, (3, 3, 0.0))):
        p = jax.jit(lambda s: curriculum.stage_params(base, s, config))(jnp.int32(stage))
        assert (int(p.team_size_min), int(p.team_size_max), float(p.dense_scale)) == want
        assert float(p.w_score) == base.w_score  # nothing else changes
    assert curriculum.stage_params(base, jnp.int32(0), StageConfig.off()) is base


# ---------------------------------------------------------------------------------------------------------
# End to end through the jitted training epoch
STAGES = StageConfig(trigger_win_rate=0.3, window=1, min_iterations=1, team_size_min=(2,), team_size_max=(2,),
                     dense_scale=(0.0,), static_share=())
PARAMS = TrainConfig().env_params.replace(team_size_min=1, team_size_max=1, field_level_min=0, field_level_max=0,
                                          episode_length_s=0.4)  # 5 control steps: every game restarts often
PPO = PPOConfig(num_steps=8, num_epochs=1, num_minibatches=1, gradient_chunk=64)


def _epochs(blue_scores: bool, iterations: int = 2, resume_dir=None):
    """Four 1v1 games in which the ball is about to enter red's goal (``blue_scores``) or blue's, then
    ``iterations`` training epochs with :data:`STAGES` (with ``resume_dir``: the state goes through a checkpoint
    there, saved and loaded, after every epoch)."""
    env = marladona.SoccerEnv(EnvConfig(max_team_size=2))
    net = ActorCritic()
    task = SoccerTask(get_adversary("static"), STAGES)
    state = ppo.init_train_state(jax.random.PRNGKey(0), env, PARAMS, net, PPO, 4, task)
    hl = PARAMS.field_lengths[0] / 2
    side = 1.0 if blue_scores else -1.0
    pose = jnp.asarray([[[-1.0, 1.0, 0.0], [0.0, -2.0, 0.0], [1.0, 1.0, np.pi], [0.0, 2.0, 0.0]]] * 4)
    ball = jnp.asarray([[side * (hl - 0.02), 0.05 * k] for k in range(4)])
    game = env.make_state(pose, ball, jnp.ones((4, 2), jnp.int32), ball_vel=jnp.asarray([[2.0 * side, 0.0]] * 4),
                          params=PARAMS)
    obs = env.observe(jax.random.split(jax.random.PRNGKey(1), 4), game, PARAMS)
    state = state.replace(env_state=game, obs=obs)
    epoch = ppo.make_train_epoch(env, net, task, PPO)
    history = []
    for k in range(iterations):
        state, metrics = epoch(state, PARAMS)
        history.append((jax.device_get(metrics), jax.device_get(state.env_state.team_size)))
        if resume_dir is not None:
            config = TrainConfig(num_envs=4, env=EnvConfig(max_team_size=2), env_params=PARAMS, stages=STAGES,
                                 ppo=PPO)
            path = ckpt_lib.save_checkpoint(resume_dir / f"iter_{k}", state.params, config, k + 1,
                                            train_state=state)
            state, _ = ckpt_lib.load_train_state(path, jax.eval_shape(lambda s: s, state))
    return state, history


def test_won_games_trigger_the_next_stage_whose_settings_reach_the_games():
    state, [(m1, sizes1), (m2, sizes2)] = _epochs(blue_scores=True)
    # Iteration 1 played stage 0 (1v1, dense terms on); its four goals for blue are four wins.
    assert float(m1["wins"]) == 4 and float(m1["curriculum/stage"]) == 0
    assert any(abs(float(m1[f"reward/{k}"])) > 0 for k in DENSE)
    np.testing.assert_array_equal(sizes1, 1)
    # The win rate (4 wins of at most 4 + 4 games) passed 0.3: iteration 2 plays stage 1.
    assert float(m2["curriculum/stage"]) == 1
    np.testing.assert_array_equal(sizes2, 2)  # every game restarted within its 8 steps, now 2v2
    for k in DENSE:
        assert float(m2[f"reward/{k}"]) == 0.0  # dense_scale 0 of stage 1
    assert int(state.task.stage.stage) == 1


def test_a_checkpoint_taken_after_the_trigger_resumes_in_the_new_stage(tmp_path):
    """The trigger's state goes through the checkpoint: resumed after every epoch, the run plays the same
    stages and ends in the same state as without a break."""
    straight, history = _epochs(blue_scores=True, iterations=3)
    resumed, history_resumed = _epochs(blue_scores=True, iterations=3, resume_dir=tmp_path)
    assert [float(m["curriculum/stage"]) for m, _ in history_resumed] == [0.0, 1.0, 1.0]
    for (m, sizes), (m_r, sizes_r) in zip(history, history_resumed, strict=True):
        np.testing.assert_array_equal(sizes, sizes_r)
        assert float(m["loss/surrogate"]) == float(m_r["loss/surrogate"])
    for a, b in zip(jax.tree.leaves(straight), jax.tree.leaves(resumed), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_stage_static_share_picks_the_stage_value():
    config = StageConfig(team_size_min=(1, 3), team_size_max=(3, 3), dense_scale=(1.0, 1.0),
                         static_share=(0.25, 0.0))
    assert [float(curriculum.stage_static_share(1.0, jnp.int32(k), config)) for k in range(3)] == [1.0, 0.25, 0.0]
    assert curriculum.stage_static_share(0.25, jnp.int32(1), StageConfig.off()) == 0.25  # no shares: unchanged
    # One rule for the traced lookup and for TrainConfig's check of static share + buffer share per stage.
    assert config.static_shares(1.0) == (1.0, 0.25, 0.0)
    assert dataclasses.replace(config, static_share=()).static_shares(0.5) == (0.5, 0.5, 0.5)
    from marladona.train.config import SelfPlayConfig, TrainConfig
    with pytest.raises(ValueError, match="stage 1: the static share 0.25 plus SelfPlayConfig.share"):
        TrainConfig(stages=config, static_share=1.0, selfplay=SelfPlayConfig(share=(0.0, 0.9)))


def test_a_stage_changes_the_share_of_standing_red_teams():
    """Stage 0 plays every game against a standing red team (share 1), stage 1 against the bot (share 0):
    red keeps its spawn pose through stage 0's rollout and runs in stage 1's."""
    stages = dataclasses.replace(STAGES, team_size_min=(1,), team_size_max=(1,), dense_scale=(1.0,),
                                 static_share=(0.0,))
    params = PARAMS.replace(episode_length_s=30.0)
    env = marladona.SoccerEnv(EnvConfig(max_team_size=1))
    net = ActorCritic()
    task = SoccerTask(get_adversary("bot"), stages, static_share=1.0)
    epoch = ppo.make_train_epoch(env, net, task, PPO)
    state = ppo.init_train_state(jax.random.PRNGKey(2), env, params, net, PPO, 8, task)
    red = np.asarray(state.env_state.pose[:, 1])
    after0, _ = epoch(state, params)
    np.testing.assert_allclose(np.asarray(after0.env_state.pose[:, 1]), red, atol=1e-6)
    after1, _ = epoch(state.replace(task=state.task.replace(stage=state.task.stage.replace(stage=jnp.int32(1)))),
                      params)
    moved = np.linalg.norm(np.asarray(after1.env_state.pose[:, 1, :2]) - red[:, :2], axis=-1)
    assert moved.min() > 0.05, moved  # the bot runs for the ball in every game


def test_lost_games_keep_the_run_at_its_stage():
    state, history = _epochs(blue_scores=False)
    m1, _ = history[0]
    assert float(m1["losses"]) == 4 and float(m1["wins"]) == 0
    for metrics, sizes in history:
        assert float(metrics["curriculum/stage"]) == 0
        np.testing.assert_array_equal(sizes, 1)
    assert int(state.task.stage.stage) == 0


# ---------------------------------------------------------------------------------------------------------
def test_stage_config_errors_name_the_field():
    with pytest.raises(ValueError, match=r"StageConfig.team_size_max=\(3, 3\) has 2 entries"):
        StageConfig(team_size_min=(3,), team_size_max=(3, 3), dense_scale=(1.0,), static_share=())
    with pytest.raises(ValueError, match=r"StageConfig.team_size_max\[0\]=2 is outside the allowed range \[3"):
        StageConfig(team_size_min=(3,), team_size_max=(2,), dense_scale=(1.0,), static_share=())
    with pytest.raises(ValueError, match=r"StageConfig.trigger_win_rate=0"):
        StageConfig(trigger_win_rate=0.0)
    with pytest.raises(ValueError, match=r"StageConfig.dense_scale\[0\]=-1"):
        StageConfig(dense_scale=(-1.0, 1.0))
    with pytest.raises(ValueError, match=r"StageConfig.static_share=\(0.5,\) has 1 entries"):
        StageConfig(static_share=(0.5,))
    with pytest.raises(ValueError, match=r"StageConfig.static_share\[0\]=1.5 is outside the allowed range"):
        StageConfig(static_share=(1.5, 0.25))
    with pytest.raises(ValueError, match=r"StageConfig.team_size_max\[0\]=3 is outside the allowed range \[1, 2\]"):
        TrainConfig(env=EnvConfig(max_team_size=2), env_params=EnvParams(team_size_max=2))
