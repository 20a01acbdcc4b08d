"""Step rates of the ecosystem interfaces: the PettingZoo ParallelEnv (one game), the Gymnasium Env (one game)
and VectorEnv (``--num-envs`` games), each with random actions against the bot, and the ONNX actor's
inference with onnxruntime for one team (``--team-size`` rows) and a batch of ``--onnx-batch`` agents.
Compilation is excluded (one warm-up step each). Not run in CI.

The last line is JSON: ``{"pettingzoo_steps_per_s": ..., "gym_steps_per_s": ..., "vector_steps_per_s": ...,
"vector_game_steps_per_s": ..., "onnx_team_ms": ..., "onnx_batch_ms": ..., ...}``.

    python bench/adapters.py [--team-size 3] [--steps 500] [--num-envs 256] [--onnx-batch 4096]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from marladona.adapters.common import AdapterConfig
from marladona.adapters.gymnasium import SoccerEnvGym, SoccerVectorEnv
from marladona.adapters.pettingzoo import parallel_env
from marladona.export import export_checkpoint, onnx_inputs, sample_observations

PRETRAINED = Path(__file__).resolve().parents[1] / "pretrained" / "3v3"


def _rate(step, reset, steps: int) -> float:
    reset()
    step()  # compile
    start = time.perf_counter()
    for _ in range(steps):
        if step():
            reset()
    return steps / (time.perf_counter() - start)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--team-size", type=int, default=3)
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--num-envs", type=int, default=256)
    ap.add_argument("--onnx-batch", type=int, default=4096)
    args = ap.parse_args()
    config = AdapterConfig(team_size=args.team_size, opponent="bot")

    pz = parallel_env(team_size=args.team_size, opponent="bot")
    rng = np.random.default_rng(0)

    def pz_step() -> bool:
        pz.step({a: rng.uniform(-1, 1, 5).astype(np.float32) for a in pz.agents})
        return not pz.agents

    pz_rate = _rate(pz_step, lambda: pz.reset(seed=0), args.steps)

    gym = SoccerEnvGym(config)
    act = rng.uniform(-1, 1, gym.action_space.shape).astype(np.float32)
    gym_rate = _rate(lambda: any(gym.step(act)[2:4]), lambda: gym.reset(seed=0), args.steps)

    vec = SoccerVectorEnv(args.num_envs, config)
    vact = rng.uniform(-1, 1, vec.action_space.shape).astype(np.float32)

    def vec_step() -> bool:
        vec.step(vact)
        return False  # the vector environment resets finished games itself

    vec_rate = _rate(vec_step, lambda: vec.reset(seed=0), args.steps)

    import onnxruntime as ort

    from marladona.env.soccer import SoccerEnv
    from marladona.train.checkpoint import load_checkpoint

    ckpt = load_checkpoint(PRETRAINED)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "policy.onnx"
        export_checkpoint(PRETRAINED, path)
        session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    env = SoccerEnv(ckpt.config.env)
    games = -(-args.onnx_batch // env.num_agents)
    obs = onnx_inputs(sample_observations(env, ckpt.config.env_params, team_sizes=[(3, 3)], games=games, steps=0))
    timings = {}
    for name, rows in (("onnx_team_ms", args.team_size), ("onnx_batch_ms", args.onnx_batch)):
        feed = {k: v[:rows] for k, v in obs.items()}
        session.run(["action"], feed)
        start = time.perf_counter()
        reps = 200 if rows < 64 else 20
        for _ in range(reps):
            session.run(["action"], feed)
        timings[name] = 1e3 * (time.perf_counter() - start) / reps

    result = {"pettingzoo_steps_per_s": pz_rate, "gym_steps_per_s": gym_rate, "vector_steps_per_s": vec_rate,
              "vector_game_steps_per_s": vec_rate * args.num_envs, **timings, "team_size": args.team_size,
              "num_envs": args.num_envs, "onnx_batch": args.onnx_batch, "cpus": os.cpu_count(),
              "machine": platform.processor() or platform.machine()}
    print(f"PettingZoo (1 game): {pz_rate:.0f} steps/s; Gymnasium Env (1 game): {gym_rate:.0f} steps/s; "
          f"VectorEnv ({args.num_envs} games): {vec_rate:.0f} steps/s = {vec_rate * args.num_envs:.0f} game steps/s")
    print(f"ONNX actor: {timings['onnx_team_ms']:.3f} ms for {args.team_size} agents, "
          f"{timings['onnx_batch_ms']:.2f} ms for {args.onnx_batch}")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
