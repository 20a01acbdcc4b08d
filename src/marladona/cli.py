"""``marladona <command>``: train, evaluate, demo, serve-sim2d.

``marladona train``, ``evaluate`` and ``demo`` are generated from their config dataclasses (tyro), so every
option is documented in ``--help``.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from typing import Literal

USAGE = """usage: marladona <command> [options]

commands:
  train        train the blue team with PPO (marladona train --help)
  evaluate     play deterministic games of a checkpoint against an adversary
  demo         simulate scripted games and draw one (no training)
  serve-sim2d  serve a game to RoboCup Soccer Simulation 2D clients
"""


@dataclasses.dataclass(frozen=True)
class EvaluateArgs:
    """Play deterministic games of a trained checkpoint (blue) against an adversary (red)."""

    checkpoint: str
    """Checkpoint directory, or a run directory (its newest checkpoint)."""
    opponent: Literal["bot", "static", "sim2d"] = "bot"
    """Red team: the heuristic bot, a static team, or an external Sim2D team (needs --sim2d-team-cmd)."""
    games: int = 100
    """Number of games."""
    seed: int = 0
    """Seed of the start positions (and of the Sim2D games)."""
    field_level: int | None = None
    """Field level (default: the highest level of the training configuration)."""
    team_size: int | None = None
    """Players per team (default: the trained maximum team size)."""
    sim2d_team_cmd: str = ""
    """--opponent sim2d: the shell command that starts the Sim2D team (e.g. a HELIOS start script)."""
    json: bool = False
    """Print one JSON line {"games": N, "win": ..., "draw": ..., "loss": ...} instead of the table."""

    def __post_init__(self) -> None:
        if self.games < 1:
            raise ValueError(f"EvaluateArgs.games={self.games} is out of range; allowed >= 1")
        if self.opponent == "sim2d" and not self.sim2d_team_cmd.strip():
            raise ValueError("EvaluateArgs.sim2d_team_cmd is empty; --opponent sim2d needs --sim2d-team-cmd")


@dataclasses.dataclass(frozen=True)
class _ResumeOption:
    resume: str | None = None


def _train(argv: list[str]) -> int:
    import tyro

    from marladona.parallel import use_host_devices
    from marladona.train.config import TrainConfig
    from marladona.train.runner import load_run_config, resolve_config, train

    # --resume RUN first: the run's saved config is the default of every other option, so that the options
    # given on the command line replace its values (and are refused below when they may not change).
    found, _ = tyro.cli(_ResumeOption, args=argv, prog="marladona train", return_unknown_args=True,
                        add_help=False)
    default = TrainConfig()
    if found.resume is not None:
        try:
            default = load_run_config(found.resume)
        except (OSError, ValueError) as e:
            print(f"marladona train: --resume {found.resume}: {e}", file=sys.stderr)
            return 2
    config = tyro.cli(TrainConfig, args=argv, default=default, prog="marladona train",
                      description="Train the blue team with PPO against an adversary (red).")
    if config.devices != 1:
        try:  # on a CPU: as many XLA devices as asked for, or one per core (before JAX's first computation)
            use_host_devices(config.devices or None)
        except RuntimeError:
            pass  # JAX already runs in this process (called from Python): train() checks the devices it has
    try:
        config = resolve_config(config)
    except ValueError as e:
        print(f"marladona train: {e}", file=sys.stderr)
        return 2
    _, run_dir = train(config)
    print(f"run directory: {run_dir}")
    return 0


def _evaluate(argv: list[str]) -> int:
    import tyro

    args = tyro.cli(EvaluateArgs, args=argv, prog="marladona evaluate")
    if args.opponent == "sim2d":
        from marladona.sim2d.evaluate import run_sim2d_games

        result = run_sim2d_games(args.sim2d_team_cmd, args.games, blue=args.checkpoint,
                                 team_size=args.team_size or 3, seed=args.seed)
    else:
        from marladona.evaluate.games import evaluate_policy
        from marladona.train.checkpoint import load_checkpoint

        params, config = load_checkpoint(args.checkpoint)
        result = evaluate_policy(params, config, opponent=args.opponent, games=args.games, seed=args.seed,
                                 field_level=args.field_level, team_size=args.team_size)
    if args.json:
        line = {k: result[k] for k in ("games", "win", "draw", "loss")}
        line.update({k: v for k, v in result.items() if k not in line and k != "per_game"})
        print(json.dumps(line))
    else:
        n = result["games"]
        print(f"{n} games vs {args.opponent}: win {result['win']} ({100 * result['win'] / n:.1f} %), "
              f"draw {result['draw']} ({100 * result['draw'] / n:.1f} %), "
              f"loss {result['loss']} ({100 * result['loss'] / n:.1f} %); "
              f"goals {result['goals_for']}:{result['goals_against']}")
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(USAGE)
        return 0 if argv else 2
    command, rest = argv[0], argv[1:]
    if command == "train":
        return _train(rest)
    if command == "evaluate":
        return _evaluate(rest)
    if command == "demo":
        from marladona.demo import main as demo_main

        return demo_main(rest)
    if command == "serve-sim2d":
        from marladona.sim2d.server import main as serve_main

        return serve_main(rest)
    print(f"marladona: unknown command {command!r}\n\n{USAGE}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
