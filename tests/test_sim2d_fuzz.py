"""Malformed, oversized, flooding and out-of-order datagrams never stop the server or disturb a valid client.

A valid client keeps playing (its dash counter advances every cycle, the game clock advances) while another
socket throws hypothesis-generated garbage at the init port and at its own dedicated port.
"""

from __future__ import annotations

import socket

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_sim2d_client import Client, last, pairs, running_server, sx

from marladona.sim2d.sexp import SexpError, parse_list

_ATOMS = st.sampled_from(
    [
        "init",
        "dash",
        "turn",
        "kick",
        "move",
        "say",
        "catch",
        "tackle",
        "change_view",
        "turn_neck",
        "done",
        "bye",
        "version",
        "goalie",
        "ear",
        "clang",
        "ver",
        "attentionto",
        "1e308",
        "-1e999",
        "nan",
        "inf",
        "100",
        "-0",
        "0x10",
        '"a"',
        '"',
        "wide",
        "our",
        "(",
        ")",
        ")(",
        "\0",
        "é",
        " ",
        "((((((((((",
        "))))",
    ]
)
_TEXT = st.lists(_ATOMS, max_size=30).map(" ".join)
_BYTES = st.one_of(st.binary(max_size=300), _TEXT.map(str.encode), _TEXT.map(lambda t: t.encode() + b"\0"))


@given(st.text(max_size=200))
@settings(max_examples=300, deadline=None)
def test_parser_never_fails_other_than_sexperror(text):
    try:
        parse_list(text)
    except SexpError:
        pass


def _valid_cycle(c: Client, n: int) -> tuple[int, int]:
    """Play ``n`` cycles dashing; returns (dash counter, game time) at the end."""
    sb = None
    for _ in range(n):
        sb = last(c.think("(dash 10)", timeout=10), "(sense_body") or sb
    d = pairs(sx(sb))
    return int(d["dash"]), int(sx(sb)[1])


class _Attacker:
    def __init__(self, port: int):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.001)
        self.port = port

    def send(self, data: bytes, addr) -> None:
        try:
            self.sock.sendto(data, addr)
        except OSError:
            pass


def test_garbage_does_not_disturb_a_playing_client():
    with running_server(team_size=2, kick_off_wait=2, synch_timeout=2.0) as srv:
        good = Client(srv.port)
        good.init("Good", 18)
        good.drain(0.2)
        evil = Client(srv.port)
        evil.init("Good", 18)
        evil.drain(0.2)
        attacker = _Attacker(srv.port)
        d0, t0 = _valid_cycle(good, 3)

        @given(data=_BYTES, target=st.sampled_from(["init", "coach", "dedicated"]))
        @settings(max_examples=150, deadline=None, suppress_health_check=list(HealthCheck))
        def throw(data, target):
            addr = {
                "init": ("127.0.0.1", srv.port),
                "coach": ("127.0.0.1", srv.coach_port),
                "dedicated": evil.peer,
            }[target]
            attacker.send(data, addr)
            if target == "dedicated":
                evil.send_raw(data)

        throw()
        # oversized datagrams, floods and out-of-order commands
        evil.send_raw(b"(dash 100)" * 900)  # 9000 bytes: dropped
        attacker.send(b"(init Big (version 18))" + b" " * 9000, ("127.0.0.1", srv.port))
        for _ in range(200):
            evil.send_raw(b"(turn 1)\0")
        evil.send("(done)(done)(kick 100 0)(move 0 0)")
        evil.send("(init Good (version 18))")
        d1, t1 = _valid_cycle(good, 10)
        assert d1 - d0 == 10  # every dash of the valid client was executed
        assert t1 > t0  # the game went on
        assert srv.server.dropped > 0  # oversized / flooding datagrams were dropped
        # the attacked client still gets answers on its own port
        evil.drain(0.1)
        evil.send("(score)")
        assert evil.recv_until(lambda m: m.startswith("(score")).startswith("(score ")
        # after (bye) the server forgets the client; its later datagrams are ignored
        evil.send("(bye)")
        evil.send("(dash 100)")
        d2, _ = _valid_cycle(good, 3)
        assert d2 - d1 == 3
        good.close()
        evil.close()
        attacker.sock.close()
        assert srv.thread.is_alive() and srv.error is None
