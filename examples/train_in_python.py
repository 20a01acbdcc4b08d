"""Train, watch and evaluate a team from Python instead of the CLI.

    python examples/train_in_python.py --run-dir runs/example --iterations 300
    python examples/train_in_python.py --run-dir runs/example --iterations 600 --resume   # continue exactly

It trains the default recipe (marladona.train.config.TrainConfig) with two changes made in one place each: a
reward weight of the environment (EnvParams.w_ball_to_goal) and the number of parallel games. Every
``--eval-every`` iterations a hook plays deterministic 3v3 games against the bot and prints the result; at the
end the trained policy plays the bot at 3v3, 5v5 and 11v11 (marladona.config.PlayConfig: from 5v5 on it observes
5 neighbours and the field grows with the team). The last line is JSON. Ctrl-C stops after the current
iteration with its checkpoint; ``--resume`` continues from it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import marladona.parallel as par
from marladona.evaluate.games import evaluate_policy
from marladona.train.config import TrainConfig
from marladona.train.runner import load_run_config, train


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run-dir", default="runs/example")
    ap.add_argument("--resume", action="store_true",
                    help="continue the run in --run-dir with its saved settings (--num-envs and --ball-to-goal "
                         "are the run's)")
    ap.add_argument("--iterations", type=int, default=300, help="last iteration of the run")
    ap.add_argument("--num-envs", type=int, default=256, help="parallel games per iteration (a new run)")
    ap.add_argument("--ball-to-goal", type=float, default=TrainConfig().env_params.w_ball_to_goal,
                    help="weight of the dense ball-to-goal reward (EnvParams.w_ball_to_goal; a new run)")
    ap.add_argument("--eval-every", type=int, default=50)
    ap.add_argument("--eval-games", type=int, default=100)
    ap.add_argument("--team-sizes", type=int, nargs="+", default=[3, 5, 11],
                    help="team sizes of the final evaluation against the bot")
    a = ap.parse_args()
    par.use_host_devices()  # one XLA device per core, before JAX's first computation (train() uses them all)

    if a.resume:  # the run's own saved configuration, with this invocation's last iteration
        config = dataclasses.replace(load_run_config(a.run_dir), resume=a.run_dir, iterations=a.iterations)
    else:
        base = TrainConfig()
        config = dataclasses.replace(base, run_dir=a.run_dir, iterations=a.iterations, num_envs=a.num_envs,
                                     env_params=base.env_params.replace(w_ball_to_goal=a.ball_to_goal))

    def evaluate(run_dir: Path, iteration: int, state, scalars: dict) -> None:
        if iteration % a.eval_every:
            return
        result = evaluate_policy(state.params, config, opponent="bot", games=a.eval_games)
        print(f"iteration {iteration}: W/D/L {result['win']}/{result['draw']}/{result['loss']} of "
              f"{result['games']} games against the bot (training reward {scalars['reward/total']:+.4f})",
              flush=True)

    state, run_dir = train(config, hooks=[evaluate])
    final = {n: evaluate_policy(state.params, config, opponent="bot", games=a.eval_games, team_size=n)
             for n in a.team_sizes}
    for n, r in final.items():
        print(f"{n}v{n}: W/D/L {r['win']}/{r['draw']}/{r['loss']} of {r['games']} games against the bot")
    print(json.dumps({"run_dir": str(run_dir), "iteration": int(state.iteration),
                      "against_bot": {f"{n}v{n}": {k: r[k] for k in ("games", "win", "draw", "loss")}
                                      for n, r in final.items()}}))


if __name__ == "__main__":
    main()
