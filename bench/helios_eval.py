"""A checkpoint against HELIOS (helios-base) on our Sim2D server: the three scenarios, at native and at matched
capabilities.

Our checkpoint plays blue (side r), HELIOS red (side l), 3v3 by default, in synch mode. Every kick-off of a game
is a scenario start (:func:`marladona.sim2d.evaluate.run_sim2d_games` with ``scenario``): the ball drawn from
the scenario's box, every player placed as at a training reset. ``native`` gives the HELIOS players
rcssserver's movement and kick parameters, ``matched`` our agents' top speed, acceleration and kick speed. Game
``i`` of a scenario has seed ``seed + i`` in every mode, so both modes start from the same positions. A game is
our evaluation game, the paper's: one half of 30 s that the first goal ends (``--halves 2 --half-time 15
--no-end-on-goal``: two halves of 15 s, play going on after a goal). ``--lineup`` gives HELIOS's players other
uniform numbers, and so other roles of its formation (default 1 to the team size: in 3v3 its goalie and two
centre backs).

Prints one line per game, then a table per mode and scenario (W / D / L in %, ball ownership of both teams,
goals, where the ball was in play, HELIOS's goalie catches and tackles, both teams' spread), then a final JSON
line ``{"modes": {"native": {"games", "win", "draw", "loss", "ownership", "opponent_ownership", "goals_for",
"goals_against", "opponent_catches", "opponent_tackles", "opponent_tackle_hits", "ball_thirds", "spread", ...,
"scenarios": {"offensive": {...}, ...}}, "matched": {...}}, "goal_width", ...}``: W / D / L, ownership and
``ball_thirds`` in %, from blue's point of view; ``decided_win`` is the share of the decided games (won or
lost) that we won, in % (none decided: null); ``goal_width`` is the goal played, in Sim2D metres
(``--goal-width``); ``ball_thirds`` is the share of the play cycles with the ball in our third, the middle
third and HELIOS's third of the pitch; ``opponent_tackles`` and ``opponent_tackle_hits`` are HELIOS's tackles
per game, tried and those that moved the ball; ``client_warnings`` counts the warning lines HELIOS's players
printed and ``client_warning_lines`` holds the most frequent of them, with the game time left out, and their
counts; ``spread`` is, for us and for HELIOS, the mean distance from a player to its nearest teammate over the
play cycles, in metres at our scale.

Needs ``MARLADONA_HELIOS_DIR`` (or ``--helios-dir``): a built helios-base directory with ``start.sh`` and
``sample_player``; exits with status 2 naming it otherwise.

    python bench/helios_eval.py [--checkpoint pretrained/3v3] [--games 20] [--half-time 30] [--halves 1]
                                [--no-end-on-goal] [--lineup 1 7 11] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import time
from collections import Counter

MODES = ("native", "matched")
WARNING_LINES = 5  # distinct HELIOS warning lines kept per mode and scenario
CYCLE_RE = re.compile(r"\[\d+, \d+\]")  # librcsc's game time in its log lines: [cycle, stopped cycles]


def helios_dir(arg: str | None) -> str | None:
    """``arg`` or ``$MARLADONA_HELIOS_DIR`` where it is a built helios-base directory (``start.sh`` and
    ``sample_player``), else None."""
    d = arg or os.environ.get("MARLADONA_HELIOS_DIR", "")
    ok = d and os.path.isfile(os.path.join(d, "start.sh")) and os.path.isfile(os.path.join(d, "sample_player"))
    return d if ok else None


def _stats(per_game: list[dict]) -> dict:
    """W / D / L and ownership (%) of both teams, goals per game, from blue's point of view."""
    from marladona.evaluate.metrics import GameResults, outcome_counts

    res = GameResults.from_sim2d(per_game)
    c = outcome_counts(res)
    n = c["games"]
    return {
        "games": n,
        "win": round(100.0 * c["win"] / n, 2), "draw": round(100.0 * c["draw"] / n, 2),
        "loss": round(100.0 * c["loss"] / n, 2),
        # the share of the decided games (won or lost) that we won: the outcome split of games without draws
        "decided_win": round(100.0 * c["win"] / (c["win"] + c["loss"]), 2) if c["win"] + c["loss"] else None,
        "ownership": round(100.0 * float(res.ownership[:, 0].mean()), 2),
        "opponent_ownership": round(100.0 * float(res.ownership[:, 1].mean()), 2),
        "goals_for": round(c["goals_for"] / n, 3), "goals_against": round(c["goals_against"] / n, 3),
        # where the play was and how often the Sim2D goalie caught the ball (our team has no goalie)
        "opponent_catches": round(sum(g["red"]["catches"] for g in per_game) / n, 3),
        # HELIOS's tackles per game: attempts in play, and those that moved the ball (our agents cannot tackle)
        "opponent_tackles": round(sum(g["red"]["tackles"] for g in per_game) / n, 3),
        "opponent_tackle_hits": round(sum(g["red"]["tackle_hits"] for g in per_game) / n, 3),
        "ball_thirds": [round(100.0 * sum(g["ball_thirds"][k] for g in per_game) / n, 1) for k in range(3)],
        # mean distance (our metres) from a player to its nearest teammate: how compact each team plays
        "spread": [_mean_spread(per_game, t) for t in (0, 1)],
        "client_warnings": sum(len(g["client_warnings"]) for g in per_game),
        # what HELIOS warned about: its most frequent distinct warning lines (the cycle left out) with their counts
        "client_warning_lines": [[line, k] for line, k in Counter(
            CYCLE_RE.sub("[cycle]", w) for g in per_game for w in g["client_warnings"]).most_common(WARNING_LINES)],
        "timed_out": sum(1 for g in per_game if g.get("timed_out")),
    }


def _mean_spread(per_game: list[dict], team: int) -> float | None:
    from marladona.sim2d.bridge import Scales

    values = [g["spread"][team] for g in per_game if g.get("spread") and g["spread"][team] is not None]
    return round(sum(values) / len(values) / Scales().length, 3) if values else None


def _row(label: str, s: dict) -> str:
    own, mid, att = s["ball_thirds"]
    decided = "-" if s["decided_win"] is None else f"{s['decided_win']:.0f}"
    return (f"| {label} | {s['games']} | {s['win']:.0f} | {s['draw']:.0f} | {s['loss']:.0f} | {decided} | "
            f"{s['ownership']:.0f}"
            f" | {s['opponent_ownership']:.0f} | {s['goals_for']:.2f} | {s['goals_against']:.2f} | "
            f"{own:.0f} / {mid:.0f} / {att:.0f} | {s['opponent_catches']:.2f} | {s['opponent_tackle_hits']:.2f} / "
            f"{s['opponent_tackles']:.2f} | {_m(s['spread'][0])} / "
            f"{_m(s['spread'][1])} |")


def _m(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--checkpoint", default="pretrained/3v3", help="checkpoint (blue) (default: pretrained/3v3)")
    ap.add_argument("--games", type=int, default=20,
                    help="games per scenario and mode (default 20: 60 per mode over the three scenarios)")
    ap.add_argument("--scenarios", default="all", help="comma-separated scenarios or all (default: all)")
    ap.add_argument("--modes", default=",".join(MODES), help="comma-separated capabilities: native, matched")
    ap.add_argument("--team-size", type=int, default=3, help="players per team (default 3)")
    ap.add_argument("--half-time", type=float, default=None,
                    help="seconds per half (default: EnvParams.episode_length_s, our games' time limit, 30 s)")
    ap.add_argument("--halves", type=int, default=1, help="halves per game (default 1)")
    ap.add_argument("--end-on-goal", action=argparse.BooleanOptionalAction, default=True,
                    help="the first goal ends the game (default: on; with one 30 s half, the game of our "
                         "evaluation suite and of the paper)")
    ap.add_argument("--lineup", type=int, nargs="+", default=None, metavar="UNUM",
                    help="HELIOS's uniform numbers, one per player (default 1 to the team size: its goalie and "
                         "centre backs in 3v3); HELIOS plays the roles its formation gives them, e.g. 1 7 11")
    ap.add_argument("--goal-width", type=float, default=None, metavar="SIM2D_M",
                    help="goal width in Sim2D metres, advertised to HELIOS and simulated (default rcssserver's "
                         "14.02: 0.74 m of ours; 18.24 is our full field's 0.96 m goal, the goal the team meets "
                         "the bot on)")
    ap.add_argument("--seed", type=int, default=0, help="seed of game 0 of each scenario (default 0)")
    ap.add_argument("--helios-dir", default=None, help="helios-base directory (default: $MARLADONA_HELIOS_DIR)")
    ap.add_argument("--game-timeout", type=float, default=600.0, help="wall seconds per game at most")
    ap.add_argument("--out", default=None, help="write every game as MODE/SCENARIO/game{i}.rcg and .json here")
    a = ap.parse_args(argv)
    if a.games < 1:
        ap.error(f"--games={a.games} is out of range; allowed >= 1")
    if not 1 <= a.halves <= 10:
        ap.error(f"--halves={a.halves} is out of range; allowed 1..10")
    if a.half_time is not None and not 0.1 <= a.half_time <= 36000.0:
        ap.error(f"--half-time={a.half_time} is out of range; allowed 0.1..36000")
    if not 1 <= a.team_size <= 11:
        ap.error(f"--team-size={a.team_size} is out of range; allowed 1..11")
    lineup = tuple(a.lineup or ())
    from marladona.sim2d.bridge import GOAL_WIDTH, Scales
    from marladona.sim2d.game import GameConfig

    goal_width = GOAL_WIDTH if a.goal_width is None else a.goal_width
    try:
        Scales(goal_width=goal_width)  # the server's own check of the width
    except ValueError as e:
        ap.error(f"--goal-width: {e}")

    try:
        GameConfig(team_size=a.team_size, lineup=lineup)  # the server's own check of the numbers
    except ValueError as e:
        ap.error(f"--lineup: {e}")
    modes = [m.strip() for m in a.modes.split(",") if m.strip()]
    if not modes or any(m not in MODES for m in modes):
        ap.error(f"--modes={a.modes!r}: allowed a list of {', '.join(MODES)}")
    helios = helios_dir(a.helios_dir)
    if helios is None:
        print("helios_eval: HELIOS not found: set MARLADONA_HELIOS_DIR (or --helios-dir) to a built helios-base "
              "directory holding start.sh and sample_player", file=sys.stderr)
        return 2
    from marladona.evaluate.scenarios import parse_scenarios
    from marladona.sim2d.evaluate import run_sim2d_games

    try:
        scenarios = parse_scenarios(a.scenarios)
    except ValueError as e:
        ap.error(str(e))
    cmd = f"cd '{helios}' && ./start.sh -h {{host}} -p {{port}} -P {{coach_port}} -t HELIOS -n {{team_size}}"
    total = len(modes) * len(scenarios) * a.games
    done, t0 = 0, time.perf_counter()
    per: dict[str, dict[str, list[dict]]] = {m: {s.name: [] for s in scenarios} for m in modes}
    game: dict = {}
    for mode in modes:
        for scen in scenarios:
            for i in range(a.games):
                record = None if a.out is None else os.path.join(a.out, mode, scen.name)
                r = run_sim2d_games(cmd, 1, blue=a.checkpoint, team_size=a.team_size, half_time_s=a.half_time,
                                    halves=a.halves, end_on_goal=a.end_on_goal, seed=a.seed + i,
                                    game_timeout_s=a.game_timeout, capabilities=mode, scenario=scen,
                                    record_dir=record, record_start=i, lineup=lineup,
                                    goal_width=goal_width)
                g, game = r["per_game"][0], r["format"]
                per[mode][scen.name].append(g)
                done += 1
                print(f"[{done}/{total}] {mode} {scen.name} game {i}: MARLadona {g['score']['r']} - "
                      f"{g['score']['l']} HELIOS, ownership {100 * g['blue']['ownership']:.0f} / "
                      f"{100 * g['red']['ownership']:.0f} %, {g['cycles_per_s'] or 0:.0f} cycles/s, "
                      f"{time.perf_counter() - t0:.0f} s"
                      + (f", {len(g['client_warnings'])} HELIOS warning lines" if g["client_warnings"] else ""),
                      flush=True)
    out = {"checkpoint": a.checkpoint, "team_size": a.team_size, "lineup": list(lineup or range(1, a.team_size + 1)),
           **game,
           "games_per_scenario": a.games, "seed": a.seed, "modes": {}}
    what = f"{game['halves']} x {game['half_time_s']:g} s" + (", the first goal ends it" if game["end_on_goal"] else "")
    what += f", goal {game['goal_width']:g} m (Sim2D; {game['goal_width'] / Scales().length:.2f} m of ours)"
    print(f"\n{a.checkpoint} vs HELIOS, {a.team_size}v{a.team_size}, games of {what}; "
          "W / D / L, the wins among the decided games and ownership in % (ours / HELIOS), goals per game, the "
          "share of play with the ball in our third / the middle / HELIOS's third (%), HELIOS goalie catches per "
          "game, HELIOS tackles per game (that moved the ball / tried), spread (mean distance to the nearest "
          "teammate, m at our scale: ours / HELIOS)")
    print("| mode / scenario | games | win | draw | loss | won of decided | own | HELIOS own | goals for "
          "| goals against | ball: ours / middle / theirs | HELIOS catches | HELIOS tackles | spread |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for mode in modes:
        games = [g for gs in per[mode].values() for g in gs]
        s = _stats(games)
        s["scenarios"] = {name: _stats(gs) for name, gs in per[mode].items()}
        for name, ss in s["scenarios"].items():
            print(_row(f"{mode} / {name}", ss))
        print(_row(f"**{mode}**", s))
        out["modes"][mode] = s
    for mode in modes:
        for line, k in out["modes"][mode]["client_warning_lines"]:
            print(f"{mode}: HELIOS warned {k} x: {line}")
    out["wall_s"] = round(time.perf_counter() - t0, 1)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
