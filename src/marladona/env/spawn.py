"""Initial positions of agents and ball, team-size and level draws (batch-first)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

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


def separate(x: jax.Array, y: jax.Array, radii: jax.Array, active: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Push overlapping discs apart by relaxation (spawn placement only, before the game starts).

    ``x, y, active``: ``[N, B]`` (batch-last); ``radii``: ``[N]``."""
    n = x.shape[0]
    i, j = np.triu_indices(n, 1)
    inc = np.zeros((n, len(i)), np.float32)
    inc[j, np.arange(len(i))] = 1.0
    inc[i, np.arange(len(i))] = -1.0
    need = (radii[i] + radii[j] + 0.01)[:, None]
    valid = active[i] & active[j]
    inc = jnp.asarray(inc)

    def body(_, xy):
        x, y = xy
        dx, dy = x[j] - x[i], y[j] - y[i]
        dist = jnp.sqrt(dx * dx + dy * dy + 1e-12)
        push = jnp.where(valid, 0.5 * jnp.maximum(need - dist, 0.0) / dist, 0.0)
        return x + inc @ (push * dx), y + inc @ (push * dy)

    return jax.lax.fori_loop(0, SPAWN_SEPARATION_ITERATIONS, body, (x, y))


def uniforms(keys: jax.Array, count: int) -> jax.Array:
    """``[count, B]`` uniform numbers in [0, 1), one threefry draw of ``count`` numbers per game."""
    return jax.vmap(lambda k: jax.random.uniform(k, (count,)))(keys).T


def spawn(u: jax.Array, config: EnvConfig, params: EnvParams, team_size: jax.Array,
          field_level: jax.Array, ball_level: jax.Array):
    """Agent poses ``[B, A, 3]`` and the ball position ``[B, 2]`` (world frame) for the given sizes and levels,
    from uniform numbers ``u [3A + 2, B]``."""
    m = config.max_team_size
    a = config.num_agents
    hl, hw, _ = field_geometry(params, field_level)                   # [B]
    boxes = jnp.concatenate([jnp.asarray(params.spawn_blue, jnp.float32)[:m],
                             jnp.asarray(params.spawn_red, jnp.float32)[:m]], 0)[..., None]   # [A, 4, 1]
    ux, uy, uyaw = u[:a], u[a:2 * a], u[2 * a:3 * a]
    sign = jnp.asarray(team_sign(a))[:, None]
    x = (boxes[:, 0] + ux * (boxes[:, 1] - boxes[:, 0])) * hl[None] * sign
    y = (boxes[:, 2] + uy * (boxes[:, 3] - boxes[:, 2])) * hw[None] * sign
    yaw = (2.0 * uyaw - 1.0) * jnp.pi
    bbox = jnp.asarray(params.ball_spawn, jnp.float32)[ball_level].T                           # [4, B]
    bx = (bbox[0] + u[3 * a] * (bbox[1] - bbox[0])) * hl
    by = (bbox[2] + u[3 * a + 1] * (bbox[3] - bbox[2])) * hw
    active = active_mask(team_size, m).T                                                       # [A, B]
    radii = jnp.where(jnp.arange(a + 1) == a, params.ball_radius, params.agent_radius)
    px, py = separate(jnp.concatenate([x, bx[None]]), jnp.concatenate([y, by[None]]), radii,
                      jnp.concatenate([active, jnp.ones_like(active[:1])]))
    # Keep everything inside the lines after the separation.
    lim_x = hl - params.agent_radius
    lim_y = hw - params.agent_radius
    px = jnp.clip(px, -lim_x, lim_x)
    py = jnp.clip(py, -lim_y, lim_y)
    pose = jnp.stack([px[:a], py[:a], yaw], -1).transpose(1, 0, 2)                            # [B, A, 3]
    pose = jnp.where(active.T[..., None], pose, parking_pose(config, hw, params))
    return pose, jnp.stack([px[a], py[a]], -1)


def uniform_int(u: jax.Array, lo, hi) -> jax.Array:
    """Integers uniform in ``[lo, hi]`` from uniform numbers ``u`` in [0, 1)."""
    return jnp.clip(lo + jnp.floor(u * (hi - lo + 1)), lo, hi).astype(jnp.int32)
