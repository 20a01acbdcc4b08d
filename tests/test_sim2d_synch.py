"""Synch mode for a whole game with several clients, real-time mode, the referee's play modes and the CLI."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time

import pytest
from test_sim2d_client import Client, last, pairs, running_server, sx

from marladona.sim2d import server as server_mod
from marladona.sim2d.referee import Referee, RefereeConfig


def test_synch_mode_full_game_with_six_players():
    """3v3 of Sim2D clients (blue played by a second Sim2D team), 2 halves of 10 s = 200 cycles."""
    with running_server(team_size=3, blue="sim2d", half_time_s=10.0, kick_off_wait=2) as st:
        clients = []
        for team in ("Left", "Right"):
            for i in range(3):
                c = Client(st.port)
                c.init(team, 18, goalie=(i == 0))
                c.drain(0.05)
                c.send(f"(move {-10 - 5 * i} {3 * i})")
                clients.append(c)
        times, order_ok = [], True
        modes = []
        for _ in range(400):
            cycle = [c.think("(dash 30)(turn 5)") for c in clients]
            msgs = cycle[0]
            sb = last(msgs, "(sense_body")
            if sb is None:
                break
            # sense_body comes before think, see (if any) after sense_body
            heads = [m.split(" ")[0] for m in msgs]
            order_ok &= heads.index("(sense_body") < len(heads) and heads[-1] == "(think)"
            times.append(int(sx(sb)[1]))
            modes += [m.split()[-1].rstrip(")") for m in msgs if " referee " in m]
            if "time_up" in modes:
                break
        assert order_ok
        assert modes[:1] == ["kick_off_l"] and "half_time" in modes and "kick_off_r" in modes
        assert modes[-1] == "time_up"
        assert max(times) == 200
        # one cycle per step, never back
        assert all(b - a in (0, 1) for a, b in zip(times, times[1:], strict=False))
        sb = pairs(sx(last(clients[1].inbox, "(sense_body")))
        assert int(sb["dash"]) >= 200  # every cycle's dash executed
        for c in clients:
            c.close()
        st.thread.join(20)
        assert st.result is not None and st.result["duration_cycles"] == 200
        assert st.result["score"] == {"l": 0, "r": 0}


def test_real_time_mode_steps_every_100_ms():
    with running_server(team_size=1, synch=False, kick_off_wait=1) as st:
        c = Client(st.port)
        c.init("RT", 18)
        stamps = []
        for _ in range(200):
            m = c.recv(2.0)
            if m.startswith("(sense_body"):
                stamps.append(time.monotonic())
                c.send("(turn 10)")
            if len(stamps) >= 8:
                break
        gaps = [b - a for a, b in zip(stamps, stamps[1:], strict=False)]
        assert all(m != "(think)" for m in c.inbox)
        assert 0.07 < sum(gaps) / len(gaps) < 0.2
        sb = pairs(sx(last(c.inbox, "(sense_body")))
        assert int(sb["turn"]) >= 5  # commands arrive between steps and are executed
        c.close()


def test_referee_goal_out_and_restart():
    ref = Referee(RefereeConfig(half_time_cycles=100, goal_wait=3, kick_off_wait=1, drop_ball_cycles=4))
    ref.end_cycle(True, True, 0)
    assert ref.mode == "kick_off_l" and ref.announcements == ["kick_off_l"]
    ref.ball_played()
    assert ref.mode == "play_on"
    ref.goal("l")
    assert ref.mode == "goal_l" and ref.score == {"l": 1, "r": 0} and ref.announcements[-1] == "goal_l_1"
    t = ref.time
    ref.end_cycle(True, True, 0)
    assert ref.time == t + 1  # rcssserver: the cycle the goal came in started in play, and counts
    ref.end_cycle(True, True, 0)
    assert ref.mode == "goal_l" and ref.time == t + 1 and ref.stopped == 1  # the clock stands after the goal
    ref.end_cycle(True, True, 0)
    assert ref.mode == "kick_off_r" and ref.time == t + 2 and ref.stopped == 0  # the cycle ending the stop counts
    ref.ball_played()
    ref.ball_out("corner_kick", "l")
    assert ref.mode == "corner_kick_l" and ref.set_play_side() == "l"
    for _ in range(4):
        ref.end_cycle(True, True, 0)
    assert ref.mode == "play_on" and "drop_ball" in ref.announcements
    ref.goalie_catch("r")
    assert ref.mode == "free_kick_r" and ref.announcements[-2] == "goalie_catch_ball_r"
    assert not ref.kick_allowed("l") or ref.mode != "goal_l"


def test_referee_end_on_goal_ends_the_game_at_the_first_goal():
    """The game of our evaluation suite: the first goal is announced, then time is up and the clock stops."""
    ref = Referee(RefereeConfig(half_time_cycles=100, halves=1, end_on_goal=True, kick_off_wait=1))
    ref.end_cycle(True, True, 0)
    ref.ball_played()
    for _ in range(7):
        ref.end_cycle(True, True, 0)
    ref.goal("r")
    assert ref.score == {"l": 0, "r": 1} and ref.over
    assert ref.announcements[-2:] == ["goal_r_1", "time_up"]
    for _ in range(5):
        ref.end_cycle(True, True, 0)
    # the goal's cycle started in play and counts (8); then the clock stands, the stop counted in ``stopped``
    assert ref.over and ref.time == 8 and ref.stopped == 4 and ref.score == {"l": 0, "r": 1}
    ref.goal("l")  # nothing counts after time over
    assert ref.score == {"l": 0, "r": 1}
    # without it the game goes on after the goal
    ref = Referee(RefereeConfig(half_time_cycles=100, halves=1, kick_off_wait=1))
    ref.end_cycle(True, True, 0)
    ref.ball_played()
    ref.goal("r")
    assert not ref.over and ref.mode == "goal_r"


def _kinematic_goal_game(clock: list | None = None, **game):
    """A Sim2D player dribbles into the right goal (kinematic world): goal_l, then kick_off_r (or time_up).
    ``clock`` collects, per cycle, the sense_body time and the referee messages heard."""
    with running_server(team_size=1, kick_off_wait=5, goal_wait=3, **game) as st:
        c = Client(st.port)
        c.init("Scorer", 18)
        c.think("(move -3.2 0)")
        modes = []
        for _ in range(200):
            msgs = c.think("(kick 100 0)")
            heard = [m.split()[-1].rstrip(")") for m in msgs if " referee " in m]
            modes += heard
            if clock is not None:
                clock += [(int(m.split()[1]), heard) for m in msgs if m.startswith("(sense_body")]
            if "kick_off_r" in modes or "time_up" in modes:
                break
        c.close()
        return modes


def _goal_cycle_clock(clock: list) -> tuple[int, int]:
    """(time of the last cycle of play, time of the cycle the goal is announced in)."""
    k = next(i for i, (_, heard) in enumerate(clock) if any(h.startswith("goal_l") for h in heard))
    return clock[k - 1][0], clock[k][0]


def test_goal_is_announced_and_play_restarts():
    clock = []
    modes = _kinematic_goal_game(clock)
    assert modes[:2] == ["kick_off_l", "play_on"]
    assert modes[-2:] == ["goal_l_1", "kick_off_r"]
    # rcssserver's clock: the goal's cycle started in play and counts, the wait after it does not, the cycle
    # that ends the wait does (librcsc warns "updateAfterSense: called twice" at a repeated time in play)
    last_play, goal = _goal_cycle_clock(clock)
    assert goal == last_play + 1
    assert clock[-1][1] == ["kick_off_r"] and clock[-1][0] == goal + 1


def test_served_game_with_end_on_goal_is_over_after_the_first_goal():
    clock = []
    modes = _kinematic_goal_game(clock, halves=1, half_time_s=60.0, end_on_goal=True)
    assert modes[:2] == ["kick_off_l", "play_on"]
    assert modes[-2:] == ["goal_l_1", "time_up"] and "kick_off_r" not in modes
    last_play, goal = _goal_cycle_clock(clock)
    assert goal == last_play + 1


def test_cli_rejects_bad_values_with_the_range(capsys):
    for argv, words in (
        (["--team-size", "0"], ["--team-size", "0", "[1, 11]"]),
        (["--port", "70000"], ["--port", "70000", "65535"]),
        (["--half-time", "-1"], ["--half-time", "-1"]),
        (["--synch-timeout", "100"], ["--synch-timeout", "100", "60"]),
        (["--blue", "no/such/checkpoint"], ["--blue", "no/such/checkpoint", "bot"]),
        (["--blue-name", "bad name"], ["--blue-name", "bad name"]),
        (["--capabilities", "fast"], ["--capabilities", "fast", "matched"]),
        (["--port", "x"], ["--port", "x"]),
    ):
        with pytest.raises(SystemExit) as e:
            server_mod.main(argv)
        assert e.value.code == 2
        err = " ".join(capsys.readouterr().err.replace("│", " ").split())
        for w in words:
            assert w in err, (argv, err)


def test_cli_help_documents_every_option(capsys):
    import dataclasses

    with pytest.raises(SystemExit) as e:
        server_mod.parse_args(["--help"])
    assert e.value.code == 0
    text = " ".join(capsys.readouterr().out.replace("│", " ").split())
    for f in dataclasses.fields(server_mod.ServeArgs):
        assert "--" + f.name.replace("_", "-") in text, f.name
    # every option's help text (the field's docstring) is shown
    for phrase in ("Player port, 0 = any free port", "Players per team, 1-11", "top speed, acceleration",
                   "Also write the JSON summary to this file", "seconds to wait for (done)"):
        assert phrase in text, phrase
    a = server_mod.parse_args(["--synch", "--no-noise", "--team-size", "2", "--capabilities", "matched"])
    cfg = a.server_config()
    assert cfg.synch and not cfg.noise and cfg.game.team_size == 2 and cfg.capabilities == "matched"


def test_cli_serves_a_game_and_prints_the_summary():
    cmd = [
        sys.executable,
        "-m",
        "marladona.sim2d.server",
        "--world",
        "kinematic",
        "--port",
        "0",
        "--coach-port",
        "0",
        "--synch",
        "--blue",
        "idle",
        "--team-size",
        "1",
        "--half-time",
        "1",
        "--kick-off-wait",
        "1",
        "--no-noise",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = proc.stdout.readline()
        m = re.search(r"players on 127\.0\.0\.1:(\d+)", first)
        assert m, first
        c = Client(int(m.group(1)))
        assert c.init("Cli", 18) == "(init l 1 before_kick_off)"
        for _ in range(100):
            try:
                c.think("(dash 50)", timeout=3)
            except AssertionError:
                break
        out, _ = proc.communicate(timeout=30)
    finally:
        proc.kill()
    lines = out.strip().splitlines()
    assert lines[-2] == "result: Cli 0 - 0 MARLadona"
    summary = json.loads(lines[-1])
    assert summary["duration_cycles"] == 20 and summary["outcome_blue"] == "draw"
    c.close()


def _one_client_in_play(team: str, goalie: bool, x: float):
    """A 1v1 kinematic game (blue idle) whose one client (side l) has moved to ``(x, 0)``, then in play."""
    from marladona.sim2d.game import Game, GameConfig
    from marladona.sim2d.server import ServerConfig, make_world

    game = Game(GameConfig(team_size=1, blue="idle", seed=0), make_world(ServerConfig(world="kinematic")))
    player = game.join(team, 18, goalie)
    game.command(player, [["move", str(x), "0"]])
    game.step()
    game.referee.kick_off("l")
    game.referee.ball_played()
    return game, player


def test_goalie_catches_and_the_balls_third_are_in_the_game_summary():
    """The summary counts each side's goalie catches and where the ball was in play (blue's thirds), which
    ``bench/helios_eval.py`` reports per mode."""
    game, keeper = _one_client_in_play("Keeper", True, -50)
    assert game.referee.mode == "play_on"
    game.world.set_ball(-49.4, 0.0)  # in front of the keeper, in its penalty area: blue's attacking third
    game.command(keeper, [["catch", "0"]])
    game.step()
    assert game.referee.mode == "free_kick_l"
    s = game.summary()
    assert s["red"]["catches"] == 1 and s["blue"]["catches"] == 0
    assert s["ball_thirds"][2] > 0 and sum(s["ball_thirds"]) == pytest.approx(1.0)


def test_the_game_summary_gives_each_teams_spread():
    """``spread``: per team, the mean distance of a player to its nearest teammate over the play cycles."""
    import math

    from marladona.sim2d.game import Game, GameConfig
    from marladona.sim2d.server import ServerConfig, make_world

    game = Game(GameConfig(team_size=3, blue="idle", seed=0), make_world(ServerConfig(world="kinematic")))
    for unum, (x, y) in enumerate(((-30, 0), (-30, 10), (-30, 25)), start=1):
        player = game.join("Cli", 18, unum == 1)
        game.command(player, [["move", str(x), str(y)]])
    assert game.summary()["spread"] == [None, None]  # no play cycle yet
    game.step()
    game.referee.kick_off("l")
    game.referee.ball_played()
    game.step()
    s = game.summary()
    assert s["spread"][1] == pytest.approx((10 + 10 + 15) / 3, abs=0.05)  # nearest: 10, 10 and 15 m
    blue = [(p.b.x, p.b.y) for p in game.players.values() if p.side == "r"]
    nearest = [min(math.dist(a, b) for b in blue if b is not a) for a in blue]
    assert s["spread"][0] == pytest.approx(sum(nearest) / 3)


def test_tackles_are_counted_per_team_in_the_game_summary():
    """The summary counts each side's tackles in play and those that moved the ball (a Sim2D team's tackles,
    which ``bench/helios_eval.py`` reports; our agents cannot tackle)."""
    import math

    game, player = _one_client_in_play("Cli", False, -10)
    px, py, reach = player.b.x, player.b.y, 0.65 * game.model.tackle_dist
    heading = math.radians(player.b.body)
    game.world.set_ball(px + reach * math.cos(heading), py + reach * math.sin(heading))  # in front: 7.5 % fail
    game.command(player, [["tackle", "0"]])
    game.step()
    s = game.summary()
    assert s["red"]["tackles"] == 1 and s["red"]["tackle_hits"] == 1
    assert math.hypot(*game.world.ball()[2:]) > 0  # the tackle moved the ball
    for _ in range(game.model.tackle_cycles + 1):  # the tackler is frozen for tackle_cycles
        game.step()
    game.world.set_ball(px + 30.0, py)  # far out of reach: the tackle is tried and misses
    game.command(player, [["tackle", "0"]])
    game.step()
    s = game.summary()
    assert (s["red"]["tackles"], s["red"]["tackle_hits"]) == (2, 1)
    assert (s["blue"]["tackles"], s["blue"]["tackle_hits"]) == (0, 0)
