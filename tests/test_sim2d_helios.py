"""Real HELIOS players (helios-base on librcsc) play a 3v3 game on our server against our bot, with rcssserver's
player parameters and with our agents' capabilities (``capabilities="matched"``); librcsc complains about
nothing either way.

Runs only where ``MARLADONA_HELIOS_DIR`` points at a built helios-base directory holding ``start.sh`` and
``sample_player`` (e.g. ``helios-base/build/bin``); skipped otherwise. Optional:
``MARLADONA_HELIOS_HALF_TIME`` (seconds per half, default 15). The games are Sim2D-style, two halves with play
going on after a goal, so that HELIOS meets half time and the second kick-off.
"""

from __future__ import annotations

import os
import pathlib

import pytest

HELIOS_DIR = os.environ.get("MARLADONA_HELIOS_DIR", "")

pytestmark = pytest.mark.skipif(
    not (
        HELIOS_DIR
        and (pathlib.Path(HELIOS_DIR) / "start.sh").is_file()
        and (pathlib.Path(HELIOS_DIR) / "sample_player").is_file()
    ),
    reason="set MARLADONA_HELIOS_DIR to a built helios-base directory with start.sh and sample_player",
)


@pytest.mark.parametrize("capabilities", ["native", "matched"])
def test_helios_plays_a_full_3v3_game(tmp_path, capabilities):
    from marladona.sim2d.evaluate import run_sim2d_games

    half = float(os.environ.get("MARLADONA_HELIOS_HALF_TIME", "15"))
    cmd = f"cd '{HELIOS_DIR}' && ./start.sh -h {{host}} -p {{port}} -P {{coach_port}} -t HELIOS"
    cmd += " -n {team_size}"
    r = run_sim2d_games(
        cmd, games=1, team_size=3, half_time_s=half, halves=2, end_on_goal=False, log_dir=str(tmp_path),
        game_timeout_s=900, capabilities=capabilities,
    )
    g = r["per_game"][0]
    log = pathlib.Path(g["client_log"]).read_text(errors="replace")
    print(g["teams"], g["score"], "cycles/s", g["cycles_per_s"], "warnings", r["client_warnings"])
    assert not g.get("timed_out")
    assert g["teams"]["l"] == "HELIOS"
    assert log.count("init ok.") == 3  # every HELIOS player was accepted
    assert g["duration_cycles"] == round(2 * half * 10)  # a Sim2D-style game of two halves ran to time over
    assert g["format"] == {"halves": 2, "half_time_s": half, "end_on_goal": False, "goal_width": 14.02}
    # HELIOS found and played the ball. Its share differs from game to game (HELIOS is not seeded): 1.7 % of one
    # native game's play was seen beside two workers' games, so any share counts, not a fixed one
    assert g["red"]["ownership"] > 0.0
    assert r["win"] + r["draw"] + r["loss"] == 1
    # no protocol complaint of librcsc: unknown parameters, view mismatch, lost commands, parse errors
    assert r["client_warnings"] == []


def test_helios_plays_from_scenario_starts_and_the_game_is_recorded(tmp_path):
    """HELIOS accepts the drop-ball starts of a scenario (no librcsc complaint) and the game is written as .rcg."""
    import numpy as np

    from marladona.evaluate.scenarios import SCENARIOS
    from marladona.sim2d.evaluate import run_sim2d_games
    from marladona.sim2d.rcg import read_rcg

    cmd = f"cd '{HELIOS_DIR}' && ./start.sh -h {{host}} -p {{port}} -P {{coach_port}} -t HELIOS -n {{team_size}}"
    r = run_sim2d_games(cmd, games=1, team_size=3, half_time_s=5.0, halves=2, end_on_goal=False,
                        log_dir=str(tmp_path), game_timeout_s=600, scenario="defensive",
                        record_dir=str(tmp_path / "games"))
    g = r["per_game"][0]
    assert not g.get("timed_out") and g["duration_cycles"] == 100
    assert r["client_warnings"] == []
    box = SCENARIOS["defensive"].ball_box
    for bx, by in g["starts"]:
        assert box[0] <= -bx / 52.5 <= box[1] and box[2] <= -by / 34.0 <= box[3]
    log = read_rcg(tmp_path / "games" / "game0.rcg")
    assert log["teams"] == ("HELIOS", "MARLadona") and len(log["players"]) == 6
    np.testing.assert_allclose(log["ball"][0], g["starts"][0], atol=1e-3)
    assert g["red"]["ownership"] > 0.0  # HELIOS played the ball


def test_helios_plays_the_roles_of_its_lineup(tmp_path):
    """With ``lineup`` (1, 7, 11) HELIOS fields an offensive half and its centre forward, which play farther from
    its goal than the two centre backs of the default numbering; librcsc accepts the numbers."""
    import numpy as np

    from marladona.sim2d.evaluate import run_sim2d_games
    from marladona.viz.replay import load_replay

    cmd = f"cd '{HELIOS_DIR}' && ./start.sh -h {{host}} -p {{port}} -P {{coach_port}} -t HELIOS -n {{team_size}}"
    depth, games = {}, 3
    for lineup in ((), (1, 7, 11)):
        out = tmp_path / (",".join(map(str, lineup)) or "default")
        r = run_sim2d_games(cmd, games=games, team_size=3, half_time_s=20.0, halves=1, end_on_goal=False,
                            log_dir=str(out), game_timeout_s=600, record_dir=str(out), lineup=lineup,
                            scenario="equal")
        assert r["client_warnings"] == [] and not any(g.get("timed_out") for g in r["per_game"])
        per_game = []
        for i in range(games):
            replay = load_replay(out / f"game{i}.json")
            pose = np.asarray(replay["pose"])  # [T, 6, 3]: blue 0-2, HELIOS 3-5 (defending the goal at +x)
            per_game.append(float(replay["field"]["half_length"] - pose[:, 4:, 0].mean()))
        depth[lineup] = float(np.mean(per_game))
    print(depth)
    # mean distance of the field players from HELIOS's goal line over 3 games, m at our scale. HELIOS is not
    # seeded, and single 20 s games overlapped (seen: centre backs 2.31-3.32, the line-up 2.69-3.90; means of 3
    # games: 2.93-3.06 against 3.25-3.41)
    assert depth[(1, 7, 11)] > depth[()] + 0.15


@pytest.mark.parametrize("goal_width", [14.02, 18.24])
def test_helios_scores_against_standing_players_and_the_goal_ends_the_game_cleanly(tmp_path, goal_width):
    """Our evaluation game (the first goal ends it, here from the defensive scenario's start) against a team
    that stands still: HELIOS's forwards score, and librcsc finds nothing wrong with the clock of the goal's
    cycle or of the end (a cycle that started in play counts, as in rcssserver; a repeated time in play makes
    librcsc warn "called twice"). On our full field's goal (18.24 Sim2D m) too: HELIOS takes the advertised
    width and still localises from the flags, which keep their default places."""
    from marladona.sim2d.evaluate import run_sim2d_games

    cmd = f"cd '{HELIOS_DIR}' && ./start.sh -h {{host}} -p {{port}} -P {{coach_port}} -t HELIOS -n {{team_size}}"
    r = run_sim2d_games(cmd, games=1, blue="idle", team_size=3, log_dir=str(tmp_path), game_timeout_s=600,
                        lineup=(1, 7, 11), scenario="defensive", goal_width=goal_width)
    g = r["per_game"][0]
    assert g["format"]["goal_width"] == goal_width
    assert not g.get("timed_out") and g["score"] == {"l": 1, "r": 0}
    assert g["duration_cycles"] < 300  # ended by the goal, before the 30 s
    assert r["client_warnings"] == []
