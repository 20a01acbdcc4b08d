"""Initial positions of agents and ball, team-size and level draws (batch-first)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from marladona.config import EnvConfig
from marladona.env.frames import team_sign
from marladona.env.params import EnvParams

SPAWN_SEPARATION_ITERATIONS = 8
"""Relaxation passes that move freshly drawn spawn points apart (placement only, before the game starts)."""


def field_geometry(params: EnvParams, level: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Half length, half width and half goal width (m) of the given field levels (any shape)."""
    hl = 0.5 * jnp.asarray(params.field_lengths, jnp.float32)[level]
    ghw = 0.5 * jnp.asarray(params.goal_widths, jnp.float32)[level]
    hw = jnp.broadcast_to(0.5 * jnp.asarray(params.field_width, jnp.float32), hl.shape)
    return hl, hw, ghw


def parking_pose(config: EnvConfig, hw: jax.Array, params: EnvParams) -> jax.Array:
    """``[B, A, 3]`` poses of inactive slots: in a row beyond the wall at -y (masked out of everything)."""
    a = config.num_agents
    x = (jnp.arange(a, dtype=jnp.float32) - 0.5 * (a - 1)) * 0.3
    y = -(hw[:, None] + params.wall_margin + 1.0)
    return jnp.stack([jnp.broadcast_to(x, y.shape[:1] + (a,)), jnp.broadcast_to(y, (y.shape[0], a)),
                      jnp.zeros((y.shape[0], a), jnp.float32)], axis=-1)


def active_mask(team_size: jax.Array, max_team_size: int) -> jax.Array:
    """``[B, A]`` bool from ``team_size [B, 2]``: the first ``team_size`` slots of each team play."""
    slot = jnp.arange(max_team_size)
    blue = slot[None] < team_size[:, 0:1]
    red = slot[None] < team_size[:, 1:2]
    return jnp.concatenate([blue, red], axis=1)


def separate(points: jax.Array, radii: jax.Array, active: jax.Array) -> jax.Array:
    """Push overlapping discs ``points [B, N, 2]`` (radii ``[N]``) apart by relaxation; used at spawn only."""
    def body(_, p):
        d = p[:, None, :, :] - p[:, :, None, :]                     # [B, i, j, 2]: from i to j
        dist = jnp.sqrt(jnp.sum(d * d, -1) + 1e-12)
        need = radii[:, None] + radii[None, :] + 0.01
        overlap = jnp.maximum(need - dist, 0.0)
        valid = active[:, :, None] & active[:, None, :] & ~jnp.eye(p.shape[1], dtype=bool)
        overlap = jnp.where(valid, overlap, 0.0)
        push = jnp.sum((overlap / dist)[..., None] * d, axis=1)     # on j, away from every i
        return p + 0.5 * push
    return jax.lax.fori_loop(0, SPAWN_SEPARATION_ITERATIONS, body, points)


def spawn(keys: jax.Array, config: EnvConfig, params: EnvParams, team_size: jax.Array,
          field_level: jax.Array, ball_level: jax.Array):
    """Draw agent poses ``[B, A, 3]`` and the ball position ``[B, 2]`` (world frame) for the given sizes/levels."""
    m = config.max_team_size
    a = config.num_agents
    hl, hw, _ = field_geometry(params, field_level)
    k = jax.vmap(lambda key: jax.random.split(key, 3))(keys)
    u_agents = jax.vmap(lambda key: jax.random.uniform(key, (a, 2)))(k[:, 0])
    yaw = jax.vmap(lambda key: jax.random.uniform(key, (a,), minval=-jnp.pi, maxval=jnp.pi))(k[:, 1])
    u_ball = jax.vmap(lambda key: jax.random.uniform(key, (2,)))(k[:, 2])
    boxes = jnp.concatenate([jnp.asarray(params.spawn_blue, jnp.float32)[:m],
                             jnp.asarray(params.spawn_red, jnp.float32)[:m]], 0)          # [A, 4]
    xn = boxes[:, 0] + u_agents[..., 0] * (boxes[:, 1] - boxes[:, 0])
    yn = boxes[:, 2] + u_agents[..., 1] * (boxes[:, 3] - boxes[:, 2])
    sign = jnp.asarray(team_sign(a))
    x = xn * hl[:, None] * sign
    y = yn * hw[:, None] * sign
    bbox = jnp.asarray(params.ball_spawn, jnp.float32)[ball_level]                          # [B, 4]
    bx = (bbox[:, 0] + u_ball[:, 0] * (bbox[:, 1] - bbox[:, 0])) * hl
    by = (bbox[:, 2] + u_ball[:, 1] * (bbox[:, 3] - bbox[:, 2])) * hw
    active = active_mask(team_size, m)
    pts = jnp.concatenate([jnp.stack([x, y], -1), jnp.stack([bx, by], -1)[:, None]], 1)
    radii = jnp.concatenate([jnp.full((a,), params.agent_radius), jnp.full((1,), params.ball_radius)])
    pts = separate(pts, radii, jnp.concatenate([active, jnp.ones_like(active[:, :1])], 1))
    # Keep everything inside the lines after the separation.
    lim_x = (hl - params.agent_radius)[:, None]
    lim_y = (hw - params.agent_radius)[:, None]
    pts = jnp.stack([jnp.clip(pts[..., 0], -lim_x, lim_x), jnp.clip(pts[..., 1], -lim_y, lim_y)], -1)
    pose = jnp.concatenate([pts[:, :a], yaw[..., None]], -1)
    pose = jnp.where(active[..., None], pose, parking_pose(config, hw, params))
    return pose, pts[:, a]


def draw_team_size(keys: jax.Array, params: EnvParams) -> jax.Array:
    """``[B, 2]`` active players per team, uniform in ``[team_size_min, team_size_max]``, independently."""
    return jax.vmap(lambda key: jax.random.randint(key, (2,), params.team_size_min,
                                                   params.team_size_max + 1))(keys).astype(jnp.int32)


def draw_level(keys: jax.Array, lo, hi) -> jax.Array:
    """``[B]`` int32 uniform in ``[lo, hi]``."""
    return jax.vmap(lambda key: jax.random.randint(key, (), lo, hi + 1))(keys).astype(jnp.int32)
