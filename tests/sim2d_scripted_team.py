"""A scripted Sim2D team for tests that start a team by command: ``python sim2d_scripted_team.py PORT N``
connects N players to the server on 127.0.0.1:PORT; each dashes ahead every cycle until the server stops
sending (or stops the team)."""

from __future__ import annotations

import sys
import threading

from test_sim2d_client import Client


def play(port: int) -> None:
    c = Client(port)
    try:
        c.init("Scripted", 18)
        while True:
            c.think("(dash 60)(turn 5)", timeout=5.0)
    except (AssertionError, OSError):
        return
    finally:
        c.close()


if __name__ == "__main__":
    threads = [threading.Thread(target=play, args=(int(sys.argv[1]),)) for _ in range(int(sys.argv[2]))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
