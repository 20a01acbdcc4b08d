"""dash / turn / kick / move / stamina: the motion a Sim2D client sees against the Sim2D model's formulas.

The expected values are computed here from the published rcssserver model (not from the server's code): dash
acceleration ``effort * power * dir_rate * dash_power_rate``, ``vel += accel``, ``pos += vel``, ``vel *=
decay``; turn ``moment / (1 + inertia_moment * speed)``; kick ``power * kick_power_rate * (1 - 0.25
dir_diff/180 - 0.25 dist_ball/kickable_margin)``. Noise is off (``player_rand = kick_rand = 0``) so the check
is exact.
"""

from __future__ import annotations

import math
import re

import pytest
from test_sim2d_client import Client, last, pairs, running_server, sx

DPR, DECAY, INERTIA, KPR = 0.006, 0.4, 5.0, 0.027
SIZE, BALL, KMARGIN = 1.9, 0.95, 0.95  # our bodies at the length scale 19


def _fs_me(fs: str, side="l", unum=1) -> list[float]:
    m = re.search(rf"\(\(p {side} {unum}(?: g)? \d+\) ([-\d.e ]+)", fs)
    return [float(v) for v in m.group(1).split()]


def _fs_ball(fs: str) -> list[float]:
    return [float(v) for v in re.search(r"\(\(b\) ([-\d.e ]+)\)", fs).group(1).split()]


def _setup(st, moves="(move -20 0)", version=18, goalie=True, drain=True):
    """A goalie client placed by ``moves``, sent right after the init: the server's stopped cycles before the
    kick-off run on their own clock, so on a loaded machine a short kick-off wait can end while the client is
    still reading the init's replies. ``drain=False`` leaves those replies unread (a test that waits for the
    kick-off looks for it in ``c.inbox`` and in later messages)."""
    c = Client(st.port)
    c.init("Mover", version, goalie)
    c.send(moves)
    if drain:
        c.drain(0.2)
    return c


def _in_play(st, moves="(move -20 0)", **kw):
    """A client placed by ``moves`` before the kick-off, returned once the kick-off is announced (players move
    from then on: before the kick-off rcssserver only turns them)."""
    c = _setup(st, moves, drain=False, **kw)
    if not any("kick_off_l" in m for m in c.inbox):
        c.recv_until(lambda m: "kick_off_l" in m)
    return c


def test_move_and_dash_follow_the_model():
    with running_server(team_size=1, fullstate=True, kick_off_wait=3) as st:
        c = _in_play(st)
        fs = last(c.think(), "(fullstate")
        assert _fs_me(fs)[:5] == [-20.0, 0.0, 0.0, 0.0, 0.0]
        c.think("(dash 100)")
        msgs = c.think()
        me = _fs_me(last(msgs, "(fullstate"))
        v = 100 * DPR  # effort 1, straight ahead
        assert me[0] == pytest.approx(-20.0 + v, abs=1e-3)
        assert me[2] == pytest.approx(v * DECAY, abs=1e-3)
        sb = pairs(sx(last(msgs, "(sense_body")))
        assert sb["dash"] == "1" and float(sb["speed"][0]) == pytest.approx(round(v * DECAY, 2))
        c.close()


def _run_dashes(cmds: list[str], start="(move -20 0)"):
    """Positions / velocities after each cycle from fullstate, for a list of per-cycle commands."""
    out = []
    with running_server(team_size=1, fullstate=True, kick_off_wait=3) as st:
        c = _in_play(st, start)
        c.think()
        c.think()
        for cmd in cmds:
            fs = last(c.think(cmd), "(fullstate")
            out.append((_fs_me(fs), fs))
        out.append((_fs_me(last(c.think(), "(fullstate")), None))
        c.close()
    return out[1:]


def test_dash_sequence_direction_and_decay():
    cmds = ["(dash 100)", "(dash 100)", "(dash 50 90)", "(dash 100 180)", ""]
    res = _run_dashes(cmds)
    x, y, vx, vy = -20.0, 0.0, 0.0, 0.0
    for cmd, (me, _) in zip(cmds, res, strict=True):
        ax = ay = 0.0
        if cmd:
            args = [float(a) for a in cmd[6:-1].split()]
            power, d = args[0], (args[1] if len(args) > 1 else 0.0)
            rate = 0.4 + 0.6 * (1 - abs(d) / 90) if abs(d) <= 90 else 0.7 - 0.3 * (1 - (abs(d) - 90) / 90)
            acc = power * rate * DPR
            ax, ay = acc * math.cos(math.radians(d)), acc * math.sin(math.radians(d))
        vx, vy = vx + ax, vy + ay
        s = math.hypot(vx, vy)
        if s > 1.05:
            vx, vy = vx * 1.05 / s, vy * 1.05 / s
        x, y = x + vx, y + vy
        vx, vy = vx * DECAY, vy * DECAY
        assert me[0] == pytest.approx(x, abs=2e-3), cmd
        assert me[1] == pytest.approx(y, abs=2e-3), cmd
        assert me[2] == pytest.approx(vx, abs=2e-3) and me[3] == pytest.approx(vy, abs=2e-3), cmd


def test_turn_with_inertia_and_neck():
    with running_server(team_size=1, fullstate=True, kick_off_wait=3) as st:
        c = _in_play(st)
        c.think()
        c.think("(dash 100)")
        fs = last(c.think("(turn 60)(turn_neck -30)"), "(fullstate")
        speed_at_turn = math.hypot(*_fs_me(fs)[2:4])  # the velocity when the turn command arrives
        fs = last(c.think(), "(fullstate")
        me = _fs_me(fs)
        assert me[4] == pytest.approx(60 / (1 + INERTIA * speed_at_turn), abs=0.01)
        assert me[5] == pytest.approx(-30, abs=1e-6)
        # neck limited to +-90
        c.think("(turn_neck 200)")
        me = _fs_me(last(c.think(), "(fullstate"))
        assert me[5] == pytest.approx(90)
        c.close()


def test_stamina_of_a_dash():
    with running_server(team_size=1, kick_off_wait=1000) as st:
        c = _setup(st)
        c.think()
        c.think("(dash 100)")
        sb = pairs(sx(last(c.think(), "(sense_body")))
        assert float(sb["stamina"][0]) == pytest.approx(8000 - 100 + 45)
        assert float(sb["stamina"][2]) == pytest.approx(130600 - 45)
        c.close()


def test_kick_follows_the_model_and_starts_play():
    """Kick-off: the kicker stands next to the ball; the ball's velocity is the kick model's acceleration."""
    with running_server(team_size=1, fullstate=True, kick_off_wait=5) as st:
        c = _setup(st, "(move -3.2 0.5)", drain=False)
        fs = None
        for _ in range(12):
            msgs = c.think()
            if any("kick_off_l" in m for m in msgs):
                fs = last(msgs, "(fullstate")
                break
        me = _fs_me(fs)
        ball = _fs_ball(fs)
        assert ball[:2] == [0.0, 0.0] and me[:2] == [-3.2, 0.5]
        msgs = c.think("(kick 80 10)")
        fs = last(c.think(), "(fullstate")
        d = math.hypot(0 - me[0], 0 - me[1])
        dir_diff = abs(math.degrees(math.atan2(0 - me[1], 0 - me[0])) - me[4])
        eff = 80 * KPR * (1 - 0.25 * dir_diff / 180 - 0.25 * (d - SIZE - BALL) / KMARGIN)
        # kinematic world: the ball moves by its new velocity, then decays once
        decay = math.exp(-0.385 * 0.1)
        b = _fs_ball(fs)
        assert b[0] == pytest.approx(eff * math.cos(math.radians(10)), abs=2e-3)
        assert b[1] == pytest.approx(eff * math.sin(math.radians(10)), abs=2e-3)
        assert b[2] == pytest.approx(eff * math.cos(math.radians(10)) * decay, abs=2e-3)
        sb = pairs(sx(last(c.think(), "(sense_body")))
        assert sb["kick"] == "1"
        assert any("(hear" in m and "play_on" in m for m in c.inbox)
        c.close()


def test_kick_out_of_reach_is_not_counted_and_move_is_refused_in_play():
    with running_server(team_size=1, kick_off_wait=5) as st:
        c = _setup(st, "(move -20 0)", drain=False)
        if not any("kick_off_l" in m for m in c.inbox):
            c.recv_until(lambda m: "kick_off_l" in m)
        c.think("(kick 100 0)")
        c.think("(move -10 0)")
        sb = pairs(sx(last(c.think(), "(sense_body")))
        assert sb["kick"] == "0" and sb["move"] == "1"
        c.close()


def test_move_of_the_right_team_is_mirrored():
    with running_server(team_size=1, blue="sim2d", fullstate=True, kick_off_wait=1000) as st:
        a = _setup(st, "(move -10 5)", goalie=False)
        b = Client(st.port)
        b.init("Other")
        b.drain(0.2)
        b.send("(move -10 5)")
        for _ in range(2):
            b.think()
            fs = last(a.think(), "(fullstate")
        assert _fs_me(fs, "l")[:2] == [-10.0, 5.0]
        assert _fs_me(fs, "r")[:2] == [10.0, -5.0]
        a.close()
        b.close()
