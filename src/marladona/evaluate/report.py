"""``marladona evaluate``: scenarios x opponents at one team size, written as ``results.json``, ``results.md`` and
the paper's Fig. 7 (``figure.png``, ``figure.svg``: rows of metrics, columns of scenarios, one bar colour per
opponent, 95 % intervals as error bars).

Sim2D games are played through :func:`marladona.sim2d.evaluate.run_sim2d_games` in every scenario: each
kick-off becomes a drop ball at a ball drawn from the scenario's box, the players placed as at a training reset.
Their cells record the Sim2D team's ``capabilities`` (``native`` or ``matched``).
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from marladona.env.params import TEAM_CHOICES
from marladona.evaluate.games import Opponent, play_games, record_games
from marladona.evaluate.metrics import Estimate, GameResults, outcome_counts, summarize
from marladona.evaluate.scenarios import PlayConfig, Scenario
from marladona.sim2d.bridge import GOAL_WIDTH

FIGURE_ROWS = (
    ("win", "Win (%)", 100.0), ("draw", "Draw (%)", 100.0), ("loss", "Loss (%)", 100.0),
    ("ownership", "Ball ownership (%)", 100.0), ("passes", "Passes", 1.0),
    ("ownership_losses", "Ownership losses", 1.0), ("goals_for", "Goals", 1.0),
    ("duration_s", "Game duration (s)", 1.0),
)
"""Fig. 7's rows: (metric, label, factor from the stored value)."""
COLOURS = ("#1f5fbf", "#e08a1e", "#3a9b3a", "#c8282d", "#7b4fb0", "#555555")
"""Bar colour of each opponent, in the order given."""


def cell(scenario: str, opponent: str, results: GameResults, **extra: Any) -> dict[str, Any]:
    """One (scenario, opponent) entry of ``results.json``: outcome counts, every metric's estimate and
    ``extra`` (e.g. a Sim2D cell's ``capabilities``)."""
    return {"scenario": scenario, "opponent": opponent, **extra, **outcome_counts(results),
            "metrics": {k: v.as_dict() for k, v in summarize(results).items()}}


def sim2d_results(checkpoint: str, team_cmd: str, games: int, team_size: int, seed: int,
                  scenario: Scenario | None = None, capabilities: str = "native",
                  record_dir: str | None = None, lineup: Sequence[int] = (),
                  goal_width: float = GOAL_WIDTH) -> tuple[GameResults, dict[str, Any]]:
    """Sim2D games of ``checkpoint`` against the team ``team_cmd`` starts, in ``scenario``: their
    :class:`GameResults` and the game played (``halves``, ``half_time_s``, ``end_on_goal``, ``goal_width``; the
    default of :func:`marladona.sim2d.evaluate.run_sim2d_games`, our evaluation game). ``record_dir``: each game's
    ``.rcg`` and replay there. ``lineup``: the Sim2D team's uniform numbers (:class:`marladona.sim2d.game.GameConfig`).
    ``goal_width``: the goal in Sim2D metres."""
    from marladona.sim2d.evaluate import run_sim2d_games

    out = run_sim2d_games(team_cmd, games, blue=checkpoint, team_size=team_size, seed=seed, scenario=scenario,
                          capabilities=capabilities, record_dir=record_dir, lineup=tuple(lineup),
                          goal_width=goal_width)
    return GameResults.from_sim2d(out["per_game"]), out["format"]


def run_evaluation(checkpoint: str, scenarios: Sequence[Scenario], opponents: Sequence[Opponent], *,
                   team_size: int | None = None, games: int = 100, seed: int = 0, field_level: int | None = None,
                   sim2d_pitch: bool = False,
                   sim2d_team_cmd: str = "", sim2d_games: int | None = None, sim2d_capabilities: str = "native",
                   sim2d_record_dir: str | None = None, sim2d_lineup: Sequence[int] = (),
                   sim2d_goal_width: float = GOAL_WIDTH,
                   play: PlayConfig = PlayConfig(),
                   goalie_catch: str | None = None, sim2d_kick: str | None = None,
                   replay_dir: str | None = None,
                   progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Play every (scenario, opponent) cell and return the ``results.json`` content (every number).

    ``sim2d_games`` (default ``games``) sets the number of Sim2D games (they run in real processes),
    ``sim2d_capabilities`` the Sim2D team's movement and kick (``native`` or ``matched``), ``sim2d_record_dir``
    a directory for their ``.rcg`` logs and replays (``SCENARIO/game{i}.rcg``, ``.json``), ``sim2d_lineup``
    the uniform numbers the Sim2D team's players get (none: 1 to the team size), ``sim2d_goal_width`` the
    goal of the Sim2D games in Sim2D metres (rcssserver's 14.02 by default). ``sim2d_pitch``
    plays the other games on the Sim2D pitch's length and that goal (:meth:`marladona.sim2d.bridge.Scales.field`), a
    field level above the checkpoint's, instead of ``field_level``. ``goalie_catch`` (a key of
    :data:`marladona.env.params.TEAM_CHOICES`; default the checkpoint's ``EnvParams.goalie_catch``) sets which
    goalies catch in those games, ``sim2d_kick`` (a key of the same table; default the checkpoint's) whose agents
    kick as Sim2D players there; the Sim2D games keep Sim2D's own rules. ``replay_dir`` writes every game against
    our adversaries as a replay (:mod:`marladona.viz.replay`), ``OPPONENT/SCENARIO/game{i}.json``, for
    ``marladona analyse``; the games are the same as without it."""
    from marladona.sim2d.bridge import Scales
    from marladona.train.checkpoint import load_checkpoint

    params, config = load_checkpoint(checkpoint)
    if sim2d_pitch:
        if field_level is not None:
            raise ValueError(f"sim2d_pitch and field_level={field_level} exclude each other")
        length, _, goal = Scales(goal_width=sim2d_goal_width).field()
        config = dataclasses.replace(config, env_params=config.env_params.with_top_level(length, goal))
    for name, value in (("goalie_catch", goalie_catch), ("sim2d_kick", sim2d_kick)):
        if value is None:
            continue
        if value not in TEAM_CHOICES:
            raise ValueError(f"{name}={value!r} is not allowed; allowed: {', '.join(TEAM_CHOICES)}")
        config = dataclasses.replace(config, env_params=config.env_params.replace(**{name: TEAM_CHOICES[value]}))
    size = config.env.max_team_size if team_size is None else team_size
    cells: list[dict[str, Any]] = []
    for opp in opponents:
        for scen in scenarios:
            if progress is not None:
                progress(f"{scen.name} vs {opp.name}")
            if opp.kind == "sim2d":
                if not sim2d_team_cmd.strip():
                    raise ValueError("opponents include sim2d but sim2d_team_cmd is empty")
                record = None if sim2d_record_dir is None else os.path.join(sim2d_record_dir, scen.name)
                res, game = sim2d_results(checkpoint, sim2d_team_cmd, sim2d_games or games, size, seed, scen,
                                          sim2d_capabilities, record, sim2d_lineup, sim2d_goal_width)
                cells.append(cell(scen.name, opp.name, res, capabilities=sim2d_capabilities, game=game,
                                  lineup=list(sim2d_lineup) or list(range(1, size + 1))))
                continue
            kw = dict(opponent=opp, games=games, seed=seed, field_level=field_level, team_size=size, scenario=scen,
                      play=play)
            if replay_dir is None:
                res = play_games(params, config, **kw)
            else:
                res, rec = record_games(params, config, **kw)
                write_replays(rec, config.env_params, os.path.join(replay_dir, _folder(opp.name), scen.name),
                              teams=(Path(str(checkpoint)).name or "blue", opp.name))
            cells.append(cell(scen.name, opp.name, res))
    return {
        "checkpoint": str(checkpoint), "team_size": size, "games": games, "seed": seed,
        "sim2d_games": (sim2d_games or games) if any(o.kind == "sim2d" for o in opponents) else 0,
        "sim2d_capabilities": sim2d_capabilities if any(o.kind == "sim2d" for o in opponents) else None,
        "field_level": field_level, "sim2d_pitch": sim2d_pitch,
        "sim2d_goal_width": sim2d_goal_width if sim2d_pitch or any(o.kind == "sim2d" for o in opponents) else None,
        "goalie_catch": list(config.env_params.goalie_catch), "sim2d_kick": list(config.env_params.sim2d_kick),
        "scenarios": [s.name for s in scenarios],
        "scenario_ball_boxes": {s.name: list(s.ball_box) for s in scenarios},
        "opponents": [o.name for o in opponents], "play": dataclasses.asdict(play), "cells": cells,
    }


def _fmt(e: dict[str, float], factor: float, digits: int) -> str:
    return f"{e['mean'] * factor:.{digits}f} [{e['low'] * factor:.{digits}f}, {e['high'] * factor:.{digits}f}]"


def _games_text(report: dict[str, Any]) -> str:
    sim2d = report.get("sim2d_games", 0)
    extra = f" ({sim2d} against the Sim2D team)" if sim2d and sim2d != report["games"] else ""
    return f"{report['games']} games per cell{extra}"


def markdown_table(report: dict[str, Any]) -> str:
    """One row per cell: games, W / D / L (%), ownership (%), passes, losses, goals, duration (95 % CI)."""
    head = ("| scenario | opponent | games | win % | draw % | loss % | ownership % | passes | ownership losses "
            "| goals for | goals against | duration (s) |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for c in report["cells"]:
        m = c["metrics"]
        lines.append(" | ".join([
            f"| {c['scenario']}", c["opponent"], str(c["games"]), _fmt(m["win"], 100, 0), _fmt(m["draw"], 100, 0),
            _fmt(m["loss"], 100, 0), _fmt(m["ownership"], 100, 0), _fmt(m["passes"], 1, 2),
            _fmt(m["ownership_losses"], 1, 2), _fmt(m["goals_for"], 1, 2), _fmt(m["goals_against"], 1, 2),
            _fmt(m["duration_s"], 1, 1)]) + " |")
    return (f"Checkpoint `{report['checkpoint']}`, {report['team_size']}v{report['team_size']}, "
            f"{_games_text(report)}, seed {report['seed']}; means with 95 % confidence intervals.\n\n"
            + "\n".join(lines) + "\n")


def draw_figure(report: dict[str, Any], paths: Sequence[str | os.PathLike]) -> list[str]:
    """The paper's Fig. 7 from a report: metric rows, scenario columns, one bar colour per opponent."""
    from marladona.viz.topdown import plt, save_figure

    scenarios, opponents = report["scenarios"], report["opponents"]
    by_key = {(c["scenario"], c["opponent"]): c["metrics"] for c in report["cells"]}
    rows = len(FIGURE_ROWS)
    fig, axes = plt.subplots(rows, len(scenarios), figsize=(2.6 * len(scenarios) + 1.2, 1.35 * rows + 0.8),
                             squeeze=False, sharey="row")
    width = 0.8 / max(1, len(opponents))
    for j, scen in enumerate(scenarios):
        for i, (metric, label, factor) in enumerate(FIGURE_ROWS):
            ax = axes[i, j]
            for k, opp in enumerate(opponents):
                m = by_key.get((scen, opp))
                if m is None:
                    continue
                e = Estimate(**m[metric])
                err = np.maximum(np.array([[e.mean - e.low], [e.high - e.mean]]) * factor, 0.0)
                ax.bar(k * width, e.mean * factor, width * 0.9, yerr=err, capsize=2,
                       color=COLOURS[k % len(COLOURS)], label=opp, error_kw={"linewidth": 0.8})
            ax.set_xticks([])
            ax.tick_params(labelsize=7)
            ax.grid(axis="y", linewidth=0.3, alpha=0.6)
            if j == 0:
                ax.set_ylabel(label, fontsize=7)
            if i == 0:
                ax.set_title(scen, fontsize=9)
    handles = [plt.Rectangle((0, 0), 1, 1, color=COLOURS[k % len(COLOURS)]) for k in range(len(opponents))]
    fig.legend(handles, opponents, loc="lower center", ncol=len(opponents), fontsize=8, frameon=False)
    fig.suptitle(f"{report['checkpoint']}, {report['team_size']}v{report['team_size']}, {_games_text(report)}",
                 fontsize=9)
    fig.tight_layout(rect=(0, 0.04, 1, 0.97))
    return save_figure(fig, paths)


def _folder(name: str) -> str:
    """A directory name for an opponent (a checkpoint path's separators become ``_``)."""
    return "".join(c if c.isalnum() or c in "+-_." else "_" for c in name).strip("._") or "opponent"


def write_replays(rec: Any, env_params: Any, directory: str | os.PathLike, teams: tuple[str, str]) -> list[str]:
    """Every game of a :class:`~marladona.evaluate.games.Recording` as ``directory/game{i}.json``."""
    from marladona.viz.replay import replay_from_recording, save_replay

    os.makedirs(directory, exist_ok=True)
    return [save_replay(os.path.join(directory, f"game{g}.json"), replay_from_recording(rec, env_params, g, teams))
            for g in range(rec.length.shape[0])]


def write_report(report: dict[str, Any], out_dir: str | os.PathLike) -> dict[str, str]:
    """``results.json``, ``results.md``, ``figure.png`` and ``figure.svg`` in ``out_dir``; returns the paths."""
    from marladona.train.checkpoint import atomic_write_bytes, atomic_write_json

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / "results.json", report)
    atomic_write_bytes(out / "results.md", markdown_table(report).encode())
    png, svg = draw_figure(report, [out / "figure.png", out / "figure.svg"])
    return {"json": str(out / "results.json"), "md": str(out / "results.md"), "png": png, "svg": svg}


def load_report(path: str | os.PathLike) -> dict[str, Any]:
    with open(path) as f:
        return json.load(f)
