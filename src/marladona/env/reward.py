"""Reward terms (the paper's Table 2), each a named function returning ``[B, A]`` *unweighted* values, and the
weight table that combines them. Every weighted term is returned for logging."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from marladona.env.frames import arctan2, team_sign, wrap_angle
from marladona.env.params import EnvParams


class RewardInputs(NamedTuple):
    """What the reward terms read after a control step (world frame, batch-first)."""

    pose: jax.Array          # [B, A, 3]
    vel: jax.Array           # [B, A, 3]
    ball_pos: jax.Array      # [B, 2]
    ball_vel: jax.Array      # [B, 2]
    active: jax.Array        # [B, A]
    hl: jax.Array            # [B] half field length
    goal: jax.Array          # [B] int32 team that scored this step (0 blue, 1 red) or -1
    ball_out: jax.Array      # [B] bool the ball left the field this step
    owner_team: jax.Array    # [B] int32 team owning the ball after the step, or -1
    in_collision: jax.Array  # [B, A] bool


def _agent_team(num_agents: int) -> jax.Array:
    return jnp.asarray(team_sign(num_agents) < 0, jnp.int32)  # [A] 0 blue, 1 red


def score(x: RewardInputs) -> jax.Array:
    """+1 to every agent of the team that scored this step, -1 to every agent of the other team (shared)."""
    team = _agent_team(x.pose.shape[1])
    scored = x.goal[:, None] == team[None]
    conceded = (x.goal[:, None] >= 0) & ~scored
    return scored.astype(jnp.float32) - conceded.astype(jnp.float32)


def ball_out(x: RewardInputs) -> jax.Array:
    """-1 to every agent when the ball left the field this step (shared by both teams)."""
    return -jnp.broadcast_to(x.ball_out[:, None], x.active.shape).astype(jnp.float32)


def collision(x: RewardInputs) -> jax.Array:
    """-1 for an agent in a collision (another agent, a goal post, or far beyond a goal line)."""
    return -x.in_collision.astype(jnp.float32)


def ball_to_goal(x: RewardInputs) -> jax.Array:
    """Ball velocity along the unit vector from the ball to the opponent goal centre (m/s, shared by the team)."""
    sign = jnp.asarray(team_sign(x.pose.shape[1]))                        # +1 blue attacks +x
    # Components written out: reductions over a trailing axis of 2 are slow on a CPU.
    dx = sign[None] * x.hl[:, None] - x.ball_pos[:, 0:1]                  # [B, A]
    dy = jnp.broadcast_to(-x.ball_pos[:, 1:2], dx.shape)
    inv = 1.0 / (jnp.sqrt(dx * dx + dy * dy) + 1e-6)
    return (dx * inv) * x.ball_vel[:, 0:1] + (dy * inv) * x.ball_vel[:, 1:2]


def base_to_ball(x: RewardInputs) -> jax.Array:
    """Agent velocity toward the ball (m/s), only while the agent's team does not own the ball (individual)."""
    dx = x.ball_pos[:, 0:1] - x.pose[..., 0]
    dy = x.ball_pos[:, 1:2] - x.pose[..., 1]
    inv = 1.0 / (jnp.sqrt(dx * dx + dy * dy) + 1e-6)
    v = (dx * inv) * x.vel[..., 0] + (dy * inv) * x.vel[..., 1]
    team = _agent_team(x.pose.shape[1])
    return jnp.where(x.owner_team[:, None] == team[None], 0.0, v)


def ball_direction(x: RewardInputs, std) -> jax.Array:
    """exp(-(bearing to the ball / std)^2): rewards facing the ball (individual)."""
    bearing = wrap_angle(arctan2(x.ball_pos[:, 1:2] - x.pose[..., 1], x.ball_pos[:, 0:1] - x.pose[..., 0])
                         - x.pose[..., 2])
    return jnp.exp(-((bearing / std) ** 2))


SPARSE_TERMS = ("score", "ball_out", "collision")
DENSE_TERMS = ("ball_to_goal", "base_to_ball", "ball_direction")


def compute_rewards(x: RewardInputs, params: EnvParams) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Weighted sum ``[B, A]`` and the weighted terms (inactive slots are 0)."""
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
    return total, terms
