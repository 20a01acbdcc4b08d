"""``marladona <command>``: train, pack, evaluate, render, value-map, league, analyse, demo, serve-sim2d, export.

``marladona train``, ``evaluate`` and ``demo`` are generated from their config dataclasses (tyro), so every
option is documented in ``--help``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
from typing import Annotated, Literal

import tyro

from marladona.config import PlayConfig
from marladona.sim2d.bridge import GOAL_WIDTH, check_goal_width

USAGE = """usage: marladona <command> [options]

commands:
  train        train the blue team with PPO (marladona train --help)
  pack         write a run's newest checkpoint with its train state and history, to continue it elsewhere
  evaluate     play deterministic games of a checkpoint: scenarios x adversaries, table and figure
  render       draw one game of a checkpoint: trajectories, frames, GIF/MP4, replay viewer, rcg log
  value-map    heat maps of the critic's value over the ball's and an agent's position
  league       ratings of checkpoints, the bot and a Sim2D team from round-robin games
  analyse      how recorded games were played: possession, ball losses, shots (from replay files)
  demo         simulate scripted games and draw one (no training)
  serve-sim2d  serve a game to RoboCup Soccer Simulation 2D clients
  export       write a checkpoint's actor as an ONNX file (needs marladona[onnx])
"""


@dataclasses.dataclass(frozen=True)
class EvaluateArgs:
    """Play deterministic games of a trained checkpoint (blue) in scenarios against adversaries (red)."""

    checkpoint: str
    """Checkpoint directory, or a run directory (its newest checkpoint)."""
    scenarios: str = "equal"
    """Comma-separated scenarios (ball spawn): offensive (deep in blue's half), equal (centre), defensive (deep in
    red's half), or all."""
    opponents: str = "bot"
    """Comma-separated red teams: bot (the pressing bot), formation (the bot holding a line, as HELIOS does),
    static, a '+'-joined mixture of them, self (the checkpoint itself), sim2d (needs --sim2d-team-cmd; every
    kick-off becomes a drop ball in the scenario) or checkpoint directories. --opponent is the same option."""
    games: int = 100
    """Games per scenario and opponent."""
    seed: int = 0
    """Seed of the start positions (and of the Sim2D games)."""
    field_level: int | None = None
    """Field level (default: the highest level of the training configuration)."""
    team_size: int | None = None
    """Players per team, 1..11 (default: the trained maximum team size)."""
    sim2d_pitch: bool = False
    """Play the games against our adversaries on the Sim2D pitch's length and goal at our scale (5.53 m, goal
    0.74 m; a field level above the checkpoint's, EnvParams.with_top_level) instead of --field-level: what
    the team meets against Sim2D teams."""
    goalie_catch: Literal["checkpoint", "none", "red", "blue", "both"] = "checkpoint"
    """Whose goalie (slot 0) catches the ball in its penalty area in the games against our adversaries
    (EnvParams.goalie_catch; red: the adversary's keeper): 'checkpoint' keeps the training configuration's rule.
    Sim2D games keep Sim2D's own rule."""
    sim2d_kick: Literal["checkpoint", "none", "red", "blue", "both"] = "checkpoint"
    """Whose agents kick as Sim2D players (the whole kick disc, the command reached at once;
    EnvParams.sim2d_kick) in the games against our adversaries: 'checkpoint' keeps the training configuration's."""
    sim2d_team_cmd: str = ""
    """Opponent sim2d: the shell command that starts the Sim2D team (e.g. a HELIOS start script)."""
    sim2d_games: int | None = None
    """Games against the Sim2D team (default: --games)."""
    sim2d_capabilities: Literal["native", "matched"] = "native"
    """Opponent sim2d: its players' movement and kick: 'native' (rcssserver's parameters) or 'matched' (our
    agents' top speed, acceleration and kick speed); recorded in each sim2d cell of results.json."""
    sim2d_lineup: tuple[int, ...] = ()
    """Opponent sim2d: the uniform numbers its players get, in the order they connect (team-size distinct numbers
    in 1-11; none: 1 to the team size). A Sim2D team plays the roles its formation gives these numbers (with
    helios-base, 1 7 11: the goalie, an offensive half and the centre forward)."""
    sim2d_goal_width: float = GOAL_WIDTH
    """Opponent sim2d: the goal in Sim2D metres, advertised to the team and simulated (rcssserver's 14.02 m, 0.74 m
    of ours; 18.24 is our full field's 0.96 m goal); with --sim2d-pitch the games against our adversaries use it
    too. Recorded in each sim2d cell's game."""
    play: PlayConfig = dataclasses.field(default_factory=PlayConfig)
    """How the checkpoint plays team sizes other than its trained one: neighbours observed and field size."""
    sim2d_record: bool = False
    """Opponent sim2d: also write each game as an rcssserver log and a replay, OUT/sim2d/SCENARIO/game{i}.rcg and
    .json (needs --out)."""
    record: bool = False
    """Also write every game against our adversaries as a replay, OUT/replays/OPPONENT/SCENARIO/game{i}.json
    (needs --out; marladona analyse reads them, the browser viewer plays them)."""
    out: str = ""
    """Directory for results.json, results.md, figure.png and figure.svg (empty: write nothing)."""
    json: bool = False
    """Print one JSON line {"games": N, "win": ..., "draw": ..., "loss": ..., "cells": [...]} (totals over the
    cells, then each cell) instead of the table."""

    def __post_init__(self) -> None:
        if self.games < 1:
            raise ValueError(f"EvaluateArgs.games={self.games} is out of range; allowed >= 1")
        if self.team_size is not None and not 1 <= self.team_size <= 11:
            raise ValueError(f"EvaluateArgs.team_size={self.team_size} is out of range; allowed 1..11")
        if "sim2d" in [o.strip() for o in self.opponents.split(",")] and not self.sim2d_team_cmd.strip():
            raise ValueError("EvaluateArgs.sim2d_team_cmd is empty; opponent sim2d needs --sim2d-team-cmd")
        check_goal_width("EvaluateArgs.sim2d_goal_width", self.sim2d_goal_width)
        if self.sim2d_pitch and self.field_level is not None:
            raise ValueError(f"EvaluateArgs.sim2d_pitch and field_level={self.field_level} exclude each other: "
                             f"the Sim2D pitch is a field level of its own")
        if self.sim2d_record and not self.out:
            raise ValueError("EvaluateArgs.sim2d_record needs --out (the directory the games are written to)")
        if self.record and not self.out:
            raise ValueError("EvaluateArgs.record needs --out (the directory the games are written to)")


@dataclasses.dataclass(frozen=True)
class _ResumeOption:
    resume: str | None = None
    run_dir: str | None = None


def _train(argv: list[str]) -> int:
    import tyro

    from marladona.parallel import use_host_devices
    from marladona.train import checkpoint as ckpt_lib
    from marladona.train.config import TrainConfig
    from marladona.train.runner import load_run_config, resolve_config, restore_run, train

    # --resume RUN first: the run's saved config is the default of every other option, so that the options
    # given on the command line replace its values (and are refused below when they may not change).
    found, _ = tyro.cli(_ResumeOption, args=argv, prog="marladona train", return_unknown_args=True,
                        add_help=False)
    default, resume = TrainConfig(), found.resume
    if resume is not None:
        try:
            if ckpt_lib.is_checkpoint(resume):  # a packed run (runner.pack_run): continue it in --run-dir
                if found.run_dir is None:
                    raise ValueError("it is a checkpoint: --run-dir names the new run directory that continues it")
                resume = str(restore_run(resume, found.run_dir))
                print(f"marladona train: {found.resume} restored into {resume}", file=sys.stderr)
            default = load_run_config(resume)
        except (OSError, ValueError) as e:
            print(f"marladona train: --resume {found.resume}: {e}", file=sys.stderr)
            return 2
    config = tyro.cli(TrainConfig, args=argv, default=default, prog="marladona train",
                      description="Train the blue team with PPO against an adversary (red). Ctrl-C or SIGTERM "
                                  "stops the run after its current iteration, with that iteration's "
                                  "checkpoint; --resume RUN_DIR continues it exactly.")
    if resume is not None:
        config = dataclasses.replace(config, resume=resume)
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


@dataclasses.dataclass(frozen=True)
class PackArgs:
    """Write a run's newest checkpoint, with its train state and its history up to that iteration, to one
    checkpoint directory (a few MB) that plays as any checkpoint and continues the run exactly elsewhere:
    ``marladona train --resume DEST --run-dir NEW``."""

    run_dir: Annotated[str, tyro.conf.Positional, tyro.conf.arg(metavar="RUN_DIR")]
    """The run directory to pack."""
    dest: Annotated[str, tyro.conf.Positional, tyro.conf.arg(metavar="DEST")]
    """The checkpoint directory to write (an existing checkpoint there is replaced)."""
    logs: Annotated[tuple[str, ...] | None, tyro.conf.arg(metavar="NAME [NAME ...]")] = None
    """JSON-lines files of the run directory to carry (each line with an ``iteration``), where present; default:
    the evaluation logs of ``bench/time_to_skill.py`` (``viz.curves.RUN_LOGS``).
    ``metrics.jsonl`` is always carried, thinned to ``runner.CARRIED_METRICS``."""


def _pack(argv: list[str]) -> int:
    from marladona.train.runner import pack_run
    from marladona.viz.curves import RUN_LOGS

    args = tyro.cli(PackArgs, args=argv, prog="marladona pack")
    try:
        dest = pack_run(args.run_dir, args.dest, logs=RUN_LOGS if args.logs is None else args.logs)
    except (OSError, ValueError) as e:
        print(f"marladona pack: {e}", file=sys.stderr)
        return 2
    print(f"marladona pack: {args.run_dir} packed into {dest} ({', '.join(sorted(p.name for p in dest.iterdir()))});"
          f" continue it with: marladona train --resume {dest} --run-dir NEW_RUN_DIR")
    return 0


def _evaluate(argv: list[str]) -> int:
    import tyro
    from rich.progress import Progress

    from marladona.evaluate.games import parse_opponents
    from marladona.evaluate.report import markdown_table, run_evaluation, write_report
    from marladona.evaluate.scenarios import parse_scenarios

    argv = [a.replace("--opponent", "--opponents", 1) if a == "--opponent" or a.startswith("--opponent=") else a
            for a in argv]  # the one-opponent spelling is the same option
    args = tyro.cli(EvaluateArgs, args=argv, prog="marladona evaluate")
    try:
        scenarios, opponents = parse_scenarios(args.scenarios), parse_opponents(args.opponents)
    except ValueError as e:
        print(f"marladona evaluate: {e}", file=sys.stderr)
        return 2
    with Progress(transient=True, disable=args.json) as bar:
        task = bar.add_task("evaluating", total=len(scenarios) * len(opponents))

        started = [0]

        def progress(label: str) -> None:  # called when a cell starts
            bar.update(task, description=label, completed=started[0])
            started[0] += 1

        report = run_evaluation(args.checkpoint, scenarios, opponents, team_size=args.team_size, games=args.games,
                                seed=args.seed, field_level=args.field_level, sim2d_pitch=args.sim2d_pitch,
                                sim2d_team_cmd=args.sim2d_team_cmd,
                                sim2d_games=args.sim2d_games, sim2d_capabilities=args.sim2d_capabilities,
                                sim2d_lineup=args.sim2d_lineup, sim2d_goal_width=args.sim2d_goal_width,
                                sim2d_record_dir=os.path.join(args.out, "sim2d") if args.sim2d_record else None,
                                play=args.play, progress=progress,
                                replay_dir=os.path.join(args.out, "replays") if args.record else None,
                                goalie_catch=None if args.goalie_catch == "checkpoint" else args.goalie_catch,
                                sim2d_kick=None if args.sim2d_kick == "checkpoint" else args.sim2d_kick)
    if args.out:
        files = write_report(report, args.out)
    if args.json:
        cells = report["cells"]
        line = {k: sum(c[k] for c in cells) for k in ("games", "win", "draw", "loss", "goals_for", "goals_against")}
        line.update(win_rate=line["win"] / line["games"], team_size=report["team_size"], seed=report["seed"],
                    field_level=report["field_level"], sim2d_pitch=report["sim2d_pitch"],
                    sim2d_goal_width=report["sim2d_goal_width"],
                    goalie_catch=report["goalie_catch"], sim2d_kick=report["sim2d_kick"], play=report["play"],
                    cells=cells)
        print(json.dumps(line))
    else:
        print(markdown_table(report), end="")
        if args.out:
            print(f"wrote {', '.join(files.values())}")
    return 0


def _render(argv: list[str]) -> int:
    import tyro

    from marladona.viz.render import render_checkpoint

    args = tyro.cli(RenderArgs, args=argv, prog="marladona render")
    out = render_checkpoint(args.checkpoint, args.out, opponent=args.opponent, team_size=args.team_size,
                            seed=args.seed, scenario=args.scenario, gif_stride=args.gif_stride)
    print(json.dumps(out))
    return 0


def _value_map(argv: list[str]) -> int:
    import tyro

    from marladona.viz.render import value_maps

    args = tyro.cli(ValueMapArgs, args=argv, prog="marladona value-map")
    print(json.dumps(value_maps(args.checkpoint, args.out, opponent=args.opponent, team_size=args.team_size,
                                seed=args.seed, scenario=args.scenario, time_s=args.time_s, agent=args.agent,
                                resolution=args.resolution)))
    return 0


def _league(argv: list[str]) -> int:
    import tyro

    from marladona.evaluate.league import format_table, load_league, play_round, save_league

    args = tyro.cli(LeagueArgs, args=argv, prog="marladona league")
    league = load_league(args.file)
    names = [n.strip() for n in args.participants.split(",") if n.strip()]
    if names:
        play_round(league, names, games=args.games, team_size=args.team_size, sim2d_team_cmd=args.sim2d_team_cmd,
                   progress=lambda label: print(f"playing {label}", file=sys.stderr))
        save_league(args.file, league)
    print(format_table(league), end="")
    return 0


@dataclasses.dataclass(frozen=True)
class _GameArgs:
    """The one game a picture is drawn from."""

    checkpoint: str
    """Checkpoint directory, or a run directory (its newest checkpoint)."""
    out: str
    """Output directory."""
    opponent: str = "bot"
    """Red team: bot, static, self or a checkpoint directory."""
    team_size: int | None = None
    """Players per team, 1..11 (default: the trained maximum team size)."""
    scenario: Literal["offensive", "equal", "defensive"] = "equal"
    """Where the ball spawns."""
    seed: int = 0
    """Seed of the start positions."""


@dataclasses.dataclass(frozen=True)
class RenderArgs(_GameArgs):
    """Play one game of a checkpoint and write its trajectory figure, frames, GIF/MP4, replay (with its browser
    viewer) and rcssserver log."""

    gif_stride: int = 2
    """The GIF and MP4 show every n-th control step."""

    def __post_init__(self) -> None:
        if self.gif_stride < 1:
            raise ValueError(f"RenderArgs.gif_stride={self.gif_stride} is out of range; allowed >= 1")


@dataclasses.dataclass(frozen=True)
class ValueMapArgs(_GameArgs):
    """The critic's value of one blue agent as heat maps over the ball's and over its own position (files
    value_ball.png, value_agent.png)."""

    time_s: float = 2.0
    """The scene is the game's state this many seconds after the start (or its last state)."""
    agent: int = 0
    """Blue agent (0-based) whose value is drawn."""
    resolution: int = 80
    """Grid points per axis."""

    def __post_init__(self) -> None:
        if self.time_s < 0:
            raise ValueError(f"ValueMapArgs.time_s={self.time_s} is out of range; allowed >= 0")
        if not 2 <= self.resolution <= 1000:
            raise ValueError(f"ValueMapArgs.resolution={self.resolution} is out of range; allowed 2..1000")


@dataclasses.dataclass(frozen=True)
class LeagueArgs:
    """Ratings (openskill Plackett-Luce) of checkpoints, the bot and a Sim2D team from round-robin games, kept in
    a JSON file; each call with participants plays one more round and updates it."""

    file: str = "league.json"
    """The league file (created when missing)."""
    participants: str = ""
    """Comma-separated: checkpoint directories, bot, static, sim2d (empty: only print the table)."""
    games: int = 10
    """Games per pair."""
    team_size: int | None = None
    """Players per team (default: each blue checkpoint's trained maximum; Sim2D games: 3)."""
    sim2d_team_cmd: str = ""
    """Participant sim2d: the shell command that starts the Sim2D team."""

    def __post_init__(self) -> None:
        if self.games < 1:
            raise ValueError(f"LeagueArgs.games={self.games} is out of range; allowed >= 1")


@dataclasses.dataclass(frozen=True)
class AnalyseArgs:
    """How recorded games were played (marladona.evaluate.play): the share of play the ball was loose,
    contested or a team's alone, where it was, each team's spells on the ball and how they ended, and the shots
    and what became of them. Reads replay files (marladona evaluate --record, --sim2d-record,
    bench/helios_eval.py --out, marladona render); every PATH is one row of the table."""

    paths: Annotated[tuple[str, ...], tyro.conf.Positional]
    """Replay files, or directories searched for them (recursively)."""
    json: bool = False
    """Print one JSON line {"profiles": [{"path", ...profile}, ...]} instead of the table."""


def _replay_files(path: str) -> list[str]:
    if os.path.isfile(path):
        return [path]
    if not os.path.isdir(path):
        raise ValueError(f"paths: {path!r} is neither a replay file nor a directory")
    found = []
    for root, _, names in os.walk(path):
        found += [os.path.join(root, n) for n in names if n.endswith(".json")]
    return sorted(found)


def _analyse(argv: list[str]) -> int:
    import tyro

    from marladona.evaluate.play import PROFILE_HEADER, play_profile, profile_rows
    from marladona.viz.replay import FORMAT, check_replay

    args = tyro.cli(AnalyseArgs, args=argv, prog="marladona analyse")
    if not args.paths:
        print("marladona analyse: paths is empty; give one or more replay files or directories", file=sys.stderr)
        return 2
    profiles = []
    for path in args.paths:
        try:
            files = _replay_files(path)
            replays = []
            for f in files:
                with open(f) as fh:
                    data = json.load(fh)
                if isinstance(data, dict) and data.get("format") == FORMAT:  # other JSON files are skipped
                    replays.append(check_replay(data))
            if not replays:
                raise ValueError(f"paths: no replay file in {path!r}")
            profiles.append({"path": path, **play_profile(replays)})
        except (ValueError, OSError, json.JSONDecodeError) as e:
            print(f"marladona analyse: {e}", file=sys.stderr)
            return 2
    if args.json:
        print(json.dumps({"profiles": profiles}))
        return 0
    print(PROFILE_HEADER)
    for p in profiles:
        print("\n".join(profile_rows(p["path"], p)))
    return 0


EVALUATION_COMMANDS = {"render": _render, "value-map": _value_map, "league": _league, "analyse": _analyse}
"""Commands of the evaluation suite besides ``evaluate``."""


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(USAGE)
        return 0 if argv else 2
    command, rest = argv[0], argv[1:]
    if command == "train":
        return _train(rest)
    if command == "pack":
        return _pack(rest)
    if command == "evaluate":
        return _evaluate(rest)
    if command in EVALUATION_COMMANDS:
        return EVALUATION_COMMANDS[command](rest)
    if command == "demo":
        from marladona.demo import main as demo_main

        return demo_main(rest)
    if command == "serve-sim2d":
        from marladona.sim2d.server import main as serve_main

        return serve_main(rest)
    if command == "export":
        from marladona.export import main as export_main

        return export_main(rest)
    print(f"marladona: unknown command {command!r}\n\n{USAGE}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
