"""Replays: the JSON file round trip and the self-contained viewer page in a real headless Chromium."""

from __future__ import annotations

import shutil
import subprocess

import imageio.v3 as iio
import numpy as np
import pytest
from test_viz import synthetic_recording

from marladona.env.params import EnvParams
from marladona.viz.replay import (
    check_replay,
    load_replay,
    replay_from_recording,
    save_replay,
    viewer_html,
    write_viewer,
)

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
WIDTH = 800


def _replay():
    return replay_from_recording(synthetic_recording(3, frames=40), EnvParams(), teams=("ours", "bot"))


def test_replay_file_round_trip_and_events(tmp_path):
    replay = _replay()
    assert replay["frames"] == 40 and replay["team_size"] == [3, 3]
    save_replay(tmp_path / "r.json", replay)
    text = (tmp_path / "r.json").read_text()
    assert text.startswith("{") and len(text) < 20_000  # compact JSON
    again = load_replay(tmp_path / "r.json")
    np.testing.assert_allclose(again["pose"], replay["pose"])
    kinds = [(e["t"], e["type"], e["team"]) for e in again["events"]]
    assert (39, "goal", 0) in kinds and (12, "pass", 0) in kinds  # owner 0 then 1 at step 12
    bad = dict(replay, pose=replay["pose"][:-1])
    with pytest.raises(ValueError, match="pose"):
        check_replay(bad)
    with pytest.raises(ValueError, match="format"):
        check_replay({"format": "other"})
    page = viewer_html(dict(replay, teams={"blue": "</script><b>", "red": "x"}))
    assert page.count("</script>") == 2  # a name cannot close the embedded data early


def _chromium(args: list[str], timeout: float = 60.0) -> subprocess.CompletedProcess:
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
           "--force-device-scale-factor=1", "--hide-scrollbars", "--virtual-time-budget=3000", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


@pytest.mark.skipif(CHROMIUM is None, reason="needs a headless Chromium (Debian: apt-get install -y chromium); "
                                             ".ci/run installs it")
def test_viewer_page_shows_the_replay_in_chromium(tmp_path):
    replay = _replay()
    page = tmp_path / "replay.html"
    write_viewer(page, replay)
    frame = 25
    url = f"file://{page}#frame={frame}&trails=0&width={WIDTH}"
    dom = _chromium(["--dump-dom", url])
    assert dom.returncode == 0, dom.stderr[-2000:]
    assert f'<span id="frames">{replay["frames"]}</span>' in dom.stdout
    assert f'<span id="frame">{frame}</span>' in dom.stdout
    score = replay["score"][frame]
    assert f"{score[0]} : {score[1]}" in dom.stdout
    shot = tmp_path / "shot.png"
    run = _chromium([f"--screenshot={shot}", "--window-size=800,900", url])
    assert run.returncode == 0 and shot.is_file(), run.stderr[-2000:]
    img = iio.imread(shot)[..., :3].astype(int)
    f = replay["field"]
    scale = WIDTH / (2 * (f["half_length"] + f["wall_margin"]))

    def pixel(x, y):
        return img[int(round((f["half_width"] + f["wall_margin"] - y) * scale)),
                   int(round((x + f["half_length"] + f["wall_margin"]) * scale))]

    blue, red, grass = np.array([0x1F, 0x5F, 0xBF]), np.array([0xC8, 0x28, 0x2D]), np.array([0x3D, 0x8B, 0x3D])
    for i, (x, y, _) in enumerate(replay["pose"][frame]):
        want = blue if i < 3 else red
        assert np.abs(pixel(x, y) - want).max() < 40, (i, pixel(x, y))
    for x, y, _ in replay["pose"][0]:  # where the players started, the field is empty now
        assert np.abs(pixel(x, y) - grass).max() < 40, pixel(x, y)
