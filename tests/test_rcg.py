"""rcssserver game logs of our games: write a version-5 .rcg, read it back, the positions match."""

from __future__ import annotations

import os
import shutil
import subprocess

import numpy as np
import pytest
from test_viz import synthetic_recording

from marladona.env.params import EnvParams
from marladona.sim2d.bridge import SIM2D_LENGTH_SCALE, Scales
from marladona.sim2d.rcg import read_rcg, write_rcg
from marladona.viz.replay import replay_from_recording


def test_rcg_round_trip_at_sim2d_scale(tmp_path):
    replay = replay_from_recording(synthetic_recording(3, frames=20), EnvParams(), teams=("our team", "bot"))
    path = write_rcg(tmp_path / "game.rcg", replay)
    lines = open(path).read().splitlines()
    assert lines[0] == "ULG5" and lines[1].startswith("(server_param ")
    assert sum(ln.startswith("(show ") for ln in lines) == 20
    assert "(team 0 bot our_team 0 0)" in lines
    assert "(playmode 1 play_on)" in lines and "(pm 3)" in lines[-1]  # rcssserver's id of play_on
    assert all(ln.count("((l ") == 11 and ln.count("((r ") == 11 for ln in lines if ln.startswith("(show "))
    sim = read_rcg(path)
    assert sorted(sim["players"]) == [("l", 1), ("l", 2), ("l", 3), ("r", 1), ("r", 2), ("r", 3)]  # enabled only
    assert sim["teams"] == ("bot", "our_team")  # red is side l, blue side r
    pose = np.asarray(replay["pose"])
    # Sim2D coordinates: a point reflection and 19 Sim2D metres per metre; blue 1 is (r 1), red 1 is (l 1)
    np.testing.assert_allclose(sim["players"][("r", 1)][:, :2], -pose[:, 0, :2] * SIM2D_LENGTH_SCALE, atol=1e-3)
    np.testing.assert_allclose(sim["ball"], -np.asarray(replay["ball"]) * SIM2D_LENGTH_SCALE, atol=1e-3)
    ours = read_rcg(path, scales=Scales())
    for k in range(3):
        np.testing.assert_allclose(ours["players"][("r", k + 1)][:, :2], pose[:, k, :2], atol=1e-5)
        np.testing.assert_allclose(ours["players"][("l", k + 1)][:, :2], pose[:, 3 + k, :2], atol=1e-5)
        yaw_err = np.angle(np.exp(1j * (ours["players"][("r", k + 1)][:, 2] - pose[:, k, 2])))
        assert np.abs(yaw_err).max() < 1e-4
    np.testing.assert_array_equal(ours["score"][:, ::-1], replay["score"])  # (l, r) = (red, blue)
    (tmp_path / "bad.rcg").write_text("ULG3\n")
    with pytest.raises(ValueError, match="header"):
        read_rcg(tmp_path / "bad.rcg")


def test_rcg_team_names_are_the_ones_the_server_accepts():
    """Game logs and the server's ``init`` share one team-name rule (bridge.TEAM_NAME_RE)."""
    from marladona.sim2d.bridge import TEAM_NAME_RE, team_name
    from marladona.sim2d.game import TEAM_NAME_RE as SERVER_RE

    assert SERVER_RE is TEAM_NAME_RE
    for text, name in [("our team", "our_team"), ("a+b-c_9", "a+b-c_9"), ("", "null"), ("ä/é" * 10, "_" * 15)]:
        assert team_name(text) == name and TEAM_NAME_RE.match(name)
    assert not TEAM_NAME_RE.match("our team") and not TEAM_NAME_RE.match("x" * 16)


RCG2TXT = shutil.which("rcg2txt")


@pytest.mark.skipif(RCG2TXT is None, reason="needs librcsc's rcg2txt on PATH (built with helios-base)")
def test_librcsc_reads_our_rcg(tmp_path):
    replay = replay_from_recording(synthetic_recording(2, frames=5), EnvParams(), teams=("ours", "bot"))
    path = write_rcg(tmp_path / "game.rcg", replay)
    env = dict(os.environ, LD_LIBRARY_PATH=os.path.join(os.path.dirname(os.path.dirname(RCG2TXT)), "lib"))
    out = subprocess.run([RCG2TXT, path], capture_output=True, text=True, timeout=60, env=env)
    assert "error" not in out.stderr + out.stdout
    assert out.stdout.count("(Info ") == 5 and out.stdout.count("(player r 2 ") == 5
    assert out.stdout.count(" play_on ") == 5  # librcsc reads our play mode
