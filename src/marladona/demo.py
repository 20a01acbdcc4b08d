"""``marladona demo``: simulate a batch of games between two scripted teams and draw one of them.

Shows the environment end to end without training: the heuristic bot (or random actions) on both sides, a
rich progress bar, a summary of the games' events and a top-down PNG with trails of the first game.
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

import marladona
from marladona.config import check_int, check_range
from marladona.policy.interface import team_actions


def _policy(name: str):
    from marladona.policy.bot import bot_policy
    from marladona.policy.interface import random_policy, static_policy

    policies = {"bot": bot_policy, "random": random_policy, "static": static_policy}
    if name not in policies:
        raise ValueError(f"--blue/--red={name!r} must be one of bot, random, static")
    return policies[name]


def run_demo(games: int = 64, team_size: int = 3, seconds: float = 30.0, blue: str = "bot", red: str = "random",
             seed: int = 0, out: str = "demo.png", field_level: int = 3, quiet: bool = False) -> dict:
    """Play ``games`` games for ``seconds`` of game time; returns a summary dict and writes ``out``."""
    check_int("--games", games, 1, 1 << 20)
    check_int("--team-size", team_size, 1, 11)
    check_range("--seconds", seconds, 0.0, 3600.0, lo_open=True)
    env = marladona.SoccerEnv(marladona.EnvConfig(max_team_size=team_size, num_neighbours=5 if team_size >= 5 else 3))
    params = env.default_params.replace(team_size_min=team_size, team_size_max=team_size,
                                        field_level_min=field_level, field_level_max=field_level)
    params.validate(env.config)
    pol_blue, pol_red = _policy(blue), _policy(red)

    @jax.jit
    def play(key, state, obs):
        k_step, k_blue, k_red = jax.random.split(key, 3)
        act = team_actions(k_blue, k_red, obs.actor, params, pol_blue, pol_red)
        return env.step(jax.random.split(k_step, games), state, act, params)

    key = jax.random.key(seed)
    key, k0 = jax.random.split(key)
    state, obs = env.reset(jax.random.split(k0, games), params)
    steps = int(round(seconds / env.control_dt(params)))
    totals = {"goals": np.zeros(2, int), "games_ended": 0, "passes": np.zeros(2, int),
              "ownership_losses": np.zeros(2, int), "ball_out": 0}
    poses, balls = [np.asarray(state.pose[0])], [np.asarray(state.ball_pos[0])]
    active = np.asarray(state.active[0])
    recording = True  # the picture shows the first game up to its end (goal or time limit)
    from rich.progress import Progress
    t0 = time.perf_counter()
    with Progress(disable=quiet, transient=True) as progress:
        task = progress.add_task("simulating", total=steps)
        for _ in range(steps):
            key, k = jax.random.split(key)
            state, obs, rew, term, trunc, info = play(k, state, obs)
            ev = info["events"]
            totals["goals"] += np.asarray(ev["goal"]).sum(0)
            totals["passes"] += np.asarray(ev["pass"]).sum(0)
            totals["ownership_losses"] += np.asarray(ev["ownership_loss"]).sum(0)
            totals["ball_out"] += int(np.asarray(ev["ball_out"]).sum())
            totals["games_ended"] += int(np.asarray(term | trunc).sum())
            if recording and not bool(term[0] | trunc[0]):
                poses.append(np.asarray(state.pose[0]))
                balls.append(np.asarray(state.ball_pos[0]))
            else:
                recording = False
            progress.update(task, advance=1)
    elapsed = time.perf_counter() - t0
    from marladona.viz.topdown import render_game
    hl, hw, ghw = (float(v[0]) for v in env.geometry(jnp.array([field_level]), params))
    summary = {
        "games": games, "team_size": team_size, "blue": blue, "red": red, "steps": steps,
        "goals_blue": int(totals["goals"][0]), "goals_red": int(totals["goals"][1]),
        "passes_blue": int(totals["passes"][0]), "passes_red": int(totals["passes"][1]),
        "ownership_losses_blue": int(totals["ownership_losses"][0]),
        "ownership_losses_red": int(totals["ownership_losses"][1]),
        "ball_out": totals["ball_out"], "games_ended": totals["games_ended"],
        "env_steps_per_s": games * steps / elapsed, "image": out,
    }
    render_game(out, poses, balls, active, (hl, hw, ghw), params,
                title=f"{blue} (blue) vs {red} (red), {team_size}v{team_size}, first game")
    return summary


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="marladona demo", description=__doc__,
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--games", type=int, default=64, help="games simulated in parallel")
    ap.add_argument("--team-size", type=int, default=3, help="players per team (1..11)")
    ap.add_argument("--seconds", type=float, default=30.0, help="game time to simulate (s)")
    ap.add_argument("--blue", default="bot", help="blue's policy: bot, random or static")
    ap.add_argument("--red", default="random", help="red's policy: bot, random or static")
    ap.add_argument("--seed", type=int, default=0, help="random seed")
    ap.add_argument("--out", default="demo.png", help="PNG written with the first game")
    ap.add_argument("--json", action="store_true", help="print the summary as one JSON line")
    args = ap.parse_args(argv)
    try:
        summary = run_demo(args.games, args.team_size, args.seconds, args.blue, args.red, args.seed, args.out,
                           quiet=args.json)
    except ValueError as e:
        ap.error(str(e))
    if args.json:
        print(json.dumps(summary))
    else:
        for k, v in summary.items():
            print(f"{k:>24}: {v:.0f}" if isinstance(v, float) else f"{k:>24}: {v}")
    return 0
