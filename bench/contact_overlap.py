"""How far bodies overlap in play: bot-against-bot 3v3 games, for one or more contact models and contact-solver
iteration counts.

The rigid-contact solver (``marladona.env.physics``, projected Jacobi) resolves a single contact exactly in one
iteration; coupled contacts (the light ball squeezed between two heavy agents, agent clusters) only partly. This
measures what that means in real games: ``--games`` games of the heuristic bot against itself (every game 3v3,
the top field level, auto-reset on) for ``--steps`` control steps, and after every control step of every game
the deepest overlap of the ball with an agent and of two agents. Printed per iteration count: the goals and
finished games (the play itself), the mean and upper quantiles of the ball overlap, the share of samples with
more than 5 and 20 mm, the share of the deep (> 20 mm) ones with two or more agents touching the ball, and the
same for agent pairs. Not run in CI.

The last line is JSON: ``{"games": ..., "steps": ..., "results": [{"contact_iterations": k, ...}, ...]}``.

    python bench/contact_overlap.py [--iterations 1 2 16] [--games 2048] [--steps 750] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import jax
import jax.numpy as jnp
import numpy as np

import marladona
from marladona.policy.bot import bot_policy

TEAM = 3


def overlaps(contact_model: int, contact_iterations: int, games: int, steps: int,
             seed: int) -> dict[str, np.ndarray]:
    """Per control step and game: deepest ball-agent and agent-agent overlap (m), agents touching the ball,
    and the finished games' goals."""
    env = marladona.SoccerEnv(marladona.EnvConfig(max_team_size=TEAM, contact_iterations=contact_iterations))
    p = env.default_params.replace(team_size_min=TEAM, team_size_max=TEAM, contact_model=contact_model)
    a = env.num_agents
    touch = p.agent_radius + p.ball_radius

    @jax.jit
    def run(key):
        k_reset, k_run = jax.random.split(key)
        state, obs = env.reset(jax.random.split(k_reset, games), p)

        def step(carry, k):
            state, obs = carry
            state, obs, _, terminated, truncated, info = env.step(jax.random.split(k, games), state,
                                                                 bot_policy(None, obs.actor, p), p)
            pos = state.pose[..., :2]
            d = jnp.linalg.norm(pos[:, :, None] - pos[:, None], axis=-1) + 1e3 * jnp.eye(a)
            d_ball = jnp.linalg.norm(pos - state.ball_pos[:, None], axis=-1)
            done = terminated | truncated
            return (state, obs), {"ball": jnp.maximum(touch - jnp.min(d_ball, axis=1), 0.0),
                                  "agents": jnp.maximum(2 * p.agent_radius - jnp.min(d, axis=(1, 2)), 0.0),
                                  "touching": jnp.sum(d_ball < touch + 0.01, axis=1),
                                  "goals": jnp.where(done, info["episode"].score.sum(-1), 0),
                                  "done": done}

        return jax.lax.scan(step, (state, obs), jax.random.split(k_run, steps))[1]

    return jax.device_get(run(jax.random.PRNGKey(seed)))


def summarise(model: int, k: int, out: dict[str, np.ndarray]) -> dict:
    ball, agents = out["ball"].ravel(), out["agents"].ravel()
    deep = out["ball"] > 0.02
    return {"contact_model": model, "contact_iterations": k, "finished_games": int(out["done"].sum()),
            "goals": int(out["goals"].sum()),
            "ball_overlap_mean_mm": round(1000 * float(ball.mean()), 2),
            "ball_overlap_p99_mm": round(1000 * float(np.quantile(ball, 0.99)), 1),
            "ball_overlap_p999_mm": round(1000 * float(np.quantile(ball, 0.999)), 1),
            "ball_overlap_max_mm": round(1000 * float(ball.max()), 1),
            "ball_over_5mm": round(float(np.mean(ball > 0.005)), 4),
            "ball_over_20mm": round(float(np.mean(deep)), 4),
            "deep_with_2plus_touching": round(float(np.mean(out["touching"][deep] >= 2)) if deep.any() else 0.0, 3),
            "agent_overlap_p999_mm": round(1000 * float(np.quantile(agents, 0.999)), 1),
            "agent_overlap_max_mm": round(1000 * float(agents.max()), 1),
            "agent_over_5mm": round(float(np.mean(agents > 0.005)), 5)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--contact-models", type=int, nargs="+", default=[1, 2], choices=[1, 2],
                    help="EnvParams.contact_model values to compare (1: the squeezed ball a rigid spacer; 2: the "
                         "ball's contacts solved together, the default)")
    ap.add_argument("--iterations", type=int, nargs="+", default=[1], help="contact iterations to compare")
    ap.add_argument("--games", type=int, default=2048, help="parallel games")
    ap.add_argument("--steps", type=int, default=750, help="control steps (0.08 s each)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, jax {jax.__version__}; "
          f"{args.games} bot-against-bot 3v3 games x {args.steps} control steps")
    results = []
    for model in args.contact_models:
        for k in args.iterations:
            t0 = time.perf_counter()
            r = summarise(model, k, overlaps(model, k, args.games, args.steps, args.seed))
            results.append(r)
            print(f"contact model {model}, {k:>2} iteration(s): {r['goals']} goals in {r['finished_games']} finished "
                  f"games | ball in an agent: mean {r['ball_overlap_mean_mm']} mm, p99 {r['ball_overlap_p99_mm']}, "
                  f"p99.9 {r['ball_overlap_p999_mm']}, max {r['ball_overlap_max_mm']}; > 5 mm "
                  f"{100 * r['ball_over_5mm']:.2f} %, > 20 mm {100 * r['ball_over_20mm']:.2f} % "
                  f"({100 * r['deep_with_2plus_touching']:.1f} % of these with 2+ agents on the ball) | agents: "
                  f"p99.9 {r['agent_overlap_p999_mm']} mm, max {r['agent_overlap_max_mm']}, > 5 mm "
                  f"{100 * r['agent_over_5mm']:.3f} % ({time.perf_counter() - t0:.0f} s)", flush=True)
    print(json.dumps({"games": args.games, "steps": args.steps, "seed": args.seed, "results": results}))


if __name__ == "__main__":
    main()
