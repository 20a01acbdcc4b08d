"""marladona.parallel: the batch split over several XLA CPU devices gives the unsharded result."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import jax
import pytest

import marladona
import marladona.parallel as par

SHARDED_SCRIPT = textwrap.dedent("""
    import marladona.parallel as par
    assert par.use_host_devices(2) == 2          # before JAX's first computation
    import jax, numpy as np
    import marladona
    assert jax.local_device_count() == 2
    env = marladona.SoccerEnv(marladona.EnvConfig(max_team_size=2))
    params = env.default_params.replace(field_curriculum=True, ball_curriculum=True, ball_level_min=0)
    keys = jax.random.split(jax.random.key(0), 8)
    reset = jax.jit(par.over_devices(env.reset, batched=(0,)))
    step = jax.jit(par.over_devices(env.step, batched=(0, 1, 2)))
    s_sh, o_sh = reset(keys, params)
    s_1, o_1 = jax.jit(env.reset)(keys, params)
    ending = np.array([0, 5, 6])                  # games on both devices end (auto-reset inside the step)
    end = lambda s: s.replace(time=s.time.at[ending].set(env.max_steps(params) - 1))
    act = jax.random.uniform(jax.random.key(1), (8, 4, 5), minval=-1, maxval=1)
    k2 = jax.random.split(jax.random.key(2), 8)
    out_sh = step(k2, end(s_sh), act, params)
    out_1 = jax.jit(env.step)(k2, end(s_1), act, params)
    assert out_sh[2].sharding.spec[0] == "batch" and len(out_sh[2].sharding.device_set) == 2
    assert np.flatnonzero(np.asarray(out_sh[4])).tolist() == ending.tolist()
    for a, b in zip(jax.tree.leaves((s_sh, o_sh, out_sh)), jax.tree.leaves((s_1, o_1, out_1)), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-6)
    try:
        step(jax.random.split(k2[0], 3), s_1, act, params)
    except ValueError as e:
        assert "multiple of the 2 devices" in str(e), e
    else:
        raise AssertionError("an odd batch was accepted")
    try:
        par.use_host_devices(3)
    except RuntimeError as e:
        assert "before JAX's first computation" in str(e), e
    else:
        raise AssertionError("use_host_devices after initialisation did not raise")
    print("OK")
""")


def test_sharded_reset_and_step_equal_the_unsharded_ones():
    run = subprocess.run([sys.executable, "-c", SHARDED_SCRIPT], capture_output=True, text=True, timeout=600,
                         env={**os.environ, "XLA_FLAGS": "", "JAX_PLATFORMS": "cpu"})
    assert run.returncode == 0, run.stdout + run.stderr
    assert run.stdout.strip().endswith("OK")


def test_one_device_mesh_returns_the_function_and_bad_counts_are_named():
    env = marladona.SoccerEnv()
    mesh = par.device_mesh(jax.local_devices()[:1])
    step = env.step
    assert par.over_devices(step, batched=(0, 1, 2), mesh=mesh) is step
    for bad in (0, -2, 1.5, True):
        with pytest.raises(ValueError, match="count="):
            par.use_host_devices(bad)
    with pytest.raises(ValueError, match="no devices"):
        par.device_mesh([])


DATA_PARALLEL_SCRIPT = textwrap.dedent("""
    import marladona.parallel as par
    assert par.use_host_devices(2) == 2
    import dataclasses, json, sys, tempfile
    from pathlib import Path
    import jax, numpy as np
    from jax.sharding import PartitionSpec as P
    from marladona.config import EnvConfig
    from marladona.env.params import EnvParams
    from marladona.env.soccer import SoccerEnv
    from marladona.policy.gee import ActorCritic
    from marladona.train import ppo
    from marladona.train.adversary import get_adversary
    from marladona.train.config import PPOConfig, StageConfig, TrainConfig
    from marladona.train.runner import read_metrics, resolve_devices, train
    from marladona.train.task import SoccerTask

    TINY = TrainConfig(
        num_envs=8, iterations=4, checkpoint_every=2, keep_checkpoints=0, progress=False, seed=3, devices=2,
        env=EnvConfig(max_team_size=2), env_params=EnvParams(team_size_min=1, team_size_max=2),
        stages=StageConfig(team_size_min=(2,), team_size_max=(2,), dense_scale=(1.0,), static_share=(0.25,)),
        ppo=PPOConfig(num_steps=8, num_epochs=2, num_minibatches=2, gradient_chunk=32))
    mesh = par.device_mesh()
    close = lambda a, b, tol: all(np.allclose(np.asarray(x), np.asarray(y), rtol=tol, atol=tol)
                                  for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True))
    same = lambda a, b: all(np.array_equal(np.asarray(x), np.asarray(y))
                            for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True))

    # One rollout's samples, on one device.
    env, net, cfg = SoccerEnv(TINY.env), ActorCritic(TINY.network), TINY.ppo
    task = SoccerTask(get_adversary("bot"))
    state = ppo.init_train_state(jax.random.PRNGKey(0), env, TINY.env_params, net, cfg, TINY.num_envs, task)
    _, _, _, transitions, _ = ppo.rollout(jax.random.PRNGKey(1), state.params, state.task, state.env_state,
                                          state.obs, TINY.env_params, env=env, network=net, task=task,
                                          num_steps=cfg.num_steps)
    # Advantage normalisation over both devices' games equals the one over all games.
    whole = ppo.make_batch(transitions, cfg)
    split_adv = jax.jit(jax.shard_map(lambda t: ppo.make_batch(t, cfg, "batch").advantage, mesh=mesh,
                                      in_specs=P(None, "batch"), out_specs=P("batch")))(transitions)
    t, b, m = transitions.mask.shape
    regrouped = np.asarray(split_adv).reshape(2, t, b // 2, m).transpose(1, 0, 2, 3).reshape(-1)
    assert np.allclose(regrouped, np.asarray(whole.advantage), atol=1e-5)
    assert abs(float(np.asarray(whole.advantage).std())) > 0.1     # the comparison is not of zeros
    # One minibatch step on two halves equals the step on the whole minibatch.
    opt = ppo.make_optimizer(cfg)
    step = lambda batch, axis: ppo.update_minibatch(state.params, state.opt_state, state.learning_rate, batch,
                                                    network=net, optimizer=opt, config=cfg, chunk_rows=32,
                                                    axis_name=axis)
    one = jax.jit(lambda batch: step(batch, None))(whole)
    two = jax.jit(jax.shard_map(lambda batch: step(batch, "batch"), mesh=mesh, in_specs=P("batch"),
                                out_specs=P(), check_vma=False))(whole)
    assert close(one, two, 2e-5), "the two-device gradient step differs from the one-device step"
    assert not close(one[0], state.params, 1e-6)                    # the step moved the parameters
    assert float(two[3]["samples"]) == float(np.asarray(whole.mask).sum())

    # Whole runs on two devices: exact resume, same seed same result, replicated parameters.
    root = Path(tempfile.mkdtemp())
    straight, _ = train(dataclasses.replace(TINY, run_dir=str(root / "straight")))
    train(dataclasses.replace(TINY, run_dir=str(root / "halves"), iterations=2))
    # Resumed with the default count (0: every device), the run keeps its saved 2.
    resumed, _ = train(dataclasses.replace(TINY, resume=str(root / "halves"), iterations=4, devices=0))
    again, _ = train(dataclasses.replace(TINY, run_dir=str(root / "again")))
    for a, b in ((straight, resumed), (straight, again)):
        assert same(a.params, b.params) and same(a.opt_state, b.opt_state) and same(a.key, b.key)
        assert same(a.env_state, b.env_state)
    assert json.loads((root / "halves" / "config.json").read_text())["config"]["devices"] == 2
    for leaf in jax.tree.leaves(straight.params):
        shards = [np.asarray(s.data) for s in leaf.addressable_shards]
        assert len(shards) == 2 and np.array_equal(shards[0], shards[1])
    assert len(straight.env_state.time.sharding.device_set) == 2
    one_device, _ = train(dataclasses.replace(TINY, run_dir=str(root / "one"), devices=1))
    assert not same(one_device.params, straight.params)             # the devices really play their own games
    for row in read_metrics(root / "straight"):
        assert row["train/update_samples"] == row["train/agent_steps"], row   # every active sample, once
        assert row["game/games"] >= 0 and row["train/minibatches"] == 2 * cfg.num_epochs
    # Bad counts are named.
    for bad, match in ((3, "not a multiple"), (4, "local device")):
        try:
            resolve_devices(dataclasses.replace(TINY, devices=bad, num_envs=12 if bad == 4 else 8))
        except ValueError as e:
            assert match in str(e), e
        else:
            raise AssertionError(f"devices={bad} was accepted")
    assert resolve_devices(dataclasses.replace(TINY, devices=0, num_envs=9)).devices == 1
    assert resolve_devices(dataclasses.replace(TINY, devices=0)).devices == 2
    print("OK")
""")


def test_data_parallel_training_sums_the_devices_gradients_and_resumes_exactly():
    """Two XLA CPU devices: a minibatch step on two halves equals the step on the whole minibatch, advantage
    normalisation spans both devices, and two-device runs resume exactly and repeat with the same seed."""
    run = subprocess.run([sys.executable, "-c", DATA_PARALLEL_SCRIPT], capture_output=True, text=True,
                         timeout=900, env={**os.environ, "XLA_FLAGS": "", "JAX_PLATFORMS": "cpu"})
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-6000:]
    assert run.stdout.strip().endswith("OK")
