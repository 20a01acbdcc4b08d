"""The heuristic bot: a pure policy on observations that scores against a static team."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import marladona
from marladona.env import physics
from marladona.policy.bot import BotParams, bot_policy, disc_to_square, formation_policy

DT_CONTROL = 0.08


def _env(m: int, **cfg) -> tuple[marladona.SoccerEnv, marladona.EnvParams]:
    env = marladona.SoccerEnv(marladona.EnvConfig(max_team_size=m, **cfg))
    return env, env.default_params.replace(team_size_min=m, team_size_max=m)


def _kick_world(action: np.ndarray, yaw: float, params: marladona.EnvParams) -> np.ndarray:
    """The world-frame ball velocity the environment commands for a kick action (its remap and scales)."""
    kx, ky = physics.disc_remap(jnp.float32(action[3]), jnp.float32(action[4]))
    kx, ky = float(kx) * params.kick_speed_forward, float(ky) * params.kick_speed_lateral
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([c * kx - s * ky, s * kx + c * ky])


def test_disc_to_square_inverts_the_environment_remap():
    r = np.linspace(0.0, 1.0, 11)
    a = np.linspace(-np.pi, np.pi, 37)
    u = jnp.asarray((r[:, None] * np.cos(a)[None]).ravel(), jnp.float32)
    v = jnp.asarray((r[:, None] * np.sin(a)[None]).ravel(), jnp.float32)
    x, y = disc_to_square(u, v)
    assert float(jnp.max(jnp.abs(x))) <= 1.0 and float(jnp.max(jnp.abs(y))) <= 1.0
    u2, v2 = physics.disc_remap(x, y)
    np.testing.assert_allclose(np.asarray(u2), np.asarray(u), atol=2e-3)
    np.testing.assert_allclose(np.asarray(v2), np.asarray(v), atol=2e-3)


@pytest.mark.parametrize("m", [1, 11])
def test_actions_in_range_and_finite_for_every_team_size(m):
    env, params = _env(m)
    # m = 11: one game per blue team size 1..11 (red 11..1), so inactive slots and every size are covered.
    sizes = np.array([[k, m + 1 - k] for k in range(1, m + 1)], np.int32)
    keys = jax.random.split(jax.random.key(m), len(sizes))
    state, obs = jax.jit(env.reset)(keys, params, team_size=sizes)
    act = jax.jit(bot_policy)(None, obs.actor, params)
    assert act.shape == (len(sizes), env.num_agents, 5)
    a = np.asarray(act)
    assert np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1.0)
    active = np.asarray(state.active)
    np.testing.assert_array_equal(a[~active], 0.0)   # inactive slots do nothing
    assert np.all(np.abs(a[active]).max(-1) > 0.05)    # every active one acts
    # Degenerate observations (everything on one point, huge velocities) stay finite too.
    worst = obs.actor.replace(local=obs.actor.local.at[..., :11].set(0.0).at[..., 9:11].set(1e3),
                              mates=jnp.zeros_like(obs.actor.mates), opps=jnp.zeros_like(obs.actor.opps))
    assert np.all(np.isfinite(np.asarray(jax.jit(bot_policy)(None, worst, params))))


def _rollout(env, params, state, seconds: float, policy, obs_kind: str = "actor"):
    """Play ``seconds`` from ``state`` with ``policy(agent_obs) -> actions``, as one XLA scan."""
    keys = jax.random.split(jax.random.key(0), state.batch_size)

    @jax.jit
    def run(state):
        def body(carry, _):
            state, obs = carry
            state, obs, *_ = env.step(keys, state, policy(getattr(obs, obs_kind)), params)
            return (state, obs), None

        (state, _), _ = jax.lax.scan(body, (state, env.observe(keys, state, params)), None,
                                     length=int(round(seconds / DT_CONTROL)))
        return state

    return run(state)


def _lone_attacker_state(env, params, pose, ball):
    a = env.num_agents
    poses = np.zeros((1, a, 3), np.float32)
    poses[0, 0] = pose
    poses[0, a // 2] = (2.3, 1.5, 0.0)                 # a static opponent out of the way
    return env.make_state(poses, np.array([ball], np.float32), np.array([[1, 1]]), field_level=3,
                          params=params)


def test_attacker_runs_to_the_ball_and_faces_it():
    env, params = _env(1)
    params = params.replace(noise_pos_actor=0.0, noise_vel_actor=0.0)
    state = _lone_attacker_state(env, params, (-1.0, -0.5, np.pi / 2), (0.2, 0.4))
    d0 = float(jnp.linalg.norm(state.pose[0, 0, :2] - state.ball_pos[0]))
    state = _rollout(env, params, state, 2.0, lambda o: bot_policy(None, o, params).at[:, 1:].set(0.0))
    rel = np.asarray(state.ball_pos[0] - state.pose[0, 0, :2])
    bearing = np.arctan2(rel[1], rel[0]) - float(state.pose[0, 0, 2])
    assert np.linalg.norm(rel) < d0 - 0.4              # ~0.3 m/s toward the ball for 2 s
    assert abs(np.arctan2(np.sin(bearing), np.cos(bearing))) < 0.3


def test_attacker_kicks_toward_the_goal_mouth():
    env, params = _env(1)
    params = params.replace(noise_pos_actor=0.0, noise_vel_actor=0.0)
    hl, ghw = 2.7, 0.48                                 # field level 3
    observe, step = jax.jit(env.observe), jax.jit(env.step)
    for yaw in (0.0, 0.4, -0.4):
        # The ball in the kickable area just in front of the agent.
        pose = (1.0, 0.6, yaw)
        ball = (1.0 + 0.17 * np.cos(yaw), 0.6 + 0.17 * np.sin(yaw))
        state = _lone_attacker_state(env, params, pose, ball)
        keys = jax.random.split(jax.random.key(1), 1)
        act = np.asarray(bot_policy(None, observe(keys, state, params).actor, params))[0, 0]
        v = _kick_world(act, yaw, params)
        assert np.linalg.norm(v) > 0.45                 # a full-strength kick
        t = (hl - ball[0]) / v[0]
        assert v[0] > 0 and abs(ball[1] + t * v[1]) < ghw
        # After one control step the ball rolls toward the goal mouth.
        state, *_ = step(keys, state, jnp.asarray(act)[None, None].repeat(2, 1).at[:, 1].set(0.0), params)
        bv = np.asarray(state.ball_vel[0])
        bp_ = np.asarray(state.ball_pos[0])
        assert bv[0] > 0.2 and abs(bp_[1] + (hl - bp_[0]) / bv[0] * bv[1]) < ghw


def test_roles_follow_positions_not_slots():
    """Permuting blue's slots permutes the actions: roles come from the observation, not the slot index."""
    env, params = _env(3)
    blue = np.array([[-2.3, 0.1, 0.0], [0.3, 0.2, 2.0], [-0.8, -1.0, -1.0]], np.float32)
    red = np.array([[2.2, 0.0, np.pi], [1.0, 0.9, 3.0], [0.9, -0.8, 2.5]], np.float32)
    ball = np.array([[0.5, 0.3]], np.float32)
    keys = jax.random.split(jax.random.key(2), 1)
    acts = []
    perm = np.array([2, 0, 1])
    for order in (np.arange(3), perm):
        pose = np.concatenate([blue[order], red])[None]
        state = env.make_state(pose, ball, np.array([[3, 3]]), field_level=3, params=params)
        acts.append(np.asarray(bot_policy(None, env.observe(keys, state, params).critic, params))[0])
    np.testing.assert_allclose(acts[1][:3], acts[0][:3][perm], atol=1e-5)
    # The keeper (slot 0 here: closest to its own goal) stays home; the attacker (slot 1) goes for the ball.
    state = env.make_state(np.concatenate([blue, red])[None], ball, np.array([[3, 3]]), field_level=3,
                           params=params)
    state = _rollout(env, params, state, 2.0, lambda o: bot_policy(None, o, params).at[:, 3:].set(0.0), "critic")
    pose = np.asarray(state.pose[0])
    assert pose[0, 0] < -2.0 and abs(pose[0, 1]) < 0.5                   # keeper in front of its goal
    assert np.linalg.norm(pose[1, :2] - np.asarray(state.ball_pos[0])) < 0.35
    assert -2.0 < pose[2, 0] < pose[1, 0]                                 # defender between ball and goal


def _play_vs_static(m: int, games: int, seed: int):
    """Bot (blue) against a team that never moves; returns blue and red goals per game (first goal only)."""
    env, params = _env(m)
    keys = jax.random.split(jax.random.key(seed), games)
    state, obs = env.reset(keys, params)

    @jax.jit
    def run(state, obs, keys):
        def body(carry, _):
            state, obs, key, score, ended = carry
            k = jax.vmap(jax.random.split)(key)
            act = bot_policy(None, obs.actor, params).at[:, m:].set(0.0)
            state, obs, _, term, trunc, info = env.step(k[:, 0], state, act, params)
            score = score + jnp.where(ended[:, None], 0, info["events"]["goal"])
            return (state, obs, k[:, 1], score, ended | term | trunc), None

        init = (state, obs, keys, jnp.zeros((games, 2), jnp.int32), jnp.zeros((games,), bool))
        (_, _, _, score, _), _ = jax.lax.scan(body, init, None, length=env.max_steps(params))
        return score

    return np.asarray(run(state, obs, keys))


@pytest.mark.parametrize("m", [1, 3])
def test_bot_scores_against_a_static_team(m):
    """Within one 30 s game (all field levels, ball around the centre) the bot scores in at least 14 of 16
    games and never scores an own goal (measured: 16 of 16)."""
    score = _play_vs_static(m, games=16, seed=10 + m)
    assert score[:, 1].sum() == 0
    assert score[:, 0].sum() >= 14


def test_training_bot_scales_its_commands_to_the_environment():
    """The adversary the training and evaluation games use reads the game's EnvParams (speed limits, kick
    speeds, reference field): with other limits and a larger field its commands are those of
    ``BotParams.from_env``, not of the default constants."""
    from marladona.train.adversary import get_adversary

    env = marladona.SoccerEnv(marladona.EnvConfig(max_team_size=2))
    base = env.default_params
    params = base.replace(max_speed_forward=0.6, max_speed_lateral=0.4, max_yaw_rate=4.0, kick_speed_forward=0.8,
                          field_lengths=tuple(1.5 * x for x in base.field_lengths),
                          field_width=1.5 * base.field_width, ref_half_length=4.0)
    _, obs = env.reset(jax.random.split(jax.random.PRNGKey(3), 16), params)
    got = np.asarray(get_adversary("bot")(jax.random.PRNGKey(0), obs.actor, params))
    want = np.asarray(bot_policy(None, obs.actor, params, BotParams.from_env(params)))
    np.testing.assert_array_equal(got, want)
    stale = np.asarray(bot_policy(None, obs.actor, params, BotParams()))
    assert np.abs(got - stale).max() > 0.05


def _line_state(env, params, ball, dribbler):
    """3v3 on field level 3: red's keeper at home, its field players off their line; blue's one field player at
    ``dribbler`` (None: far from the ball), blue's others standing back."""
    blue = np.array([[-2.5, 0.0, 0.0], dribbler or (-2.0, 1.5, 0.0), (-2.0, -1.5, 0.0)], np.float32)
    red = np.array([[2.5, 0.0, np.pi], [0.6, 1.2, np.pi], [0.4, -1.3, np.pi]], np.float32)
    return env.make_state(np.concatenate([blue, red])[None], np.array([ball], np.float32), np.array([[3, 3]]),
                          field_level=3, params=params)


def _red_plays(policy, params):
    return lambda o: policy(None, o, params).at[:, :3].set(0.0)   # blue stands still


def test_formation_field_players_hold_their_line_while_an_opponent_has_the_ball():
    """The formation bot's field players do not run at a ball a nearer opponent holds: they stand on HELIOS's
    centre-back line for that ball (BotParams line_*, in red's frame), one each side, while the pressing bot's
    closest field player goes for the ball."""
    env, params = _env(3)
    params = params.replace(noise_pos_actor=0.0, noise_vel_actor=0.0)
    ball = (-0.3, 0.25)
    state = _line_state(env, params, ball, dribbler=(-0.45, 0.25, 0.0))
    end = _rollout(env, params, state, 8.0, _red_plays(formation_policy, params))
    p, hl, hw = BotParams(), params.field_lengths[3] / 2, params.field_width / 2
    bx, by = -ball[0], -ball[1]                               # the ball in red's team frame (point reflection)
    home = [(-(p.line_depth * hl + p.line_follow_x * bx), -(side * p.line_width * hw + p.line_follow_y * by))
            for side in (1.0, -1.0)]                          # back in the world frame
    got = sorted(np.asarray(end.pose[0, 4:, :2]).tolist(), key=lambda q: q[1])
    np.testing.assert_allclose(got, sorted(home, key=lambda q: q[1]), atol=0.08)
    assert min(np.hypot(q[0] - ball[0], q[1] - ball[1]) for q in got) > 0.5
    np.testing.assert_allclose(np.asarray(end.ball_pos[0]), ball, atol=1e-3)   # nobody touched the ball
    pressed = _rollout(env, params, state, 4.0, _red_plays(bot_policy, params))
    assert min(np.hypot(*(np.asarray(pressed.pose[0, k, :2]) - ball)) for k in (4, 5)) < 0.35


def test_formation_field_player_chases_a_ball_it_reaches_first():
    """With no opponent near a loose ball, the formation bot's closest field player leaves the line for it and
    the other one stays on the line (passes off, so that the ball does not go to the other one afterwards)."""
    env, params = _env(3)
    params = params.replace(noise_pos_actor=0.0, noise_vel_actor=0.0)
    ball = (0.2, 0.6)
    state = _line_state(env, params, ball, dribbler=None)
    bot = BotParams.from_env(params, formation=True, pass_max_distance=0.0)
    end = _rollout(env, params, state, 5.0, lambda o: bot_policy(None, o, params, bot).at[:, :3].set(0.0))
    d = sorted(float(np.hypot(*(np.asarray(end.pose[0, k, :2]) - np.asarray(end.ball_pos[0])))) for k in (4, 5))
    assert d[0] < 0.35 and d[1] > 0.6


def test_formation_field_player_shoots_near_goal_and_passes_or_dribbles_farther():
    """A pressed red field player (blue's player within BotParams.hold_near) in its own half passes to the
    teammate with an open lane; with no open teammate it dribbles forward, sideways away from the presser, at
    dribble_speed; near blue's goal (within shot_range) it shoots at the goal; with shot_range inf it kicks at
    blue's goal from its own half, as the bot did before passes. Red kicks as a Sim2D player; blue stands."""
    env, params = _env(3)
    params = params.replace(noise_pos_actor=0.0, noise_vel_actor=0.0, sim2d_kick=(False, True))
    bot = BotParams.from_env(params, formation=True)

    def kick(passer, presser, ball, bot, seconds=0.5):
        blue = np.array([[-2.5, 0.0, 0.0], presser, (-2.0, -1.5, 0.0)], np.float32)
        red = np.array([[2.5, 0.0, np.pi], passer, [0.6, 1.2, np.pi]], np.float32)
        state = env.make_state(np.concatenate([blue, red])[None], np.array([ball], np.float32),
                               np.array([[3, 3]]), field_level=3, params=params)
        end = _rollout(env, params, state, seconds, lambda o: bot_policy(None, o, params, bot).at[:, :3].set(0.0))
        return np.asarray(end.ball_pos[0]), np.asarray(end.ball_vel[0])

    def angle(u, v):
        return float(np.degrees(np.arccos(np.dot(u, v) / np.linalg.norm(u) / np.linalg.norm(v))))

    own_half = dict(passer=(0.5, 0.0, np.pi), presser=(0.3, -0.2, 0.0), ball=(0.35, 0.0))
    _, v = kick(**own_half, bot=bot)
    assert angle(v, np.array([0.6, 1.2]) - own_half["ball"]) < 20          # to the open teammate
    _, v = kick(**own_half, bot=bot.replace(pass_max_distance=0.0))         # no teammate in reach: dribble
    assert v[0] < -0.1 and v[1] > 0.02 and np.hypot(*v) < 0.36             # forward (-x for red), away from blue
    _, v = kick(**own_half, bot=bot.replace(shot_range=math.inf))
    assert v[0] < 0 and angle(v, np.array([-1.0, 0.0])) < 30 and np.hypot(*v) > 0.4   # at blue's goal

    near_goal = dict(passer=(-1.4, 0.1, np.pi), presser=(-1.55, -0.1, 0.0), ball=(-1.55, 0.1))
    pos, v = kick(**near_goal, bot=bot, seconds=0.3)
    assert v[0] < -0.3 and abs(pos[1] + v[1] / v[0] * (-2.7 - pos[0])) < params.goal_widths[3] / 2
    _, v = kick(**near_goal, bot=bot.replace(shot_range=0.0, pass_max_distance=0.0), seconds=0.3)
    assert np.hypot(*v) < 0.36                                             # out of range everywhere: no shot
    with pytest.raises(ValueError, match=r"BotParams.dribble_evade=-1.0 must be >= 0"):
        BotParams.from_env(params, formation=True, dribble_evade=-1.0)


def test_mixtures_of_adversaries_give_each_game_one_policy():
    """'bot+static' plays the bot in even games and stands still in odd ones, for every agent of the game; an
    unknown part names itself and the known adversaries."""
    from marladona.train.adversary import get_adversary

    env, params = _env(2)
    _, obs = env.reset(jax.random.split(jax.random.PRNGKey(4), 6), params)
    mixed = np.asarray(get_adversary("bot+static")(jax.random.PRNGKey(0), obs.actor, params))
    bot = np.asarray(bot_policy(None, obs.actor, params))
    np.testing.assert_array_equal(mixed[0::2], bot[0::2])
    np.testing.assert_array_equal(mixed[1::2], 0.0)
    assert np.abs(bot[1::2]).max() > 0.1
    with pytest.raises(ValueError, match=r"unknown adversary 'nope' in 'bot\+nope'.*formation"):
        get_adversary("bot+nope")
    from marladona.train.config import TrainConfig

    assert TrainConfig(adversary="bot+formation").adversary == "bot+formation"
    with pytest.raises(ValueError, match=r"TrainConfig.adversary='bot\+nope'"):
        TrainConfig(adversary="bot+nope")


def test_formation_field_player_cuts_off_a_rolling_ball():
    """A ball shot past red's line: the formation bot's field player runs to where the ball's predicted path
    meets it (BotParams.intercept_*, HELIOS's intercept) and stops most of its run (out of shot range it
    dribbles it on, no longer clears it at full power); with no prediction (one step of zero time: only a ball
    already kickable counts) the ball rolls on."""
    env, params = _env(3)
    params = params.replace(noise_pos_actor=0.0, noise_vel_actor=0.0)
    blue = np.array([[-2.5, 0.0, 0.0], (-2.0, 1.5, 0.0), (-2.0, -1.5, 0.0)], np.float32)
    red = np.array([[2.5, 0.0, np.pi], [1.0, 0.55, np.pi], [0.7, -1.3, np.pi]], np.float32)
    state = env.make_state(np.concatenate([blue, red])[None], np.array([[-0.3, 0.1]], np.float32),
                           np.array([[3, 3]]), field_level=3, ball_vel=np.array([[1.0, 0.0]], np.float32),
                           params=params)

    def closest_approach(bot):
        def policy(o):
            return bot_policy(None, o, params, bot).at[:, :3].set(0.0)
        d = []
        s = state
        for _ in range(12):   # 12 x 0.25 s
            s = _rollout(env, params, s, 0.25, policy)
            d.append(float(np.hypot(*(np.asarray(s.pose[0, 4, :2]) - np.asarray(s.ball_pos[0])))))
        return min(d), float(np.asarray(s.ball_pos[0, 0])), float(np.asarray(s.ball_vel[0, 0]))

    bot = BotParams.from_env(params, formation=True)
    reached, ball_x, ball_vx = closest_approach(bot)
    _, passed_x, passed_vx = closest_approach(bot.replace(intercept_steps=1, intercept_dt=0.0))
    assert passed_x > 1.2 and passed_vx > 0.2                 # the ball rolled on past it (measured: 1.43)
    assert reached < 0.3 and ball_x < passed_x - 0.25 and ball_vx < passed_vx - 0.1   # met it and slowed it


def test_formation_field_player_holds_the_ball_until_an_opponent_commits():
    """A red field player on the ball with blue's nearest player 0.6 m away stands and keeps the ball at
    BotParams.hold_radius (HELIOS's hold); without the hold (hold_far 0) it kicks the ball on at once, and with
    blue's player within hold_near it kicks too. Red kicks as a Sim2D player."""
    env, params = _env(3)
    params = params.replace(noise_pos_actor=0.0, noise_vel_actor=0.0, sim2d_kick=(False, True))

    def play(blue_field, bot, seconds=3.0):
        blue = np.array([[-2.5, 0.0, 0.0], blue_field, (-2.0, -1.5, 0.0)], np.float32)
        red = np.array([[2.5, 0.0, np.pi], [0.5, 0.0, np.pi], [0.4, -1.3, np.pi]], np.float32)
        state = env.make_state(np.concatenate([blue, red])[None], np.array([[0.35, 0.0]], np.float32),
                               np.array([[3, 3]]), field_level=3, params=params)
        end = _rollout(env, params, state, seconds, lambda o: bot_policy(None, o, params, bot).at[:, :3].set(0.0))
        gap = float(np.hypot(*(np.asarray(end.ball_pos[0]) - np.asarray(end.pose[0, 4, :2]))))
        moved = float(np.hypot(*(np.asarray(end.pose[0, 4, :2]) - red[1, :2])))
        return gap, float(np.hypot(*np.asarray(end.ball_vel[0]))), moved

    bot = BotParams.from_env(params, formation=True)
    gap, speed, moved = play((0.5, 0.6, 0.0), bot)
    assert gap == pytest.approx(bot.hold_radius, abs=0.01) and speed < 0.02 and moved < 0.05   # held
    gap, _, _ = play((0.5, 0.6, 0.0), bot.replace(hold_far=0.0), seconds=1.0)
    assert gap > 0.5                                           # passed on at once
    gap, _, _ = play((0.35, 0.25, 0.0), bot, seconds=1.0)
    assert gap > 0.4                                           # pressed within hold_near: kicked
    with pytest.raises(ValueError, match=r"BotParams.hold_radius=0.25 must lie in \(0, kick_radius=0.2\)"):
        BotParams.from_env(params, formation=True, hold_radius=0.25)
