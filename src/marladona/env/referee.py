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


def rule_ball(b: Bodies, geo: Geometry, ruling: BallRuling, params: EnvParams) -> tuple[Bodies, BallRuling]:
    """After a substep: a ball centre beyond a goal line between the posts is a goal (blue attacks +x); a ball
    beyond a line otherwise is out and respawns at rest ``out_respawn_inset`` inside the line it crossed.
    Once a goal is given the ball is left alone until the game resets."""
    beyond_x = jnp.abs(b.bx) > geo.hl
    between_posts = jnp.abs(b.by) < geo.ghw
    undecided = ruling.goal == NO_GOAL
    goal_now = undecided & beyond_x & between_posts & (jnp.abs(b.by) <= geo.hw)
    scorer = jnp.where(b.bx > 0, 0, 1)
    out_now = undecided & ~goal_now & (beyond_x | (jnp.abs(b.by) > geo.hw))
    lim_x = geo.hl - params.out_respawn_inset
    lim_y = geo.hw - params.out_respawn_inset
    bx = jnp.where(out_now, jnp.clip(b.bx, -lim_x, lim_x), b.bx)
    by = jnp.where(out_now, jnp.clip(b.by, -lim_y, lim_y), b.by)
    bvx = jnp.where(out_now, 0.0, b.bvx)
    bvy = jnp.where(out_now, 0.0, b.bvy)
    goal = jnp.where(goal_now, scorer, ruling.goal)
    return (b._replace(bx=bx, by=by, bvx=bvx, bvy=bvy),
            BallRuling(goal=goal.astype(jnp.int32), out=ruling.out + out_now.astype(jnp.int32)))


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
