"""Cycles per second of a 3v3 Sim2D game in synch mode, with scripted clients.

Three scripted Sim2D players (side l, our red team) answer every ``(think)`` with a dash, a turn or a kick
toward the ball they see; our heuristic bot plays blue inside our JAX environment. The server and the clients
run in one asyncio loop on loopback. Prints the figures, then a final JSON line ``{"cycles_per_s": ...}`` (the
``env`` world). ``--world kinematic`` is also measured for comparison: the protocol without our physics.

    python bench/sim2d_cycles.py [--cycles 300] [--team-size 3]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import re
import time

from marladona.sim2d.game import GameConfig
from marladona.sim2d.server import ServerConfig, Sim2DServer

_BALL = re.compile(r"\(\(b\) ([-\d.]+) ([-\d.]+)")


class ScriptedPlayer(asyncio.DatagramProtocol):
    """Answers each (think): kick when the ball is close, turn toward it when it is off to the side, else
    dash."""

    def __init__(self, team: str, goalie: bool, start: tuple[float, float]):
        self.team, self.goalie, self.start = team, goalie, start
        self.transport = None
        self.peer = None
        self.ball = None
        self.moved = False
        self.thinks = 0

    def connection_made(self, transport):
        self.transport = transport

    def datagram_received(self, data, addr):
        self.peer = addr
        msg = data.rstrip(b"\0").decode()
        if msg.startswith("(see "):
            m = _BALL.search(msg)
            self.ball = (float(m.group(1)), float(m.group(2))) if m else None
        elif msg == "(think)":
            self.thinks += 1
            self.transport.sendto(self._act().encode() + b"\0", self.peer)

    def _act(self) -> str:
        if not self.moved:
            self.moved = True
            return f"(move {self.start[0]} {self.start[1]})(change_view narrow)(done)"
        if self.ball is None:
            return "(turn 60)(done)"
        dist, direction = self.ball
        if dist < 3.5:
            return "(kick 80 0)(done)"
        if abs(direction) > 15:
            return f"(turn {direction})(done)"
        return f"(dash {min(100.0, 20 + 10 * dist):.1f})(done)"


async def _run(world: str, team_size: int, cycles: int) -> dict:
    half = cycles / 2 * 0.1
    cfg = ServerConfig(
        port=0,
        coach_port=0,
        synch=True,
        world=world,
        idle_sleep=0.0,
        noise=True,
        game=GameConfig(
            team_size=team_size, half_time_s=half, blue="bot", kick_off_wait=5, goal_wait=10, game_over_wait=0
        ),
    )
    t_setup = time.perf_counter()
    server = Sim2DServer(cfg, log=lambda m: None)
    await server.start()
    setup_s = time.perf_counter() - t_setup
    loop = asyncio.get_running_loop()
    players = []
    for i in range(team_size):
        start = (-45.0 if i == 0 else -5.0 - 8.0 * i, 0.0 if i == 0 else (-1) ** i * 6.0 * i)
        tr, pr = await loop.create_datagram_endpoint(
            lambda s=start, g=(i == 0): ScriptedPlayer("Bench", g, s), local_addr=("127.0.0.1", 0)
        )
        tr.sendto(
            f"(init Bench (version 18){' (goalie)' if i == 0 else ''})\0".encode(), ("127.0.0.1", server.port)
        )
        players.append((tr, pr))
    t0 = time.perf_counter()
    summary = await server.run()
    wall = time.perf_counter() - t0
    for tr, _ in players:
        tr.close()
    server.close()
    return {
        "world": world,
        "setup_s": setup_s,
        "wall_s": wall,
        "cycles": server.game.cycles,
        "play_cycles_per_s": summary["cycles_per_s"],
        "score": summary["score"],
        "thinks": sum(p.thinks for _, p in players),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=300, help="game length in cycles (default 300 = 30 s)")
    ap.add_argument("--team-size", type=int, default=3, help="players per team (default 3)")
    a = ap.parse_args()
    results = {}
    for world in ("kinematic", "env"):
        r = asyncio.run(_run(world, a.team_size, a.cycles))
        results[world] = r
        print(
            f"{world:9s}: {r['play_cycles_per_s']:8.1f} cycles/s in play ({r['cycles']} cycles incl. stops "
            f"in {r['wall_s']:.1f} s, setup {r['setup_s']:.1f} s), score l-r {r['score']['l']}-"
            f"{r['score']['r']}, {r['thinks']} client answers"
        )
    env = results["env"]["play_cycles_per_s"]
    kin = results["kinematic"]["play_cycles_per_s"]
    print(f"ratio env / kinematic: {env / kin:.2f}" if kin and not math.isinf(kin) else "")
    print(json.dumps({"cycles_per_s": env, "kinematic_cycles_per_s": kin, "team_size": a.team_size}))


if __name__ == "__main__":
    main()
