"""Pictures of play: trajectory figures, frame sequences, GIF/MP4 for any team size, and the critic's heat maps."""

from __future__ import annotations

import imageio.v3 as iio
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marladona.config import EnvConfig
from marladona.env.params import EnvParams
from marladona.env.soccer import SoccerEnv
from marladona.env.state import AgentObs
from marladona.evaluate.games import Recording
from marladona.policy.gee import ActorCritic, NetworkConfig

PARAMS = EnvParams()


def synthetic_recording(team_size: int, frames: int = 30) -> Recording:
    """Blue runs in a line towards +x, red towards -x, the ball between them; one goal for blue at the end."""
    a = 2 * team_size
    t = np.arange(frames)[:, None]
    y = np.linspace(-1.2, 1.2, team_size)[None]
    pose = np.zeros((frames, 1, a, 3), np.float32)
    pose[:, 0, :team_size, 0] = -2.0 + 0.05 * t
    pose[:, 0, :team_size, 1] = y
    pose[:, 0, team_size:, 0] = 2.0 - 0.05 * t
    pose[:, 0, team_size:, 1] = -y
    pose[:, 0, team_size:, 2] = np.pi
    ball = np.stack([-1.0 + 0.12 * t[:, 0], 0.3 * np.sin(t[:, 0] / 5.0)], -1)[:, None].astype(np.float32)
    score = np.zeros((frames, 1, 2), np.int32)
    score[-1, 0, 0] = 1
    owner = np.full((frames, 1), -1, np.int32)
    owner[5:10] = 0
    owner[12:15] = 1 if team_size > 1 else 0
    return Recording(pose=pose, ball=ball, owner=owner, score=score, active=np.ones((1, a), bool),
                     length=np.array([frames - 1]), field=np.array([[2.7, 1.8, 0.48]], np.float32), control_dt=0.08)


def _colourful(path) -> np.ndarray:
    img = iio.imread(path)
    rgb = img[..., :3].astype(int)
    assert rgb.std() > 20
    blue = (rgb[..., 2] > 150) & (rgb[..., 0] < 80)
    red = (rgb[..., 0] > 150) & (rgb[..., 2] < 80) & (rgb[..., 1] < 80)
    assert blue.sum() > 50 and red.sum() > 50  # both teams are drawn
    return img


@pytest.mark.parametrize("team_size", [1, 3, 11])
def test_trajectory_figure_and_frame_sequence_for_any_team_size(tmp_path, team_size):
    from marladona.viz.trajectory import frame_sequence, trajectory_figure

    rec = synthetic_recording(team_size)
    png, svg = trajectory_figure(rec, tmp_path / "traj.png", PARAMS, svg=True)
    assert (tmp_path / "traj.png").stat().st_size > 20_000 and (tmp_path / "traj.svg").stat().st_size > 20_000
    _colourful(png)
    frames = frame_sequence(rec, tmp_path / "frames.png", PARAMS, count=6)
    img = _colourful(frames)
    assert img.shape[1] > 900  # three frames side by side


def test_gif_and_mp4_of_a_game(tmp_path):
    from marladona.viz.trajectory import frame_images
    from marladona.viz.video import MP4_MISSING, mp4_available, write_gif, write_mp4

    rec = synthetic_recording(2, frames=12)
    images = frame_images(rec, PARAMS, stride=3, width=4.0)
    assert len(images) == 5 and images[0].shape[0] % 16 == 0  # frames 0, 3, 6, 9 and the last
    assert not np.array_equal(images[0], images[-1])  # the players moved
    gif = iio.imread(write_gif(tmp_path / "g.gif", images, fps=4), index=None)
    assert gif.shape[0] == 5
    # imageio-ffmpeg is a dependency, so MP4 must be available wherever marladona is installed.
    assert mp4_available(), MP4_MISSING
    assert write_mp4(tmp_path / "g.mp4", images, fps=4) is not None
    assert (tmp_path / "g.mp4").stat().st_size > 5_000


@pytest.fixture(scope="module")
def critic():
    env = SoccerEnv(EnvConfig(max_team_size=1))
    params = env.default_params.replace(team_size_min=1, team_size_max=1)
    n, f = env.config.num_neighbours, 4 * env.config.history
    obs = AgentObs(local=jnp.zeros((1, 18)), mates=jnp.zeros((1, n, f)), mates_mask=jnp.ones((1, n), bool),
                   opps=jnp.zeros((1, n, f)), opps_mask=jnp.ones((1, n), bool))  # only the shapes matter
    net = ActorCritic(NetworkConfig())
    return env, params, net, net.init(jax.random.PRNGKey(1), obs)


def test_value_map_follows_the_critic_and_the_scene_symmetry(critic, tmp_path):
    from marladona.viz.heatmap import value_figure, value_map

    env, params, net, weights = critic
    # a point-symmetric 1v1 scene: red stands where blue stands, reflected through the centre spot
    pose = np.array([[-1.0, 0.4, 0.3], [1.0, -0.4, 0.3 - np.pi]], np.float32)
    ball = np.array([0.2, 0.1], np.float32)
    blue = value_map(weights, net, env, params, pose, ball, (1, 1), agent=0, over="ball", resolution=20)
    red = value_map(weights, net, env, params, pose, ball, (1, 1), agent=1, over="ball", resolution=20)
    assert blue.shape == (20, 20) and blue.std() > 1e-4
    # blue's value with the ball at b is red's value with the ball at -b
    np.testing.assert_allclose(blue, red[::-1, ::-1], atol=1e-5)
    moved = value_map(weights, net, env, params, pose, ball, (1, 1), agent=0, over="agent", resolution=20)
    assert not np.allclose(moved, blue)
    other = jax.tree.map(lambda x: x, weights)
    other["critic"] = jax.tree.map(lambda x: x * 1.1 + 0.01, weights["critic"])
    changed = value_map(other, net, env, params, pose, ball, (1, 1), agent=0, over="ball", resolution=20)
    assert np.abs(changed - blue).max() > 1e-3
    path = value_figure(tmp_path / "v.png", blue, pose, ball, np.ones(2, bool), (2.7, 1.8, 0.48), params, 0)
    _colourful(path)


def test_value_map_rejects_bad_input(critic):
    from marladona.viz.heatmap import value_map

    env, params, net, weights = critic
    pose = np.zeros((2, 3), np.float32)
    with pytest.raises(ValueError, match="over"):
        value_map(weights, net, env, params, pose, np.zeros(2), (1, 1), over="goal")
    with pytest.raises(ValueError, match="agent=5"):
        value_map(weights, net, env, params, pose, np.zeros(2), (1, 1), agent=5)
