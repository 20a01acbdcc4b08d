"""``marladona.evaluate.play``: possession shares, spells and shots of hand-made replays with known answers, and
``marladona evaluate --record`` + ``marladona analyse`` on real games."""

from __future__ import annotations

import json

import numpy as np
import pytest

from marladona.evaluate.play import ProfileConfig, play_profile

HL, HW, GHW = 2.0, 1.5, 0.4
FAR = (-1.8, 1.4)  # a parking spot far from every ball below


def _replay(ball, blue, red, score=None, playmode=None, dt=0.1):
    """A 1v1 replay: per frame the ball (x, y), blue's and red's (x, y)."""
    t = len(ball)
    pose = [[[*blue[i], 0.0], [*red[i], 0.0]] for i in range(t)]
    rep = {"format": "marladona-replay", "version": 1, "dt": dt, "frames": t,
           "field": {"half_length": HL, "half_width": HW, "half_goal_width": GHW, "wall_margin": 0.1},
           "agent_radius": 0.1, "ball_radius": 0.05, "team_size": [1, 1], "teams": {"blue": "b", "red": "r"},
           "pose": pose, "ball": [list(b) for b in ball], "score": score or [[0, 0]] * t, "events": []}
    if playmode is not None:
        rep["playmode"] = playmode
    return rep


def test_possession_and_spells_count_known_frames():
    # frames: blue alone x3, contested x1, red alone x2, loose x4
    ball = [(0.0, 0.0)] * 10
    blue = [(0.1, 0.0)] * 3 + [(0.1, 0.0)] + [FAR] * 6
    red = [FAR] * 3 + [(-0.1, 0.0)] + [(-0.1, 0.0)] * 2 + [(1.0, 1.0)] * 4
    p = play_profile([_replay(ball, blue, red)])
    assert p["possession"] == {"loose": 0.4, "contested": 0.1, "blue": 0.3, "red": 0.2}
    assert p["ball_thirds"] == [0.0, 1.0, 0.0]
    assert p["blue"]["spells"]["ended"] == {"kicked": 0.0, "taken": 0.0, "contested": 1.0, "stopped": 0.0}
    assert p["red"]["spells"]["ended"] == {"kicked": 1.0, "taken": 0.0, "contested": 0.0, "stopped": 0.0}
    assert p["blue"]["spells"]["mean_s"] == pytest.approx(0.3) and p["red"]["spells"]["mean_s"] == pytest.approx(0.2)
    assert p["blue"]["spells"]["per_min"] == pytest.approx(60.0)  # one spell in 1 s of play


def test_sim2d_frames_out_of_play_are_left_out():
    ball = [(0.0, 0.0)] * 4
    blue = [(0.1, 0.0)] * 4
    red = [FAR] * 4
    modes = ["play_on", "play_on", "kick_in_l", "kick_in_l"]
    p = play_profile([_replay(ball, blue, red, playmode=modes)])
    assert p["possession"]["blue"] == 1.0 and p["play_s"] == pytest.approx(0.2)
    assert p["blue"]["spells"]["ended"]["stopped"] == 1.0


def _shot(end_at, red_at=None, score_at=None, y_speed=0.0, frames=12):
    """Blue, just behind the ball at x=1.0, sends it towards +x at 1 m/s from frame 2 on."""
    ball, blue, red = [], [], []
    for t in range(frames):
        x = 1.0 + max(0, t - 2) * 0.1
        ball.append((min(x, end_at), max(0, t - 2) * 0.1 * y_speed))
        blue.append((0.9 if t <= 2 else -1.0, 0.0))
        red.append(red_at(t) if red_at else FAR)
    score = [[0, 0]] * frames
    if score_at is not None:
        score = [[0, 0]] * score_at + [[1, 0]] * (frames - score_at)
    return _replay(ball, blue, red, score=score)


def test_shot_outcomes_goal_keeper_and_wide():
    goal = play_profile([_shot(end_at=2.05, score_at=11)])
    assert goal["blue"]["shots"]["outcome"]["goal"] == 1 and goal["blue"]["shots"]["per_game"] == 1.0
    assert goal["blue"]["goals_per_game"] == 1.0
    assert goal["blue"]["shots"]["median_distance_m"] == pytest.approx(HL - 1.0, abs=0.11)
    # red's slot 0 (its only player, the goalie) stands on the line of the ball at x=1.6
    saved = play_profile([_shot(end_at=1.6, red_at=lambda t: (1.7, 0.0))])
    assert saved["blue"]["shots"]["outcome"]["keeper"] == 1
    # heading at y = 1 m on the goal line: wide of the 0.4 m mouth, not a shot
    wide = play_profile([_shot(end_at=2.0, y_speed=1.0)])
    assert wide["blue"]["shots"]["per_game"] == 0.0
    assert wide["red"]["shots"]["per_game"] == 0.0


def test_a_dribble_is_not_a_shot():
    # blue walks the ball at 0.3 m/s into the goal mouth: slower than shot_min_speed
    ball = [(1.0 + 0.03 * max(0, t - 2), 0.0) for t in range(20)]
    blue = [(0.9 + 0.03 * max(0, t - 2), 0.0) for t in range(20)]
    p = play_profile([_replay(ball, blue, [FAR] * 20)])
    assert p["blue"]["shots"]["per_game"] == 0.0
    assert play_profile([_replay(ball, blue, [FAR] * 20)], ProfileConfig(shot_min_speed=0.2))[
        "blue"]["shots"]["per_game"] == 1.0


def test_bad_profile_config_names_the_field():
    with pytest.raises(ValueError, match="ProfileConfig.shot_reach"):
        ProfileConfig(shot_reach=-1.0)
    with pytest.raises(ValueError, match="no replays"):
        play_profile([])


def test_evaluate_record_writes_the_games_and_analyse_reads_them(tmp_path, capsys):
    from marladona.cli import main

    out = tmp_path / "eval"
    assert main(["evaluate", "--checkpoint", "pretrained/3v3", "--opponents", "bot", "--games", "3",
                 "--record", "--out", str(out), "--json"]) == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    files = sorted((out / "replays" / "bot" / "equal").glob("game*.json"))
    assert [f.name for f in files] == ["game0.json", "game1.json", "game2.json"]
    replays = [json.loads(f.read_text()) for f in files]
    # the replays are the games of the report: their final scores give its goals
    goals = np.sum([r["score"][-1] for r in replays], axis=0)
    assert (int(goals[0]), int(goals[1])) == (line["goals_for"], line["goals_against"])
    assert main(["analyse", str(out / "replays"), "--json"]) == 0
    prof = json.loads(capsys.readouterr().out)["profiles"][0]
    assert prof["games"] == 3 and abs(sum(prof["possession"].values()) - 1.0) < 1e-3
    assert prof["blue"]["goals_per_game"] == pytest.approx(line["goals_for"] / 3, abs=1e-3)
    assert main(["analyse", str(tmp_path / "missing")]) == 2
    assert "neither a replay file nor a directory" in capsys.readouterr().err
    assert main(["analyse"]) == 2 and "paths is empty" in capsys.readouterr().err
    (tmp_path / "other.json").write_text("{}")
    assert main(["analyse", str(tmp_path / "other.json")]) == 2 and "no replay file" in capsys.readouterr().err
