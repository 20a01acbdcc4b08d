"""Sim2D games in the evaluation scenarios (drop-ball starts at a ball drawn from the scenario's box, players as
at a training reset) and served games recorded as .rcg logs and replays.

A scripted test client plays red in the kinematic world with fullstate on; blue stands still.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from test_sim2d_client import Client, ServerThread, kinematic_config

from marladona.env.params import EnvParams
from marladona.evaluate.scenarios import SCENARIOS
from marladona.sim2d.bridge import PITCH_LENGTH, PITCH_WIDTH, Scales
from marladona.sim2d.rcg import read_rcg
from marladona.viz.replay import load_replay

_FS = re.compile(r"\(fullstate (\d+) .*?\(\(b\) ([-\d.e]+) ([-\d.e]+)")
_FS_ME = re.compile(r"\(\(p l 1(?: g)? \d+\) ([-\d.e]+) ([-\d.e]+)")


def _play(scenario: str, seed: int, record_dir=None) -> tuple[dict, list[str], dict[int, tuple]]:
    """One game of 2 halves of 1 s; the client dashes ahead. Returns the summary, the referee messages it heard
    and the fullstate (ball x, y, own x, y) per game time."""
    cfg = kinematic_config(team_size=1, half_time_s=1.0, kick_off_wait=2, fullstate=True, seed=seed,
                           ball_box=SCENARIOS[scenario].ball_box)
    if record_dir is not None:
        cfg.record_dir, cfg.record_name = str(record_dir), f"{scenario}{seed}"
    st = ServerThread(cfg).start()
    c = Client(st.port)
    referee, seen = [], {}
    try:
        c.init("Red", 18)
        while st.thread.is_alive():
            try:
                msgs = c.think("(dash 60)(turn 5)", timeout=2.0)
            except (AssertionError, OSError):
                break
            referee += [m.split()[-1].rstrip(")") for m in msgs if " referee " in m]
            if "time_up" in referee:
                c.send("(bye)")  # as librcsc clients do: the player leaves before the record is written
                st.thread.join(10)  # the server ends the game by itself
                break
            for m in msgs:
                fs, me = _FS.match(m), _FS_ME.search(m)
                if fs and me:
                    seen[int(fs.group(1))] = tuple(float(v) for v in (*fs.groups()[1:], *me.groups()))
    finally:
        c.close()
        st.stop()
    assert st.result is not None, st.error
    return st.result, referee, seen


@pytest.mark.parametrize("scenario", list(SCENARIOS))
def test_scenario_starts_place_the_ball_in_the_box(scenario):
    box = SCENARIOS[scenario].ball_box
    starts, first = [], None
    for seed in range(3):
        summary, referee, _ = _play(scenario, seed)
        first = first or summary["starts"]
        assert summary["duration_cycles"] == 20  # both halves were played
        assert not any(r.startswith("kick_off") for r in referee)
        assert referee[:2] == ["drop_ball", "play_on"]
        starts += summary["starts"]
    assert len(starts) >= 6  # each half of each game starts from the scenario
    # Sim2D -> blue's normalised frame: blue plays side r (a point reflection)
    xn = -np.array(starts)[:, 0] / (PITCH_LENGTH / 2)
    yn = -np.array(starts)[:, 1] / (PITCH_WIDTH / 2)
    assert np.all((xn >= box[0]) & (xn <= box[1]) & (yn >= box[2]) & (yn <= box[3])), (xn, yn)
    assert len({round(x, 6) for x in xn}) == len(xn)  # a new draw at every start
    assert _play(scenario, 0)[0]["starts"] == first  # same seed, same starts


def test_scenario_start_places_the_players_as_in_training():
    summary, _, seen = _play("equal", 5)
    x, y = seen[0][2:]  # the last fullstate at time 0 follows the drop ball: the player where it was placed
    box = EnvParams().spawn_red[0]  # red is side l; its team frame is Sim2D's
    step = 1.5  # moved off the ball at most
    assert box[0] * PITCH_LENGTH / 2 - step <= x <= box[1] * PITCH_LENGTH / 2 + step
    assert box[2] * PITCH_WIDTH / 2 - step <= y <= box[3] * PITCH_WIDTH / 2 + step


def test_served_game_is_recorded_as_rcg_and_replay(tmp_path):
    summary, _, seen = _play("defensive", 1, record_dir=tmp_path)
    assert summary["rcg"] == str(tmp_path / "defensive1.rcg")
    log = read_rcg(summary["rcg"])
    assert log["teams"] == ("Red", "MARLadona")
    assert sorted(log["players"]) == [("l", 1), ("r", 1)]
    # the log's ball and red player match the fullstate the server sent: one frame per cycle from the first
    # start on, frame i at game time i in the first half (the clock stands still at half time)
    assert len(log["time"]) > 20
    for i in range(10):
        np.testing.assert_allclose(log["ball"][i], seen[i][:2], atol=2e-3)
        np.testing.assert_allclose(log["players"][("l", 1)][i, :2], seen[i][2:], atol=2e-3)
    assert np.ptp(log["players"][("l", 1)][:10, 0]) > 1.0  # the client moved
    # the play modes as served: play_on from the start, before_kick_off at half time, time_over at the end
    modes = log["playmode"]
    assert modes[0] == "play_on" and modes[-1] == "time_over" and "before_kick_off" in modes[10:]
    # the first frame's ball is the scenario start; the replay holds the same game in our world frame
    np.testing.assert_allclose(log["ball"][0], summary["starts"][0], atol=1e-3)
    replay = load_replay(summary["replay"])
    assert replay["frames"] == len(log["time"]) and replay["team_size"] == [1, 1]
    ours = read_rcg(summary["rcg"], scales=Scales())
    np.testing.assert_allclose(ours["ball"], replay["ball"], atol=1e-4)


def _scripted_games(monkeypatch, calls: list[dict]) -> None:
    """``run_sim2d_games`` as ``marladona evaluate`` calls it, but in the kinematic world with blue idle and
    a game of 1 s (the games are real, the world cheap); ``calls`` collects the arguments."""
    import marladona.sim2d.evaluate as sim2d_evaluate

    real = sim2d_evaluate.run_sim2d_games

    def games(team_cmd, games=1, **kw):
        calls.append(dict(kw, games=games))
        kw.update(blue="idle", world="kinematic", half_time_s=1.0, kick_off_wait=2, team_size=1)
        return real(team_cmd, games, **kw)

    monkeypatch.setattr(sim2d_evaluate, "run_sim2d_games", games)


def test_evaluate_plays_sim2d_in_every_scenario_and_records_the_games(tmp_path, monkeypatch):
    import json
    import os
    import sys

    from marladona.cli import main

    calls: list[dict] = []
    _scripted_games(monkeypatch, calls)
    team = f"'{sys.executable}' '{os.path.join(os.path.dirname(__file__), 'sim2d_scripted_team.py')}' {{port}} 1"
    out = tmp_path / "eval"
    assert main(["evaluate", "--checkpoint", "pretrained/3v3", "--scenarios", "all", "--opponents", "sim2d",
                 "--sim2d-team-cmd", team, "--sim2d-games", "1", "--sim2d-capabilities", "matched",
                 "--sim2d-record", "--out", str(out)]) == 0
    assert [c["scenario"].name for c in calls] == ["offensive", "equal", "defensive"]
    assert {c["capabilities"] for c in calls} == {"matched"} and {c["blue"] for c in calls} == {"pretrained/3v3"}
    report = json.loads((out / "results.json").read_text())
    assert [c["scenario"] for c in report["cells"]] == ["offensive", "equal", "defensive"]
    assert all(c["capabilities"] == "matched" and c["games"] == 1 for c in report["cells"])
    # the evaluation game: one half ended by the first goal, as the suite's other games
    assert all(c["game"]["halves"] == 1 and c["game"]["end_on_goal"] for c in report["cells"])
    assert report["sim2d_capabilities"] == "matched"
    for name, scen in SCENARIOS.items():
        log = read_rcg(out / "sim2d" / name / "game0.rcg")
        assert log["teams"] == ("Scripted", "MARLadona") and len(log["time"]) > 20
        xn, yn = -log["ball"][0] / np.array([PITCH_LENGTH / 2, PITCH_WIDTH / 2])  # blue's frame
        box = scen.ball_box
        assert box[0] <= xn <= box[1] and box[2] <= yn <= box[3]
        assert (out / "sim2d" / name / "game0.json").is_file()


def test_helios_benchmark_records_every_game_under_its_own_number(tmp_path, monkeypatch, capsys, helios_bench):
    """``bench/helios_eval.py --out`` plays one game per call; game i of a scenario is ``game{i}`` (each call once
    wrote ``game0`` and renamed it, which overwrote game 0 with game 1). The Sim2D team here is the scripted one
    in the kinematic world, in place of HELIOS; the benchmark needs only a directory that looks like helios-base."""
    import json
    import os
    import sys

    helios = tmp_path / "helios"
    helios.mkdir()
    for name in ("start.sh", "sample_player"):
        (helios / name).write_text("")
    team = f"'{sys.executable}' '{os.path.join(os.path.dirname(__file__), 'sim2d_scripted_team.py')}' {{port}} 1"
    calls: list[dict] = []
    _scripted_games(monkeypatch, calls)
    import marladona.sim2d.evaluate as sim2d_evaluate

    scripted = sim2d_evaluate.run_sim2d_games
    monkeypatch.setattr(sim2d_evaluate, "run_sim2d_games", lambda cmd, games=1, **kw: scripted(team, games, **kw))
    bench = helios_bench
    out = tmp_path / "games"
    assert bench.main(["--helios-dir", str(helios), "--games", "3", "--scenarios", "equal", "--modes", "matched",
                       "--out", str(out)]) == 0
    assert [c["seed"] for c in calls] == [0, 1, 2] and {c["record_start"] for c in calls} == {0, 1, 2}
    starts = []
    for i in range(3):
        log = read_rcg(out / "matched" / "equal" / f"game{i}.rcg")
        assert (out / "matched" / "equal" / f"game{i}.json").is_file()
        starts.append(tuple(np.round(log["ball"][0], 3)))
    assert len(set(starts)) == 3  # three games, three seeds: no file holds another's game
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    matched = line["modes"]["matched"]
    assert matched["games"] == 3 and matched["opponent_catches"] == 0  # the scripted team has no goalie
    assert sum(matched["ball_thirds"]) == pytest.approx(100.0, abs=0.2)
    assert matched["decided_win"] is None or 0 <= matched["decided_win"] <= 100


def _game(blue_goals: int, red_goals: int) -> dict:
    """A Sim2D game summary with the fields the benchmark reads."""
    team = {"ownership": 0.2, "passes": 0, "ownership_losses": 0, "catches": 0, "tackles": 2, "tackle_hits": 1}
    return {"blue": dict(team, goals=blue_goals), "red": dict(team, goals=red_goals), "duration_s": 10.0,
            "ball_thirds": [0.2, 0.5, 0.3], "spread": [9.5, 19.0], "client_warnings": []}


def test_helios_benchmark_counts_the_wins_among_the_decided_games(helios_bench):
    """``decided_win``: of the games won or lost, the share won (draws left out), as the paper's split of games
    that hardly ever end level; none when every game is drawn."""
    stats = helios_bench._stats
    assert stats([_game(1, 0), _game(0, 1), _game(0, 0), _game(1, 0)])["decided_win"] == pytest.approx(66.67)
    assert stats([_game(1, 0), _game(0, 0)])["decided_win"] == 100.0
    assert stats([_game(0, 0), _game(0, 0)])["decided_win"] is None
    s = stats([_game(0, 1), _game(0, 0)])
    assert s["decided_win"] == 0.0 and s["draw"] == 50.0 and s["spread"] == [0.5, 1.0]
    assert (s["opponent_tackles"], s["opponent_tackle_hits"]) == (2.0, 1.0)  # HELIOS's, per game


def test_helios_benchmark_reports_what_helios_warned_about(helios_bench):
    """The benchmark counts HELIOS's warning lines and keeps the most frequent distinct ones with their counts,
    so that a count in the JSON line can be read."""
    a, b = "HELIOS 1: [{}, 0]  WARNING. no body command.", "world.updateAfterSense: called twice"
    games = [dict(_game(0, 0), client_warnings=[a.format(269), b, a.format(7)]),
             dict(_game(1, 0), client_warnings=[a.format(224)]), _game(0, 0)]
    s = helios_bench._stats(games)  # the same warning in other cycles counts as one line
    no_body = "HELIOS 1: [cycle]  WARNING. no body command."
    assert s["client_warnings"] == 4 and s["client_warning_lines"] == [[no_body, 3], [b, 1]]
    many = [dict(_game(0, 0), client_warnings=[f"warning {k}" for k in range(9)])]
    assert len(helios_bench._stats(many)["client_warning_lines"]) == helios_bench.WARNING_LINES
    assert helios_bench._stats([_game(0, 0)])["client_warning_lines"] == []


def test_serve_sim2d_options_set_the_scenario_and_the_record(tmp_path):
    from marladona.sim2d.server import parse_args

    cfg = parse_args(["--scenario", "defensive", "--record-dir", str(tmp_path)]).server_config()
    assert cfg.game.ball_box == SCENARIOS["defensive"].ball_box and cfg.record_dir == str(tmp_path)
    assert parse_args([]).server_config().game.ball_box is None  # Sim2D kick-offs by default
    with pytest.raises(SystemExit):
        parse_args(["--scenario", "corner"])


def test_a_bad_ball_box_is_refused_with_the_field():
    from marladona.sim2d.game import Game, GameConfig
    from marladona.sim2d.server import ServerConfig, make_world

    for box, words in (((-0.2, -0.5, 0.0, 0.1), "min <= max"), ((-1.5, 0.0, 0.0, 0.1), "ball_box[0]")):
        cfg = ServerConfig(world="kinematic", game=GameConfig(ball_box=box))
        with pytest.raises(ValueError, match=re.escape(words)):
            Game(cfg.game, make_world(cfg))


def _lineup_game(lineup, ball_box=None):
    from marladona.sim2d.game import Game, GameConfig
    from marladona.sim2d.server import ServerConfig, make_world

    game = Game(GameConfig(team_size=3, blue="idle", seed=4, lineup=lineup, ball_box=ball_box),
                make_world(ServerConfig(world="kinematic")))
    joined = [game.join("Cli", 18, k == 0) for k in range(3)]
    return game, joined


def test_a_lineup_numbers_the_sim2d_team_and_keeps_its_slots():
    """``GameConfig.lineup``: the Sim2D team's k-th player gets the k-th number and plays slot k; our team keeps
    1 to 3; the scenario start places each slot as without the lineup; reconnects take only the lineup's
    numbers; a bad lineup is refused by name."""
    from marladona.sim2d.game import GameConfig
    from marladona.sim2d.server import parse_args

    game, joined = _lineup_game((1, 7, 11))
    assert [(p.unum, p.slot, p.goalie) for p in joined] == [(1, 3, True), (7, 4, False), (11, 5, False)]
    assert sorted((p.unum, p.slot) for p in game.players.values() if p.side == "r") == [(1, 0), (2, 1), (3, 2)]
    assert game.join("Cli", 18, False) == "(error no_more_player_or_goalie_or_illegal_client_version)"
    game.leave(joined[1])
    assert game.reconnect("Cli", 2, 18) == "(error reconnect)"  # 2 is not in the lineup
    back = game.reconnect("Cli", 7, 18)
    assert (back.unum, back.slot) == (7, 4)
    # Scenario starts: the same seed places the same slots where the default numbering does.
    box = SCENARIOS["equal"].ball_box
    placed = []
    for lineup in ((1, 7, 11), ()):
        g, _ = _lineup_game(lineup, ball_box=box)
        g._scenario_start()
        placed.append(sorted((p.slot, round(p.b.x, 6), round(p.b.y, 6)) for p in g.players.values()))
    assert placed[0] == placed[1]
    for bad in ((1, 2), (1, 1, 2), (0, 2, 3), (1, 2, 12)):
        with pytest.raises(ValueError, match=r"GameConfig.lineup=.*3 distinct uniform numbers in 1..11"):
            GameConfig(team_size=3, lineup=bad)
    assert parse_args(["--lineup", "1", "7", "11"]).server_config().game.lineup == (1, 7, 11)
    assert parse_args([]).server_config().game.lineup == ()


def test_a_served_sim2d_team_hears_its_lineup_numbers():
    cfg = kinematic_config(team_size=2, lineup=(1, 9))
    st = ServerThread(cfg).start()
    clients = [Client(st.port), Client(st.port)]
    try:
        replies = [c.init("Red", 18, goalie=(k == 0)) for k, c in enumerate(clients)]
    finally:
        for c in clients:
            c.close()
        st.stop()
    assert [r.split()[:3] for r in replies] == [["(init", "l", "1"], ["(init", "l", "9"]]
