"""Reward terms (the paper's Table 2), each a named function returning ``[B, A]`` *unweighted* values, and the
weight table that combines them. Every weighted term is returned for logging."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from marladona.env.frames import arctan2, team_sign
from marladona.env.params import EnvParams


class RewardInputs(NamedTuple):
    """What the reward terms read after a control step: world frame, **batch-last** (``[A, B]`` per agent,
    ``[B]`` per game), the layout of the physics, so that XLA vectorises along the batch."""

    x: jax.Array             # [A, B] agent positions
    y: jax.Array             # [A, B]
    sin: jax.Array           # [A, B] sine and cosine of the agents' yaw
    cos: jax.Array           # [A, B]
    vx: jax.Array            # [A, B] agent linear velocities
    vy: jax.Array            # [A, B]
    bx: jax.Array            # [B] ball position and velocity
    by: jax.Array            # [B]
    bvx: jax.Array           # [B]
    bvy: jax.Array           # [B]
    active: jax.Array        # [A, B]
    hl: jax.Array            # [B] half field length
    goal: jax.Array          # [B] int32 team that scored this step (0 blue, 1 red) or -1
    ball_out: jax.Array      # [B] bool the ball left the field this step
    owner_team: jax.Array    # [B] int32 team owning the ball after the step, or -1
    in_collision: jax.Array  # [A, B] bool


def _agent_team(num_agents: int) -> np.ndarray:
    return (team_sign(num_agents) < 0).astype(np.int32)[:, None]          # [A, 1] 0 blue, 1 red


def score(x: RewardInputs) -> jax.Array:
    """+1 to every agent of the team that scored this step, -1 to every agent of the other team (shared)."""
    team = _agent_team(x.x.shape[0])
    scored = x.goal[None] == team
    conceded = (x.goal[None] >= 0) & ~scored
    return scored.astype(jnp.float32) - conceded.astype(jnp.float32)


def ball_out(x: RewardInputs) -> jax.Array:
    """-1 to every agent when the ball left the field this step (shared by both teams)."""
    return -jnp.broadcast_to(x.ball_out[None], x.active.shape).astype(jnp.float32)


def collision(x: RewardInputs) -> jax.Array:
    """-1 for an agent in a collision (another agent, a goal post, or far beyond a goal line)."""
    return -x.in_collision.astype(jnp.float32)


def ball_to_goal(x: RewardInputs) -> jax.Array:
    """Ball velocity along the unit vector from the ball to the opponent goal centre (m/s, shared by the team)."""
    sign = team_sign(x.x.shape[0])[:, None]                                # [A, 1] +1: blue attacks +x
    # Components written out: reductions over a trailing axis of 2 are slow on a CPU.
    dx = sign * x.hl[None] - x.bx[None]                                   # [A, B]
    dy = jnp.broadcast_to(-x.by[None], dx.shape)
    inv = 1.0 / (jnp.sqrt(dx * dx + dy * dy) + 1e-6)
    return (dx * inv) * x.bvx[None] + (dy * inv) * x.bvy[None]


def base_to_ball(x: RewardInputs) -> jax.Array:
    """Agent velocity toward the ball (m/s), only while the agent's team does not own the ball (individual)."""
    dx = x.bx[None] - x.x
    dy = x.by[None] - x.y
    inv = 1.0 / (jnp.sqrt(dx * dx + dy * dy) + 1e-6)
    v = (dx * inv) * x.vx + (dy * inv) * x.vy
    return jnp.where(x.owner_team[None] == _agent_team(x.x.shape[0]), 0.0, v)


def ball_direction(x: RewardInputs, std) -> jax.Array:
    """exp(-(bearing to the ball / std)^2): rewards facing the ball (individual). The bearing is the angle of
    the ball in the agent's body frame, in [-pi, pi]."""
    dx = x.bx[None] - x.x
    dy = x.by[None] - x.y
    bearing = arctan2(-x.sin * dx + x.cos * dy, x.cos * dx + x.sin * dy)
    return jnp.exp(-((bearing / std) ** 2))


SPARSE_TERMS = ("score", "ball_out", "collision")
DENSE_TERMS = ("ball_to_goal", "base_to_ball", "ball_direction")


def compute_rewards(x: RewardInputs, params: EnvParams) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Weighted sum ``[B, A]`` and the weighted terms ``[B, A]`` (inactive slots are 0), from batch-last inputs."""
    dense = params.dense_scale
    raw = {
        "score": (score(x), params.w_score),
        "ball_out": (ball_out(x), params.w_ball_out),
        "collision": (collision(x), params.w_collision),
        "ball_to_goal": (ball_to_goal(x), params.w_ball_to_goal * dense),
        "base_to_ball": (base_to_ball(x), params.w_base_to_ball * dense),
        "ball_direction": (ball_direction(x, params.ball_direction_std), params.w_ball_direction * dense),
    }
    terms = {k: jnp.where(x.active, v * (w * params.reward_scale), 0.0) for k, (v, w) in raw.items()}
    total = sum(terms.values())
    return total.T, {k: v.T for k, v in terms.items()}
