"""The environment: API contract, rules, rewards, physics invariants, frames, determinism."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import marladona
from marladona import EnvParams
from marladona.env import frames, physics
from marladona.env.layout import ACTION_LAYOUT, ACTION_SIZE, LOCAL_SIZE, NEIGHBOUR_STEP_SIZE, layout_table
from marladona.env.observation import LOCAL_LAYOUT, slice_of


@functools.cache
def make_env(max_team_size: int = 3, num_neighbours: int = 3) -> marladona.SoccerEnv:
    return marladona.SoccerEnv(marladona.EnvConfig(max_team_size=max_team_size, num_neighbours=num_neighbours))


@functools.cache
def jitted(env: marladona.SoccerEnv):
    return jax.jit(env.reset), jax.jit(env.step), jax.jit(env._clean_obs)


@pytest.fixture(scope="module")
def env3():
    return make_env(3)


def keys(batch: int, seed: int = 0):
    return jax.random.split(jax.random.key(seed), batch)


def scene(env, params, agents, ball, ball_vel=(0.0, 0.0), team_size=(1, 1), field_level=3, agent_vel=None):
    """One game: ``agents`` maps slot -> (x, y, yaw); everything else is parked."""
    pose = np.zeros((1, env.num_agents, 3), np.float32)
    vel = np.zeros((1, env.num_agents, 3), np.float32)
    for slot, p in agents.items():
        pose[0, slot] = p
    for slot, v in (agent_vel or {}).items():
        vel[0, slot] = v
    return env.make_state(pose, np.array([ball], np.float32), np.array([team_size]), field_level=field_level,
                          ball_vel=np.array([ball_vel], np.float32), agent_vel=vel, params=params)


def zero_actions(env, batch=1):
    return jnp.zeros((batch, env.num_agents, ACTION_SIZE))


# --------------------------------------------------------------------------------------------------------
# API contract
# --------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("size", [1, 2, 3, 5, 11])
def test_api_contract_fixed_sizes(size):
    env = make_env(size, 5 if size >= 5 else 3)
    params = env.default_params.replace(team_size_min=size, team_size_max=size)
    reset, step, _ = jitted(env)
    b = 3
    state, obs = reset(keys(b), params)
    a, n, h = env.num_agents, env.config.num_neighbours, env.config.history
    assert a == 2 * size
    assert obs.actor.local.shape == (b, a, LOCAL_SIZE)
    assert obs.actor.mates.shape == (b, a, n, NEIGHBOUR_STEP_SIZE * h) and obs.actor.mates_mask.shape == (b, a, n)
    assert obs.critic.opps.shape == (b, a, n, NEIGHBOUR_STEP_SIZE * h) and obs.critic.opps_mask.dtype == jnp.bool_
    assert bool(state.active.all())
    np.testing.assert_array_equal(np.asarray(obs.actor.mates_mask.sum(-1)), min(n, size - 1))
    np.testing.assert_array_equal(np.asarray(obs.actor.opps_mask.sum(-1)), min(n, size))
    act = jax.random.uniform(jax.random.key(1), (b, a, ACTION_SIZE), minval=-1, maxval=1)
    state, obs, rew, term, trunc, info = step(keys(b, 1), state, act, params)
    assert rew.shape == (b, a) and rew.dtype == jnp.float32
    assert term.shape == (b,) and trunc.shape == (b,) and term.dtype == jnp.bool_
    assert set(info["reward_terms"]) == {"score", "ball_out", "collision", "ball_to_goal", "base_to_ball",
                                         "ball_direction"}
    np.testing.assert_allclose(np.asarray(sum(info["reward_terms"].values())), np.asarray(rew), atol=1e-6)
    for leaf in jax.tree.leaves((obs, rew)):
        assert bool(jnp.all(jnp.isfinite(leaf)))


def test_mixed_team_sizes_in_one_batch():
    env = make_env(11, 5)
    params = env.default_params.replace(team_size_min=1, team_size_max=11)
    reset, step, _ = jitted(env)
    b = 64
    state, obs = reset(keys(b, 3), params)
    ts = np.asarray(state.team_size)
    assert ts.min() == 1 and ts.max() == 11 and len(np.unique(ts[:, 0])) > 5
    active = np.asarray(state.active)
    np.testing.assert_array_equal(active[:, :11].sum(1), ts[:, 0])
    np.testing.assert_array_equal(active[:, 11:].sum(1), ts[:, 1])
    # Masks follow the sizes; inactive slots observe nothing and absent neighbours are exact zeros.
    mates = np.asarray(obs.critic.mates_mask.sum(-1))
    opps = np.asarray(obs.critic.opps_mask.sum(-1))
    own = np.where(np.arange(22) < 11, ts[:, :1], ts[:, 1:])
    other = np.where(np.arange(22) < 11, ts[:, 1:], ts[:, :1])
    np.testing.assert_array_equal(mates, np.where(active, np.minimum(5, own - 1), 0))
    np.testing.assert_array_equal(opps, np.where(active, np.minimum(5, other), 0))
    assert not np.any(np.asarray(obs.actor.local)[~active])
    assert not np.any(np.asarray(obs.actor.mates)[~np.asarray(obs.actor.mates_mask)])
    # Counts observed are capped at count_cap = 3.
    counts = np.asarray(obs.critic.local[..., slice_of("team_counts")])
    assert counts.max() == 3
    state, obs, rew, *_ = step(keys(b, 4), state, jnp.ones((b, 22, ACTION_SIZE)), params)
    assert not np.any(np.asarray(rew)[~np.asarray(state.active)])


def test_vmap_over_params_and_batches():
    env3 = make_env(1)
    params = env3.default_params
    outer = 2
    many = jax.tree.map(lambda x: jnp.stack([jnp.asarray(x)] * outer), params)
    many = many.replace(dense_scale=jnp.array([1.0, 0.0]))
    k = jnp.stack([keys(4, 0)] * outer)  # same games, different params
    state, obs = jax.vmap(env3.reset)(k, many)
    assert state.pose.shape == (outer, 4, 2, 3)
    act = jnp.ones((outer, 4, 2, ACTION_SIZE)) * 0.5
    state, obs, rew, term, trunc, info = jax.vmap(env3.step)(k, state, act, many)
    dense = info["reward_terms"]["base_to_ball"]
    assert float(jnp.abs(dense[1]).max()) == 0.0  # dense terms removed where dense_scale = 0
    # Dense weights do not change the dynamics.
    np.testing.assert_array_equal(np.asarray(state.pose[0]), np.asarray(state.pose[1]))


def test_raw_uint32_keys_accepted_and_bad_keys_rejected(env3):
    raw = jax.random.key_data(keys(2))
    assert raw.shape == (2, 2)
    s1, _ = env3.reset(raw, env3.default_params)
    s2, _ = env3.reset(keys(2), env3.default_params)
    np.testing.assert_array_equal(np.asarray(s1.pose), np.asarray(s2.pose))
    with pytest.raises(ValueError, match="keys"):
        env3.reset(jnp.zeros((2, 3), jnp.float32), env3.default_params)


def test_bad_actions_and_state_inputs_are_named(env3):
    state, _ = env3.reset(keys(2), env3.default_params)
    with pytest.raises(ValueError, match=r"actions must have shape"):
        env3.step(keys(2), state, jnp.zeros((2, 6, 4)), env3.default_params)
    with pytest.raises(ValueError, match="agent_pose"):
        env3.make_state(np.zeros((1, 5, 3)), np.zeros((1, 2)), np.array([[1, 1]]))
    with pytest.raises(ValueError, match=r"team_size values must be in \[0, 3\]"):
        env3.make_state(np.zeros((1, 6, 3)), np.zeros((1, 2)), np.array([[4, 1]]))


def test_params_and_config_validation_name_field_value_range(env3):
    with pytest.raises(ValueError, match=r"EnvParams.team_size_max=5 is outside the allowed range \[1, 3\]"):
        env3.default_params.replace(team_size_max=5).validate(env3.config)
    with pytest.raises(ValueError, match=r"EnvConfig.max_team_size=12 is outside the allowed range \[1, 11\]"):
        marladona.EnvConfig(max_team_size=12)
    with pytest.raises(ValueError, match="restitution_static"):
        env3.default_params.replace(restitution_static=1.5).validate(env3.config)
    with pytest.raises(ValueError, match="goal_widths"):
        env3.default_params.replace(goal_widths=(1.0,)).validate(env3.config)
    assert env3.default_params.validate(env3.config) is not None


def test_a_top_level_with_the_sim2d_pitch_is_the_field_of_reset_and_goals(env3):
    """``with_top_level`` appends a level (here the Sim2D pitch at our scale) that becomes the curriculum's top:
    games reset on it have its length, and a shot between its narrower posts scores while one just outside
    them, which scores at level 3, does not."""
    from marladona.sim2d.bridge import Scales

    length, width, goal = Scales().field()
    assert (length, width, goal) == pytest.approx((105 / 19, 68 / 19, 14.02 / 19))
    base = env3.default_params
    params = base.with_top_level(length, goal).validate(env3.config)
    assert params.num_levels == base.num_levels + 1 and params.field_level_max == base.num_levels
    assert params.field_lengths[:-1] == base.field_lengths and params.goal_widths[-1] == pytest.approx(goal)
    assert params.field_width == base.field_width
    top = params.field_level_max
    state, _ = env3.reset(keys(2), params, field_level=jnp.full((2,), top, jnp.int32))
    half_length, _, half_goal = (np.asarray(g) for g in env3.geometry(state.field_level, params))
    np.testing.assert_allclose(half_length, length / 2, rtol=1e-6)
    np.testing.assert_allclose(half_goal, goal / 2, rtol=1e-6)
    with pytest.raises(ValueError, match=r"EnvParams.goal_widths\[4\]"):
        base.with_top_level(length, 2 * base.field_width).validate(env3.config)
    # a ball rolling over the goal line at y = 0.42 m: inside level 3's goal (0.48 m), outside the Sim2D one
    goals = {}
    for level in (top - 1, top):
        hl = params.field_lengths[level] / 2
        pose = np.array([[-1.0, 1.5, 0], [-1.5, 1.5, 0], [-2.0, 1.5, 0], [1.0, -1.5, 0], [1.5, -1.5, 0],
                         [0.5, -1.5, 0]], np.float32)
        st = env3.make_state(pose[None], np.array([[hl - 0.1, 0.42]], np.float32), [[3, 3]], field_level=level,
                             ball_vel=np.array([[2.0, 0.0]], np.float32), params=params)
        goals[level] = 0
        for _ in range(10):
            st, _, _, term, _, info = env3.step(keys(1), st, jnp.zeros((1, 6, ACTION_SIZE)), params)
            if bool(term[0]):
                goals[level] = int(np.asarray(info["episode"].score)[0, 0])
                break
    assert goals == {top - 1: 1, top: 0}


# --------------------------------------------------------------------------------------------------------
# Rules and rewards
# --------------------------------------------------------------------------------------------------------
def test_reward_terms_have_the_values_of_table_2():
    """Each named term on a hand-made 1v1 scene (batch-last inputs): blue at the origin facing +x moves at 1 m/s
    toward the ball at (1, 0), which rolls at 2 m/s toward red's goal; red at (2, 0) faces +y (the ball at a
    bearing of pi/2) and moves at 0.5 m/s toward the ball; blue scored and owns the ball; blue is in a
    collision. Weighted terms = raw value x weight x reward_scale (dense ones x dense_scale too)."""
    from marladona.env import reward

    params = make_env(1).default_params.replace(dense_scale=0.5)
    col = lambda *v: jnp.asarray(v, jnp.float32)[:, None]            # noqa: E731  [A, 1]
    row = lambda v, dt=jnp.float32: jnp.asarray([v], dt)              # noqa: E731  [1]
    x = reward.RewardInputs(
        x=col(0.0, 2.0), y=col(0.0, 0.0), sin=col(0.0, 1.0), cos=col(1.0, 0.0), vx=col(1.0, -0.5),
        vy=col(0.0, 0.0), bx=row(1.0), by=row(0.0), bvx=row(2.0), bvy=row(0.0), active=col(1, 1) > 0,
        hl=row(5.0), goal=row(0, jnp.int32), ball_out=row(False, bool), owner_team=row(0, jnp.int32),
        in_collision=col(1, 0) > 0)
    raw = {"score": [1.0, -1.0], "ball_out": [0.0, 0.0], "collision": [-1.0, 0.0],
           "ball_to_goal": [2.0, -2.0], "base_to_ball": [0.0, 0.5],       # blue owns the ball: blue's term is 0
           "ball_direction": [1.0, float(np.exp(-(np.pi / 2 / params.ball_direction_std) ** 2))]}
    weight = {"score": params.w_score, "ball_out": params.w_ball_out, "collision": params.w_collision,
              "ball_to_goal": params.w_ball_to_goal * 0.5, "base_to_ball": params.w_base_to_ball * 0.5,
              "ball_direction": params.w_ball_direction * 0.5}
    total, terms = reward.compute_rewards(x, params)
    assert set(terms) == set(raw)
    for k, v in raw.items():
        np.testing.assert_allclose(np.asarray(terms[k]), np.asarray([v]) * weight[k] * params.reward_scale,
                                   rtol=1e-5, atol=1e-6, err_msg=k)
    np.testing.assert_allclose(np.asarray(total), sum(np.asarray(t) for t in terms.values()), rtol=1e-6)
    assert total.shape == (1, 2)                                      # batch-first out: [B, A]
    assert float(terms["score"][0, 0]) == params.w_score * params.reward_scale > 0    # the goal really pays


def test_goal_between_posts_terminates_and_rewards_the_scoring_team(env3):
    params = env3.default_params
    _, step, _ = jitted(env3)
    hl, ghw = 2.7, 0.48
    # Blue (slots 0..2) attacks +x. Two players per team, far from the ball.
    agents = {0: (0.0, 1.0, 0.0), 1: (-1.0, -1.0, 0.0), 3: (1.0, 1.2, 0.0), 4: (-1.5, 0.5, 0.0)}
    state = scene(env3, params, agents, (hl - 0.01, 0.2), ball_vel=(1.0, 0.0), team_size=(2, 2))
    state, obs, rew, term, trunc, info = step(keys(1), state, zero_actions(env3), params)
    assert bool(term[0]) and not bool(trunc[0])
    np.testing.assert_array_equal(np.asarray(info["episode"].score[0]), [1, 0])
    np.testing.assert_array_equal(np.asarray(info["events"]["goal"][0]), [1, 0])
    score = np.asarray(info["reward_terms"]["score"][0])
    goal_value = params.w_score * params.reward_scale
    np.testing.assert_allclose(score, [goal_value, goal_value, 0, -goal_value, -goal_value, 0], rtol=1e-6)
    assert float(rew[0, 0]) > 0.9 * goal_value and float(rew[0, 3]) < -0.9 * goal_value
    # Auto-reset: a fresh game with zeroed counters.
    assert int(state.time[0]) == 0 and int(state.stats.score.sum()) == 0
    # Red scores in blue's goal.
    state = scene(env3, params, agents, (-hl + 0.01, -0.3), ball_vel=(-1.0, 0.0), team_size=(2, 2))
    _, _, _, term, _, info = step(keys(1), state, zero_actions(env3), params)
    assert bool(term[0])
    np.testing.assert_array_equal(np.asarray(info["episode"].score[0]), [0, 1])
    assert float(info["reward_terms"]["score"][0, 3]) == pytest.approx(goal_value)
    del ghw


def test_ball_just_outside_post_is_out_not_goal(env3):
    params = env3.default_params
    _, step, _ = jitted(env3)
    hl, ghw = 2.7, 0.72  # level 2: goal 1.44 m
    agents = {0: (0.0, 1.0, 0.0), 3: (1.0, -1.2, 0.0)}
    state = scene(env3, params, agents, (hl - 0.01, ghw + params.post_radius + params.ball_radius + 0.01),
                  ball_vel=(1.0, 0.0), field_level=2)
    state, obs, rew, term, trunc, info = step(keys(1), state, zero_actions(env3), params)
    assert not bool(term[0])
    assert int(info["events"]["ball_out"][0]) == 1 and int(state.stats.ball_out[0]) == 1
    np.testing.assert_allclose(np.asarray(state.ball_pos[0, 0]), hl - params.out_respawn_inset, atol=1e-6)
    np.testing.assert_allclose(np.asarray(state.ball_vel[0]), 0.0, atol=1e-6)
    out = np.asarray(info["reward_terms"]["ball_out"][0])
    np.testing.assert_allclose(out[[0, 3]], -params.w_ball_out * params.reward_scale)
    np.testing.assert_array_equal(out[[1, 2, 4, 5]], 0.0)  # inactive slots get nothing


def test_ball_over_side_line_respawns_on_the_line(env3):
    params = env3.default_params
    _, step, _ = jitted(env3)
    hw = 1.8
    state = scene(env3, params, {0: (-1.0, 0.0, 0.0), 3: (1.0, 0.0, 0.0)}, (0.3, hw - 0.01), ball_vel=(0.2, 1.0))
    state, _, _, term, _, info = step(keys(1), state, zero_actions(env3), params)
    assert not bool(term[0]) and int(info["events"]["ball_out"][0]) == 1
    np.testing.assert_allclose(np.asarray(state.ball_pos[0, 1]), hw - params.out_respawn_inset, atol=1e-6)
    assert 0.3 < float(state.ball_pos[0, 0]) < 0.35


def test_ball_out_respawns_clear_of_agents_and_posts(env3):
    """A ball out next to agents respawns on the line beside them, not inside one: inside an agent it would be
    pushed back over the line every substep and stay stuck there (one ball-out per substep)."""
    params = env3.default_params
    _, step, _ = jitted(env3)
    hl, hw, ghw = 2.7, 1.8, 0.48
    reach = params.agent_radius + params.ball_radius
    # Side line: blue 0 stands on the respawn point, blue 1 beside it on the left. The point just left of blue 0
    # is nearer but overlaps blue 1; the one just right of blue 0 is clear.
    agents = {0: (0.5, hw - 0.02, 0.0), 1: (0.28, hw - 0.05, 0.0), 3: (-1.0, 0.0, 0.0)}
    state = scene(env3, params, agents, (0.45, hw + 0.01), ball_vel=(0.0, 0.5), team_size=(2, 1))
    state, _, _, _, _, info = step(keys(1), state, zero_actions(env3), params)
    assert int(info["events"]["ball_out"][0]) == 1
    ball = np.asarray(state.ball_pos[0])
    assert ball[1] == pytest.approx(hw - params.out_respawn_inset, abs=1e-3) and ball[0] > 0.6
    gaps = np.linalg.norm(np.asarray(state.pose[0, [0, 1, 3], :2]) - ball, axis=-1)
    assert gaps.min() >= reach - 1e-4, gaps
    for _ in range(5):  # it stays out of the agents and in play
        state, _, _, _, _, info = step(keys(1), state, zero_actions(env3), params)
        assert int(info["events"]["ball_out"][0]) == 0
    np.testing.assert_allclose(np.asarray(state.ball_pos[0]), ball, atol=0.01)
    # End line just outside a post, an agent beside the post: the ball slides along the line past both.
    post_reach = params.post_radius + params.ball_radius
    agents = {0: (hl - 0.03, ghw + 0.18, 0.0), 3: (-1.0, 0.0, 0.0)}
    state = scene(env3, params, agents, (hl + 0.01, ghw + 0.05), ball_vel=(0.5, 0.0))
    state, _, _, term, _, info = step(keys(1), state, zero_actions(env3), params)
    assert not bool(term[0]) and int(info["events"]["ball_out"][0]) == 1
    ball = np.asarray(state.ball_pos[0])
    assert ball[0] == pytest.approx(hl - params.out_respawn_inset, abs=1e-6)
    assert np.hypot(ball[0] - hl, ball[1] - ghw) >= post_reach - 1e-4
    assert np.linalg.norm(np.asarray(state.pose[0, 0, :2]) - ball) >= reach - 1e-4
    # The rule before (out_respawn_clear off): the ball respawns inside blue 0 and is pushed out again.
    old = params.replace(out_respawn_clear=False)
    state = scene(env3, old, {0: (0.5, hw - 0.02, 0.0), 3: (-1.0, 0.0, 0.0)}, (0.5, hw + 0.01), ball_vel=(0.0, 0.5))
    state, _, _, _, _, info = step(keys(1), state, zero_actions(env3), old)
    assert int(info["events"]["ball_out"][0]) > 1
    assert np.linalg.norm(np.asarray(state.pose[0, 0, :2] - state.ball_pos[0])) < reach - 0.05


def test_ownership_rule(env3):
    from marladona.env.referee import ownership
    params = env3.default_params
    pose = np.zeros((3, 6, 3), np.float32)
    active = np.zeros((3, 6), bool)
    active[:, [0, 1, 3]] = True
    pose[:, 0, :2] = (0.2, 0.0)   # blue 0 within 0.25
    pose[:, 1, :2] = (0.24, 0.1)  # blue 1 farther than blue 0
    pose[0, 3, :2] = (1.0, 0.0)   # red far: blue owns, owner = closest blue
    pose[1, 3, :2] = (-0.2, 0.0)  # red also within 0.25: nobody owns
    pose[2, 3, :2] = (-0.1, 0.0)  # red within, blue 0 within too -> nobody
    ball = np.zeros((3, 2), np.float32)
    own = ownership(jnp.asarray(pose), jnp.asarray(active), jnp.asarray(ball), params.ownership_radius)
    np.testing.assert_array_equal(np.asarray(own), [0, -1, -1])
    pose[2, 0, :2] = (0.5, 0.0)
    pose[2, 1, :2] = (0.5, 0.5)   # only red near
    own = ownership(jnp.asarray(pose), jnp.asarray(active), jnp.asarray(ball), params.ownership_radius)
    assert int(own[2]) == 3


def _kick_to(env, receiver_slot, receiver_pos, steps=60):
    """Blue 0 kicks the ball forward toward ``receiver_slot`` standing at ``receiver_pos``."""
    params = env.default_params
    _, step, _ = jitted(env)
    agents = {0: (-0.5, 0.0, 0.0), receiver_slot: (*receiver_pos, np.pi), 2: (-1.5, 1.5, 0.0),
              5: (-2.0, -1.5, 0.0)}
    if receiver_slot != 1:
        agents[1] = (-1.5, -1.5, 0.0)
    if receiver_slot != 4:
        agents[4] = (1.5, 1.5, 0.0)
    if receiver_slot != 3:
        agents[3] = (2.0, -1.5, 0.0)
    state = scene(env, params, agents, (-0.5 + 0.17, 0.0), team_size=(3, 3))
    assert int(state.owner[0]) == 0
    act = np.zeros((1, 6, ACTION_SIZE), np.float32)
    act[0, 0] = (1.0, 0.0, 0.0, 1.0, 0.0)  # drive forward and kick forward
    events = {"pass": np.zeros(2, int), "ownership_loss": np.zeros(2, int)}
    owners = []
    for t in range(steps):
        if t == 8:
            act[0, 0] = 0.0  # stop behind the ball once it is away
        state, _, _, term, trunc, info = step(keys(1, t), state, jnp.asarray(act), params)
        for k in events:
            events[k] += np.asarray(info["events"][k][0])
        owners.append(int(state.owner[0]))
        assert not bool(term[0] | trunc[0])
    return events, owners, state


def test_pass_between_teammates_is_counted(env3):
    events, owners, state = _kick_to(env3, 1, (0.4, 0.0))
    assert owners[-1] == 1, owners
    np.testing.assert_array_equal(events["pass"], [1, 0])
    np.testing.assert_array_equal(events["ownership_loss"], [0, 0])
    np.testing.assert_array_equal(np.asarray(state.stats.passes[0]), [1, 0])


def test_ball_lost_to_the_other_team_is_counted(env3):
    events, owners, state = _kick_to(env3, 3, (0.4, 0.0))
    assert owners[-1] == 3, owners
    np.testing.assert_array_equal(events["ownership_loss"], [1, 0])
    np.testing.assert_array_equal(events["pass"], [0, 0])


def test_dribbled_goal_reaches_the_scoring_team_through_step(env3):
    """End to end: a blue agent pushes the ball into red's goal; blue's summed reward holds the +goal."""
    params = env3.default_params
    _, step, _ = jitted(env3)
    state = scene(env3, params, {0: (2.1, 0.0, 0.0), 3: (-1.0, 1.0, 0.0)}, (2.1 + 0.16, 0.0))
    act = np.zeros((1, 6, ACTION_SIZE), np.float32)
    act[0, 0] = (1.0, 0.0, 0.0, 1.0, 0.0)
    total = np.zeros(6)
    for t in range(150):
        state, _, rew, term, trunc, info = step(keys(1, t), state, jnp.asarray(act), params)
        total += np.asarray(rew[0])
        if bool(term[0]):
            break
    assert bool(term[0]), "the dribble never reached the goal"
    np.testing.assert_array_equal(np.asarray(info["episode"].score[0]), [1, 0])
    goal_value = params.w_score * params.reward_scale
    assert total[0] > 0.9 * goal_value
    assert total[3] < -0.9 * goal_value


def _curriculum_batch(env, params, games):
    """Games ``(field_level, ball_level, outcome)``: outcome 'blue' / 'red' scores this step, 'draw' ends at the
    time limit this step."""
    b = len(games)
    pose = np.zeros((b, env.num_agents, 3), np.float32)
    pose[:, 0] = (0.0, 1.0, 0.0)
    pose[:, 3] = (0.5, -1.0, 0.0)
    ball, ball_vel, time = np.zeros((b, 2), np.float32), np.zeros((b, 2), np.float32), np.zeros(b, np.int32)
    for i, (level, _, outcome) in enumerate(games):
        hl = params.field_lengths[level] / 2
        if outcome == "draw":
            time[i] = env.max_steps(params) - 1
        else:
            sign = 1.0 if outcome == "blue" else -1.0
            ball[i], ball_vel[i] = (sign * (hl - 0.01), 0.2), (sign * 1.0, 0.0)
    return env.make_state(pose, ball, np.ones((b, 2), np.int32), field_level=np.array([g[0] for g in games]),
                          ball_level=np.array([g[1] for g in games]), ball_vel=ball_vel, time=time, params=params)


def test_curricula_move_levels_by_the_game_outcome(env3):
    """Field and ball-spawn levels go up after a blue win, down after a loss, stay after a draw, within the
    params' range; a win at the top field level sends the game to a drawn level; off, nothing moves."""
    params = env3.default_params.replace(field_curriculum=True, ball_curriculum=True, ball_level_min=0)
    _, step, _ = jitted(env3)
    games = [(1, 5, "blue"), (1, 5, "red"), (1, 5, "draw"), (0, 0, "red"), (2, 10, "blue"), (2, 9, "draw")]
    state = _curriculum_batch(env3, params, games)
    new, _, _, term, trunc, info = step(keys(len(games)), state, zero_actions(env3, len(games)), params)
    assert np.asarray(term | trunc).all()
    np.testing.assert_array_equal(np.asarray(info["episode"].score)[:, 0] > 0, [1, 0, 0, 0, 1, 0])
    np.testing.assert_array_equal(np.asarray(new.field_level), [2, 0, 1, 0, 3, 2])
    np.testing.assert_array_equal(np.asarray(new.ball_level), [6, 4, 5, 0, 10, 9])
    np.testing.assert_array_equal(np.asarray(new.next_field_level), np.asarray(new.field_level))
    np.testing.assert_array_equal(np.asarray(new.next_ball_level), np.asarray(new.ball_level))
    # The new game is really played on its new level: the field geometry follows it.
    assert np.isclose(float(env3.geometry(new.field_level, params)[0][1]), params.field_lengths[0] / 2)
    # A win at the top field level (field_top_stay 0): the next level is drawn in [field_level_min, field_level_max].
    top = [(3, 10, "blue")] * 64
    new, *_ = step(keys(64, 1), _curriculum_batch(env3, params, top), zero_actions(env3, 64), params)
    levels = set(np.asarray(new.field_level).tolist())
    assert levels <= {0, 1, 2, 3} and len(levels) >= 3, levels
    narrow = params.replace(field_level_min=2)
    new, *_ = step(keys(64, 1), _curriculum_batch(env3, narrow, top), zero_actions(env3, 64), narrow)
    assert set(np.asarray(new.field_level).tolist()) == {2, 3}
    # field_top_stay: that share of the top-level winners stays at the top, the rest is drawn as before.
    top = [(3, 10, "blue")] * 2000
    batch = _curriculum_batch(env3, params, top)
    for stay in (0.0, 0.5, 1.0):
        p = params.replace(field_top_stay=stay)
        new, *_ = step(keys(2000, 2), batch, zero_actions(env3, 2000), p)
        levels = np.asarray(new.field_level)
        counts = np.bincount(levels, minlength=4) / 2000
        np.testing.assert_allclose(counts, [(1 - stay) / 4] * 3 + [stay + (1 - stay) / 4], atol=0.04)
    with pytest.raises(ValueError, match="field_top_stay"):
        params.replace(field_top_stay=1.5).validate(env3.config)
    # Off (the environment's default): every game keeps its levels.
    off = env3.default_params.replace(ball_level_min=0)
    new, *_ = step(keys(len(games)), _curriculum_batch(env3, off, games), zero_actions(env3, len(games)), off)
    np.testing.assert_array_equal(np.asarray(new.field_level), [g[0] for g in games])
    np.testing.assert_array_equal(np.asarray(new.ball_level), [g[1] for g in games])


def test_time_limit_truncates_and_final_obs_is_pre_reset(env3):
    params = env3.default_params
    _, step, clean = jitted(env3)
    max_steps = env3.max_steps(params)
    assert max_steps == 375
    # The same int while tracing a jitted function that closes over params (scan lengths need it), and for
    # other lengths/substep sizes it agrees with the limit the step applies.
    assert jax.jit(lambda: jnp.int32(env3.max_steps(params)))() == 375
    with pytest.raises(TypeError, match="concrete params"):
        jax.jit(env3.max_steps)(params)
    for length, dt in ((30.0, 0.02), (12.3, 0.02), (7.0, 0.015)):
        p = params.replace(episode_length_s=length, dt=dt)
        assert env3.max_steps(p) == int(env3._max_steps_traced(p)), (length, dt)
    state = scene(env3, params, {0: (-1.0, 0.0, 0.0), 3: (1.0, 0.0, 0.0)}, (0.0, 0.5))
    state = state.replace(time=jnp.array([max_steps - 1], jnp.int32))
    new, obs, _, term, trunc, info = step(keys(1), state, zero_actions(env3), params)
    assert bool(trunc[0]) and not bool(term[0])
    assert int(new.time[0]) == 0 and int(info["episode"].length[0]) == 1
    # final_obs is the observation of the finished game: agent 0 is still near (-1, 0), not at a new spawn.
    np.testing.assert_allclose(float(info["final_obs"].local[0, 0, 0]) * 2.7, -1.0, atol=0.02)
    # One step earlier nothing ends and final_obs equals the critic observation.
    state2 = state.replace(time=jnp.array([10], jnp.int32))
    _, obs2, _, term2, trunc2, info2 = step(keys(1), state2, zero_actions(env3), params)
    assert not bool(term2[0] | trunc2[0])
    np.testing.assert_allclose(np.asarray(info2["final_obs"].local), np.asarray(obs2.critic.local), atol=1e-6)


def test_collision_penalty_and_event(env3):
    params = env3.default_params
    _, step, _ = jitted(env3)
    state = scene(env3, params, {0: (0.0, 0.0, 0.0), 3: (0.19, 0.0, np.pi)}, (-1.0, 1.0))
    assert bool(state.in_collision[0, 0])
    state = state.replace(in_collision=jnp.zeros_like(state.in_collision))
    state, _, _, _, _, info = step(keys(1), state, zero_actions(env3), params)
    c = np.asarray(info["reward_terms"]["collision"][0])
    assert c[0] == pytest.approx(-params.reward_scale) and c[3] == pytest.approx(-params.reward_scale)
    np.testing.assert_array_equal(np.asarray(info["events"]["collision"][0]), [1, 1])


# --------------------------------------------------------------------------------------------------------
# Physics
# --------------------------------------------------------------------------------------------------------
def test_velocity_commands_reach_the_speed_limits(env3):
    params = env3.default_params
    _, step, _ = jitted(env3)
    agents = {0: (-1.5, 0.5, 0.0), 1: (1.5, -0.5, 0.0), 3: (1.5, 1.0, 0.0)}
    state = scene(env3, params, agents, (0.0, 1.5), team_size=(2, 1))
    act = np.zeros((1, 6, ACTION_SIZE), np.float32)
    act[0, 0, 0] = 1.0    # forward
    act[0, 1, 0] = -1.0   # backward
    act[0, 3, 2] = 1.0    # spin
    for t in range(60):
        state, *_ = step(keys(1, t), state, jnp.asarray(act), params)
    v = np.asarray(state.vel[0])
    assert v[0, 0] == pytest.approx(params.max_speed_forward, rel=0.02)
    assert v[1, 0] == pytest.approx(-params.max_speed_backward, rel=0.02)
    assert v[3, 2] == pytest.approx(params.max_yaw_rate, rel=0.01)


def test_disc_remap_matches_eq1():
    from marladona.env.physics import disc_remap
    x, y = disc_remap(jnp.array([1.0, 1.0, 0.0, -1.0]), jnp.array([1.0, 0.0, 1.0, 1.0]))
    np.testing.assert_allclose(np.asarray(x), [np.sqrt(0.5), 1.0, 0.0, -np.sqrt(0.5)], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(y), [np.sqrt(0.5), 0.0, 1.0, np.sqrt(0.5)], rtol=1e-6)
    assert float(jnp.max(jnp.hypot(x, y))) <= 1.0 + 1e-6


def test_kick_only_from_the_kickable_area(env3):
    params = env3.default_params
    _, step, _ = jitted(env3)
    act = np.zeros((1, 6, ACTION_SIZE), np.float32)
    act[0, 0, 4] = 1.0  # kick to the left, full lateral speed
    front = scene(env3, params, {0: (0.0, 0.0, 0.0), 3: (2.0, 1.0, 0.0)}, (0.17, 0.0))
    behind = scene(env3, params, {0: (0.0, 0.0, 0.0), 3: (2.0, 1.0, 0.0)}, (-0.17, 0.0))
    s1, *_ = step(keys(1), front, jnp.asarray(act), params)
    s2, *_ = step(keys(1), behind, jnp.asarray(act), params)
    assert float(s1.ball_vel[0, 1]) > 0.3
    assert float(jnp.abs(s2.ball_vel[0]).max()) < 1e-6


def test_ball_rolls_with_rolling_resistance(env3):
    params = env3.default_params
    _, step, _ = jitted(env3)
    state = scene(env3, params, {0: (-2.0, 1.5, 0.0), 3: (2.0, 1.5, 0.0)}, (-1.0, 0.0), ball_vel=(0.8, 0.0))
    for t in range(25):  # 2 s
        state, *_ = step(keys(1, t), state, zero_actions(env3), params)
    k = float(state.ball_damping[0])
    np.testing.assert_allclose(float(state.ball_vel[0, 0]), 0.8 * np.exp(-k * 2.0), rtol=1e-3)


@pytest.mark.parametrize("size", [3, 11])
def test_invariants_under_random_extreme_actions(size):
    env = make_env(size, 5 if size > 3 else 3)
    params = env.default_params.replace(team_size_min=size, team_size_max=size, field_level_min=0,
                                        field_level_max=0)
    reset, step, _ = jitted(env)
    b = 8
    state, _ = reset(keys(b, 7), params)
    hl, hw = 0.5 * params.field_lengths[0], 0.5 * params.field_width
    r = params.agent_radius
    worst_pen = 0.0
    for t in range(150):
        act = jnp.sign(jax.random.uniform(jax.random.key(100 + t), (b, env.num_agents, ACTION_SIZE), minval=-1,
                                          maxval=1))
        state, obs, rew, *_ = step(keys(b, t), state, act, params)
        pose = np.asarray(state.pose)
        active = np.asarray(state.active)
        assert np.all(np.isfinite(pose)) and np.all(np.isfinite(np.asarray(rew)))
        assert np.all(np.isfinite(np.asarray(obs.actor.local)))
        xy = pose[..., :2][active]
        assert np.all(np.abs(xy[:, 0]) <= hl + params.wall_margin - r + 0.01)
        assert np.all(np.abs(xy[:, 1]) <= hw + params.wall_margin - r + 0.01)
        ball = np.asarray(state.ball_pos)
        assert np.all(np.abs(ball[:, 0]) <= hl + params.wall_margin) and np.all(np.abs(ball[:, 1]) <= hw + 1e-4)
        for g in range(b):
            p = pose[g, active[g], :2]
            d = np.linalg.norm(p[:, None] - p[None], axis=-1) + np.eye(len(p)) * 10
            worst_pen = max(worst_pen, float(2 * r - d.min()))
    assert worst_pen < 0.01, f"agents interpenetrated by {worst_pen:.4f} m"


def test_head_on_collision_conserves_momentum_and_does_not_overlap(env3):
    params = env3.default_params
    _, step, _ = jitted(env3)
    state = scene(env3, params, {0: (-0.3, 0.0, 0.0), 3: (0.3, 0.0, np.pi)}, (0.0, 1.5),
                  agent_vel={0: (0.3, 0.0, 0.0), 3: (-0.3, 0.0, 0.0)})
    for t in range(10):
        state, *_ = step(keys(1, t), state, zero_actions(env3), params)
        d = float(jnp.linalg.norm(state.pose[0, 0, :2] - state.pose[0, 3, :2]))
        assert d > 2 * params.agent_radius - 0.005
    # Symmetric head-on: equal and opposite velocities stay opposite (total momentum 0).
    v = np.asarray(state.vel[0])
    np.testing.assert_allclose(v[0, 0], -v[3, 0], atol=1e-5)


def test_post_and_end_wall_share_a_contact_row_without_losing_a_contact(env3):
    """Every disc position near a goal end: the two static rows hold exactly the contacts (within the solver's
    reach) of the three obstacles, end wall, side wall and nearest post, each with its own gap and normal."""
    from marladona.env import physics

    params = env3.default_params
    hl, hw, ghw = params.field_lengths[-1] / 2, params.field_width / 2, params.goal_widths[-1] / 2
    geo = physics.Geometry(hl=jnp.full((1,), hl), hw=jnp.full((1,), hw), ghw=jnp.full((1,), ghw))
    reach = physics.SPECULATIVE_MARGIN
    g = np.linspace(-0.3, 0.6, 181) + 1.3e-3   # off the post centre, where its normal is undefined
    for radius in (params.agent_radius, params.ball_radius):
        for y0 in (ghw, -ghw, hw):   # around a post, the other post, and the corner of end and side walls
            px, py = np.meshgrid(hl + g, y0 + g * np.sign(y0))
            px, py = (jnp.asarray(v.reshape(1, -1), jnp.float32) for v in (px, py))
            geo_b = physics.Geometry(*(jnp.broadcast_to(v, px.shape) for v in geo))
            nx, ny, sep, _ = physics._static_contacts(px, py, jnp.zeros_like(px), jnp.zeros_like(px), radius, geo_b,
                                                      params)
            assert sep.shape[0] == 2
            d_post = np.hypot(np.asarray(px) - hl, np.asarray(py) - np.sign(np.asarray(py)) * ghw)
            want = {
                "end": (hl + params.wall_margin - np.asarray(px) - radius, -1.0, 0.0),
                "side": (hw + params.wall_margin - np.abs(np.asarray(py)) - radius, 0.0, -np.sign(np.asarray(py))),
                "post": (d_post - radius - params.post_radius, (np.asarray(px) - hl) / d_post,
                         (np.asarray(py) - np.sign(np.asarray(py)) * ghw) / d_post),
            }
            in_reach = {k: v[0] < reach for k, v in want.items()}
            assert not np.any(in_reach["end"] & in_reach["post"])     # the claim the shared row rests on
            assert in_reach["end"].any() and in_reach["side" if y0 == hw else "post"].any()   # the scan reaches them
            got_sep, got_nx, got_ny = np.asarray(sep), np.asarray(nx), np.asarray(ny)
            for k, row in (("end", 0), ("post", 0), ("side", 1)):
                m = in_reach[k]
                np.testing.assert_allclose(got_sep[row][m], want[k][0][m], atol=1e-5)
                np.testing.assert_allclose(got_nx[row][m], np.broadcast_to(want[k][1], m.shape)[m], atol=1e-5)
                np.testing.assert_allclose(got_ny[row][m], np.broadcast_to(want[k][2], m.shape)[m], atol=1e-5)
            # nothing else in reach: a row in reach is one of the obstacles in reach
            assert np.array_equal(got_sep[0] < reach, in_reach["end"] | in_reach["post"])
            assert np.array_equal(got_sep[1] < reach, in_reach["side"])
    # a wall too close to the posts for the shared row is refused, naming the bound
    with pytest.raises(ValueError, match=r"EnvParams.wall_margin=0.3 is outside the allowed range \[0.349, 10.0\]"):
        params.replace(wall_margin=0.3).validate(env3.config)


def _squeezed_ball_top_speed(params: EnvParams, substeps: int = 12) -> float:
    """The ball's top speed while two agents, facing each other across it, press it between them and slide
    past it side by side (both contacts sliding the same way)."""
    col = lambda a: jnp.asarray(a, jnp.float32)[:, None]
    b = physics.Bodies(x=col([-0.1505, 0.1505]), y=col([0.0, 0.0]), th=col([0.0, np.pi]), vx=col([0.3, -0.3]),
                       vy=col([0.3, 0.3]), w=col([0.0, 0.0]), bx=jnp.zeros(1), by=jnp.zeros(1), bvx=jnp.zeros(1),
                       bvy=jnp.zeros(1))
    z = jnp.zeros((2, 1))
    cmd = physics.Commands(vx=col([0.35, 0.35]), vy=col([-0.25, 0.25]), w=z, kx=z, ky=z,
                           ext=jnp.zeros((2, 1), bool), ext_vx=z, ext_vy=z, ext_w=z)
    geo = physics.Geometry(hl=jnp.array([2.7]), hw=jnp.array([1.8]), ghw=jnp.array([0.48]))
    top = 0.0
    for _ in range(substeps):
        b = physics.substep(b, cmd, jnp.ones((2, 1), bool), jnp.array([0.3]), geo, params, 1)
        top = max(top, float(jnp.hypot(b.bvx[0], b.bvy[0])))
    return top


def test_ball_between_two_sliding_contacts_is_not_shot_out():
    """Across two opposite contacts that both slide, the ball's Newton step sees only its own mass; its trust
    region keeps the ball below the bodies' speeds (without it the ball left at about 3 m/s)."""
    assert _squeezed_ball_top_speed(EnvParams()) < 0.5
    assert _squeezed_ball_top_speed(EnvParams(ball_solver_trust=1e6)) > 2.0


def test_contact_model_is_validated_and_model_1_still_steps(env3):
    """Every configuration states its contact model (2 by default) and its ball solve's steps, both validated
    with the field's name; contact model 1, the physics of older checkpoints, still steps."""
    params = env3.default_params
    assert (params.contact_model, params.ball_solver_steps) == (2, 3)
    with pytest.raises(ValueError, match=r"EnvParams.contact_model=3 is outside the allowed range \[1, 2\]"):
        params.replace(contact_model=3).validate(env3.config)
    with pytest.raises(ValueError, match=r"EnvParams.ball_solver_steps=0 is outside the allowed range \[1, 8\]"):
        params.replace(ball_solver_steps=0).validate(env3.config)
    with pytest.raises(ValueError, match=r"EnvParams.wall_solver_mass=0.0 is outside the allowed range"):
        params.replace(wall_solver_mass=0.0).validate(env3.config)
    old = params.replace(contact_model=1)
    state, _ = env3.reset(keys(2), old)
    state, *_ = env3.step(keys(2, 1), state, jnp.ones((2, env3.num_agents, 5)), old)
    assert np.all(np.isfinite(np.asarray(state.pose)))


# --------------------------------------------------------------------------------------------------------
# Frames and determinism
# --------------------------------------------------------------------------------------------------------
def test_red_view_of_swapped_state_equals_blue_view(env3):
    params = env3.default_params
    reset, step, clean = jitted(env3)
    state, _ = reset(keys(4, 11), params)
    for t in range(3):  # some motion so velocities and history are non-trivial
        state, *_ = step(keys(4, t), state, jnp.full((4, 6, ACTION_SIZE), 0.7), params)
    o = clean(state, params)
    s = clean(frames.swap_sides(state), params)
    for f in ("local", "mates", "mates_mask", "opps", "opps_mask"):
        a, b = np.asarray(getattr(o, f)), np.asarray(getattr(s, f))
        np.testing.assert_allclose(b[:, 3:], a[:, :3], atol=1e-5, err_msg=f)
        np.testing.assert_allclose(b[:, :3], a[:, 3:], atol=1e-5, err_msg=f)
    # Swapping twice is the identity.
    back = frames.swap_sides(frames.swap_sides(state))
    np.testing.assert_allclose(np.asarray(back.pose), np.asarray(state.pose), atol=1e-6)


def test_y_mirror_of_observation_is_observation_of_mirrored_world(env3):
    params = env3.default_params
    reset, step, clean = jitted(env3)
    state, _ = reset(keys(4, 5), params)
    for t in range(3):
        state, *_ = step(keys(4, t), state, jnp.full((4, 6, ACTION_SIZE), 0.6), params)

    def mirror(p):
        return jnp.stack([p[..., 0], -p[..., 1], -p[..., 2]], -1)

    ms = state.replace(pose=mirror(state.pose), vel=mirror(state.vel), pose_hist=mirror(state.pose_hist),
                       ball_pos=state.ball_pos * jnp.array([1.0, -1.0]),
                       ball_vel=state.ball_vel * jnp.array([1.0, -1.0]))
    a, b = frames.mirror_obs_y(clean(state, params)), clean(ms, params)
    for f in ("local", "mates", "opps"):
        np.testing.assert_allclose(np.asarray(getattr(a, f)), np.asarray(getattr(b, f)), atol=1e-5, err_msg=f)
    np.testing.assert_array_equal(np.asarray(frames.mirror_actions_y(jnp.ones(ACTION_SIZE))), [1, -1, -1, 1, -1])


def test_same_seed_same_game_different_seed_different_game(env3):
    params = env3.default_params
    reset, step, _ = jitted(env3)

    def play(seed):
        state, _ = reset(keys(4, seed), params)
        out = []
        for t in range(20):
            act = jax.random.uniform(jax.random.key(seed * 1000 + t), (4, 6, ACTION_SIZE), minval=-1, maxval=1)
            state, obs, rew, *_ = step(keys(4, seed * 1000 + t), state, act, params)
            out.append(np.asarray(obs.actor.local))
        return np.stack(out)

    np.testing.assert_array_equal(play(1), play(1))
    assert not np.allclose(play(1), play(2))


def test_actor_noise_is_bounded_and_critic_is_clean(env3):
    params = env3.default_params
    reset, _, clean = jitted(env3)
    state, obs = reset(keys(8, 2), params)
    c = clean(state, params)
    np.testing.assert_array_equal(np.asarray(obs.critic.local), np.asarray(c.local))
    diff = np.abs(np.asarray(obs.actor.local) - np.asarray(c.local))
    for entry in LOCAL_LAYOUT:  # each entry's noise is of its table kind
        d = diff[..., slice_of(entry.name)]
        if entry.noise == "none":
            np.testing.assert_array_equal(d, 0.0, err_msg=entry.name)
        else:
            amp = params.noise_pos_actor if entry.noise == "position" else params.noise_vel_actor
            assert 0 < d.max() <= amp + 1e-6, entry.name


def test_local_layout_names_every_observed_quantity(env3):
    """The table's entries hold what their names say (read by name through slice_of), and cover the vector."""
    params = env3.default_params.replace(team_size_min=2, team_size_max=3)
    reset, _, clean = jitted(env3)
    state, _ = reset(keys(4, 7), params)
    obs = np.asarray(clean(state, params).local)
    table = layout_table(LOCAL_LAYOUT)
    assert sum(e["width"] for e in table) == LOCAL_SIZE == obs.shape[-1]
    assert [e["start"] for e in table] == list(np.cumsum([0] + [e["width"] for e in table])[:-1])
    assert all(e["meaning"] and e["units"] for e in table)
    active = np.asarray(state.active)
    hl = np.asarray(params.field_lengths)[np.asarray(state.field_level)] / 2
    pos = obs[..., slice_of("position")]
    np.testing.assert_allclose(pos[:, :3, 0][active[:, :3]], (np.asarray(state.pose[:, :3, 0]) / hl[:, None])
                               [active[:, :3]], atol=1e-6)
    np.testing.assert_array_equal(obs[..., slice_of("active")][..., 0], active.astype(np.float32))
    own = np.where(np.arange(6) < 3, np.asarray(state.team_size)[:, :1], np.asarray(state.team_size)[:, 1:])
    np.testing.assert_array_equal(obs[..., slice_of("team_counts")][..., 0], np.where(active, own, 0))
    heading = obs[..., slice_of("heading")][active]
    np.testing.assert_allclose(np.sum(heading ** 2, axis=-1), 1.0, atol=1e-5)
    assert [e.name for e in ACTION_LAYOUT] == ["velocity", "yaw_rate", "kick"]
    with pytest.raises(ValueError, match="no entry 'nothing' in the local layout"):
        slice_of("nothing")


def test_chunked_step_equals_unchunked_step():
    plain = marladona.SoccerEnv(marladona.EnvConfig(max_team_size=1, batch_chunk=0))
    chunked = marladona.SoccerEnv(marladona.EnvConfig(max_team_size=1, batch_chunk=4))
    params = plain.default_params
    state, _ = plain.reset(keys(8, 9), params)
    state = state.replace(time=state.time.at[:2].set(374))  # two games end in this step: auto-reset inside
    act = jax.random.uniform(jax.random.key(3), (8, 2, 5), minval=-1, maxval=1)
    out_a = jax.jit(plain.step)(keys(8, 1), state, act, params)
    out_b = jax.jit(chunked.step)(keys(8, 1), state, act, params)
    assert bool(out_a[4][:2].all())
    for x, y in zip(jax.tree.leaves(out_a), jax.tree.leaves(out_b), strict=True):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), atol=1e-6)


@pytest.mark.parametrize("ended", [(1, 6), (0, 2, 3, 5, 7)])
@pytest.mark.parametrize("chunk, slots", [(0, 3), (4, 1)])
def test_reset_of_the_ended_games_only_equals_resetting_all(ended, chunk, slots):
    """reset_slots=3 for the batch (or 1 per chunk of 4 games, i.e. 2 for the batch of 8): with two ended games
    only their fresh starts are computed; with five the step falls back to fresh starts for all. Both must equal
    the plain reset of every game (reset_slots=0)."""
    plain = marladona.SoccerEnv(marladona.EnvConfig(max_team_size=2, batch_chunk=0, reset_slots=0))
    few = marladona.SoccerEnv(marladona.EnvConfig(max_team_size=2, batch_chunk=chunk, reset_slots=slots))
    params = plain.default_params.replace(field_curriculum=True, ball_curriculum=True, ball_level_min=0)
    state, _ = plain.reset(keys(8, 4), params)
    ended = np.asarray(ended)
    state = state.replace(time=state.time.at[ended].set(plain.max_steps(params) - 1),
                          field_level=state.field_level.at[ended].set(1))
    act = jax.random.uniform(jax.random.key(5), (8, 4, 5), minval=-1, maxval=1)
    out_a = jax.jit(plain.step)(keys(8, 2), state, act, params)
    out_b = jax.jit(few.step)(keys(8, 2), state, act, params)
    done = np.asarray(out_a[4])
    np.testing.assert_array_equal(np.flatnonzero(done), ended)
    np.testing.assert_array_equal(np.asarray(out_b[0].time)[ended], 0)            # the ended games restarted
    assert (np.delete(np.asarray(out_b[0].time), ended) == np.delete(np.asarray(state.time), ended) + 1).all()
    for x, y in zip(jax.tree.leaves(out_a), jax.tree.leaves(out_b), strict=True):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), atol=1e-6)


# --- elementwise trigonometry (frames.sincos / frames.arctan2) and the carried yaw sine and cosine ---------
def test_sincos_matches_the_exact_values():
    x = np.concatenate([np.linspace(-1e4, 1e4, 400_001), np.linspace(-7.0, 7.0, 400_001),
                        [0.0, -0.0, np.pi, -np.pi, 0.5 * np.pi, 0.25 * np.pi, 1e-30]]).astype(np.float32)
    s, c = jax.jit(frames.sincos)(x)
    exact = x.astype(np.float64)
    assert np.max(np.abs(np.asarray(s, np.float64) - np.sin(exact))) < 1e-7
    assert np.max(np.abs(np.asarray(c, np.float64) - np.cos(exact))) < 1e-7
    assert np.asarray(s)[-1] == np.float32(1e-30)        # no flush of tiny angles


def test_arctan2_matches_the_exact_values_in_every_octant():
    rng = np.random.default_rng(0)
    scale = rng.choice([1e-3, 1.0, 1e3], (2, 400_000))
    y, x = (rng.normal(size=(2, 400_000)) * scale).astype(np.float32)
    axes_y = np.array([0, 0, 1, -1, 1, -1, 1, -1, 0], np.float32)   # the axes, the diagonals, the origin
    axes_x = np.array([1, -1, 0, 0, 1, 1, -1, -1, 0], np.float32)
    y, x = np.concatenate([y, axes_y]), np.concatenate([x, axes_x])
    got = np.asarray(jax.jit(frames.arctan2)(y, x), np.float64)
    err = np.abs(got - np.arctan2(y.astype(np.float64), x.astype(np.float64)))
    assert np.max(np.minimum(err, 2 * np.pi - err)) < 3e-7
    assert got[-1] == 0.0


def test_carried_yaw_sine_and_cosine_follow_the_yaw():
    """The substep rotates a carried sin/cos of the yaw instead of recomputing it: after many substeps at the
    yaw-rate limit and beyond, it still equals the sine and cosine of the integrated yaw; without a carried
    pair in, none comes out and the motion is the same."""
    from marladona.env import physics

    env = marladona.SoccerEnv(marladona.EnvConfig(max_team_size=3))
    params = env.default_params
    a, b = env.num_agents, 64
    rng = np.random.default_rng(1)
    f = lambda *shape: jnp.asarray(rng.uniform(-1, 1, shape), jnp.float32)          # noqa: E731
    bodies = physics.Bodies(x=3 * f(a, b), y=2 * f(a, b), th=3 * f(a, b), vx=f(a, b), vy=f(a, b), w=f(a, b),
                            bx=f(b), by=f(b), bvx=f(b), bvy=f(b))
    zeros = jnp.zeros((a, b))
    cmd = physics.Commands(vx=f(a, b), vy=f(a, b), w=6.0 * f(a, b), kx=zeros, ky=zeros, ext=zeros > 0,
                           ext_vx=zeros, ext_vy=zeros, ext_w=zeros)
    geo = physics.Geometry(hl=jnp.full(b, 4.5), hw=jnp.full(b, 3.0), ghw=jnp.full(b, 1.3))
    active, damping = jnp.ones((a, b), bool), jnp.full(b, 0.5)
    params = params.replace(max_yaw_rate=6.0)

    @functools.partial(jax.jit, static_argnums=1)
    def run(bodies, substeps):
        def body(_, pair):
            carried, plain = pair
            return (physics.substep(carried, cmd, active, damping, geo, params, 2),
                    physics.substep(plain, cmd, active, damping, geo, params, 2))
        return jax.lax.fori_loop(0, substeps, body, (physics.with_trig(bodies), bodies))

    carried, plain = run(bodies, 200)                                   # 50 control steps, no re-derivation
    assert plain.sin is None and plain.cos is None
    assert np.max(np.abs(np.asarray(carried.w))) > 4.0                 # the agents really turned fast
    s, c = frames.sincos(carried.th)
    np.testing.assert_allclose(carried.sin, s, atol=2e-5)
    np.testing.assert_allclose(carried.cos, c, atol=2e-5)
    carried, plain = run(bodies, 8)           # two control steps (contacts make longer runs diverge by rounding)
    for name in ("x", "y", "th", "vx", "vy", "w", "bx", "by"):
        np.testing.assert_allclose(getattr(carried, name), getattr(plain, name), atol=1e-5, err_msg=name)


def test_step_observation_from_the_carried_yaw_equals_a_fresh_observation():
    """The step's observation reuses the substeps' sine and cosine of the yaw (local features and the newest
    neighbour history entry); it must equal ``observe`` of the same state, which computes them afresh."""
    env = marladona.SoccerEnv(marladona.EnvConfig(max_team_size=3, auto_reset=False))
    params = env.default_params.replace(team_size_min=1, team_size_max=3)   # inactive slots included
    b = 32
    keys = jax.random.split(jax.random.key(3), b)
    state, _ = jax.jit(env.reset)(keys, params)
    step = jax.jit(env.step)
    for t in range(6):                                                   # turning agents, growing history
        actions = jax.random.uniform(jax.random.key(10 + t), (b, env.num_agents, ACTION_SIZE), minval=-1.0, maxval=1.0)
        state, obs, *_ = step(keys, state, actions, params)
    fresh = jax.jit(env.observe)(keys, state, params)
    assert np.ptp(np.asarray(state.pose[..., 2])) > 1.0
    for name in ("local", "mates", "opps", "mates_mask", "opps_mask"):
        np.testing.assert_allclose(np.asarray(getattr(obs.critic, name), np.float32),
                                   np.asarray(getattr(fresh.critic, name), np.float32), atol=2e-6, err_msg=name)
