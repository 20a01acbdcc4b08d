"""Rules of the game: goals and ball out (checked every substep), ownership, passes, ownership losses and
collisions (checked every control step)."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from marladona.env.params import EnvParams
from marladona.env.physics import Bodies, Geometry

NO_GOAL = -1


class BallRuling(NamedTuple):
    """Substep ruling on the ball, batch-last ``[B]``."""

    goal: jax.Array  # int32: team that scored (0 blue, 1 red) or NO_GOAL
    out: jax.Array   # int32: number of times the ball left the field this control step


def rule_ball(b: Bodies, geo: Geometry, ruling: BallRuling, params: EnvParams,
              active: jax.Array | None = None) -> tuple[Bodies, BallRuling]:
    """After a substep: a ball centre beyond a goal line between the posts is a goal (blue attacks +x); a ball
    beyond a line otherwise is out and respawns at rest ``out_respawn_inset`` inside the line it crossed, slid
    along that line to the nearest point clear of every active agent (``active [A, B]``) and goal post.
    Once a goal is given the ball is left alone until the game resets."""
    beyond_x = jnp.abs(b.bx) > geo.hl
    between_posts = jnp.abs(b.by) < geo.ghw
    undecided = ruling.goal == NO_GOAL
    goal_now = undecided & beyond_x & between_posts & (jnp.abs(b.by) <= geo.hw)
    scorer = jnp.where(b.bx > 0, 0, 1)
    out_now = undecided & ~goal_now & (beyond_x | (jnp.abs(b.by) > geo.hw))
    lim_x = geo.hl - params.out_respawn_inset
    lim_y = geo.hw - params.out_respawn_inset
    bx = jnp.clip(b.bx, -lim_x, lim_x)
    by = jnp.clip(b.by, -lim_y, lim_y)
    if active is not None:
        bx, by = clear_respawn(bx, by, beyond_x, b, active, geo, lim_x, lim_y, params)
    bx = jnp.where(out_now, bx, b.bx)
    by = jnp.where(out_now, by, b.by)
    bvx = jnp.where(out_now, 0.0, b.bvx)
    bvy = jnp.where(out_now, 0.0, b.bvy)
    goal = jnp.where(goal_now, scorer, ruling.goal)
    return (b._replace(bx=bx, by=by, bvx=bvx, bvy=bvy),
            BallRuling(goal=goal.astype(jnp.int32), out=ruling.out + out_now.astype(jnp.int32)))


def clear_respawn(bx: jax.Array, by: jax.Array, along_y: jax.Array, b: Bodies, active: jax.Array, geo: Geometry,
                  lim_x: jax.Array, lim_y: jax.Array, params: EnvParams,
                  sweeps: int = 3) -> tuple[jax.Array, jax.Array]:
    """Slide a respawn point ``(bx, by) [B]`` along its line to a point near it whose ball overlaps no active
    agent and no goal post: along y on an end line (``along_y``), along x on a side line. A ball respawned
    inside an agent is pushed out through the line again every substep and stays stuck in it.

    Each obstacle blocks an open interval of the line. The point is pushed past the intervals that hold it,
    ``sweeps`` times towards +u and, apart, towards -u (a chain of up to ``sweeps`` touching obstacles is
    crossed); the nearer of the two ends that is clear and within the line's limits is taken, or the point
    itself when it is clear or neither is. Arrays stay ``[A + 4, B]``: this runs every substep."""
    post_x = jnp.stack([geo.hl, geo.hl, -geo.hl, -geo.hl])                          # [4, B]
    post_y = jnp.stack([geo.ghw, -geo.ghw, geo.ghw, -geo.ghw])
    ox = jnp.concatenate([b.x, post_x])                                              # [A + 4, B]
    oy = jnp.concatenate([b.y, post_y])
    reach = jnp.concatenate([jnp.broadcast_to(params.agent_radius, b.x.shape),
                             jnp.broadcast_to(params.post_radius, post_x.shape)]) + params.ball_radius
    present = jnp.concatenate([active, jnp.ones(post_x.shape, bool)])
    u0, v = jnp.where(along_y, by, bx), jnp.where(along_y, bx, by)                  # slide u, keep v
    ou = jnp.where(along_y, oy, ox)
    half_sq = reach**2 - (jnp.where(along_y, ox, oy) - v) ** 2
    blocks = present & (half_sq > 0.0)
    half = jnp.sqrt(jnp.maximum(half_sq, 0.0)) * (1.0 + 1e-4) + 1e-5                 # ends just outside
    lo, hi = ou - half, ou + half
    lim_u = jnp.where(along_y, lim_y, lim_x)

    def held(u):  # [O, B]: the obstacles whose interval holds u
        return blocks & (u > lo) & (u < hi)

    up, down = u0, u0
    for _ in range(sweeps):
        up = jnp.maximum(up, jnp.max(jnp.where(held(up), hi, -jnp.inf), axis=0))
        down = jnp.minimum(down, jnp.min(jnp.where(held(down), lo, jnp.inf), axis=0))

    def free(u):
        return ~held(u).any(0) & (jnp.abs(u) <= lim_u)

    up_ok, down_ok = free(up), free(down)  # a clear u0 is both ends (the sweeps do not move it)
    u = jnp.where(up_ok & (~down_ok | (up - u0 <= u0 - down)), up, jnp.where(down_ok, down, u0))
    return jnp.where(along_y, v, u), jnp.where(along_y, u, v)


def goalie_catch(b: Bodies, geo: Geometry, active: jax.Array, last_owner: jax.Array, goal: jax.Array,
                 params: EnvParams) -> tuple[Bodies, jax.Array]:
    """After a control step's physics: the goalies of the teams in ``params.goalie_catch`` catch the ball (Sim2D's
    goalie catch; see ``EnvParams.goalie_catch``). Returns the bodies and the catches ``[B, 2]`` (int32, 1 for
    the team whose goalie caught).

    A team's goalie is its slot 0 (blue ``0``, red ``A / 2``); blue defends -x. It catches when it is active,
    the ball's centre lies in its own penalty area and within ``catch_reach`` of the goalie's centre, the ball
    was not last owned by one of its team (``last_owner``, the agent slot or -1) and no goal was scored this step
    (``goal [B]``, ``NO_GOAL`` for none). The caught ball comes to rest ``agent_radius + ball_radius +
    out_respawn_inset`` in front of the goalie along +-x toward the other goal (clipped into the field), and
    each active opponent closer to it than ``catch_clear_radius`` is moved, at rest, out to that distance along
    the line from the ball (toward the other goal when on the ball; clipped into the field, so near a line it
    may stay closer). ``active [A, B]``, bodies batch-last."""
    a = b.x.shape[0]
    m = a // 2
    caught = []
    bx, by, bvx, bvy = b.bx, b.by, b.bvx, b.bvy
    x, y, vx, vy = b.x, b.y, b.vx, b.vy
    lim_x, lim_y = geo.hl - params.ball_radius, geo.hw - params.ball_radius
    for team, on in enumerate(params.goalie_catch):
        if not on:
            caught.append(jnp.zeros_like(goal))
            continue
        g = team * m
        into_field = 1.0 if team == 0 else -1.0          # from the goalie's own goal line toward the other goal
        depth = into_field * (b.bx + into_field * geo.hl)  # the ball's distance in front of its own goal line
        in_area = (depth >= 0.0) & (depth <= params.catch_area_length) & (
            jnp.abs(b.by) <= jnp.minimum(params.catch_area_half_width, geo.hw))
        near = jnp.hypot(b.bx - b.x[g], b.by - b.y[g]) <= params.catch_reach
        not_own = team_of(last_owner, a) != team
        now = active[g] & in_area & near & not_own & (goal == NO_GOAL)
        caught.append(now.astype(jnp.int32))
        hold = params.agent_radius + params.ball_radius + params.out_respawn_inset
        cbx = jnp.clip(b.x[g] + into_field * hold, -lim_x, lim_x)
        cby = jnp.clip(b.y[g], -lim_y, lim_y)
        bx, by = jnp.where(now, cbx, bx), jnp.where(now, cby, by)
        bvx, bvy = jnp.where(now, 0.0, bvx), jnp.where(now, 0.0, bvy)
        # Opponents out to the clear radius.
        opp = jnp.arange(a)[:, None] // m != team                                          # [A, 1]
        dx, dy = x - cbx, y - cby
        d = jnp.hypot(dx, dy)
        close = now & opp & active & (d < params.catch_clear_radius)
        on_ball = d < 1e-6
        ux = jnp.where(on_ball, into_field, dx / jnp.maximum(d, 1e-6))
        uy = jnp.where(on_ball, 0.0, dy / jnp.maximum(d, 1e-6))
        r = params.catch_clear_radius
        ax_lim, ay_lim = geo.hl - params.agent_radius, geo.hw - params.agent_radius
        x = jnp.where(close, jnp.clip(cbx + r * ux, -ax_lim, ax_lim), x)
        y = jnp.where(close, jnp.clip(cby + r * uy, -ay_lim, ay_lim), y)
        vx, vy = jnp.where(close, 0.0, vx), jnp.where(close, 0.0, vy)
    bodies = b._replace(x=x, y=y, vx=vx, vy=vy, bx=bx, by=by, bvx=bvx, bvy=bvy)
    return bodies, jnp.stack(caught, -1)


def ownership(pose: jax.Array, active: jax.Array, ball_pos: jax.Array, radius) -> jax.Array:
    """``[B]`` int32 agent slot owning the ball, or -1.

    A team owns the ball when its closest active agent is within ``radius`` of the ball centre and no active
    opponent is; the owner is that closest agent. ``pose [B, A, >=2]``, ``active [B, A]``, ``ball_pos [B, 2]``.
    """
    m = pose.shape[1] // 2
    dx = pose[..., 0] - ball_pos[:, 0:1]
    dy = pose[..., 1] - ball_pos[:, 1:2]
    d = jnp.sqrt(dx * dx + dy * dy)
    d = jnp.where(active, d, jnp.inf)
    d_blue, d_red = d[:, :m], d[:, m:]
    blue_min, red_min = d_blue.min(1), d_red.min(1)
    blue_owns = (blue_min < radius) & (red_min >= radius)
    red_owns = (red_min < radius) & (blue_min >= radius)
    return jnp.where(blue_owns, jnp.argmin(d_blue, 1),
                     jnp.where(red_owns, m + jnp.argmin(d_red, 1), -1)).astype(jnp.int32)


def team_of(slot: jax.Array, num_agents: int) -> jax.Array:
    """Team (0 blue, 1 red) of an agent slot; -1 for -1."""
    return jnp.where(slot < 0, -1, slot // (num_agents // 2))


def possession_events(owner: jax.Array, last_owner: jax.Array, num_agents: int):
    """Passes and ownership losses ``[B, 2]`` when the owner changes from ``last_owner`` to ``owner``.

    A pass: the ball goes from one agent to a teammate (counted for that team). An ownership loss: it goes to
    the other team (counted for the team that lost it). Returns ``(passes, losses, new_last_owner)``."""
    changed = (owner >= 0) & (last_owner >= 0) & (owner != last_owner)
    t_new = team_of(owner, num_agents)
    t_old = team_of(last_owner, num_agents)
    teams = jnp.arange(2)
    passes = (changed & (t_new == t_old))[:, None] & (t_new[:, None] == teams)
    losses = (changed & (t_new != t_old))[:, None] & (t_old[:, None] == teams)
    new_last = jnp.where(owner >= 0, owner, last_owner)
    return passes.astype(jnp.int32), losses.astype(jnp.int32), new_last


def collisions(pose: jax.Array, active: jax.Array, hl: jax.Array, ghw: jax.Array,
               params: EnvParams) -> jax.Array:
    """``[B, A]`` bool: agent closer than ``collision_radius`` to another active agent, closer than
    ``post_collision_radius`` to a goal post, or more than ``collision_out_margin`` beyond a goal line.

    Computed batch-last with squared distances; the nearest of the four posts is the one in the agent's
    quadrant, ``(sign(x) hl, sign(y) ghw)``."""
    x, y, act = pose[..., 0].T, pose[..., 1].T, active.T                # [A, B]
    a = x.shape[0]
    dx = x[:, None] - x[None]
    dy = y[:, None] - y[None]
    others = act[:, None] & act[None] & jnp.asarray(~np.eye(a, dtype=bool))[..., None]
    near_agent = jnp.any(others & (dx * dx + dy * dy < params.collision_radius ** 2), axis=1)
    px = jnp.abs(x) - hl[None]
    py = jnp.abs(y) - ghw[None]
    near_post = px * px + py * py < params.post_collision_radius ** 2
    off_field = jnp.abs(x) > hl[None] + params.collision_out_margin
    return (act & (near_agent | near_post | off_field)).T
