"""How often a checkpoint's policy is flat: the share of its agents' steps in which every movement component of
the action (velocity and yaw rate) has a Beta with both concentrations below ``--threshold``.

The actor's concentrations are ``softplus(z) + 1``; a flat Beta (``alpha = beta = 1``) has the mean action 0, so
in deterministic play (evaluation, Sim2D games, exported models) an agent whose movement is flat stands still.
The benchmark plays ``--games`` deterministic games per scenario and opponent (the evaluation suite's scenarios,
3v3 on the top field level) and counts, over blue's active agents and the steps before each game ended, the flat
steps. With ``--replays DIR`` it also reads recorded games (our replay JSON files, for instance the Sim2D games
``bench/helios_eval.py --out`` writes) and evaluates blue's policy on their frames: observations are rebuilt from
the poses (velocities from frame differences, every history step the current frame, no observation noise) on
the replay's own field, so the figure is an estimate.

Several checkpoints may be given; the first is the baseline of the ``ratio`` column (flat share over the
baseline's, same games).

    python bench/flat_policy.py --checkpoints pretrained/3v3 runs/x/checkpoint [--games 100] [--replays DIR]

The last line is JSON: ``{"checkpoints": {path: {"env": {"bot/equal": share, ...}, "replays": share}}, ...}``.
"""

from __future__ import annotations

import argparse
import functools
import glob
import json
import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from marladona.env.layout import ACTION_LAYOUT, layout_slices
from marladona.env.soccer import SoccerEnv
from marladona.evaluate.games import probe_games
from marladona.evaluate.scenarios import SCENARIOS, parse_scenarios
from marladona.policy.gee import ActorCritic
from marladona.train.checkpoint import load_checkpoint

_ACTION = layout_slices(ACTION_LAYOUT)
MOVEMENT = np.r_[_ACTION["velocity"], _ACTION["yaw_rate"]]
"""Action components that move the agent (velocity command and yaw rate)."""


def flat_mask(dist, threshold: float) -> jax.Array:
    """``[...]`` True where every movement component's concentrations are below ``threshold``."""
    conc = jnp.maximum(dist.alpha, dist.beta)[..., MOVEMENT]
    return jnp.all(conc < threshold, axis=-1)


@functools.cache
def _flat_probe(threshold: float):
    """A :data:`marladona.evaluate.games.Probe`: flat and counted blue agent-steps of each step (one function
    object per threshold, so that the game loop compiles once per threshold)."""

    def probe(dist, state, finished):
        counted = state.active[:, :dist.alpha.shape[1]] & ~finished[:, None]
        return jnp.sum(flat_mask(dist, threshold) & counted), jnp.sum(counted)

    return probe


def env_share(params, config, opponent: str, scenario: str, games: int, seed: int, threshold: float) -> float:
    """Flat share of blue's active agent-steps in ``games`` deterministic games against ``opponent`` (the
    games of :func:`marladona.evaluate.games.play_games`)."""
    _, (flat, counted) = probe_games(params, config, _flat_probe(threshold), opponent=opponent, games=games,
                                     seed=seed, scenario=SCENARIOS[scenario])
    return float(np.sum(flat) / max(int(np.sum(counted)), 1))


def _first(n: int, x: jax.Array) -> jax.Array:
    return x[:, :n]


def replay_share(params, config, paths: list[str], threshold: float) -> tuple[float, int]:
    """Flat share of blue's agent-cycles in play (``play_on`` where the replay has play modes) over the
    replays, and the number of agent-cycles counted."""
    from marladona.viz.replay import load_replay

    net = ActorCritic(config.network)
    env = SoccerEnv(config.env)
    flat_total, counted_total = 0, 0
    for path in paths:
        replay = load_replay(path)
        nb, nr = replay["team_size"]
        if (nb, nr) != (config.env.max_team_size,) * 2:
            raise ValueError(f"{path}: team_size {replay['team_size']} differs from the checkpoint's "
                             f"{config.env.max_team_size}v{config.env.max_team_size}")
        f = replay["field"]
        ep = config.env_params
        ep = ep.replace(field_lengths=(2 * f["half_length"],) * ep.num_levels,
                        goal_widths=(2 * f["half_goal_width"],) * ep.num_levels, field_width=2 * f["half_width"],
                        noise_pos_actor=0.0, noise_vel_actor=0.0)
        pose = np.asarray(replay["pose"], np.float32)
        ball = np.asarray(replay["ball"], np.float32)
        vel = np.zeros_like(pose)
        vel[1:] = (pose[1:] - pose[:-1]) / replay["dt"]
        vel[1:, :, 2] = (np.angle(np.exp(1j * (pose[1:, :, 2] - pose[:-1, :, 2])))) / replay["dt"]
        bvel = np.zeros_like(ball)
        bvel[1:] = (ball[1:] - ball[:-1]) / replay["dt"]
        n = pose.shape[0]
        state = env.make_state(pose, ball, np.full((n, 2), nb), field_level=0, agent_vel=vel, ball_vel=bvel,
                               params=ep)
        obs = env.observe(jax.random.split(jax.random.PRNGKey(0), n), state, ep).actor
        dist = net.distribution(params, jax.tree.map(functools.partial(_first, nb), obs))
        flat = np.asarray(flat_mask(dist, threshold))
        in_play = np.ones(n, bool)
        if "playmode" in replay:
            in_play = np.asarray(replay["playmode"]) == "play_on"
        flat_total += int(flat[in_play].sum())
        counted_total += int(in_play.sum()) * nb
    return flat_total / max(counted_total, 1), counted_total


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--checkpoints", nargs="+", default=["pretrained/3v3"],
                    help="checkpoints; the first is the baseline of the ratio (default: pretrained/3v3)")
    ap.add_argument("--games", type=int, default=100, help="games per scenario and opponent (default 100)")
    ap.add_argument("--opponents", default="bot,self", help="comma-separated: bot, self (default: both)")
    ap.add_argument("--scenarios", default="all", help="comma-separated scenarios or all (default: all)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threshold", type=float, default=1.1,
                    help="a movement component is flat when both concentrations are below this (default 1.1)")
    ap.add_argument("--replays", default=None, metavar="DIR",
                    help="also evaluate on the replay JSON files under DIR (recursively)")
    args = ap.parse_args(argv)
    if args.games < 1:
        ap.error(f"--games {args.games} is out of range; allowed >= 1")
    if not args.threshold > 1.0:
        ap.error(f"--threshold {args.threshold} is out of range; allowed > 1 (concentrations are >= 1)")
    opponents = [o for o in args.opponents.split(",") if o]
    for o in opponents:
        if o not in ("bot", "self"):
            ap.error(f"--opponents: {o!r} is not one of bot, self")
    scenarios = [s.name for s in parse_scenarios(args.scenarios)]
    replays = sorted(glob.glob(os.path.join(args.replays, "**", "*.json"), recursive=True)) if args.replays else []
    if args.replays and not replays:
        ap.error(f"--replays {args.replays}: no replay JSON files there")
    t0 = time.time()
    out: dict[str, dict] = {}
    for path in args.checkpoints:
        params, config = load_checkpoint(path)
        res: dict = {"env": {}}
        for opp in opponents:
            for sc in scenarios:
                share = env_share(params, config, opp, sc, args.games, args.seed, args.threshold)
                res["env"][f"{opp}/{sc}"] = round(100.0 * share, 2)
                print(f"{path}: {opp} {sc}: flat {100 * share:.2f} % of blue's agent-steps", flush=True)
        if replays:
            share, n = replay_share(params, config, replays, args.threshold)
            res["replays"] = round(100.0 * share, 2)
            res["replay_agent_cycles"] = n
            print(f"{path}: {len(replays)} replays: flat {100 * share:.2f} % of {n} agent-cycles in play",
                  flush=True)
        out[path] = res
    base = out[args.checkpoints[0]]
    cols = list(base["env"]) + (["replays"] if replays else [])
    print(f"\nflat movement (% of blue's agent-steps; concentrations < {args.threshold}), {args.games} games per "
          f"cell, seed {args.seed}")
    print("| checkpoint | " + " | ".join(cols) + " |")
    print("|---|" + "---|" * len(cols))
    for path, res in out.items():
        vals = [res["env"][c] if c in res["env"] else res["replays"] for c in cols]
        ref = [base["env"][c] if c in base["env"] else base["replays"] for c in cols]
        cells = [f"{v:.1f}" + ("" if path == args.checkpoints[0] else f" ({v / r:.2f}x)" if r else "")
                 for v, r in zip(vals, ref, strict=True)]
        print(f"| {path} | " + " | ".join(cells) + " |")
    print(json.dumps({"checkpoints": out, "games": args.games, "seed": args.seed, "threshold": args.threshold,
                      "replays": len(replays), "wall_s": round(time.time() - t0, 1)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
