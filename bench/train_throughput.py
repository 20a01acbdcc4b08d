"""End-to-end training throughput: trained (active blue) agent-steps per second of the jitted training epoch
(rollout + GAE + PPO update) on the default 3v3 configuration against the bot.

The CPU is split into one XLA device per core first, and the training epoch runs data-parallel over
``--devices`` of them (default: all; ``TrainConfig.devices``), as ``marladona train`` does; in the same run the
one-device epoch is timed as the baseline (``--no-baseline`` skips it), and ``ratio_vs_one_device`` compares
the two.

Also times, on the same shapes, the environment alone (48 steps of ``SoccerEnv.step`` with the bot for red and
zero actions for blue) and the update alone (GAE + all PPO epochs on one rollout's batch); their shares of the
epoch are ``env_share`` and ``update_share`` (the rest is the policy's inference in the rollout). The shares
compare CPU time (core-seconds of this process), which other jobs on a shared machine disturb much less than
wall time; ``agent_steps_per_s`` is wall time.

    python bench/train_throughput.py [--num-envs 512] [--iterations 5] [--devices N] [--no-baseline]

The last line is JSON: ``{"agent_steps_per_s": ..., "env_share": ..., "update_share": ..., "devices": ...,
"one_device_agent_steps_per_s": ..., "ratio_vs_one_device": ...}``. The shares are of the one-device epoch.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import os
import time

import jax
import jax.numpy as jnp

import marladona.parallel as par
from marladona.policy.interface import join_teams
from marladona.train import ppo
from marladona.train.config import TrainConfig
from marladona.train.runner import Trainer


def _timed(fn, *args, repeats: int):
    """Best wall time and best CPU time (core-seconds, all threads) of ``repeats`` calls after a warm-up."""
    jax.block_until_ready(fn(*args))
    wall, cpu = float("inf"), float("inf")
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        jax.block_until_ready(fn(*args))
        wall, cpu = min(wall, time.perf_counter() - t0), min(cpu, time.process_time() - c0)
    return wall, cpu


def time_training(config: TrainConfig, iterations: int) -> tuple[Trainer, object, dict]:
    """Train ``iterations`` timed iterations (after one for compilation); returns the trainer, the final state
    and the sums."""
    trainer = Trainer(config)
    t0 = time.perf_counter()
    state = trainer.init_state()
    state, metrics = trainer.train_epoch(state, trainer.env_params)
    jax.block_until_ready(metrics)
    print(f"[{trainer.devices} device(s)] compile + first iteration: {time.perf_counter() - t0:.1f} s", flush=True)
    sums = {"steps": 0.0, "seconds": 0.0, "cpu": 0.0, "best_cpu": float("inf")}
    for i in range(iterations):
        t0, c0 = time.perf_counter(), time.process_time()
        state, metrics = trainer.train_epoch(state, trainer.env_params)
        jax.block_until_ready(metrics)
        dt, dc = time.perf_counter() - t0, time.process_time() - c0
        sums["steps"] += float(metrics["agent_steps"])
        sums["seconds"] += dt
        sums["cpu"] += dc
        sums["best_cpu"] = min(sums["best_cpu"], dc)
        print(f"[{trainer.devices} device(s)] iteration {i + 1}: {dt:.2f} s, "
              f"{float(metrics['agent_steps']) / dt:,.0f} agent-steps/s (CPU {dc:.2f} core-s)", flush=True)
    return trainer, state, sums


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--num-envs", type=int, default=TrainConfig().num_envs)
    ap.add_argument("--iterations", type=int, default=5, help="timed training iterations (after one warm-up)")
    ap.add_argument("--devices", type=int, default=0, help="data-parallel devices (0: all, one per core)")
    ap.add_argument("--no-baseline", action="store_true", help="skip the one-device baseline")
    args = ap.parse_args()
    par.use_host_devices()  # one XLA CPU device per core, before JAX's first computation
    config = dataclasses.replace(TrainConfig(), num_envs=args.num_envs, progress=False, devices=args.devices)
    print(f"3v3 vs bot, {config.num_envs} games x {config.ppo.num_steps} steps per iteration, "
          f"{jax.device_count()} {jax.devices()[0].platform} device(s), load average {os.getloadavg()[0]:.1f}",
          flush=True)
    trainer, state, main_sums = time_training(config, args.iterations)
    devices = trainer.devices
    one = main_sums
    if devices > 1 and not args.no_baseline:
        trainer, state, one = time_training(dataclasses.replace(config, devices=1), args.iterations)
    elif devices > 1:
        one = None
    env, env_params, cfg = trainer.env, trainer.env_params, config.ppo
    steps, seconds, cpu = main_sums["steps"], main_sums["seconds"], main_sums["cpu"]
    best_cpu = (one or main_sums)["best_cpu"]
    epoch_s = seconds / args.iterations

    # --- the environment alone -------------------------------------------------------------------------
    num_blue = env.num_agents // 2

    def env_only(key, env_state, obs):
        def step(carry, key_step):
            s, o = carry
            key_adversary, key_env = jax.random.split(key_step)
            red = trainer.task.act_opponents(state.task, key_adversary, o.actor, env_params)
            actions = join_teams(jnp.zeros_like(red[:, :num_blue]), red)
            s, o, *_ = env.step(jax.random.split(key_env, config.num_envs), s, actions, env_params)
            return (s, o), None

        return jax.lax.scan(step, (env_state, obs), jax.random.split(key, cfg.num_steps))[0]

    env_wall, env_cpu = _timed(jax.jit(env_only), jax.random.PRNGKey(1), state.env_state, state.obs, repeats=3)

    # --- the update alone --------------------------------------------------------------------------------
    rollout = jax.jit(functools.partial(ppo.rollout, env=env, network=trainer.network,
                                        task=trainer.task, num_steps=cfg.num_steps))
    _, _, _, transitions, _ = rollout(jax.random.PRNGKey(2), state.params, state.task, state.env_state, state.obs,
                                      env_params)
    optimizer = ppo.make_optimizer(cfg)

    def update(key, params, opt_state, learning_rate, transitions):
        batch = ppo.make_batch(transitions, cfg)

        def epoch(carry, key_shuffle):
            out = ppo.update_epoch(key_shuffle, *carry, batch, network=trainer.network, optimizer=optimizer,
                                   config=cfg, minibatch_size=config.minibatch_size)
            return out[:3], None

        return jax.lax.scan(epoch, (params, opt_state, learning_rate), jax.random.split(key, cfg.num_epochs))[0]

    update_wall, update_cpu = _timed(jax.jit(update), jax.random.PRNGKey(3), state.params, state.opt_state,
                                     state.learning_rate, transitions, repeats=2)

    one_rate = None if one is None else one["steps"] / one["seconds"]
    result = {
        "agent_steps_per_s": round(steps / seconds, 1),
        "devices": devices,
        "one_device_agent_steps_per_s": None if one_rate is None else round(one_rate, 1),
        "ratio_vs_one_device": None if one_rate is None else round(steps / seconds / one_rate, 2),
        "env_share": round(env_cpu / best_cpu, 3),
        "update_share": round(update_cpu / best_cpu, 3),
        "iteration_s": round(epoch_s, 3),
        "cpu_core_s_per_iteration": round(cpu / args.iterations, 3),
        "env_wall_s": round(env_wall, 3),
        "update_wall_s": round(update_wall, 3),
        "agent_steps_per_iteration": round(steps / args.iterations, 1),
        "num_envs": config.num_envs,
        "load_average": round(os.getloadavg()[0], 2),
    }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
