"""What a Sim2D client plans with is what the server simulates: each check against rcssserver 19's model
equations, written out here (not taken from the server's code), with noise off.

* the ball: ``pos += vel; vel *= ball_decay`` over 30 cycles of free rolling, in our physics;
* before the kick-off players only turn (velocity zeroed), as ``Stadium::turnMovableObjects``;
* a player running into the ball: ``(collision (ball))`` and ``vel *= -0.1`` (``updateCollisionVel``);
* the two-leg dash at low stamina (``Player::applyDashEffect`` shares the stamina with the rescaled left leg);
* ``sense_body`` and ``hear`` angles truncated toward zero (``Rad2IDeg``), normalised to [-pi, pi];
* one player type, advertised consistently;
* ``capabilities="matched"``: a full-power dash sequence and kick reach our agents' limits.
"""

from __future__ import annotations

import math
import re

import pytest
from test_sim2d_client import Client, last, pairs, running_server, sx

DPR, DECAY, SIZE, BALL = 0.006, 0.4, 1.9, 0.95
RAD2DEG, DEG2RAD = 180.0 / math.pi, math.pi / 180.0


def rad2ideg(a: float) -> int:
    """rcssserver: ``static_cast<int>(normalize_angle(a) * RAD2DEG)``; normalised to [-pi, pi], both ends
    kept (``math.remainder`` rounds the tie to even: pi stays pi, -pi stays -pi)."""
    return int(math.remainder(a, 2 * math.pi) * RAD2DEG)


def _fs_me(fs: str, side="l", unum=1) -> list[float]:
    m = re.search(rf"\(\(p {side} {unum}(?: g)? \d+\) ([-\d.e ]+)", fs)
    return [float(v) for v in m.group(1).split()]


def _stamina(fs: str, side="l", unum=1) -> list[float]:
    m = re.search(rf"\(\(p {side} {unum}(?: g)? \d+\) [^(]*\(focus_point [^)]*\) \(stamina ([-\d.e ]+)\)", fs)
    return [float(v) for v in m.group(1).split()]


def _client(st, moves: str, team="Fid", version=18, goalie=False) -> Client:
    c = Client(st.port)
    c.init(team, version, goalie)
    c.send(moves)
    return c


def _wait_kick_off(c: Client) -> None:
    if not any("kick_off_l" in m for m in c.inbox):
        c.recv_until(lambda m: "kick_off_l" in m)


# ---- 2. before the kick-off ---------------------------------------------------------------------------------
def test_before_kick_off_players_only_turn():
    with running_server(team_size=1, fullstate=True, kick_off_wait=1000) as st:
        c = _client(st, "(move -20 -5)")
        c.drain(0.2)
        c.think()
        for _ in range(3):
            fs = last(c.think("(dash 100)"), "(fullstate")
        me = _fs_me(fs)
        assert me[:4] == [-20.0, -5.0, 0.0, 0.0]  # no motion, velocity zeroed
        assert _stamina(fs)[0] <= 8000 - 100 + 45  # the dashes still used stamina
        c.think("(turn 40)")
        msgs = c.think()
        assert _fs_me(last(msgs, "(fullstate"))[4] == pytest.approx(40.0)  # turns do happen
        sb = pairs(sx(last(msgs, "(sense_body")))
        # at rest rcssserver's velocity direction is atan2(0, 0) = 0 minus the face direction
        assert sb["speed"] == ["0", str(rad2ideg(0.0 - 40 * DEG2RAD))]
        c.close()


# ---- 3. running into the ball -------------------------------------------------------------------------------
def test_running_into_the_ball_is_a_ball_collision_and_the_player_bounces():
    with running_server(team_size=1, fullstate=True, kick_off_wait=3) as st:
        c = _client(st, "(move -3 0)")
        _wait_kick_off(c)
        fs = last(c.think(), "(fullstate")
        fs = last(c.think(), "(fullstate") or fs
        x0 = _fs_me(fs)[0]
        assert x0 == pytest.approx(-3.0)
        c.think("(dash 100)")  # 0.6 m: from 3 m to 2.4 m from the ball, inside player_size + ball_size 2.85
        msgs = c.think()
        sb = pairs(sx(last(msgs, "(sense_body")))
        assert sb["collision"] == ["ball"]
        me = _fs_me(last(msgs, "(fullstate"))
        assert me[2] == pytest.approx(-0.1 * 100 * DPR * DECAY, abs=1e-4)  # vel = -0.1 * decay * vel
        assert me[3] == pytest.approx(0.0, abs=1e-4)
        # outside play_on rcssserver moves the player off the ball
        assert math.hypot(me[0], me[1]) >= SIZE + BALL
        sb = pairs(sx(last(c.think(), "(sense_body")))
        assert sb["collision"] == "none"
        c.close()


# ---- 4. the two-leg dash at low stamina ---------------------------------------------------------------------
def _two_leg_turn(stamina: float, effort: float, power: float = 100.0) -> float:
    """Body turn (degrees) of ``(dash POWER 0)``: both legs dash; rcssserver shares the stamina use with the
    left leg's rescaled share; each leg's accel ``effort * 2 * share * dpr`` forward; omega = (left - right) /
    (2 * player_size) radians."""
    need_l = need_r = power * 0.5
    use = min(need_l + need_r, stamina + 50.0)
    left = use * need_l / (need_l + need_r)
    right = use * need_r / (left + need_r)
    acc_l, acc_r = effort * min(2 * left, 100.0) * DPR, effort * min(2 * right, 100.0) * DPR
    return (acc_l - acc_r) / (2 * SIZE) * RAD2DEG


def test_two_leg_dash_at_low_stamina_turns_the_body():
    with running_server(team_size=1, fullstate=True, kick_off_wait=3, half_time_s=3000.0) as st:
        c = _client(st, "(move -30 0)")
        _wait_kick_off(c)
        fs = last(c.think(), "(fullstate")
        # run the stamina down on the spot (left and right): 100 per dash, 45 recovered per cycle
        for i in range(400):
            if _stamina(fs)[0] < 40:
                break
            fs = last(c.think("(dash 100 90)" if i % 2 else "(dash 100 -90)"), "(fullstate") or fs
        assert _stamina(fs)[0] < 40
        # a dash every cycle: each change of the body between two cycles is one dash, from the stamina and
        # effort of the earlier cycle (whichever cycle the client reads, the server runs one dash per step)
        states = []
        for _ in range(11):
            fs = last(c.think("(dash 100)"), "(fullstate") or fs
            states.append((_fs_me(fs)[4], *_stamina(fs)[:2]))
        pairs_ = zip(states[:-1], states[1:], strict=True)
        turns = [(b1 - b0, _two_leg_turn(s0, e0)) for (b0, s0, e0), (b1, _, _) in pairs_]
        for got, want in turns[1:]:
            assert got == pytest.approx(want, abs=2e-3)  # fullstate prints the body to 1e-3 deg
        assert all(want < -0.1 for _, want in turns[1:])  # the right leg gets more power: the body turns right
        # ample stamina: equal legs, no turn
        assert _two_leg_turn(4000.0, 1.0) == 0.0
        c.close()


# ---- 5. angles -------------------------------------------------------------------------------------------
def test_sense_body_angles_are_truncated_as_rcssserver():
    with running_server(team_size=1, kick_off_wait=3) as st:
        c = _client(st, "(move -30 0)")
        c.send("(turn_neck 10.6)")
        _wait_kick_off(c)
        c.think()
        c.think("(dash 100)")  # forward: velocity direction 0, face 10.6
        sb = pairs(sx(last(c.think("(turn_neck -40.6)"), "(sense_body")))
        assert sb["speed"][1] == str(rad2ideg(0.0 - 10.6 * DEG2RAD)) == "-10"  # rounding gives -11
        assert sb["head_angle"] == str(rad2ideg(10.6 * DEG2RAD)) == "10"
        sb = pairs(sx(last(c.think(), "(sense_body")))
        assert sb["head_angle"] == str(rad2ideg(-30 * DEG2RAD)) == "-29"  # 30 deg in radians and back: 29.999...
        c.close()
    with running_server(team_size=1, kick_off_wait=3) as st:
        c = _client(st, "(move -30 0)")
        c.drain(0.1)
        c.think("(turn 90)")  # a cycle after the move: one body command per cycle
        _wait_kick_off(c)
        c.think()
        c.think("(dash 100 180)")  # backward with the body at 90: velocity -90, relative -180 (not 180)
        sb = pairs(sx(last(c.think(), "(sense_body")))
        th = math.atan2(-1.0, 0.0)
        assert sb["speed"][1] == str(rad2ideg(th - 90 * DEG2RAD)) == "-180"
        c.close()


def test_hear_direction_is_truncated_and_relative_to_the_body():
    with running_server(team_size=2, kick_off_wait=1000) as st:
        a = _client(st, "(move -20 0)")
        b = _client(st, "(move -10 5.3)")
        a.send("(turn_neck 50)")  # the hear direction does not depend on the neck
        a.drain(0.1)
        b.drain(0.1)
        for _ in range(2):
            b.think()
            a.think()
        b.think('(say "hi")')
        a.think()
        heard = []
        for _ in range(2):
            b.think()
            heard += [m for m in a.think() if m.startswith("(hear") and '"hi"' in m]
        want = rad2ideg(math.atan2(5.3, 10.0) - 0.0)  # 27.92 deg: rcssserver says 27, rounding 28
        assert heard and heard[0].split()[2] == str(want) == "27"
        assert heard[0].endswith('our 2 "hi")')
        a.close()
        b.close()


# ---- 6. player types ---------------------------------------------------------------------------------------
def test_one_player_type_is_advertised_and_used():
    with running_server(team_size=1, kick_off_wait=1000) as st:
        c = Client(st.port)
        c.init("Types", 18)
        msgs = c.drain(0.3)
        assert sum(1 for m in msgs if m.startswith("(player_type ")) == 1
        pp = pairs(sx(last(msgs, "(player_param")))
        assert pp["player_types"] == "1" and pp["allow_mult_default_type"] == "1"
        assert pairs(sx(last(msgs, "(player_type")))["id"] == "0"
        coach = Client(st.coach_port)
        coach.send("(init Types (version 18))")
        coach.drain(0.3)
        coach.send("(change_player_type 1 3)")
        assert coach.recv_until(lambda m: "change_player_type" in m or "error" in m) == "(error illegal_command_form)"
        coach.send("(change_player_type 1 0)")
        assert coach.recv_until(lambda m: "change_player_type" in m) == "(ok change_player_type 1 0)"
        c.close()
        coach.close()


# ---- 1. the ball and the matched capabilities, in our physics ---------------------------------------------
@pytest.fixture(scope="module")
def matched_world():
    from marladona.sim2d.bridge import Scales
    from marladona.sim2d.envworld import EnvWorld

    world = EnvWorld(team_size=1, scales=Scales(), blue="idle", noise=False, capabilities="matched")
    return world


def test_ball_rolls_as_the_advertised_model(matched_world):
    w = matched_world
    w.reset([False, False])  # no agents: the ball rolls freely
    w.set_ball(-40.0, -3.0, 0.0, 0.0)
    decay = w.model.ball_decay
    assert decay == pytest.approx(math.exp(-0.385 * 0.1), rel=1e-6)
    # a kick: the ball's new velocity, then 29 cycles of free rolling (positions to 1 cm, Sim2D units)
    x, y, vx, vy = -40.0, -3.0, 2.6, 0.4
    w.step({}, (vx, vy))
    for i in range(30):
        x, y = x + vx, y + vy
        vx, vy = vx * decay, vy * decay
        bx, by, bvx, bvy = w.ball()
        assert (bx, by) == pytest.approx((x, y), abs=0.01), i
        assert (bvx, bvy) == pytest.approx((vx, vy), abs=1e-4), i  # the velocity a client sees
        w.step({}, None)
    # our own physics stays physical: our ball's velocity is the Sim2D velocity over the travel factor
    assert w.ball_travel == pytest.approx(0.9763, abs=1e-4)
    assert w.ball()[2] == pytest.approx(-w._ball_ours[2] * 1.9 * w.ball_travel, rel=1e-6)


def _limits():
    from marladona.env.params import EnvParams

    p = EnvParams()
    return p, p.force_gain / p.agent_mass, 0.1 / 4


def test_matched_dash_sequence_reaches_our_agents_speed_and_acceleration(matched_world):
    from marladona.sim2d.game import Game, GameConfig
    from marladona.sim2d.params import player_type_message, server_params

    w = matched_world
    p, gain, dt = _limits()
    keep = (1 - gain * dt) ** 4  # our velocity controller over one cycle
    sp = server_params(w.model, w.ptype)
    pt = pairs(sx(player_type_message(0, w.ptype, 18)))
    assert float(sp["player_speed_max"]) == float(pt["player_speed_max"]) == w.ptype.player_speed_max
    assert float(pt["player_decay"]) == w.ptype.player_decay and float(pt["dash_power_rate"]) == w.ptype.dash_power_rate
    assert float(sp["player_accel_max"]) == w.model.player_accel_max
    # the advertised values: top speed is ours, the decay our controller's
    assert float(pt["player_speed_max"]) == pytest.approx(p.max_speed_forward * 1.9, rel=1e-5)
    assert float(pt["player_decay"]) == pytest.approx(keep, rel=1e-5)
    game = Game(GameConfig(team_size=1, blue="idle", seed=0), w)
    player = game.join("Fast", 18, False)
    game.command(player, [["move", "-45", "0"]])
    game.step()
    game.referee.kick_off("l")
    speeds = []
    for _ in range(50):
        game.command(player, [["dash", "100"]])
        game.step()
        speeds.append(float(math.hypot(*w._vel_ours[player.slot, :2])))  # m/s in our world
    # Sim2D's u' = decay * u + dpr * 100 with the advertised numbers, in m/s
    u, want = 0.0, []
    for _ in range(50):
        u = min(float(pt["player_decay"]) * u + float(pt["dash_power_rate"]) * 100, float(pt["player_speed_max"]))
        want.append(u / 1.9)
    assert speeds == pytest.approx(want, abs=1e-5)
    # our agents from rest at full command: v = v_max (1 - keep^k); 6-digit parameters and float32: 1e-5 m/s
    assert speeds[0] == pytest.approx(p.max_speed_forward * (1 - keep), abs=1e-5)
    assert speeds[-1] == pytest.approx(p.max_speed_forward, abs=1e-4)  # the top speed after 50 cycles


def test_matched_kick_reaches_our_agents_kick_speed(matched_world):
    from marladona.sim2d.game import Game, GameConfig
    from marladona.sim2d.params import server_params

    w = matched_world
    p, _, _ = _limits()
    game = Game(GameConfig(team_size=1, blue="idle", seed=0), w)
    player = game.join("Kick", 18, False)
    game.command(player, [["move", "-20", "0"]])
    game.step()
    game.referee.kick_off("l")
    reach = w.ptype.player_size + w.model.ball_size + 0.01
    w.set_ball(-20.0 + reach, 0.0)
    player.b.vx = player.b.vy = 0.0
    game.command(player, [["kick", "100", "0"]])
    game.step()
    speed_ours = float(math.hypot(*w._ball_ours[2:])) / w.model.ball_decay  # before this cycle's decay
    fastest = max(p.kick_speed_forward, p.kick_speed_lateral)
    # the kick factor 1 - 0.25 * 0.01 / kickable_margin: 0.26 % short of full; 6-digit parameters
    assert speed_ours == pytest.approx(fastest * (1 - 0.25 * 0.01 / w.ptype.kickable_margin), rel=1e-4)
    assert float(server_params(w.model, w.ptype)["ball_speed_max"]) == w.model.ball_speed_max
