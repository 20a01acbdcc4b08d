"""The goalie catch (``EnvParams.goalie_catch``): a team's slot 0 catches a ball in its own penalty area, the
ball comes to rest in front of it and the opponents are moved out to the clear radius; not its own team's ball,
not outside the area, not when off."""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import marladona
from marladona import EnvParams

ROOT = Path(__file__).resolve().parents[1]
ENV = marladona.SoccerEnv(marladona.EnvConfig(max_team_size=2, auto_reset=False))
TOP = 3  # field level 3: 5.4 m long, half length 2.7
HL = 2.7
RED_CATCHES = ENV.default_params.replace(goalie_catch=(False, True))


def _state(goalie_x: float, ball: tuple[float, float], attacker: tuple[float, float], last_owner: int,
           params: EnvParams):
    """Blue 0 (the attacker) and 1 (far), red 2 (the goalie, on y = 0) and 3 (far); red defends +x."""
    pose = jnp.array([[[attacker[0], attacker[1], 0.0], [-1.0, 1.0, 0.0], [goalie_x, 0.0, np.pi],
                       [0.0, -1.2, np.pi]]], jnp.float32)
    state = ENV.make_state(pose, jnp.array([ball], jnp.float32), jnp.array([[2, 2]]), field_level=TOP,
                           params=params)
    return state.replace(last_owner=jnp.array([last_owner], jnp.int32))


@jax.jit
def _step(state, params):
    return ENV.step(jax.random.PRNGKey(0)[None], state, jnp.zeros((1, 4, 5)), params)[0]


def test_the_goalie_catches_an_opponents_ball_in_its_area_and_the_opponents_are_cleared():
    params = RED_CATCHES
    state = _state(2.5, (2.36, 0.0), (2.18, 0.08), last_owner=0, params=params)
    after = _step(state, params)
    hold = params.agent_radius + params.ball_radius + params.out_respawn_inset
    goalie = np.asarray(after.pose[0, 2, :2])
    np.testing.assert_allclose(np.asarray(after.ball_pos[0]), [goalie[0] - hold, goalie[1]], atol=1e-5)
    np.testing.assert_allclose(np.asarray(after.ball_vel[0]), 0.0, atol=1e-6)
    assert np.asarray(after.stats.catches).tolist() == [[0, 1]]
    d = np.hypot(*(np.asarray(after.pose[0, 0, :2]) - np.asarray(after.ball_pos[0])))
    assert d == pytest.approx(params.catch_clear_radius, abs=1e-4)
    np.testing.assert_allclose(np.asarray(after.vel[0, 0, :2]), 0.0, atol=1e-6)
    # Red owns the caught ball, so the goalie does not catch it again while it holds it.
    assert int(after.last_owner[0]) == 2
    again = _step(after, params)
    assert np.asarray(again.stats.catches).tolist() == [[0, 1]]
    # The same game without the rule: the ball is not caught and nobody is moved.
    plain = _step(_state(2.5, (2.36, 0.0), (2.18, 0.08), 0, ENV.default_params), ENV.default_params)
    assert np.asarray(plain.stats.catches).tolist() == [[0, 0]]
    assert np.hypot(*(np.asarray(plain.pose[0, 0, :2]) - np.asarray(plain.ball_pos[0]))) < 0.3


def test_no_catch_of_its_own_teams_ball_outside_the_area_or_beyond_reach():
    params = RED_CATCHES
    own = _step(_state(2.5, (2.36, 0.0), (2.18, 0.08), last_owner=3, params=params), params)
    assert np.asarray(own.stats.catches).tolist() == [[0, 0]]                       # Sim2D's back-pass rule
    depth = params.catch_area_length
    outside = _step(_state(HL - depth - 0.2, (HL - depth - 0.34, 0.0), (HL - depth - 0.55, 0.3), 0, params), params)
    assert np.asarray(outside.stats.catches).tolist() == [[0, 0]]
    far = _step(_state(2.5, (2.5 - params.catch_reach - 0.05, 0.0), (2.0, 0.3), 0, params), params)
    assert np.asarray(far.stats.catches).tolist() == [[0, 0]]
    # Blue's goal is at -x: red's goalie never catches there, blue's does when on.
    blue_catches = ENV.default_params.replace(goalie_catch=(True, False))
    pose = jnp.array([[[-2.5, 0.0, 0.0], [1.0, 1.0, 0.0], [-2.18, 0.08, np.pi], [0.0, -1.2, np.pi]]], jnp.float32)
    state = ENV.make_state(pose, jnp.array([[-2.36, 0.0]]), jnp.array([[2, 2]]), field_level=TOP,
                           params=blue_catches).replace(last_owner=jnp.array([2], jnp.int32))
    for params, expected in ((blue_catches, [[1, 0]]), (RED_CATCHES, [[0, 0]])):
        after = _step(state, params)
        assert np.asarray(after.stats.catches).tolist() == expected
    caught = _step(state, blue_catches)
    assert float(caught.ball_pos[0, 0]) > float(caught.pose[0, 0, 0])                # in front, toward +x


def test_goalie_catch_values_are_checked_by_name():
    config = ENV.config
    with pytest.raises(ValueError, match=r"EnvParams.goalie_catch=\(True,\) must be two booleans"):
        EnvParams(goalie_catch=(True,)).validate(config)
    with pytest.raises(ValueError, match=r"EnvParams.catch_clear_radius=0.1 is outside the allowed range"):
        EnvParams(catch_clear_radius=0.1).validate(config)
    with pytest.raises(ValueError, match=r"EnvParams.catch_reach=-1"):
        EnvParams(catch_reach=-1.0).validate(config)


def test_the_evaluation_plays_the_rule_it_is_given():
    """``run_evaluation(goalie_catch=...)`` (``marladona evaluate --goalie-catch``): with the bot's keeper
    catching, the shipped team's games count catches against it; with the checkpoint's rule (none) they count
    none; a name outside the table is refused."""
    from marladona.evaluate.games import parse_opponents
    from marladona.evaluate.report import run_evaluation
    from marladona.evaluate.scenarios import SCENARIOS

    ckpt = str(ROOT / "pretrained" / "3v3")
    kwargs = dict(games=24, seed=3, sim2d_pitch=True)
    scen, bot = [SCENARIOS["offensive"]], parse_opponents("bot")
    caught = run_evaluation(ckpt, scen, bot, goalie_catch="red", **kwargs)
    assert caught["goalie_catch"] == [False, True]
    assert caught["cells"][0]["metrics"]["opponent_catches"]["mean"] > 0
    assert caught["cells"][0]["metrics"]["catches"]["mean"] == 0
    plain = run_evaluation(ckpt, scen, bot, **kwargs)
    assert plain["goalie_catch"] == [False, False]
    assert plain["cells"][0]["metrics"]["opponent_catches"]["mean"] == 0
    with pytest.raises(ValueError, match="goalie_catch='keeper' is not allowed; allowed: none, red, blue, both"):
        run_evaluation(ckpt, scen, bot, goalie_catch="keeper", **kwargs)
