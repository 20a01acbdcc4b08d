"""The Sim2D-style kick (``EnvParams.sim2d_kick``): the agents of a chosen team reach the ball anywhere in the
kick disc and set it to their command in one substep; the other team and the default keep our kick (a box in
front, the ball pulled toward the command by ``kick_gain``)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import marladona
from marladona import EnvParams

ENV = marladona.SoccerEnv(marladona.EnvConfig(max_team_size=2, auto_reset=False))
BASE = ENV.default_params.replace(noise_pos_actor=0.0, noise_vel_actor=0.0)
def _kick_once(params: EnvParams, kicker: int, ball_offset: tuple[float, float]) -> np.ndarray:
    """The ball's velocity after one control step in which agent ``kicker`` (facing +x, at (0, 0)) kicks at
    full strength away from itself, toward the ball; the ball starts at rest at ``ball_offset`` from it, every
    other agent far away and still."""
    pose = np.array([[[-2.0, 1.2, 0.0], [-2.0, -1.2, 0.0], [2.0, 1.2, 0.0], [2.0, -1.2, 0.0]]], np.float32)
    pose[0, kicker] = (0.0, 0.0, 0.0)
    state = ENV.make_state(jnp.asarray(pose), jnp.array([ball_offset], jnp.float32), jnp.array([[2, 2]]),
                           field_level=3, params=params)
    actions = np.zeros((1, 4, 5), np.float32)
    actions[0, kicker, 3:] = np.sign(ball_offset)        # body frame = world frame at yaw 0
    state = jax.jit(ENV.step)(jax.random.PRNGKey(0)[None], state, jnp.asarray(actions), params)[0]
    return np.asarray(state.ball_vel[0])


@pytest.mark.parametrize("kicker", [0, 2])
def test_a_sim2d_kicker_reaches_a_ball_behind_it_and_kicks_at_full_speed_at_once(kicker):
    """Red (2) kicks as a Sim2D player: a ball behind or beside it, 0.17 m from its centre, leaves at the
    commanded speed (0.5 m/s backward, 1 m/s sideways; less the rolling over the step); blue (0) keeps our kick
    and does not touch it. In front, our kick gets the ball to well under the command in one step, the Sim2D
    kick to the command."""
    params = BASE.replace(sim2d_kick=(False, True))
    fwd, lat = params.kick_speed_forward, params.kick_speed_lateral
    behind = _kick_once(params, kicker, (-0.17, 0.0))
    side = _kick_once(params, kicker, (0.0, 0.17))
    front = _kick_once(params, kicker, (0.17, 0.0))
    front_ours = _kick_once(BASE, kicker, (0.17, 0.0))
    assert front_ours[0] < 0.85 * fwd            # our kick pulls the ball toward the command over the substeps
    if kicker == 2:
        assert -behind[0] > 0.9 * fwd and abs(behind[1]) < 0.02
        assert side[1] > 0.9 * lat and abs(side[0]) < 0.02
        assert front[0] > 0.9 * fwd > front_ours[0] + 0.05
    else:
        np.testing.assert_allclose(behind, 0.0, atol=1e-6)
        np.testing.assert_allclose(side, 0.0, atol=1e-6)
        np.testing.assert_allclose(front, front_ours, atol=1e-6)


def test_the_default_and_a_bad_setting():
    assert ENV.default_params.sim2d_kick == (False, False)
    np.testing.assert_allclose(_kick_once(BASE, 2, (-0.17, 0.0)), 0.0, atol=1e-6)
    with pytest.raises(ValueError, match=r"EnvParams.sim2d_kick=\(1, 0\) must be two booleans"):
        EnvParams(sim2d_kick=(1, 0)).validate(ENV.config)


def test_the_evaluation_plays_the_kick_it_is_given():
    """``run_evaluation(sim2d_kick="red")`` (``marladona evaluate --sim2d-kick red``): the bot kicking as Sim2D
    players take games off the shipped team (measured: 28 of 50 won in the equal scenario on the Sim2D pitch,
    45 of 50 with our kick), and the report records the rule; a name outside the table is refused."""
    from pathlib import Path

    from marladona.evaluate.games import parse_opponents
    from marladona.evaluate.report import run_evaluation
    from marladona.evaluate.scenarios import SCENARIOS

    ckpt = str(Path(__file__).resolve().parents[1] / "pretrained" / "3v3")
    kwargs = dict(games=40, seed=5, sim2d_pitch=True)
    scen, bot = [SCENARIOS["equal"]], parse_opponents("bot")
    sim2d = run_evaluation(ckpt, scen, bot, sim2d_kick="red", **kwargs)
    ours = run_evaluation(ckpt, scen, bot, **kwargs)
    assert sim2d["sim2d_kick"] == [False, True] and ours["sim2d_kick"] == [False, False]
    assert sim2d["cells"][0]["win"] + 6 <= ours["cells"][0]["win"]
    with pytest.raises(ValueError, match="sim2d_kick='all' is not allowed; allowed: none, red, blue, both"):
        run_evaluation(ckpt, scen, bot, sim2d_kick="all", **kwargs)
