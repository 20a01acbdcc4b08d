"""``marladona demo``: simulate a batch of games between two scripted teams and draw one of them.

Shows the environment end to end without training: the heuristic bot (or random actions) on both sides, a
rich progress bar, a summary of the games' events and a top-down PNG with trails of the first game.
"""

from __future__ import annotations

import dataclasses
import json
import time
from typing import Literal

import jax
import jax.numpy as jnp
import numpy as np

import marladona
from marladona.config import check_int, check_range
from marladona.env.params import EnvParams
from marladona.policy.interface import team_actions

Policy = Literal["bot", "random", "static"]


@dataclasses.dataclass(frozen=True)
class DemoArgs:
    """Simulate a batch of games between two scripted teams and draw the first one (no training)."""

    games: int = 64
    """Games simulated in parallel."""
    team_size: int = 3
    """Players per team (1 to 11)."""
    seconds: float = 30.0
    """Game time to simulate (s); a game that ends earlier restarts."""
    blue: Policy = "bot"
    """Blue's policy: the heuristic bot, uniform random actions, or standing still."""
    red: Policy = "random"
    """Red's policy: the heuristic bot, uniform random actions, or standing still."""
    seed: int = 0
    """Seed of the games' start positions and of the random actions."""
    field_level: int = 3
    """Field level of every game (0: the smallest field; the highest level is the full field)."""
    out: str = "demo.png"
    """PNG written with the first game."""
    json: bool = False
    """Print the summary as one JSON line (and no progress bar) instead of a table."""

    def __post_init__(self) -> None:
        check_int("DemoArgs.games", self.games, 1, 1 << 20)
        check_int("DemoArgs.team_size", self.team_size, 1, 11)
        check_range("DemoArgs.seconds", self.seconds, 0.0, 3600.0, lo_open=True)
        check_int("DemoArgs.field_level", self.field_level, 0, EnvParams().num_levels - 1)
        for side in ("blue", "red"):
            if getattr(self, side) not in ("bot", "random", "static"):
                raise ValueError(f"DemoArgs.{side}={getattr(self, side)!r} must be one of bot, random, static")


def _policy(name: str):
    from marladona.policy.bot import bot_policy
    from marladona.policy.interface import random_policy, static_policy

    return {"bot": bot_policy, "random": random_policy, "static": static_policy}[name]  # DemoArgs checked name


def run_demo(args: DemoArgs = DemoArgs()) -> dict:
    """Play ``args.games`` games for ``args.seconds`` of game time; returns a summary dict and writes
    ``args.out``."""
    games, team_size, seconds, blue, red = args.games, args.team_size, args.seconds, args.blue, args.red
    seed, out, field_level, quiet = args.seed, args.out, args.field_level, args.json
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
    state, obs = jax.jit(env.reset)(jax.random.split(k0, games), params)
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
    import tyro

    args = tyro.cli(DemoArgs, args=argv, prog="marladona demo")
    summary = run_demo(args)
    if args.json:
        print(json.dumps(summary))
    else:
        for k, v in summary.items():
            print(f"{k:>24}: {v:.0f}" if isinstance(v, float) else f"{k:>24}: {v}")
    return 0
