"""Role-based heuristic bot (goalkeeper, defenders, attacker) as a pure, jittable policy.

The bot acts from the actor observation alone (:class:`marladona.env.state.AgentObs`), in each agent's team
frame (own goal at -x, opponent goal at +x), so the same function drives blue and red and any team size
1..11. :func:`bot_policy` has the common policy signature ``(key, obs, env_params) -> actions``
(:mod:`marladona.policy.interface`); its constants come from the environment's parameters
(:meth:`BotParams.from_env`) unless given. It is deterministic; the key is unused.

Roles, decided independently by every agent from what it observes (itself plus its ``N`` observed teammates):

* **keeper**: in a team of two or more (observed active count >= 2), the agent closest to its own goal centre.
  It stands between the ball and its goal: on its deepest line (``keeper_line_offset`` in front of the goal
  line) while the ball is far, drawn toward the ball as it comes near (``keeper_near`` / ``keeper_far``),
  laterally on the ball's predicted crossing point when the ball rolls toward the goal, clipped to the goal
  mouth. It rushes (plays as attacker) when the ball is in its own half more than ``rush_line`` from the
  centre line, within ``rush_distance``, and it is its team's closest agent to the ball. Its kick points away
  from its own goal centre.
* **attacker**: among the others, the agent closest to the ball (a lone agent is always the attacker).
  Farther than ``circle_distance`` from the ball it runs to the ball (led by ``lead_time`` of the ball's
  motion). Within it, it circles the ball at ``hold_distance`` while misaligned (the angle between "ball to
  shot target" and "agent to ball" above ``alignment_angle``) and pushes forward when aligned. Its kick points
  from the ball toward the shot target, so whenever the ball is kickable it is driven at goal.
* **defender**: every other agent goes to the midpoint between the ball and its own goal centre, kept apart
  from observed teammates by a short-range repulsion.

**Formation style** (``BotParams.formation``, :func:`formation_policy`), modelled on how HELIOS (helios-base)
plays 3v3, where its line-up is a goalie and its two centre backs: the keeper is as above; the other agents
stand in one line across the pitch whose depth and lateral shift follow the ball (``line_*``, a least-squares
fit of the centre backs' positions in helios-base's normal formation), ordered by their y. A field player leaves
the line for the ball only when it can have it kickable within ``chase_time``, or when it is its team's first field
player to the ball and no opponent gets there more than ``chase_margin`` earlier (HELIOS's intercept rule); the
times are found on the ball's predicted path (``intercept_*``, as HELIOS's intercept table), and the chaser runs
to where it meets the ball, so it cuts off passes and shots. So unlike the pressing bot, whose closest field
player always runs at the ball, it lets an opponent dribble up to its line. A field player on the ball holds it
(``hold_*``): it stands and keeps the ball close while an opponent approaches, and kicks it on once one commits
or none is near, as HELIOS's players do. It shoots only within ``shot_range`` of the goal; farther it passes to
the field player with the clearest lane (``pass_*``) or, with none open, dribbles forward away from the nearest
opponent (``dribble_*``), as HELIOS keeps the ball instead of kicking it at goal from its own half.

The shot target is the point of the opponent goal mouth (``shot_candidates`` points spread over
``shot_spread`` of the goal half width) whose segment from the ball passes farthest from the observed
opponents, preferring the centre when several are clear.

With more teammates than observed neighbours (e.g. 11v11 with N = 3) the roles are decided among the observed
agents only, so a large team may field more than one keeper or attacker; each agent's choice stays a pure
function of its own observation. The structure follows the public MARLadona code's bot (circle distance
0.35 m, alignment 1.5 rad). Its gains there are in action units; here every gain is physical (m/s per m,
rad/s per rad) and the commands are inverted through the environment's square-to-disc remap and speed limits,
so they are realised exactly within the limits.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from flax import struct

from marladona.env.layout import ACTION_LAYOUT, index_of
from marladona.env.state import AgentObs

_ACTIVE_FLAG = 0.5
"""The local observation's ``active`` entry is 1 for a player and 0 for an empty slot; above this it is one."""
_MIN_HALF_SIZE = 1e-3
"""Floor (m) of the field half sizes decoded from the observation (an empty slot observes zeros)."""
_FAR = 1e6
"""Distance (m) standing in for "no such neighbour" in the minimum / argmin over neighbours."""
_EPS = 1e-9
"""Floor of squared lengths and norms that are divided by."""
_MIN_SEPARATION = 1e-6
"""Floor (m) of the distance to a teammate in the defenders' repulsion (coincident agents)."""


@struct.dataclass
class BotParams:
    """Constants of the heuristic bot (a pytree: every field may be traced)."""

    # --- environment model (defaults = EnvParams defaults; see :meth:`from_env`) -------------------------
    ref_half_length: float = 2.7
    """Reference half length (m) that normalises the field-info entry hl (EnvParams.ref_half_length)."""
    ref_half_width: float = 1.8
    """Reference half width (m) that normalises the field-info entry hw (EnvParams.ref_half_width)."""
    max_speed_forward: float = 0.35
    """Forward speed reached at action v_x = 1 (m/s)."""
    max_speed_backward: float = 0.25
    """Backward speed reached at action v_x = -1 (m/s)."""
    max_speed_lateral: float = 0.25
    """Sideways speed reached at action v_y = +-1 (m/s)."""
    max_yaw_rate: float = 2.5
    """Yaw rate reached at action v_theta = +-1 (rad/s)."""
    kick_speed_forward: float = 0.5
    """Commanded ball speed at kick k_x = +-1 (m/s)."""
    kick_speed_lateral: float = 1.0
    """Commanded ball speed at kick k_y = +-1 (m/s)."""
    kick_radius: float = 0.2
    """Centre distance (m) within which the ball is kickable (EnvParams.kick_radius)."""
    # --- behaviour ---------------------------------------------------------------------------------------
    pos_gain: float = 4.0
    """Position error to velocity command (m/s per m), saturated at the speed limits."""
    yaw_gain: float = 6.0
    """Bearing to the ball to yaw-rate command (rad/s per rad), saturated at the yaw-rate limit."""
    strafe_gain: float = 0.5
    """Misalignment to sideways speed while circling the ball (m/s per rad)."""
    circle_distance: float = 0.35
    """Within this distance of the ball (m) the attacker circles / pushes instead of running to it."""
    hold_distance: float = 0.25
    """Distance (m) the attacker keeps from the ball while circling it misaligned."""
    alignment_angle: float = 1.5
    """The attacker pushes when its misalignment is below this angle (rad)."""
    lead_time: float = 0.5
    """The attacker runs to where the ball will be after this time at its current velocity (s)."""
    shot_candidates: int = struct.field(pytree_node=False, default=5)
    """Number of candidate shot points across the goal mouth (static)."""
    shot_spread: float = 0.7
    """Candidate shot points span this fraction of the goal half width on each side of the centre."""
    shot_clearance_cap: float = 0.4
    """Clearance from opponents (m) beyond which a shot line counts as fully open (then the centre wins)."""
    keeper_line_offset: float = 0.2
    """The keeper's deepest position is this far in front of its goal line (m)."""
    keeper_near: float = 0.3
    """Keeper blend ratio = clip(ball-to-own-goal distance, keeper_near, keeper_far) / keeper_far (m) ..."""
    keeper_far: float = 2.0
    """... so at ratio 1 (ball far) it stands on its deepest line, and toward ratio 0 it follows the ball."""
    rush_distance: float = 0.5
    """The keeper rushes the ball when it is closer than this (m) ..."""
    rush_line: float = 0.5
    """... and at least this far (m) into the keeper's own half."""
    separation_distance: float = 0.4
    """Defenders closer than this to an observed teammate (m) are pushed apart."""
    separation_gain: float = 1.0
    """Repulsion speed per metre of intrusion (m/s per m)."""
    keeper_min_team: int = struct.field(pytree_node=False, default=2)
    """A team fields a keeper when it has at least this many active players (observed count; static)."""
    centre_preference: float = 0.01
    """Shot score deducted per unit of a candidate's offset from the goal centre (in units of ``shot_spread``
    goal half widths): among equally clear shot points the central one wins."""
    approach_speed: float = 0.05
    """The keeper predicts where the ball crosses its goal line when the ball moves toward the goal faster than
    this (m/s); it also floors the closing speed of that prediction."""
    # --- formation style (``formation=True``: :func:`formation_policy`) -----------------------------------
    formation: bool = struct.field(pytree_node=False, default=False)
    """Field players hold a line and chase the ball only when they reach it first (static; see the module
    docstring). False: the pressing bot."""
    line_depth: float = -0.35
    """The line's x with the ball on the centre spot, as a fraction of the half length (HELIOS's centre backs
    in its normal formation, least-squares fit: -18.4 m of 52.5 m)."""
    line_follow_x: float = 0.48
    """The line moves this many metres forward per metre the ball moves forward (HELIOS: 0.48)."""
    line_width: float = 0.166
    """Neighbouring field players stand twice this fraction of the half width apart (HELIOS's centre backs:
    +-5.6 m of 34 m)."""
    line_follow_y: float = 0.32
    """The line shifts this many metres sideways per metre the ball moves sideways (HELIOS: 0.32)."""
    line_max_y: float = 0.9
    """A field player's line position stays within this fraction of the half width."""
    chase_time: float = 0.3
    """A field player that can have the ball within its kick radius in this time at its top forward speed
    always chases it (s; HELIOS: 3 cycles of 0.1 s to a kickable ball) ..."""
    chase_margin: float = 0.3
    """... and the team's first field player to the ball chases it unless an opponent gets there more than this
    time earlier (s; HELIOS: 3 cycles); every other field player holds its line position."""
    intercept_steps: int = struct.field(pytree_node=False, default=20)
    """Formation style: the times to the ball are found on the ball's predicted path (rolling out with
    ``ball_damping``) at this many steps of ``intercept_dt`` (static), as HELIOS's intercept table does: a player
    reaches the ball at the first step where it is within its kick radius plus its top forward speed times the
    time, and runs to that point."""
    intercept_dt: float = 0.1
    """Time step (s) of the predicted ball path (HELIOS: one cycle)."""
    ball_damping: float = 0.385
    """Decay rate (1/s) of the ball's speed on the predicted path (EnvParams: the middle of ball_damping_min and
    ball_damping_max)."""
    hold_near: float = 0.3
    """Formation style: a field player with the ball in its kick radius holds it (stands and keeps the ball at
    ``hold_radius``) while its nearest observed opponent is between ``hold_near`` and ``hold_far`` (m) away;
    nearer or farther it kicks the ball on as the pressing bot does. So it waits for an approaching opponent and
    kicks once one commits, as HELIOS's players do (docs/architecture.md, "Scripted adversaries")."""
    hold_far: float = 2.0
    """See ``hold_near`` (m); ``hold_far <= hold_near``: it never holds."""
    hold_radius: float = 0.18
    """Where a holding player keeps the ball: this far from its centre (m; below ``kick_radius``), on the
    ball's bearing (HELIOS: a median 0.18 m)."""
    hold_gain: float = 5.0
    """A holding player's kick commands a ball velocity of this many m/s per metre between the ball and its hold
    point (1/s), within the kick speed limits."""
    shot_range: float = 1.5
    """Formation style: a field player shoots only with the ball within this distance (m) of the opponent goal's
    centre; farther, it passes to an open teammate or dribbles, as HELIOS does (its goalward kicks come from
    within about half the half length of the goal). ``math.inf``: it shoots from anywhere, as the pressing bot."""
    pass_clearance: float = 0.3
    """A teammate is open for a pass when every observed opponent ahead of the ball (along the pass) is farther
    than this (m) from the segment from the ball to it ..."""
    pass_min_distance: float = 0.4
    """... and it is between this ..."""
    pass_max_distance: float = 2.5
    """... and this distance (m) from the ball; the teammate it takes for its keeper is never one. Among open
    teammates the passer picks the one whose lane is clearest (lanes clearer than ``shot_clearance_cap`` count as fully
    open), plus ``pass_forward`` per metre the receiver stands ahead of the ball."""
    pass_forward: float = 0.2
    """See ``pass_max_distance`` (score per metre of forward progress)."""
    pass_arrival_speed: float = 0.3
    """A pass is kicked so that the ball, rolling out with ``ball_damping``, would still move this fast (m/s)
    when it has covered the distance to the receiver; within the kick speed limits."""
    dribble_speed: float = 0.3
    """With no open teammate, out of shot range, a field player dribbles: it kicks the ball at this speed (m/s)
    forward, turned away from the opponent nearest the ball, and follows it; below ``max_speed_forward``, so it
    keeps up with the ball."""
    dribble_evade: float = 0.8
    """The dribble goes forward and this much sideways per unit forward (>= 0), times the sideways part of the
    unit vector from the opponent nearest the ball to the ball: at most atan(0.8) = 39 degrees off forward, away
    from an opponent beside the ball, and straight on past one far ahead or behind."""

    @classmethod
    def from_env(cls, env_params, **overrides) -> BotParams:
        """Bot constants matching an :class:`marladona.env.params.EnvParams` (speed limits, kick speeds)."""
        names = ("ref_half_length", "ref_half_width", "max_speed_forward", "max_speed_backward",
                 "max_speed_lateral", "max_yaw_rate", "kick_speed_forward", "kick_speed_lateral", "kick_radius")
        values = {n: getattr(env_params, n) for n in names}
        values["ball_damping"] = 0.5 * (env_params.ball_damping_min + env_params.ball_damping_max)
        values.update(overrides)
        bot = cls(**values)
        try:  # checked where the values are concrete (inside jit the environment's may be traced)
            bad = not 0.0 < float(bot.hold_radius) < float(bot.kick_radius)
        except TypeError:
            bad = False
        if bad:
            raise ValueError(f"BotParams.hold_radius={bot.hold_radius} must lie in (0, kick_radius="
                             f"{bot.kick_radius}): the held ball stays kickable")
        try:
            evade = float(bot.dribble_evade)
        except TypeError:
            evade = 0.0
        if not evade >= 0.0:
            raise ValueError(f"BotParams.dribble_evade={bot.dribble_evade} must be >= 0 (sideways per unit "
                             "forward, away from the nearest opponent)")
        return bot


# --- geometry helpers (pure, elementwise) ---------------------------------------------------------------

def _wrap(angle: jax.Array) -> jax.Array:
    return jnp.arctan2(jnp.sin(angle), jnp.cos(angle))


def _to_body(x: jax.Array, y: jax.Array, s: jax.Array, c: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Rotate a team-frame vector (x, y) into the body frame of yaw with (sin, cos) = (s, c)."""
    return c * x + s * y, -s * x + c * y


def disc_to_square(u: jax.Array, v: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Inverse of the square-to-disc remap ``(x sqrt(1 - y^2/2), y sqrt(1 - x^2/2))`` (paper eq. 1).

    ``(u, v)`` must lie in the closed unit disc; the result lies in ``[-1, 1]^2``.
    """
    r8 = 2.0 * math.sqrt(2.0)
    a = 2.0 + u * u - v * v
    b = 2.0 - u * u + v * v
    x = 0.5 * jnp.sqrt(jnp.maximum(a + r8 * u, 0.0)) - 0.5 * jnp.sqrt(jnp.maximum(a - r8 * u, 0.0))
    y = 0.5 * jnp.sqrt(jnp.maximum(b + r8 * v, 0.0)) - 0.5 * jnp.sqrt(jnp.maximum(b - r8 * v, 0.0))
    return jnp.clip(x, -1.0, 1.0), jnp.clip(y, -1.0, 1.0)


def _within_limits(u: jax.Array, v: jax.Array) -> tuple[jax.Array, jax.Array]:
    """A command in units of its limits -> action; scaled down (direction kept) into the unit disc."""
    scale = 1.0 / jnp.maximum(jnp.hypot(u, v), 1.0)
    return disc_to_square(u * scale, v * scale)


def _move_action(vx: jax.Array, vy: jax.Array, p: BotParams) -> tuple[jax.Array, jax.Array]:
    """Body-frame velocity (m/s) -> action (a_x, a_y); scaled down (direction kept) to the speed limits."""
    return _within_limits(vx / jnp.where(vx >= 0.0, p.max_speed_forward, p.max_speed_backward),
                          vy / p.max_speed_lateral)


def _kick_action(dx: jax.Array, dy: jax.Array, p: BotParams) -> tuple[jax.Array, jax.Array]:
    """Body-frame kick direction -> the strongest kick whose commanded ball velocity has that direction."""
    u = dx / p.kick_speed_forward
    v = dy / p.kick_speed_lateral
    n = jnp.maximum(jnp.hypot(u, v), _EPS)
    return disc_to_square(u / n, v / n)


def _ball_velocity_action(vx: jax.Array, vy: jax.Array, p: BotParams) -> tuple[jax.Array, jax.Array]:
    """Body-frame ball velocity (m/s) -> kick action; scaled down (direction kept) to the kick speed limits."""
    return _within_limits(vx / p.kick_speed_forward, vy / p.kick_speed_lateral)


def _segment_distance(px, py, ax, ay, bx, by):
    """Distance from point p to segment a-b (broadcasting)."""
    ex, ey = bx - ax, by - ay
    t = jnp.clip(((px - ax) * ex + (py - ay) * ey) / jnp.maximum(ex * ex + ey * ey, _EPS), 0.0, 1.0)
    return jnp.hypot(px - ax - t * ex, py - ay - t * ey)


# --- the policy -----------------------------------------------------------------------------------------

def bot_policy(key: jax.Array | None, obs: AgentObs, env_params, bot: BotParams | None = None) -> jax.Array:
    """Actions ``[B, A, ACTION_SIZE]`` in [-1, 1] (v_x, v_y, v_theta, k_x, k_y; body frame) for every agent slot.

    ``obs`` is an :class:`AgentObs` (``local [B, A, L]``, neighbours ``[B, A, N, 4H]`` with masks). Inactive
    slots (all-zero observation) get zero actions. ``key`` is unused (the bot is deterministic). ``bot``: the
    bot's constants, by default ``BotParams.from_env(env_params)`` (speed limits, kick speeds and reference
    field of the environment the actions are for).
    """
    del key
    p = BotParams.from_env(env_params) if bot is None else bot
    loc = obs.local
    at = index_of
    active = loc[..., at("active")] > _ACTIVE_FLAG                               # [B, A]
    hl = jnp.maximum(loc[..., at("field_size", component=0)] * p.ref_half_length, _MIN_HALF_SIZE)
    hw = jnp.maximum(loc[..., at("field_size", component=1)] * p.ref_half_width, _MIN_HALF_SIZE)
    ghw = jnp.abs(loc[..., at("goal_posts")]) * hw
    n_team = loc[..., at("team_counts")]

    x, y = loc[..., at("position")] * hl, loc[..., at("position", component=1)] * hw
    s, c = loc[..., at("heading")], loc[..., at("heading", component=1)]
    bx, by = loc[..., at("ball_position")] * hl, loc[..., at("ball_position", component=1)] * hw
    bvx, bvy = loc[..., at("ball_velocity")], loc[..., at("ball_velocity", component=1)]
    nx, ny = index_of("position", "neighbour"), index_of("position", "neighbour", 1)

    # Teammates / opponents (current poses, metres), [B, A, N].
    hl_n, hw_n = hl[..., None], hw[..., None]
    mx, my = obs.mates[..., nx] * hl_n, obs.mates[..., ny] * hw_n
    ox, oy = obs.opps[..., nx] * hl_n, obs.opps[..., ny] * hw_n
    mmask, omask = obs.mates_mask, obs.opps_mask
    big = jnp.float32(_FAR)

    # --- roles ------------------------------------------------------------------------------------------
    d_goal_self = jnp.hypot(x + hl, y)
    d_goal_mates = jnp.where(mmask, jnp.hypot(mx + hl_n, my), big)
    d_ball_self = jnp.hypot(bx - x, by - y)
    d_ball_mates = jnp.where(mmask, jnp.hypot(mx - bx[..., None], my - by[..., None]), big)
    team_play = n_team > p.keeper_min_team - 0.5
    is_keeper = team_play & (d_goal_self < jnp.min(d_goal_mates, axis=-1))
    # A non-keeper ignores the teammate it takes for the keeper (the observed one closest to the own goal).
    slot = jnp.arange(mmask.shape[-1])
    mate_keeper = team_play[..., None] & (slot == jnp.argmin(d_goal_mates, axis=-1)[..., None])
    closest_to_ball = d_ball_self < jnp.min(d_ball_mates, axis=-1)
    closest_field_player = d_ball_self < jnp.min(jnp.where(mate_keeper, big, d_ball_mates), axis=-1)
    keeper_rush = (is_keeper & closest_to_ball & (d_ball_self < p.rush_distance) & (bx < -p.rush_line))
    if p.formation:
        # HELIOS's intercept: who reaches the ball first on its predicted path, and where
        ts = p.intercept_dt * jnp.arange(p.intercept_steps + 1, dtype=jnp.float32)          # [K], 0 first
        travel = (1.0 - jnp.exp(-p.ball_damping * ts)) / jnp.maximum(p.ball_damping, _EPS)
        fbx = jnp.clip(bx[..., None] + bvx[..., None] * travel, -hl[..., None], hl[..., None])   # [B, A, K]
        fby = jnp.clip(by[..., None] + bvy[..., None] * travel, -hw[..., None], hw[..., None])
        radius = p.kick_radius + p.max_speed_forward * ts

        def reach_time(px, py, path_x, path_y):
            ok = jnp.hypot(path_x - px[..., None], path_y - py[..., None]) <= radius
            return jnp.where(ok.any(-1), ts[jnp.argmax(ok, axis=-1)], big), jnp.argmax(ok, axis=-1)

        t_self, k_self = reach_time(x, y, fbx, fby)
        t_mates, _ = reach_time(mx, my, fbx[..., None, :], fby[..., None, :])
        t_opps, _ = reach_time(ox, oy, fbx[..., None, :], fby[..., None, :])
        t_opp = jnp.min(jnp.where(omask, t_opps, big), axis=-1)
        first_field_player = t_self < jnp.min(jnp.where(mmask & ~mate_keeper, t_mates, big), axis=-1)
        chases = (t_self <= p.chase_time) | (first_field_player & (t_self < t_opp + p.chase_margin))
        is_attacker = (~is_keeper & chases) | keeper_rush
        # the attacker runs to where it meets the ball (the ball's end point when it cannot)
        k_meet = jnp.where(t_self < big, k_self, p.intercept_steps)
        meet_x = jnp.take_along_axis(fbx, k_meet[..., None], axis=-1)[..., 0]
        meet_y = jnp.take_along_axis(fby, k_meet[..., None], axis=-1)[..., 0]
    else:
        is_attacker = (~is_keeper & closest_field_player) | keeper_rush

    # --- shot target: the clearest point of the opponent goal mouth --------------------------------------
    k = p.shot_candidates
    frac = jnp.linspace(-1.0, 1.0, k) if k > 1 else jnp.zeros((1,))
    ty_c = ghw[..., None] * p.shot_spread * frac                                 # [B, A, K]
    tx_c = hl[..., None] + jnp.zeros_like(ty_c)
    clear = _segment_distance(ox[..., None, :], oy[..., None, :], bx[..., None, None], by[..., None, None],
                              tx_c[..., None], ty_c[..., None])                   # [B, A, K, N]
    clear = jnp.min(jnp.where(omask[..., None, :], clear, big), axis=-1)
    score = jnp.minimum(clear, p.shot_clearance_cap) - p.centre_preference * jnp.abs(frac)
    best = jnp.argmax(score, axis=-1)
    tx = jnp.take_along_axis(tx_c, best[..., None], axis=-1)[..., 0]
    ty = jnp.take_along_axis(ty_c, best[..., None], axis=-1)[..., 0]
    if p.formation:
        # HELIOS shoots only near the goal; farther, a field player passes to an open teammate or dribbles
        releases = ~is_keeper & (jnp.hypot(hl - bx, by) > p.shot_range)
        lane = _segment_distance(ox[..., None, :], oy[..., None, :], bx[..., None, None], by[..., None, None],
                                 mx[..., None], my[..., None])                  # [B, A, N mates, N opps]
        # an opponent behind the ball (seen along the pass) cannot cut it off
        ahead = ((ox[..., None, :] - bx[..., None, None]) * (mx - bx[..., None])[..., None]
                 + (oy[..., None, :] - by[..., None, None]) * (my - by[..., None])[..., None]) > 0.0
        lane = jnp.min(jnp.where(omask[..., None, :] & ahead, lane, big), axis=-1)
        d_pass = jnp.hypot(mx - bx[..., None], my - by[..., None])
        open_mate = (mmask & ~mate_keeper & (lane > p.pass_clearance) & (d_pass > p.pass_min_distance)
                     & (d_pass < p.pass_max_distance))
        pass_score = jnp.minimum(lane, p.shot_clearance_cap) + p.pass_forward * (mx - bx[..., None])
        receiver = jnp.argmax(jnp.where(open_mate, pass_score, -big), axis=-1)[..., None]
        passes = releases & open_mate.any(axis=-1)
        dribbles = releases & ~passes
        rx = jnp.take_along_axis(mx, receiver, axis=-1)[..., 0]
        ry = jnp.take_along_axis(my, receiver, axis=-1)[..., 0]
        rd = jnp.take_along_axis(d_pass, receiver, axis=-1)[..., 0]
        # the dribble: forward, turned sideways away from the opponent nearest the ball
        d_opp_ball = jnp.where(omask, jnp.hypot(ox - bx[..., None], oy - by[..., None]), big)
        nearest = jnp.argmin(d_opp_ball, axis=-1)[..., None]
        awx = bx - jnp.take_along_axis(ox, nearest, axis=-1)[..., 0]
        awy = by - jnp.take_along_axis(oy, nearest, axis=-1)[..., 0]
        aw_n = jnp.where(omask.any(axis=-1), jnp.maximum(jnp.hypot(awx, awy), _EPS), jnp.inf)
        tx = jnp.where(passes, rx, jnp.where(dribbles, bx + 1.0, tx))
        ty = jnp.where(passes, ry, jnp.where(dribbles, by + p.dribble_evade * awy / aw_n, ty))
        # ball speed of the release: a pass still rolls at pass_arrival_speed at the receiver
        release_speed = jnp.where(passes, p.ball_damping * rd + p.pass_arrival_speed, p.dribble_speed)

    # --- attacker ---------------------------------------------------------------------------------------
    # Misalignment: angle from the desired agent direction seen from the ball (away from the target) to the
    # actual one; positive: the agent should circle clockwise, i.e. move to its left while facing the ball.
    mis = _wrap(jnp.arctan2(y - by, x - bx) - jnp.arctan2(by - ty, bx - tx))
    rbx, rby = _to_body(bx - x, by - y, s, c)                                     # ball in the body frame
    if p.formation:
        lx, ly = _to_body(meet_x - x, meet_y - y, s, c)
    else:
        lx, ly = _to_body(bx + p.lead_time * bvx - x, by + p.lead_time * bvy - y, s, c)
    near = d_ball_self < p.circle_distance
    aligned = jnp.abs(mis) < p.alignment_angle
    att_vx = jnp.where(near, jnp.where(aligned, p.max_speed_forward, p.pos_gain * (rbx - p.hold_distance)),
                       p.pos_gain * lx)
    att_vy = jnp.where(near, p.strafe_gain * mis, p.pos_gain * ly)
    att_kx, att_ky = _to_body(tx - bx, ty - by, s, c)

    # --- keeper -----------------------------------------------------------------------------------------
    d_ball_goal = jnp.hypot(bx + hl, by)
    ratio = jnp.clip(d_ball_goal, p.keeper_near, p.keeper_far) / p.keeper_far
    kx_t = ratio * (-hl + p.keeper_line_offset) + (1.0 - ratio) * bx
    approaching = bvx < -p.approach_speed
    t_cross = jnp.where(approaching, (bx + hl) / jnp.maximum(-bvx, p.approach_speed), 0.0)
    y_cross = jnp.where(approaching, by + bvy * t_cross, by)
    ky_t = jnp.clip(ratio * y_cross + (1.0 - ratio) * by, -ghw, ghw)
    kpx, kpy = _to_body(kx_t - x, ky_t - y, s, c)
    kee_kx, kee_ky = _to_body(bx + hl, by, s, c)

    # --- defender ---------------------------------------------------------------------------------------
    dmx, dmy = x[..., None] - mx, y[..., None] - my
    dm = jnp.maximum(jnp.hypot(dmx, dmy), _MIN_SEPARATION)
    push = jnp.where(mmask, p.separation_gain * jnp.maximum(p.separation_distance - dm, 0.0) / dm, 0.0)
    if p.formation:
        # one line across the pitch, its players in the order of their y, centred on the ball's side
        field_mate = mmask & ~mate_keeper
        rank = jnp.sum(field_mate & (my < y[..., None]), axis=-1)
        n_field = 1 + jnp.sum(field_mate, axis=-1)
        offset = (rank - 0.5 * (n_field - 1)) * 2.0 * p.line_width * hw
        home_x = p.line_depth * hl + p.line_follow_x * bx
        home_y = jnp.clip(offset + p.line_follow_y * by, -p.line_max_y * hw, p.line_max_y * hw)
    else:
        home_x, home_y = 0.5 * (bx - hl), 0.5 * by   # midway between the ball and the own goal centre
    dfx_t = home_x - x + jnp.sum(push * dmx, axis=-1)
    dfy_t = home_y - y + jnp.sum(push * dmy, axis=-1)
    dpx, dpy = _to_body(dfx_t, dfy_t, s, c)

    # --- compose ----------------------------------------------------------------------------------------
    is_def = ~is_keeper & ~is_attacker
    vx = jnp.where(is_attacker, att_vx, jnp.where(is_def, p.pos_gain * dpx, p.pos_gain * kpx))
    vy = jnp.where(is_attacker, att_vy, jnp.where(is_def, p.pos_gain * dpy, p.pos_gain * kpy))
    kdx = jnp.where(is_keeper & ~keeper_rush, kee_kx, att_kx)
    kdy = jnp.where(is_keeper & ~keeper_rush, kee_ky, att_ky)
    ax, ay = _move_action(vx, vy, p)
    aw = jnp.clip(p.yaw_gain * jnp.arctan2(rby, rbx) / p.max_yaw_rate, -1.0, 1.0)
    akx, aky = _kick_action(kdx, kdy, p)
    if p.formation:
        norm = jnp.maximum(jnp.hypot(att_kx, att_ky), _EPS)
        rkx, rky = _ball_velocity_action(release_speed * att_kx / norm, release_speed * att_ky / norm, p)
        akx, aky = jnp.where(releases, rkx, akx), jnp.where(releases, rky, aky)
        # HELIOS's hold: a field player on the ball stands and keeps it at hold_radius until an opponent commits
        d_opp = jnp.min(jnp.where(omask, jnp.hypot(ox - x[..., None], oy - y[..., None]), big), axis=-1)
        holds = (is_attacker & ~is_keeper & (d_ball_self < p.kick_radius)
                 & (d_opp > p.hold_near) & (d_opp < p.hold_far))
        bearing = p.hold_radius / jnp.maximum(d_ball_self, _EPS)
        hold_x, hold_y = _to_body(x + (bx - x) * bearing - bx, y + (by - y) * bearing - by, s, c)
        hkx, hky = _ball_velocity_action(p.hold_gain * hold_x, p.hold_gain * hold_y, p)
        ax, ay = jnp.where(holds, 0.0, ax), jnp.where(holds, 0.0, ay)
        akx, aky = jnp.where(holds, hkx, akx), jnp.where(holds, hky, aky)
    components = {"velocity": (ax, ay), "yaw_rate": (aw,), "kick": (akx, aky)}
    act = jnp.stack([c for entry in ACTION_LAYOUT for c in components[entry.name]], axis=-1)
    return jnp.where(active[..., None], jnp.nan_to_num(act), 0.0)


def formation_policy(key: jax.Array | None, obs: AgentObs, env_params) -> jax.Array:
    """The bot in its formation style (``BotParams(formation=True)``), modelled on HELIOS's 3v3 line-up (a goalie
    and two centre backs): :func:`bot_policy` with ``BotParams.from_env(env_params, formation=True)``."""
    return bot_policy(key, obs, env_params, BotParams.from_env(env_params, formation=True))
