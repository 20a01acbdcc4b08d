"""The goal width a Sim2D server plays (``serve-sim2d --goal-width``, ``Scales.goal_width``): advertised in
``server_param`` and simulated by both worlds, recorded in the summary, the replay and the game log, with the
flags where librcsc expects them; bad widths are refused by name."""

from __future__ import annotations

import dataclasses
import re

import pytest
from test_sim2d_client import Client, ServerThread, kinematic_config, pairs, sx

from marladona.sim2d.bridge import GOAL_WIDTH, Scales
from marladona.sim2d.rcg import read_rcg
from marladona.sim2d.server import ServerConfig, make_world
from marladona.viz.replay import load_replay

WIDE = 18.24
"""Our full field's 0.96 m goal at the length scale 19."""


def _first_shot(world, y: float) -> tuple[int | None, bool]:
    """Roll the ball from just in front of side l's goal line toward it at height ``y`` (Sim2D metres); the
    first step's (goal, ball_out) that ends it."""
    world.reset([False] * world.num_slots)
    world.set_poses({s: (30.0 - 10 * s, 25.0, 0.0) for s in range(world.num_slots)})  # far from the ball
    world.set_ball(-49.0, y, -1.5, 0.0)
    for _ in range(20):
        r = world.step({}, None)
        if r.goal is not None or r.ball_out:
            return r.goal, r.ball_out
    raise AssertionError("the ball never reached the goal line")


@pytest.mark.parametrize("kind", ["kinematic", "env"])
def test_a_ball_between_the_default_and_the_wider_post_scores_only_in_the_wider_goal(kind):
    """8 m from the centre line is outside rcssserver's 7.01 m half goal and inside 9.12 m."""
    outcomes = {}
    for width in (GOAL_WIDTH, WIDE):
        world = make_world(dataclasses.replace(kinematic_config(team_size=1), world=kind, goal_width=width))
        assert world.scales.goal_width == width
        outcomes[width] = _first_shot(world, 8.0)
        if kind == "env":
            assert world.params.goal_widths == (pytest.approx(width / 19),)
    assert outcomes[GOAL_WIDTH] == (None, True)
    goal, out = outcomes[WIDE]
    assert goal is not None and not out


def _served(tmp_path, width: float) -> tuple[dict, dict[str, str], list[str]]:
    """A 1 s game in the kinematic world: the summary, the server_param pairs and the see messages heard."""
    cfg = dataclasses.replace(kinematic_config(team_size=1, half_time_s=1.0, halves=1, kick_off_wait=2),
                              goal_width=width, record_dir=str(tmp_path), record_name=f"w{width}")
    st = ServerThread(cfg).start()
    c = Client(st.port)
    sees, sp = [], None
    try:
        c.init("Red", 18)
        c.send("(move -10 -5)")
        while st.thread.is_alive():
            try:
                msgs = c.think("(turn 20)", timeout=2.0)
            except (AssertionError, OSError):
                break
            sp = sp or next((m for m in c.inbox if m.startswith("(server_param")), None)
            sees += [re.sub(r"^\(see \d+ ", "(see ", m) for m in msgs if m.startswith("(see ")]
            if any("time_up" in m for m in msgs):
                c.send("(bye)")
                st.thread.join(10)
                break
    finally:
        c.close()
        st.stop()
    assert st.result is not None, st.error
    return st.result, pairs(sx(sp)), sees


def test_the_server_advertises_and_records_the_goal_width_and_keeps_the_flags(tmp_path):
    default, sp_default, sees_default = _served(tmp_path, GOAL_WIDTH)
    wide, sp_wide, sees_wide = _served(tmp_path, WIDE)
    assert float(sp_default["goal_width"]) == GOAL_WIDTH and float(sp_wide["goal_width"]) == WIDE
    assert default["format"]["goal_width"] == GOAL_WIDTH and wide["format"]["goal_width"] == WIDE
    # the goal flags stay at rcssserver's default positions: librcsc's landmark table is built before
    # server_param arrives, so the same state is seen alike with either goal
    n = min(len(sees_wide), len(sees_default))  # the last cycle heard may differ by one see
    assert n >= 3 and any("(f g " in s for s in sees_wide[:n])
    assert sees_wide[:n] == sees_default[:n]
    replay = load_replay(wide["replay"])
    assert replay["field"]["half_goal_width"] == pytest.approx(WIDE / 2 / 19)
    with open(wide["rcg"]) as f:
        assert f"(goal_width {WIDE:.4f})" in f.read()
    assert len(read_rcg(wide["rcg"])["time"]) > 5  # the log reads back


def test_bad_goal_widths_are_refused_by_name(capsys, tmp_path):
    from marladona.cli import EvaluateArgs
    from marladona.sim2d import server as server_mod
    from marladona.sim2d.evaluate import run_sim2d_games

    for bad in (1.0, 70.0, float("nan")):
        with pytest.raises(ValueError, match=r"Scales\.goal_width="):
            Scales(goal_width=bad)
    # a zero or negative scale would divide by zero or mirror the pitch: refused by name, with the range
    for field, kwargs in (("length", {"length": 0.0}), ("cycle_s", {"cycle_s": 0.0}), ("length", {"length": -19.0}),
                          ("cycle_s", {"cycle_s": float("nan")})):
        with pytest.raises(ValueError, match=rf"Scales\.{field}=.*(outside the allowed range \[|NaN)"):
            Scales(**kwargs)
    assert Scales(length=1.0, cycle_s=1.0).vel_to_ours(1.0, 0.0) == (-1.0, -0.0)
    with pytest.raises(ValueError, match=r"goal_width=0\.5 is outside the allowed range \[2\.0, 68\.0\]"):
        run_sim2d_games("true", goal_width=0.5)
    with pytest.raises(ValueError, match=r"EvaluateArgs\.sim2d_goal_width=100\.0 is outside"):
        EvaluateArgs(checkpoint="pretrained/3v3", sim2d_goal_width=100.0)
    with pytest.raises(SystemExit) as e:
        server_mod.main(["--goal-width", "70"])
    assert e.value.code == 2
    err = " ".join(capsys.readouterr().err.replace("│", " ").split())
    assert "--goal-width" in err and "70" in err and "68.0" in err
    assert server_mod.parse_args(["--goal-width", "18.24"]).server_config().goal_width == WIDE
    assert ServerConfig().goal_width == GOAL_WIDTH


def test_helios_benchmark_refuses_a_bad_goal_width_before_looking_for_helios(capsys, helios_bench):
    with pytest.raises(SystemExit) as e:
        helios_bench.main(["--goal-width", "0", "--helios-dir", "/nonexistent"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "--goal-width" in err and "Scales.goal_width=0.0" in err
