"""Play our team against an installed Sim2D team: ``run_sim2d_games`` (``marladona evaluate --opponent
sim2d``).

::

    run_sim2d_games(team_cmd: str, games: int = 1, *, blue: str = "bot", team_size: int = 3,
                    half_time_s: float | None = None, halves: int = 1, end_on_goal: bool = True,
                    synch: bool = True, fullstate: bool = False,
                    host: str = "127.0.0.1", seed: int = 0, game_timeout_s: float = 600.0,
                    log_dir: str | None = None, world: str = "env", kick_off_wait: int = 20,
                    connect_wait: int = 300, capabilities: str = "native",
                    scenario: Scenario | str | None = None, record_dir: str | None = None,
                    record_start: int = 0, lineup: tuple[int, ...] = (),
                    goal_width: float = 14.02) -> dict

For each game a fresh server is started on free ports, then ``team_cmd`` is run through the shell with these
placeholders filled in: ``{host}``, ``{port}`` (players), ``{coach_port}`` (online coach) and ``{team_size}``,
e.g. ``"/opt/helios-base/src/start.sh -h {host} -p {port} -P {coach_port} -t HELIOS -n {team_size}"``. The
team plays side l (our red); ``blue`` (``bot`` or a checkpoint path) plays side r. When the game is over the
team's process group is terminated. The result counts wins / draws / losses from blue's point of view and
averages the game metrics. ``capabilities="matched"`` gives the Sim2D team our agents' top speed, acceleration
and kick speed (see ``serve-sim2d --capabilities``).

The game is by default our evaluation game, the paper's: one half as long as our games
(``EnvParams.episode_length_s``, 30 s), ended by the first goal (``end_on_goal``). ``halves=2, half_time_s=15,
end_on_goal=False`` plays a Sim2D-style game instead: two halves, each opened by a kick-off, play going on after a
goal.

``scenario`` (a :class:`marladona.evaluate.scenarios.Scenario` or its name) starts every kick-off of the game
(each half's and after each goal) as a drop ball instead: the ball at a point drawn from the scenario's box with
the game's seed, every player (ours and the Sim2D team's) placed as at a training reset
(:class:`marladona.sim2d.game.GameConfig` ``ball_box``); ``None`` keeps the Sim2D kick-offs. ``record_dir``
writes each game there as ``game{i}.rcg`` and ``game{i}.json`` (``ServerConfig.record_dir``), numbered from
``record_start``. ``lineup`` gives the Sim2D team's players these uniform numbers in the order they connect
(:class:`marladona.sim2d.game.GameConfig` ``lineup``; a Sim2D team takes its players' roles from their numbers).
``goal_width`` is the goal in Sim2D metres (``serve-sim2d --goal-width``; 18.24 is our full field's 0.96 m goal).
"""

from __future__ import annotations

import asyncio
import os
import re
import signal
import subprocess
import tempfile
from typing import TYPE_CHECKING

from marladona.sim2d.bridge import CAPABILITIES, GOAL_WIDTH, check_goal_width
from marladona.sim2d.game import GameConfig
from marladona.sim2d.server import ServerConfig, Sim2DServer

if TYPE_CHECKING:
    from marladona.evaluate.scenarios import Scenario

WARNING_RE = re.compile(
    r"lost (dash|turn|move|turn_neck|change_view|say|pointto|attentionto)\?|does not match|"
    r"unknown parameter|illegal|\bERROR\b|\bwarning\b|got see without|called twice",
    re.IGNORECASE,
)
"""Lines of a Sim2D client's output that point at a protocol mismatch (librcsc's own diagnostics)."""
PERCEPTION_RE = re.compile(r"lost (kick|catch|tackle)\?")
"""librcsc's "lost kick?": the client believed the ball kickable and the server did not (a perception error of
the client, e.g. from the quantised vision, rather than a protocol error)."""


def _kill_group(proc: asyncio.subprocess.Process) -> None:
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        except PermissionError:
            return


async def _play_one(cfg: ServerConfig, team_cmd: str, log_path: str, game_timeout_s: float) -> dict:
    server = Sim2DServer(cfg, log=lambda m: None)
    await server.start()
    cmd = team_cmd.format(
        host=cfg.host, port=server.port, coach_port=server.coach_port, team_size=cfg.game.team_size
    )
    with open(log_path, "wb") as log:
        proc = await asyncio.create_subprocess_shell(
            cmd, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
        )
        try:
            summary = await asyncio.wait_for(server.run(), game_timeout_s)
        except asyncio.TimeoutError:
            summary = server.game.summary()
            summary["timed_out"] = True
        finally:
            server.close()
            _kill_group(proc)
            try:
                await asyncio.wait_for(proc.wait(), 10)
            except asyncio.TimeoutError:
                pass
    with open(log_path, errors="replace") as f:
        lines = f.read().splitlines()
    summary["client_warnings"] = [ln for ln in lines if WARNING_RE.search(ln)][:200]
    summary["client_lost_kicks"] = sum(1 for ln in lines if PERCEPTION_RE.search(ln))
    summary["client_log"] = log_path
    return summary


def run_sim2d_games(
    team_cmd: str,
    games: int = 1,
    *,
    blue: str = "bot",
    team_size: int = 3,
    half_time_s: float | None = None,
    halves: int = 1,
    end_on_goal: bool = True,
    synch: bool = True,
    fullstate: bool = False,
    host: str = "127.0.0.1",
    seed: int = 0,
    game_timeout_s: float = 600.0,
    log_dir: str | None = None,
    world: str = "env",
    kick_off_wait: int = 20,
    connect_wait: int = 300,
    capabilities: str = "native",
    scenario: Scenario | str | None = None,
    record_dir: str | None = None,
    record_start: int = 0,
    lineup: tuple[int, ...] = (),
    goal_width: float = GOAL_WIDTH,
) -> dict:
    """Play ``games`` games of ``blue`` against the Sim2D team started by ``team_cmd`` (see the module
    docstring).

    Returns ``{"games", "win", "draw", "loss", "win_rate", "goals_for", "goals_against", "ownership",
    "passes", "ownership_losses", "duration_s", "cycles_per_s", "client_warnings", "client_lost_kicks",
    "format", "per_game": [...]}`` with per-game averages for the metrics, all from blue's point of view, counted
    by :class:`marladona.evaluate.metrics.GameResults` (``GameResults.from_sim2d(result["per_game"])``);
    ``format`` is the game played: ``{"halves", "half_time_s", "end_on_goal", "goal_width"}``.
    """
    if games < 1:
        raise ValueError(f"games={games} is out of range; allowed >= 1")
    if half_time_s is None:
        from marladona.env.params import EnvParams

        half_time_s = EnvParams().episode_length_s
    if not 1 <= halves <= 10:
        raise ValueError(f"halves={halves} is out of range; allowed 1..10")
    if record_start < 0:
        raise ValueError(f"record_start={record_start} is out of range; allowed >= 0")
    if capabilities not in CAPABILITIES:
        raise ValueError(f"capabilities={capabilities!r} is not allowed; allowed: {', '.join(CAPABILITIES)}")
    check_goal_width("goal_width", goal_width)
    if not team_cmd.strip():
        raise ValueError("team_cmd is empty; give the command that starts the Sim2D team")
    if isinstance(scenario, str):
        from marladona.evaluate.scenarios import SCENARIOS

        if scenario not in SCENARIOS:
            raise ValueError(f"scenario={scenario!r} is not allowed; allowed: {', '.join(SCENARIOS)} or None")
        scenario = SCENARIOS[scenario]
    log_dir = log_dir or tempfile.mkdtemp(prefix="sim2d-team-")
    os.makedirs(log_dir, exist_ok=True)
    per_game = []
    for i in range(games):
        gc = GameConfig(
            team_size=team_size,
            half_time_s=half_time_s,
            halves=halves,
            end_on_goal=end_on_goal,
            synch=synch,
            fullstate=fullstate,
            blue=blue,
            seed=seed + i,
            kick_off_wait=kick_off_wait,
            connect_wait=connect_wait,
            ball_box=None if scenario is None else scenario.ball_box,
            lineup=tuple(lineup),
        )
        cfg = ServerConfig(
            host=host, port=0, coach_port=0, synch=synch, world=world, capabilities=capabilities, game=gc,
            goal_width=goal_width, record_dir=record_dir, record_name=f"game{record_start + i}",
        )
        per_game.append(
            asyncio.run(_play_one(cfg, team_cmd, os.path.join(log_dir, f"game{i}.log"), game_timeout_s))
        )
    from marladona.evaluate.metrics import GameResults, outcome_counts

    results = GameResults.from_sim2d(per_game)
    counts = outcome_counts(results)
    n = counts["games"]
    rates = [g["cycles_per_s"] for g in per_game if g.get("cycles_per_s")]
    return {
        "games": n,
        "win": counts["win"],
        "draw": counts["draw"],
        "loss": counts["loss"],
        "win_rate": counts["win"] / n,
        "goals_for": counts["goals_for"] / n,
        "goals_against": counts["goals_against"] / n,
        "ownership": float(results.ownership[:, 0].mean()),
        "opponent_ownership": float(results.ownership[:, 1].mean()),
        "passes": float(results.passes[:, 0].mean()),
        "opponent_passes": float(results.passes[:, 1].mean()),
        "ownership_losses": float(results.ownership_losses[:, 0].mean()),
        "opponent_ownership_losses": float(results.ownership_losses[:, 1].mean()),
        "duration_s": float(results.duration_s.mean()),
        "cycles_per_s": sum(rates) / len(rates) if rates else None,
        "client_warnings": [w for g in per_game for w in g["client_warnings"]][:200],
        "client_lost_kicks": sum(g["client_lost_kicks"] for g in per_game),
        "capabilities": capabilities,
        "format": per_game[0]["format"],
        "scenario": None if scenario is None else scenario.name,
        "per_game": per_game,
    }
