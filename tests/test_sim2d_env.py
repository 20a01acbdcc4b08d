"""The game runs in our JAX environment: Sim2D motion and kicks reach it through ExternalControl, the bot
plays.

One server (3v3, blue = the heuristic bot, noise off, fullstate on) is shared by the tests of this module; the
environment is compiled once when the server starts.
"""

from __future__ import annotations

import math
import re

import pytest
from test_sim2d_client import Client, ServerThread, kinematic_config, last, pairs, sx

DPR, DECAY, KPR, SIZE, BALL, KMARGIN = 0.006, 0.4, 0.027, 1.9, 0.95, 0.95
BALL_DECAY = math.exp(-0.385 * 0.1)


def _fs(fs: str, side: str, unum: int) -> list[float]:
    m = re.search(rf"\(\(p {side} {unum}(?: g)? \d+\) ([-\d.e ]+)", fs)
    return [float(v) for v in m.group(1).split()]


def _ball(fs: str) -> list[float]:
    return [float(v) for v in re.search(r"\(\(b\) ([-\d.e ]+)\)", fs).group(1).split()]


@pytest.fixture(scope="module")
def env_server():
    cfg = kinematic_config(
        world="env",
        team_size=3,
        blue="bot",
        fullstate=True,
        kick_off_wait=4,
        half_time_s=300.0,
        synch_timeout=5.0,
    )
    st = ServerThread(cfg).start()
    yield st
    st.stop()


def test_dash_and_kick_in_our_physics(env_server):
    st = env_server
    kicker, runner, keeper = Client(st.port), Client(st.port), Client(st.port)
    keeper.init("Sim", 18, goalie=True)
    kicker.init("Sim", 18)
    runner.init("Sim", 18)
    clients = (keeper, kicker, runner)
    keeper.send("(move -50 0)")
    kicker.send("(move -3.2 0)")
    runner.send("(move -30 -25)")
    fs = None
    for _ in range(20):
        msgs = [c.think() for c in clients]
        if any("kick_off_l" in m for m in msgs[1]):
            fs = last(msgs[1], "(fullstate")
            break
    assert fs is not None, "no kick-off"
    r0 = _fs(fs, "l", 3)
    k0 = _fs(fs, "l", 2)
    assert r0[:2] == pytest.approx([-30, -25], abs=1e-3) and _ball(fs)[:2] == pytest.approx([0, 0], abs=1e-3)
    # one cycle: the runner dashes, the kicker kicks
    kick_at = len(kicker.inbox)
    keeper.think()
    runner.think("(dash 100)")
    kicker.think("(kick 100 0)")
    msgs = [keeper.think(), runner.think(), kicker.think()]
    fs = last(msgs[1], "(fullstate")
    r1 = _fs(fs, "l", 3)
    assert r1[0] - r0[0] == pytest.approx(100 * DPR, abs=2e-3)  # accel 0.6 m/cycle, one step
    assert r1[1] == pytest.approx(r0[1], abs=2e-3)
    assert r1[2] == pytest.approx(100 * DPR * DECAY, abs=2e-3)  # then vel *= decay
    d = math.hypot(k0[0], k0[1])
    eff = 100 * KPR * (1 - 0.25 * (d - SIZE - BALL) / KMARGIN)
    b = _ball(fs)
    # as Sim2D's model: the ball moves by its velocity, then decays by ball_decay (our rolling resistance over a
    # cycle); fullstate prints 1e-4, our world is float32 (5e-7 m ours, 1e-5 Sim2D m)
    assert b[0] == pytest.approx(eff, abs=1.5e-4)
    assert b[2] == pytest.approx(eff * BALL_DECAY, abs=1.5e-4)  # fullstate prints 1e-4
    # our bot moves its agents (blue) in play_on
    blue0 = [_fs(fs, "r", u)[:2] for u in (1, 2, 3)]
    for _ in range(5):
        fs = last([c.think() for c in clients][1], "(fullstate")
    blue1 = [_fs(fs, "r", u)[:2] for u in (1, 2, 3)]
    assert max(math.dist(a, b) for a, b in zip(blue0, blue1, strict=True)) > 0.5
    # the kick started play, announced once. Counted over every message since the kick rather than in one
    # cycle's: after a synch timeout on a loaded machine a client's (done) can count for the next cycle, and that
    # client then reads each cycle's messages one (think) late.
    assert sum(1 for m in kicker.inbox[kick_at:] if m.endswith(" referee play_on)")) == 1
    sb = pairs(sx(last(kicker.inbox, "(sense_body")))
    assert sb["kick"] == "1"
    for c in clients:
        c.close()


def test_a_checkpoint_plays_blue(tmp_path):
    ckpt = pytest.importorskip("marladona.train.checkpoint")
    import jax
    import numpy as np

    from marladona.sim2d.bridge import Scales
    from marladona.sim2d.envworld import EnvWorld
    from marladona.train.config import TrainConfig

    cfg = TrainConfig()
    env_world = EnvWorld(team_size=2, scales=Scales(), blue="bot")      # for an observation of the right shape
    obs = env_world.env.observe(jax.random.split(jax.random.key(0), 1), env_world.state, env_world.params).actor
    net = ckpt.Checkpoint(params=None, config=cfg).network()
    params = net.init(jax.random.key(1), obs)
    path = ckpt.save_checkpoint(tmp_path / "ck", params, cfg, iteration=0)
    world = EnvWorld(team_size=2, scales=Scales(), blue=str(path), seed=3)
    world.reset([True, True, False, False])
    world.set_poses({0: (20.0, 0.0, 180.0), 1: (10.0, 10.0, 180.0)})
    before = np.array(world.poses()[:2])
    for _ in range(5):
        world.step({}, None)
    after = np.array(world.poses()[:2])
    assert world.internal == frozenset({0, 1})
    assert np.abs(after - before).max() > 1e-3          # the learned policy moves our agents
