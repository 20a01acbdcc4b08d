"""Training runs end to end: exact resume, determinism, checkpoints, logged game outcomes, the CLI."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import signal

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import marladona
from marladona import cli
from marladona.config import EnvConfig
from marladona.env.params import EnvParams
from marladona.policy.gee import ActorCritic
from marladona.train import checkpoint as ckpt_lib
from marladona.train import ppo
from marladona.train.adversary import get_adversary
from marladona.train.config import PPOConfig, SelfPlayConfig, StageConfig, TrainConfig, config_from_dict, config_to_dict
from marladona.train.migrations import FORMAT_VERSION
from marladona.train.runner import load_run_config, read_metrics, train
from marladona.train.task import SoccerTask

TINY = TrainConfig(
    num_envs=8, iterations=4, checkpoint_every=2, keep_checkpoints=0, progress=False, seed=3, static_share=0.25,
    env=EnvConfig(max_team_size=2), env_params=EnvParams(team_size_min=1, team_size_max=2),
    stages=StageConfig(team_size_min=(2,), team_size_max=(2,), dense_scale=(1.0,), static_share=(0.25,)),
    # A trigger threshold of 0: the current policy joins the buffer every second iteration.
    selfplay=SelfPlayConfig(buffer_size=2, trigger_win_rate=0.0, window=1, min_iterations=2, start_stage=0,
                            share=(0.5,)),
    ppo=PPOConfig(num_steps=8, num_epochs=2, num_minibatches=2, gradient_chunk=32))


def _leaves_equal(a, b) -> bool:
    return all(np.array_equal(np.asarray(x), np.asarray(y))
               for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True))


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    straight, _ = train(dataclasses.replace(TINY, run_dir=str(root / "straight")))
    train(dataclasses.replace(TINY, run_dir=str(root / "halves"), iterations=2))
    resumed, _ = train(dataclasses.replace(TINY, resume=str(root / "halves"), iterations=4))
    return root, straight, resumed


def test_resume_continues_exactly(runs):
    root, straight, resumed = runs
    assert int(straight.iteration) == int(resumed.iteration) == 4
    assert _leaves_equal(straight.params, resumed.params)
    assert _leaves_equal(straight.opt_state, resumed.opt_state)
    assert _leaves_equal(straight.env_state, resumed.env_state)
    assert _leaves_equal(straight.key, resumed.key)
    assert _leaves_equal(straight.task, resumed.task)
    # The resumed checkpoint (iteration 2) held a non-empty self-play buffer; the run went on adding to it.
    assert int(resumed.task.selfplay.count) == 2 and int(resumed.task.selfplay.added) == 2
    assert bool(resumed.task.selfplay.dense_off)
    np.testing.assert_array_equal(np.asarray(resumed.task.selfplay.params["mlp_0"]["kernel"][1]),
                                  np.asarray(resumed.params["actor"]["mlp_0"]["kernel"]))  # the last addition
    assert float(straight.learning_rate) == float(resumed.learning_rate)
    a, b = read_metrics(root / "straight"), read_metrics(root / "halves")
    assert [m["train/iteration"] for m in b] == [1, 2, 3, 4]
    assert [m["selfplay/added"] for m in b] == [0, 1, 0, 1]
    assert [m["selfplay/buffer_size"] for m in b] == [0, 1, 1, 2]
    assert [m["selfplay/dense_removed"] for m in b] == [0, 1, 1, 1]
    # Without the dense rewards the learning rate adapts to SelfPlayConfig.sparse_desired_kl, from the
    # iteration after their removal on.
    kl, sparse = TINY.ppo.desired_kl, TINY.selfplay.sparse_desired_kl
    assert sparse != kl
    assert [m["train/desired_kl"] for m in b] == pytest.approx([kl, kl, sparse, sparse])
    for ma, mb in zip(a, b, strict=True):
        for key in ("loss/total", "loss/kl", "train/learning_rate", "game/games", "reward/total",
                    "selfplay/win_rate"):
            assert ma[key] == mb[key] or (ma[key] is None and mb[key] is None), key


def test_same_seed_same_result_and_different_seed_differs(runs):
    root, straight, _ = runs
    again, _ = train(dataclasses.replace(TINY, run_dir=str(root / "again")))
    assert _leaves_equal(straight.params, again.params)
    other, _ = train(dataclasses.replace(TINY, run_dir=str(root / "other"), seed=4, iterations=1))
    first = ckpt_lib.load_checkpoint(root / "straight" / "checkpoints" / "iter_00000002")
    assert not _leaves_equal(first.params, other.params)


def test_run_directory_contents(runs):
    root, straight, _ = runs
    run = root / "straight"
    record = json.loads((run / "config.json").read_text())
    assert record["format"] == FORMAT_VERSION
    saved = config_from_dict(TrainConfig, record["config"])
    # devices=0 ("every local device") is saved as the count used: one in this process.
    assert saved == dataclasses.replace(TINY, run_dir=str(run), devices=1)
    assert "commit" in json.loads((run / "git.json").read_text())
    assert list((run / "tb").glob("events.out.tfevents.*"))
    names = [p.name for p in ckpt_lib.list_checkpoints(run)]
    assert names == ["iter_00000002", "iter_00000004"]
    assert not [p for p in (run / "checkpoints").iterdir() if p.name.startswith(".")]  # no temp leftovers
    metrics = read_metrics(run)
    prefixes = ("train/", "loss/", "perf/", "reward/", "game/", "curriculum/", "selfplay/")
    assert all(k.startswith(prefixes) for m in metrics for k in m)
    levels = TINY.env_params
    for m in metrics:
        assert levels.field_level_min <= m["curriculum/field_level"] <= levels.field_level_max
        assert levels.ball_level_min <= m["curriculum/ball_level"] <= levels.ball_level_max
        assert 0.0 <= m["curriculum/top_share"] <= 1.0
    for term in ("score", "ball_out", "collision", "ball_to_goal", "base_to_ball", "ball_direction"):
        assert f"reward/{term}" in metrics[0]
    assert metrics[-1]["perf/agent_steps_per_s"] > 0
    # The logged per-term rewards add up to the logged total.
    m = metrics[-1]
    total = sum(v for k, v in m.items() if k.startswith("reward/") and k != "reward/total")
    assert math.isclose(total, m["reward/total"], rel_tol=1e-4, abs_tol=1e-6)


def test_resume_rejects_a_changed_config(runs):
    root, _, _ = runs
    with pytest.raises(ValueError, match="TrainConfig.num_envs"):
        train(dataclasses.replace(TINY, resume=str(root / "halves"), num_envs=16, iterations=5))
    with pytest.raises(FileExistsError, match="--resume"):
        train(dataclasses.replace(TINY, run_dir=str(root / "straight")))


def test_cli_resume_applies_the_given_values(runs, capsys):
    """Values given with `--resume` that equal the run's, and the mutable ones, are applied (the refusals:
    tests/test_resume.py)."""
    root, _, _ = runs
    run = str(root / "halves")
    saved = load_run_config(run)
    assert cli.main(["train", "--resume", run, "--seed", "3", "--iterations", "4", "--no-progress"]) == 0
    assert load_run_config(run) == dataclasses.replace(saved, resume=run, run_dir=run, progress=False)
    assert cli.main(["train", "--resume", str(root / "nothing")]) == 2
    assert "no config.json" in capsys.readouterr().err


def _signal_at(iteration: int, *signals: int):
    """A hook that sends this process ``signals`` after ``iteration``, recording the iterations it saw."""
    seen: list[int] = []

    def hook(run_dir, it, state, scalars):
        seen.append(it)
        if it == iteration:
            for s in signals:
                os.kill(os.getpid(), s)

    return hook, seen


@pytest.fixture
def sigint_handled():
    """SIGINT handled as in an interactive process (KeyboardInterrupt) for the test, whatever the test process
    inherited: a shell starts background jobs (``cmd &``) with SIGINT ignored, which the run keeps ignored."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def test_a_signal_stops_the_run_after_its_iteration_and_the_resume_is_exact(runs, sigint_handled):
    """Ctrl-C (SIGINT) ends the run after the iteration it arrived in, with that iteration's hooks and its
    checkpoint (none was due: checkpoint_every is 100), and the handlers are restored; the resumed run equals
    the one that was never stopped."""
    root, straight, _ = runs
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    # SIGINT, then SIGTERM twice as `timeout` sends it (to the process and to its group): still one stop request.
    hook, seen = _signal_at(2, signal.SIGINT, signal.SIGTERM, signal.SIGTERM)
    run = root / "stopped"
    state, _ = train(dataclasses.replace(TINY, run_dir=str(run), checkpoint_every=100), hooks=[hook])
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before
    assert seen == [1, 2] and int(state.iteration) == 2
    assert [p.name for p in ckpt_lib.list_checkpoints(run)] == ["iter_00000002"]
    assert [m["train/iteration"] for m in read_metrics(run)] == [1, 2]
    resumed, _ = train(dataclasses.replace(TINY, resume=str(run), checkpoint_every=100))
    assert int(resumed.iteration) == 4
    assert _leaves_equal(straight.params, resumed.params) and _leaves_equal(straight.task, resumed.task)


def test_a_second_ctrl_c_stops_at_once(tmp_path, monkeypatch, sigint_handled):
    """SIGTERM asks for the stop after the iteration; a later SIGINT (Ctrl-C again) raises KeyboardInterrupt at
    once: the iteration is lost (no checkpoint was due) and the previous handlers come back."""
    from marladona.train.runner import StopSignals

    monkeypatch.setattr(StopSignals, "REPEAT_S", 0.0)  # the SIGINT below comes microseconds after the SIGTERM
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    hook, seen = _signal_at(1, signal.SIGTERM, signal.SIGINT)
    with pytest.raises(KeyboardInterrupt, match="stopped at once"):
        train(dataclasses.replace(TINY, run_dir=str(tmp_path / "run"), checkpoint_every=100), hooks=[hook])
    assert seen == [1]
    assert ckpt_lib.list_checkpoints(tmp_path / "run") == []
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before
    # Without stop_on_signals the run leaves the handlers alone: the default SIGINT handler interrupts it.
    hook, seen = _signal_at(1, signal.SIGINT)
    with pytest.raises(KeyboardInterrupt):
        train(dataclasses.replace(TINY, run_dir=str(tmp_path / "plain"), checkpoint_every=100), hooks=[hook],
              stop_on_signals=False)
    assert seen == [1]


def test_an_ignored_sigint_stays_ignored(tmp_path, capsys):
    """A process started with SIGINT ignored (a background job) keeps ignoring it during the run: SIGINT changes
    nothing, SIGTERM still stops the run after its iteration, and SIGINT is ignored again afterwards."""
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        hook, seen = _signal_at(1, signal.SIGINT, signal.SIGTERM)
        state, _ = train(dataclasses.replace(TINY, run_dir=str(tmp_path / "run"), checkpoint_every=100),
                         hooks=[hook])
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, previous)
    assert seen == [1] and int(state.iteration) == 1
    assert [p.name for p in ckpt_lib.list_checkpoints(tmp_path / "run")] == ["iter_00000001"]
    assert "iteration 1: stopped on SIGTERM" in capsys.readouterr().out  # not on the ignored SIGINT


def test_checkpoint_round_trip(runs, tmp_path):
    root, straight, _ = runs
    path = ckpt_lib.save_checkpoint(tmp_path / "ck", straight.params, TINY, 4)
    params, config = marladona.load_checkpoint(path)
    assert config == TINY
    assert _leaves_equal(params, straight.params)
    # A run directory resolves to its newest checkpoint.
    newest = marladona.load_checkpoint(root / "straight")
    assert _leaves_equal(newest.params, straight.params)
    # The loaded policy acts: deterministic Beta means in [-1, 1] for every slot.
    env = marladona.SoccerEnv(TINY.env)
    _, obs = env.reset(jax.random.split(jax.random.PRNGKey(0), 3), TINY.env_params)
    act = newest.policy(None, obs.actor)
    assert act.shape == (3, env.num_agents, 5) and float(jnp.max(jnp.abs(act))) <= 1.0
    # Policy-only checkpoints cannot be resumed; a missing path is a clear error.
    with pytest.raises(FileNotFoundError, match="resumed"):
        ckpt_lib.load_train_state(path, straight)
    with pytest.raises(FileNotFoundError, match="checkpoint"):
        marladona.load_checkpoint(tmp_path / "nothing")
    # Saving over a checkpoint replaces it and keeps its other files; any other directory is refused, untouched.
    (path / "README.md").write_text("the team")
    ckpt_lib.save_checkpoint(path, straight.params, TINY, 5)
    assert ckpt_lib.read_meta(path)["iteration"] == 5 and (path / "README.md").read_text() == "the team"
    for other in (root / "straight", tmp_path):
        before = sorted(p.name for p in other.iterdir())
        with pytest.raises(FileExistsError, match="not a checkpoint directory"):
            ckpt_lib.save_checkpoint(other, straight.params, TINY, 6)
        assert sorted(p.name for p in other.iterdir()) == before


def test_config_json_round_trip_and_validation():
    cfg = dataclasses.replace(TINY, ppo=PPOConfig(learning_rate=3e-4),
                              env_params=EnvParams(team_size_max=2, field_level_max=1))
    assert config_from_dict(TrainConfig, json.loads(json.dumps(config_to_dict(cfg)))) == cfg
    with pytest.raises(ValueError, match="TrainConfig.num_envs"):
        TrainConfig(num_envs=0)
    with pytest.raises(ValueError, match="PPOConfig.gamma"):
        PPOConfig(gamma=1.5)
    with pytest.raises(ValueError, match="TrainConfig.adversary"):
        TrainConfig(adversary="nobody")
    with pytest.raises(ValueError, match="EnvParams.team_size_max"):
        TrainConfig(env=EnvConfig(max_team_size=2))  # default params draw up to 3 players
    with pytest.raises(ValueError, match=r"TrainConfig.static_share=1.5 is outside the allowed range \[0"):
        TrainConfig(static_share=1.5)


def test_initial_levels_start_every_game_there_and_are_validated():
    from marladona.train.runner import Trainer

    drawn = Trainer(dataclasses.replace(TINY, initial_field_level=None, initial_ball_level=None)).init_state().env_state
    assert len(set(np.asarray(drawn.field_level).tolist())) > 1  # drawn per game by default
    state = Trainer(dataclasses.replace(TINY, initial_field_level=0, initial_ball_level=10)).init_state()
    np.testing.assert_array_equal(np.asarray(state.env_state.field_level), 0)
    np.testing.assert_array_equal(np.asarray(state.env_state.ball_level), 10)
    # Only the levels change: the games' other draws (team sizes, poses) are those of the default start.
    np.testing.assert_array_equal(np.asarray(state.env_state.team_size), np.asarray(drawn.team_size))
    with pytest.raises(ValueError, match=r"TrainConfig.initial_field_level=4 is outside the allowed range \[0"):
        dataclasses.replace(TINY, initial_field_level=4)
    with pytest.raises(ValueError, match="TrainConfig.initial_ball_level=-1"):
        dataclasses.replace(TINY, initial_ball_level=-1)


def test_init_from_starts_a_run_from_a_checkpoints_parameters(runs, tmp_path):
    from marladona.train.runner import Trainer

    root, straight, _ = runs
    source = ckpt_lib.load_checkpoint(root / "straight")
    tuned = dataclasses.replace(TINY, init_from=str(root / "straight"), initial_stage=1, iterations=1,
                                run_dir=str(tmp_path / "tuned"))
    trainer = Trainer(tuned)
    state = trainer.init_state(trainer.initial_params())
    assert _leaves_equal(state.params, source.params)  # the checkpoint's actor and critic, not drawn ones
    assert not _leaves_equal(state.params, Trainer(TINY).init_state().params)
    assert all(not np.any(np.asarray(x)) for x in jax.tree.leaves(state.opt_state))  # a fresh Adam
    assert int(state.task.stage.stage) == 1 and int(state.task.selfplay.count) == 0
    # The run trains from there, records where it started, and resumes from its own checkpoint.
    final, run_dir = train(tuned)
    saved = json.loads((run_dir / "config.json").read_text())["config"]
    assert (saved["init_from"], saved["initial_stage"]) == (str(root / "straight"), 1)
    assert not _leaves_equal(final.params, source.params)
    resumed, _ = train(dataclasses.replace(tuned, resume=str(run_dir), iterations=2))
    assert int(resumed.iteration) == 2 and int(resumed.task.stage.stage) >= 1
    # A different network or observation layout is refused, naming what differs.
    wide = dataclasses.replace(tuned, network=dataclasses.replace(TINY.network, mlp_hidden=(64, 64)))
    with pytest.raises(ValueError, match=r"init_from=.*network.mlp_hidden=\(128, 128, 128\) there"):
        Trainer(wide).initial_params()
    short = dataclasses.replace(tuned, env=dataclasses.replace(TINY.env, history=1))
    with pytest.raises(ValueError,
                       match=r"init_from=.*must match; parameter \['actor'\].* is \(.*\) there, \(.*\) in this run"):
        Trainer(short).initial_params()
    with pytest.raises(ValueError, match=r"TrainConfig.initial_stage=2 is outside the allowed range \[0, 1\]"):
        dataclasses.replace(TINY, initial_stage=2)


def test_check_like_names_the_first_leaf_that_differs():
    t = {"a": np.zeros((2,), np.float32), "b": np.zeros((3,), np.int32)}
    ckpt_lib.check_like(t, dict(t), "state:")
    with pytest.raises(ValueError, match=r"state: \['a'\] is \(4,\) float32 there, \(2,\) float32 in this run"):
        ckpt_lib.check_like(t, {**t, "a": np.zeros((4,), np.float32)}, "state:")
    with pytest.raises(ValueError, match=r"\['b'\] is \(3,\) float32 there, \(3,\) int32 in this run"):
        ckpt_lib.check_like(t, {**t, "b": np.zeros((3,), np.float32)}, "state:")
    ckpt_lib.check_like(t, {**t, "b": np.zeros((3,), np.float32)}, "state:", dtypes=False)
    with pytest.raises(ValueError, match=r"\['b'\] is absent there, \(3,\) int32 in this run"):
        ckpt_lib.check_like(t, {"a": t["a"]}, "state:")
    with pytest.raises(ValueError, match=r"\['c'\] is \(1,\) float32 there, absent in this run"):
        ckpt_lib.check_like(t, {**t, "c": np.zeros((1,), np.float32)}, "state:")


def test_static_share_stills_the_first_games_only():
    env = marladona.SoccerEnv(EnvConfig(max_team_size=2))
    params = env.default_params
    _, obs = env.reset(jax.random.split(jax.random.PRNGKey(4), 8), params)
    bot = get_adversary("bot")
    task = SoccerTask(bot, static_share=0.3)  # ceil(0.3 * 8) = 3 static games
    act = jax.jit(lambda o: task.act_opponents(task.init_state(None, 8), None, o, params))
    full, part = bot(None, obs.actor, params), act(obs.actor)
    assert float(jnp.abs(full[:3]).max()) > 0.1  # the bot does move in those games
    np.testing.assert_array_equal(np.asarray(part[:3]), 0.0)
    np.testing.assert_allclose(np.asarray(part[3:]), np.asarray(full[3:]), atol=1e-5)
    same = SoccerTask(bot, static_share=0.3)
    assert same == task and hash(same) == hash(task)  # one compiled epoch


def test_logged_outcomes_come_from_the_finished_games():
    """Blue scores in two games and red in two at the first step: the rollout must count 2 wins, 2 losses.
    (Reading the score after the reset zeroed it, as the public code does, would count 4 draws.)"""
    config = EnvConfig(max_team_size=1)
    env = marladona.SoccerEnv(config)
    # The training curricula are on: the next games' levels must follow these outcomes through the rollout.
    params = TrainConfig().env_params.replace(team_size_min=1, team_size_max=1, field_level_min=0,
                                              field_level_max=1)
    assert params.field_curriculum and params.ball_curriculum
    hl = params.field_lengths[0] / 2
    pose = jnp.asarray([[[-1.0, 1.0, 0.0], [1.0, 1.0, np.pi]]] * 4)
    ball = jnp.asarray([[hl - 0.02, 0.0], [hl - 0.02, 0.1], [-hl + 0.02, 0.0], [-hl + 0.02, -0.1]])
    ball_vel = jnp.asarray([[2.0, 0.0], [2.0, 0.0], [-2.0, 0.0], [-2.0, 0.0]])
    state = env.make_state(pose, ball, jnp.ones((4, 2), jnp.int32), ball_vel=ball_vel, ball_level=5,
                           params=params)
    obs = env.observe(jax.random.split(jax.random.PRNGKey(0), 4), state, params)
    net = ActorCritic()
    net_params = net.init(jax.random.PRNGKey(1), jax.tree.map(lambda x: x[:, :1], obs.actor))
    task = SoccerTask(get_adversary("static"))
    _, env_state, _, transitions, stats = ppo.rollout(jax.random.PRNGKey(2), net_params, task.init_state(None, 4),
                                                      state, obs, params, env=env, network=net, task=task,
                                                      num_steps=3)
    # Wins moved the field level up (0 -> 1) and the ball towards the centre (5 -> 6); losses moved the ball
    # deeper into blue's half (5 -> 4) and kept the field at its lowest level. (No game ends again in 3 steps.)
    np.testing.assert_array_equal(np.asarray(env_state.field_level), [1, 1, 0, 0])
    np.testing.assert_array_equal(np.asarray(env_state.ball_level), [6, 6, 4, 4])
    assert int(jnp.sum(transitions.terminated[0])) == 4  # all four games end with a goal at the first step
    assert float(stats["wins"]) == 2 and float(stats["losses"]) == 2 and float(stats["draws"]) == 0
    assert float(stats["goals_for"]) == 2 and float(stats["goals_against"]) == 2
    assert float(stats["games"]) == int(jnp.sum(transitions.terminated | transitions.truncated))
    # The goal reward reached the trainee: +w_score * reward_scale for the scorers, minus for the others.
    goal_reward = params.w_score * params.reward_scale
    np.testing.assert_allclose(np.sign(np.asarray(transitions.reward[0, :, 0])), [1, 1, -1, -1])
    assert float(jnp.max(transitions.reward[0])) >= goal_reward - 1.0


def test_rollout_counts_match_the_terminal_flags():
    """Over a longer rollout vs the bot, every finished game is counted exactly once."""
    config = EnvConfig(max_team_size=1)
    env = marladona.SoccerEnv(config)
    params = EnvParams(team_size_min=1, team_size_max=1, field_level_min=0, field_level_max=0,
                       episode_length_s=8.0)
    state, obs = env.reset(jax.random.split(jax.random.PRNGKey(5), 16), params)
    net = ActorCritic()
    net_params = net.init(jax.random.PRNGKey(1), jax.tree.map(lambda x: x[:, :1], obs.actor))
    task = SoccerTask(get_adversary("bot"))
    _, _, _, tr, stats = jax.jit(ppo.rollout, static_argnames=("env", "network", "task", "num_steps"))(
        jax.random.PRNGKey(2), net_params, task.init_state(None, 16), state, obs, params, env=env, network=net,
        task=task, num_steps=120)
    terminated, truncated = int(jnp.sum(tr.terminated)), int(jnp.sum(tr.truncated))
    assert truncated > 0  # 8 s games: 100 steps, so every game ended at least once
    assert float(stats["games"]) == terminated + truncated
    assert float(stats["wins"] + stats["losses"]) == terminated
    assert float(stats["draws"]) == truncated
    assert float(stats["goals_for"] + stats["goals_against"]) == terminated


def test_cli_help_documents_every_field(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["train", "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for opt in ("--run-dir", "--iterations", "--seed", "--resume", "--num-envs", "--ppo.num-steps",
                "--ppo.learning-rate", "--network.mlp-hidden", "--env.max-team-size",
                "--env-params.team-size-max"):
        assert opt in text, opt
    # Every field's docstring reaches --help (first words of a few).
    assert "Parallel games" in text and "Discount factor" in text and "Rows per forward/backward" in text
    with pytest.raises(SystemExit) as exc:
        cli.main(["evaluate", "--help"])
    assert exc.value.code == 0
    assert "--checkpoint" in capsys.readouterr().out
    assert cli.main(["frobnicate"]) == 2


def test_cli_evaluate_json(runs, capsys):
    root, _, _ = runs
    assert cli.main(["evaluate", "--checkpoint", str(root / "straight"), "--opponent", "bot", "--games", "6",
                     "--json"]) == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert line["games"] == 6 and line["win"] + line["draw"] + line["loss"] == 6
    # Deterministic: the same seed gives the same games.
    assert cli.main(["evaluate", "--checkpoint", str(root / "straight"), "--games", "6", "--json"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1]) == line


@pytest.mark.parametrize("name", ["3v3", "3v3-long-best"])
def test_shipped_pretrained_checkpoint_loads_and_plays(name, capsys):
    """`marladona evaluate --checkpoint pretrained/NAME --opponent bot` works from a fresh checkout."""
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "pretrained" / name
    params, config = marladona.load_checkpoint(path)
    assert config.env.max_team_size == 3 and jax.tree.leaves(params)
    assert cli.main(["evaluate", "--checkpoint", str(path), "--opponent", "bot", "--games", "4", "--json"]) == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert line["games"] == 4 and line["win"] + line["draw"] + line["loss"] == 4


def test_the_shipped_best_policy_is_the_best_evaluation_of_the_shipped_packed_run():
    """`pretrained/3v3-long-best` is the policy of the best bot evaluation that `pretrained/3v3-long` logged, from
    the same configuration: repacking the run without exporting its best again fails here."""
    from pathlib import Path

    from marladona.viz.curves import read_evaluations

    root = Path(__file__).resolve().parents[1] / "pretrained"
    evaluations = {r["iteration"]: r["win_rate"] for r in read_evaluations(root / "3v3-long")}
    best = ckpt_lib.read_meta(root / "3v3-long-best")["iteration"]
    assert best in evaluations and evaluations[best] == max(evaluations.values())
    assert ckpt_lib.read_config(root / "3v3-long-best").env == ckpt_lib.read_config(root / "3v3-long").env


def test_the_shipped_packed_run_restores_and_its_train_state_loads(tmp_path):
    """`pretrained/3v3-long` is a packed run: it restores into a run directory whose train state loads under
    today's code, with its evaluation history up to its iteration."""
    from pathlib import Path

    from marladona.train.runner import Trainer, restore_run
    from marladona.viz.curves import read_evaluations

    path = Path(__file__).resolve().parents[1] / "pretrained" / "3v3-long"
    iteration = ckpt_lib.read_meta(path)["iteration"]
    run = restore_run(path, tmp_path / "run")
    config = load_run_config(run)
    assert config.run_dir == str(run) and config.env.max_team_size == 3
    state, at = ckpt_lib.load_train_state(run, Trainer(dataclasses.replace(config, devices=1)).state_template())
    assert at == int(state.iteration) == iteration
    evaluations = read_evaluations(run)
    assert evaluations and max(r["iteration"] for r in evaluations) <= iteration
    assert [m["train/iteration"] for m in read_metrics(run)] == list(range(1, iteration + 1))
    # the restore starts no JAX backend, so that `marladona train` can still make the run's CPU devices after it
    import subprocess
    import sys

    code = ("import sys; from jax._src import xla_bridge; from marladona.train.runner import restore_run; "
            "restore_run(sys.argv[1], sys.argv[2]); print(xla_bridge.backends_are_initialized())")
    out = subprocess.run([sys.executable, "-c", code, str(path), str(tmp_path / "again")], capture_output=True,
                         text=True, check=True).stdout
    assert out.strip() == "False"


def test_initial_policies_fill_the_buffer_that_red_teams_then_play(runs, tmp_path, capsys):
    """A fresh run's buffer starts with the given checkpoints' actors, in order; the buffer's games play them
    from the first iteration and a resume keeps them."""
    from marladona.train.runner import Trainer

    root, _, _ = runs
    sources = [str(root / "straight"), str(root / "halves")]
    seeded = dataclasses.replace(
        TINY, iterations=2, run_dir=str(tmp_path / "seeded"),
        selfplay=dataclasses.replace(TINY.selfplay, initial_policies=tuple(sources), start_stage=5))
    state = Trainer(seeded).init_state()
    sp = state.task.selfplay
    assert int(sp.count) == 2 and int(sp.added) == 2
    for k, source in enumerate(sources):
        actor = ckpt_lib.load_checkpoint(source).params["actor"]
        assert _leaves_equal(jax.tree.map(lambda x, k=k: x[k], sp.params), actor)
    assert not _leaves_equal(state.params["actor"], ckpt_lib.load_checkpoint(sources[0]).params["actor"])
    assert set(np.asarray(sp.opponent).tolist()) == {1, 2}  # the first games already play both entries
    final, run_dir = train(seeded)
    metrics = read_metrics(run_dir)
    assert [m["selfplay/buffer_size"] for m in metrics] == [2, 2]  # no addition (start_stage 5), both kept
    assert [m["selfplay/share"] for m in metrics] == [0.5, 0.5]
    assert "(25 % static, 50 % buffer of 2)" in capsys.readouterr().out  # the progress line says who plays red
    assert _leaves_equal(final.task.selfplay.params, sp.params)
    saved = json.loads((run_dir / "config.json").read_text())["config"]
    assert saved["selfplay"]["initial_policies"] == sources
    resumed, _ = train(dataclasses.replace(seeded, resume=str(run_dir), iterations=3))
    assert _leaves_equal(resumed.task.selfplay.params, sp.params)
    # Errors name the field: more checkpoints than entries, and a checkpoint of another network.
    with pytest.raises(ValueError, match=r"SelfPlayConfig.initial_policies has 3 entries but buffer_size=2"):
        SelfPlayConfig(buffer_size=2, initial_policies=("a", "b", "c"))
    wide = dataclasses.replace(seeded, network=dataclasses.replace(TINY.network, mlp_hidden=(64, 64)))
    with pytest.raises(ValueError, match=r"initial_policies\[0\]=.*network.mlp_hidden=\(128, 128, 128\) there"):
        Trainer(wide).init_state()


def test_the_progress_line_names_who_plays_red(capsys):
    from marladona.train.runner import _Progress

    base = {"game/wins": 3.0, "game/draws": 1.0, "game/losses": 0.0, "perf/agent_steps_per_s": 1000.0,
            "curriculum/field_level": 1.0, "curriculum/ball_level": 2.0, "curriculum/stage": 0.0,
            "train/learning_rate": 1e-3, "reward/total": 0.1}
    lines = []
    for extra in ({"curriculum/static_share": 1.0},
                  {"curriculum/static_share": 0.25},
                  {"curriculum/static_share": 0.25, "selfplay/share": 0.5, "selfplay/buffer_size": 3.0}):
        _Progress(False, 0, 10, "bot").update(1, {**base, **extra})
        lines.append(capsys.readouterr().out)
    assert "75/25/0 % of 4 games vs standing teams  levels" in lines[0]
    assert "games vs bot (25 % static)  levels" in lines[1]
    assert "games vs bot (25 % static, 50 % buffer of 3)  levels" in lines[2]


def test_a_run_says_what_it_does_before_the_first_compile(tmp_path, capsys):
    """Before the first iteration (which waits for XLA's compile) a run prints where it writes, what one
    iteration is and that the first one compiles; a resume says where it continues; then the iterations."""
    from pathlib import Path

    from marladona.train.runner import start_line

    cfg = dataclasses.replace(TINY, devices=1, progress=False)
    line = start_line(cfg, Path("runs/x"), 0)
    assert line.startswith(f"training into runs/x: iterations 1-{cfg.iterations}, each {cfg.num_envs} games x "
                           f"{cfg.ppo.num_steps} steps then {cfg.ppo.num_epochs} PPO epochs, on 1 cpu device;")
    assert line.endswith("the first iteration waits for XLA to compile the training program (a minute or more on "
                         "a CPU)")
    assert start_line(cfg, Path("runs/x"), 2).startswith("resuming runs/x after iteration 2: iterations 3-")
    assert "nothing to do" in start_line(cfg, Path("runs/x"), cfg.iterations)
    train(dataclasses.replace(cfg, run_dir=str(tmp_path / "r"), iterations=1))
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith(f"training into {tmp_path / 'r'}: iterations 1-1,")
    assert out[1].startswith("iteration 1/1 ")


def _run_at_iteration_2(runs, dest):
    """A copy of the run "halves" as it stood at iteration 2 (its metrics and an evaluation log go on to 4)."""
    import shutil

    root, _, _ = runs
    shutil.copytree(root / "halves", dest)
    shutil.rmtree(dest / "checkpoints" / "iter_00000004")
    (dest / "time_to_skill.jsonl").write_text("".join(
        json.dumps({"iteration": i, "train_s": 10.0 * i, "win_rate": 0.1 * i, "loss": 0}) + "\n" for i in (1, 2, 4)))
    return dest


def test_a_packed_run_continues_exactly_in_a_new_run_directory(runs, tmp_path):
    """pack_run writes the newest checkpoint with its train state and the run's history up to its iteration;
    restore_run rebuilds a run directory from it that resumes to the same result as the run never stopped."""
    from marladona.train.runner import CARRIED_METRICS, pack_run, restore_run

    root, straight, _ = runs
    run = _run_at_iteration_2(runs, tmp_path / "at2")
    packed = pack_run(run, tmp_path / "packed", logs=("time_to_skill.jsonl", "absent.jsonl"))
    assert sorted(p.name for p in packed.iterdir()) == ["checkpoint.json", "metrics.jsonl", "policy.msgpack",
                                                         "time_to_skill.jsonl", "train_state.msgpack"]
    for name in ("policy.msgpack", "train_state.msgpack"):  # byte for byte
        assert (packed / name).read_bytes() == (run / "checkpoints" / "iter_00000002" / name).read_bytes()
    meta = ckpt_lib.read_meta(packed)
    assert meta["iteration"] == 2 and meta["config"]["run_dir"] is None and meta["config"]["resume"] is None
    carried = [json.loads(line) for line in (packed / "metrics.jsonl").read_text().splitlines()]
    assert [m["train/iteration"] for m in carried] == [1, 2]           # the lines after iteration 2 are left out
    assert all(set(m) <= set(CARRIED_METRICS) and "perf/iteration_s" in m for m in carried)
    assert [json.loads(line)["iteration"] for line in (packed / "time_to_skill.jsonl").read_text().splitlines()] \
        == [1, 2]
    # it plays as any checkpoint
    assert _leaves_equal(marladona.load_checkpoint(packed).params,
                         marladona.load_checkpoint(run / "checkpoints" / "iter_00000002").params)

    new = restore_run(packed, tmp_path / "moved")
    at2 = ckpt_lib.load_checkpoint(run / "checkpoints" / "iter_00000002").config
    assert load_run_config(new) == dataclasses.replace(at2, run_dir=str(new), resume=None)
    assert [p.name for p in ckpt_lib.list_checkpoints(new)] == ["iter_00000002"]
    assert (new / "time_to_skill.jsonl").read_text() == (packed / "time_to_skill.jsonl").read_text()
    resumed, _ = train(dataclasses.replace(load_run_config(new), resume=str(new), iterations=4))
    assert int(resumed.iteration) == 4
    for field in ("params", "opt_state", "env_state", "key", "task"):
        assert _leaves_equal(getattr(straight, field), getattr(resumed, field)), field
    assert [m["train/iteration"] for m in read_metrics(new)] == [1, 2, 3, 4]

    # refusals, each leaving things as they were
    with pytest.raises(FileExistsError, match="already holds a run"):
        restore_run(packed, new)
    policy_only = ckpt_lib.save_checkpoint(tmp_path / "policy_only", straight.params, TINY, 4)
    with pytest.raises(FileNotFoundError, match="cannot be resumed"):
        restore_run(policy_only, tmp_path / "never")
    assert not (tmp_path / "never").exists()
    ckpt_lib.save_checkpoint(tmp_path / "bare" / "checkpoints" / "iter_00000001", straight.params, TINY, 1)
    with pytest.raises(FileNotFoundError, match="no train state"):
        pack_run(tmp_path / "bare", tmp_path / "p2")
    with pytest.raises(FileNotFoundError, match="no checkpoints"):
        pack_run(tmp_path / "never", tmp_path / "p2")
    (run / "bad.jsonl").write_text('{"no_iteration": 1}\n')
    with pytest.raises(ValueError, match="line 1 has no iteration"):
        pack_run(run, tmp_path / "p2", logs=("bad.jsonl",))
    assert not (tmp_path / "p2").exists()


@pytest.mark.parametrize("name", ["policy.msgpack", "checkpoint.json", "train_state.msgpack", "../x", "a/b",
                                  ".hidden"])
def test_checkpoint_files_may_not_replace_its_own_or_leave_it(name, tmp_path, runs):
    _, straight, _ = runs
    with pytest.raises(ValueError, match="files may not name"):
        ckpt_lib.save_checkpoint(tmp_path / "ck", straight.params, TINY, 1, files={name: b"x"})
    assert not (tmp_path / "ck").exists()


def test_cli_and_time_to_skill_continue_a_packed_run(runs, tmp_path, capsys):
    """`marladona train --resume PACKED --run-dir NEW` restores and resumes; without --run-dir it is refused.
    time_to_skill's finish exports the best evaluation and packs the run."""
    from conftest import load_bench

    run = _run_at_iteration_2(runs, tmp_path / "at2")
    bench = load_bench("time_to_skill")
    summary = bench.finish(run, tmp_path / "best", str(tmp_path / "packed"))
    assert summary["packed"] == str(tmp_path / "packed") and summary["exported_iteration"] == 2
    assert ckpt_lib.has_train_state(tmp_path / "packed") and not ckpt_lib.has_train_state(tmp_path / "best")
    assert "packed" not in bench.finish(run, tmp_path / "best", None)

    # marladona pack writes the same checkpoint (the default logs: the benchmark's)
    assert cli.main(["pack", str(run), str(tmp_path / "cli_packed")]) == 0
    assert "--resume" in capsys.readouterr().out
    for name in ("train_state.msgpack", "metrics.jsonl", "time_to_skill.jsonl"):
        assert (tmp_path / "cli_packed" / name).read_bytes() == (tmp_path / "packed" / name).read_bytes()
    assert cli.main(["pack", str(tmp_path / "nothing"), str(tmp_path / "p")]) == 2
    assert "holds no checkpoints" in capsys.readouterr().err

    assert cli.main(["train", "--resume", str(tmp_path / "packed")]) == 2
    assert "--run-dir names the new run directory" in capsys.readouterr().err
    new = tmp_path / "moved"
    # restored and resumed to the packed iteration (the training itself: the test above, without a compile here)
    assert cli.main(["train", "--resume", str(tmp_path / "packed"), "--run-dir", str(new), "--iterations", "2",
                     "--no-progress"]) == 0
    assert "restored into" in capsys.readouterr().err
    assert [p.name for p in ckpt_lib.list_checkpoints(new)] == ["iter_00000002"]
    assert load_run_config(new).resume == str(new) and (new / "time_to_skill.jsonl").is_file()
