"""Handshake and message formats of the Sim2D server against the captured traffic of the real rcssserver 19.

Runs the server with the kinematic world (no JAX) and talks to it with the independent test client.
"""

from __future__ import annotations

import math
import re

import pytest
from test_sim2d_client import (
    CAPTURED,
    SERVER_PARAM_KEYS_V19,
    Client,
    last,
    pairs,
    running_server,
    skeleton,
    sx,
)

V19_ONLY = {"dist_noise_rate", "focus_dist_noise_rate", "land_dist_noise_rate", "land_focus_dist_noise_rate"}


def _handshake(c: Client, team="T", version=18, goalie=False) -> list[str]:
    reply = c.init(team, version, goalie)
    msgs = [reply] + c.drain(0.3)
    return msgs


def test_handshake_v18_matches_rcssserver(tmp_path):
    with running_server() as st:
        c = Client(st.port)
        msgs = _handshake(c, "HELIOS_L", 18, goalie=True)
        # the init reply has the captured form and comes from a dedicated port
        assert re.fullmatch(r"\(init l 1 before_kick_off\)", msgs[0])
        assert skeleton(msgs[0]) == skeleton(CAPTURED["init"])
        assert c.peer is not None and c.peer[1] != st.port
        heads = [m.split(" ")[0] for m in msgs[1:5]]
        assert heads == ["(server_param", "(player_param", "(player_type", "(ok"]
        assert msgs[4] == CAPTURED["ok_synch_see"]
        sp = pairs(sx(msgs[1]))
        assert set(sp) == SERVER_PARAM_KEYS_V19 - V19_ONLY
        assert sp["synch_mode"] == "1" and sp["use_offside"] == "0"
        assert set(pairs(sx(msgs[2]))) == set(pairs(sx(CAPTURED["player_param"])))
        # player_type: (id N) first, the captured keys in the captured order
        ours = [e[0] for e in sx(msgs[3])[1:]]
        theirs = [e[0] for e in sx(CAPTURED["player_type_v18"])[1:]]
        assert ours == theirs and ours[0] == "id"
        assert len(msgs[1]) < 8192
        # HELIOS's next message and the reply it gets
        c.send("(ear (off opp))(clang (ver 7 8))")
        assert c.recv() == CAPTURED["ok_clang"]
        c.close()


def test_handshake_v19_params():
    with running_server() as st:
        c = Client(st.port)
        msgs = _handshake(c, "Probe", 19)
        sp = pairs(sx(last(msgs, "(server_param")))
        assert set(sp) == SERVER_PARAM_KEYS_V19
        pt = [e[0] for e in sx(last(msgs, "(player_type"))[1:]]
        assert pt == [e[0] for e in sx(CAPTURED["player_type_v19"])[1:]]
        c.send("(gaussian_see)")
        assert c.recv() == CAPTURED["ok_gaussian_see"]
        c.close()


def test_advertised_params_are_the_simulated_ones():
    """The sizes and decays a client plans with are those of our world at the length scale 19."""
    with running_server() as st:
        c = Client(st.port)
        msgs = _handshake(c)
        sp = pairs(sx(last(msgs, "(server_param")))
        pt = pairs(sx(last(msgs, "(player_type")))
        assert float(pt["player_size"]) == pytest.approx(0.1 * 19)
        assert float(sp["ball_size"]) == pytest.approx(0.05 * 19)
        # kickable distance = our kick radius 0.2 m
        assert float(pt["player_size"]) + float(sp["ball_size"]) + float(
            pt["kickable_margin"]
        ) == pytest.approx(0.2 * 19)
        assert float(sp["ball_decay"]) == pytest.approx(math.exp(-0.385 * 0.1), rel=1e-5)
        assert sp["ball_rand"] == "0" and sp["wind_force"] == "0"
        pp = pairs(sx(last(msgs, "(player_param")))
        assert pp["player_types"] == "1"
        c.close()


def test_uniform_numbers_sides_and_init_errors():
    with running_server(team_size=2) as st:
        a, b, g = Client(st.port), Client(st.port), Client(st.port)
        assert a.init("Alpha", goalie=True) == "(init l 1 before_kick_off)"
        assert b.init("Alpha") == "(init l 2 before_kick_off)"
        assert g.init("Alpha") == "(error no_more_player_or_goalie_or_illegal_client_version)"
        other = Client(st.port)
        # blue is our own team: a second Sim2D team gets no side
        assert other.init("Beta") == "(error no_more_team)"
        bad = Client(st.port)
        assert bad.init("bad name!") in ("(error illegal_teamname)", "(error illegal_command_form)")
        assert bad.init("Waytoolongteamname1") == "(error illegal_teamname)"
        bad.send_raw(b"(init Alpha (version 18)\0", to_init=True)
        assert bad.recv() == "(error illegal_command_form)"
        bad.send_raw(b"(dispinit version 5)\0", to_init=True)
        assert bad.recv() == "(error unknown_command)"
        # a connected client may send only init to the init port
        a.send_raw(b"(turn 10)\0", to_init=True)
        assert a.recv_until(lambda m: m.startswith("(error")) == "(error only_init_allowed_on_init_port)"
        for c in (a, b, g, other, bad):
            c.close()


def test_two_sim2d_teams_when_blue_is_sim2d():
    with running_server(team_size=1, blue="sim2d") as st:
        a, b = Client(st.port), Client(st.port)
        assert a.init("Alpha") == "(init l 1 before_kick_off)"
        assert b.init("Beta") == "(init r 1 before_kick_off)"
        a.close()
        b.close()


def test_sense_body_v18_format_matches_capture():
    with running_server(team_size=1) as st:
        c = Client(st.port)
        _handshake(c, version=18)
        msgs = c.think("(change_view wide)(turn_neck 20)(attentionto our 4)")
        msgs = c.think()
        sb = last(msgs, "(sense_body")
        # same structure as the captured HELIOS sense_body (which also had attentionto our 4)
        assert skeleton(sb) == skeleton(CAPTURED["sense_body_v18"])
        d = pairs(sx(sb))
        assert d["view_mode"] == ["high", "wide"] and d["head_angle"] == "20"
        assert d["turn_neck"] == "1" and d["change_view"] == "1"
        assert d["stamina"] == ["8000", "1", "130600"]
        c.close()


def test_sense_body_v19_probe_sequence():
    """The probe's commands give the probe's sense_body (move -10 0; turn ignored in the same cycle)."""
    with running_server(team_size=1) as st:
        c = Client(st.port)
        _handshake(c, "Probe", 19)
        c.send("(move -10 0)")
        c.send("(turn 30)")
        c.send("(change_view wide)")
        c.send("(turn_neck 45)")
        c.send("(bogus 1)")
        assert c.recv_until(lambda m: m.startswith("(error")) == CAPTURED["error_illegal"]
        msgs = c.think()
        msgs = c.think()
        sb = last(msgs, "(sense_body")
        assert sb.split(" ", 2)[2] == CAPTURED["sense_body_v19_probe"].split(" ", 2)[2]
        c.close()


def _see_items(msg: str) -> dict:
    out = {}
    for e in sx(msg)[2:]:
        name = " ".join(e[0])
        out[name] = e[1:]
    return out


def test_see_matches_the_probe_capture():
    """Player at (-10, 0), body 0, neck 45, wide view: the same flags, directions and (within the quantisation
    and the capture's Gaussian noise) distances as rcssserver; goals, line and ball too."""
    with running_server(team_size=1) as st:
        c = Client(st.port)
        _handshake(c, "Probe", 18)
        c.send("(move -10 0)(turn_neck 45)(change_view wide)")
        see = None
        for _ in range(8):
            see = last(c.think(), "(see ") or see
            if see and "((f c)" in see:
                break
        ours = {k: v for k, v in _see_items(see).items() if not k.startswith("p")}  # our idle blue team
        theirs = _see_items(CAPTURED["see_v19_probe"])
        assert set(ours) == set(theirs)
        for name, vals in theirs.items():
            assert ours[name][1] == vals[1], name  # direction, integer degrees
            d_ours, d_cap = float(ours[name][0]), float(vals[0])
            tol = 0.1 if name.startswith("b") else 0.015  # ball: dist noise rate 0.0125
            assert abs(d_ours - d_cap) <= tol * d_cap + 0.15, (name, d_ours, d_cap)
        assert ours["l b"] == theirs["l b"]
        # same structure as rcssserver's: ((f c) D DIR DCHG DIRCHG) close, ((f r t) D DIR) far
        assert len(ours["f c"]) == 4 and len(ours["f r t"]) == 2
        c.close()


def test_see_of_players_and_velocity_fields():
    with running_server(team_size=2) as st:
        a, b = Client(st.port), Client(st.port)
        _handshake(a, "HELIOS_L", 18, goalie=True)
        _handshake(b, "HELIOS_L", 18)
        a.send("(move -20 0)")
        b.send("(move -10 5)")
        seen = None
        for _ in range(6):
            b.think()
            seen = last(a.think(), "(see ") or seen
        items = _see_items(seen)
        mate = items['p "HELIOS_L" 2']
        # distance, direction, dist change, dir change, body dir, head dir (the captured v18 player form)
        assert len(mate) == 6
        assert skeleton(f'(see 1 ((p "HELIOS_L" 2) {" ".join(mate)}))') == skeleton(
            '(see 1 ((p "HELIOS_L" 5) 16.4 -33 -0 -0.7 -45 16))'
        )
        assert float(mate[0]) == pytest.approx(math.hypot(10, 5), abs=0.6)
        assert int(mate[1]) == round(math.degrees(math.atan2(5, 10)))
        # our blue agents are seen too (beyond 40 m without their number, as rcssserver does)
        assert 'p "MARLadona"' in items
        a.close()
        b.close()


def test_fullstate_and_coach_formats():
    with running_server(team_size=1, fullstate=True, kick_off_wait=500) as st:
        c = Client(st.port)
        _handshake(c, "Probe", 18)
        c.send("(move -10 0)(turn_neck 45)(change_view wide)")
        msgs = c.think()
        msgs = c.think()
        fs = last(msgs, "(fullstate")
        # everything up to the first player equals the capture's structure
        head = fs[: fs.index(" ((p ")]
        cap = CAPTURED["fullstate_v18_probe"]
        assert skeleton(head) == skeleton(cap[: cap.index(" ((p ")])
        me = re.search(r"\(\(p l 1 0\) (.*?\)\))", fs).group(0)
        cap_me = re.search(r"\(\(p l 1 0\) (.*?\)\))", cap).group(0)
        assert skeleton(me) == skeleton(cap_me)
        assert me.startswith("((p l 1 0) -10 0 0 0 0 45 ")
        # the online coach: init, clang of the connected players, eye on, see_global
        co = Client(st.coach_port)
        co.send("(init Probe (version 18))")
        assert skeleton(co.recv()) == skeleton(CAPTURED["coach_init"])
        msgs = co.drain(0.3)
        assert [m.split(" ")[0] for m in msgs[:3]] == ["(server_param", "(player_param", "(player_type"]
        assert '(clang (ver (p "Probe" 1) 7 8))' in msgs
        co.send("(eye on)")
        assert co.recv() == CAPTURED["coach_ok_eye"]
        co.send("(change_player_type 1 0)")
        assert co.recv_until(lambda m: m.startswith("(ok change")) == "(ok change_player_type 1 0)"
        assert c.recv_until(lambda m: m.startswith("(change_player_type")) == "(change_player_type 1 0)"
        sg = co.recv_until(lambda m: m.startswith("(see_global"))
        assert sg.startswith("(see_global 0 ((g r) 52.5 0) ((g l) -52.5 0) ((b) 0 0 0 0)")
        assert '((p "Probe" 1) -10 0 0 0 0 45)' in sg
        assert skeleton(sg.split(" ((p ")[0]) == skeleton(CAPTURED["see_global"].split(" ((p ")[0])
        co.close()
        c.close()


def test_hear_referee_and_say():
    with running_server(team_size=2, kick_off_wait=2) as st:
        a, b = Client(st.port), Client(st.port)
        _handshake(a, "Alpha", 18, goalie=True)
        _handshake(b, "Alpha", 18)
        a.send("(move -20 0)")
        b.send("(move -10 0)")
        heard = []
        for i in range(8):
            b.think('(say "hello")' if i == 3 else "")
            heard += a.think()
        assert "(hear 0 referee kick_off_l)" in heard
        said = [m for m in heard if '"hello"' in m]
        assert said and re.fullmatch(r'\(hear \d+ -?\d+ our 2 "hello"\)', said[0])
        assert skeleton(said[0]) == skeleton(CAPTURED["hear_our"].replace('"Rh6<vUAUEs"', '"hello"'))
        a.close()
        b.close()


def test_messages_without_nul_get_a_warning_but_are_executed():
    with running_server(team_size=1) as st:
        c = Client(st.port)
        _handshake(c)
        c.send("(turn_neck 45)", nul=False)
        assert c.recv_until(lambda m: m.startswith("(warning")) == "(warning message_not_null_terminated)"
        sb = last(c.think(), "(sense_body")
        sb = last(c.think(), "(sense_body") or sb
        assert pairs(sx(sb))["head_angle"] == "45"
        c.close()
