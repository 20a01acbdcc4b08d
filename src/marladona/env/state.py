"""Pytrees of the soccer environment: game state, per-game statistics, observations, external control.

All arrays are batch-first (``B`` games). ``A`` is the number of agent slots (blue ``[0, M)``, red ``[M, 2M)``),
``N`` the number of observed neighbours, ``H`` the history length.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class GameStats:
    """Per-game counters since the game's last reset (index 0 = blue, 1 = red)."""

    score: jax.Array             # [B, 2] int32 goals scored
    length: jax.Array            # [B] int32 control steps played
    ball_out: jax.Array          # [B] int32 times the ball left the field (not through a goal)
    passes: jax.Array            # [B, 2] int32 ownership moved from one teammate to another
    ownership_losses: jax.Array  # [B, 2] int32 ownership moved from this team to the other
    collisions: jax.Array        # [B, 2] int32 agents entering a collision (agent, post, beyond a goal line)
    owned_steps: jax.Array       # [B, 2] int32 control steps this team owned the ball
    catches: jax.Array           # [B, 2] int32 balls this team's goalie caught (EnvParams.goalie_catch)

    @staticmethod
    def zeros(batch: int) -> GameStats:
        z2 = jnp.zeros((batch, 2), jnp.int32)
        z1 = jnp.zeros((batch,), jnp.int32)
        return GameStats(score=z2, length=z1, ball_out=z1, passes=z2, ownership_losses=z2, collisions=z2,
                         owned_steps=z2, catches=z2)


@struct.dataclass
class GameState:
    """The full state of a batch of games (world frame, SI units)."""

    pose: jax.Array              # [B, A, 3] x, y, yaw
    vel: jax.Array               # [B, A, 3] vx, vy, yaw rate (world frame)
    ball_pos: jax.Array          # [B, 2]
    ball_vel: jax.Array          # [B, 2]
    active: jax.Array            # [B, A] bool
    team_size: jax.Array         # [B, 2] int32 active players per team
    field_level: jax.Array       # [B] int32 index into EnvParams.field_lengths / goal_widths
    ball_level: jax.Array        # [B] int32 index into EnvParams.ball_spawn
    next_field_level: jax.Array  # [B] int32 field level used at this game's next reset
    next_ball_level: jax.Array   # [B] int32 ball-spawn level used at this game's next reset
    ball_damping: jax.Array      # [B] float32 rolling-resistance decay rate (1/s)
    time: jax.Array              # [B] int32 control steps since reset
    pose_hist: jax.Array         # [B, H-1, A, 3] poses of the previous H-1 control steps (newest first)
    owner: jax.Array             # [B] int32 agent slot owning the ball, -1 if none
    last_owner: jax.Array        # [B] int32 last agent slot that owned the ball, -1 if none since reset/out
    in_collision: jax.Array      # [B, A] bool agent was in a collision at the last control step
    stats: GameStats

    @property
    def batch_size(self) -> int:
        return self.pose.shape[0]

    @property
    def num_agents(self) -> int:
        return self.pose.shape[1]


@struct.dataclass
class AgentObs:
    """Observation of every agent slot (see docs/architecture.md for the layout)."""

    local: jax.Array       # [B, A, L] entries of marladona.env.layout.LOCAL_LAYOUT
    mates: jax.Array       # [B, A, N, 4H] H steps of marladona.env.layout.NEIGHBOUR_LAYOUT, newest first
    mates_mask: jax.Array  # [B, A, N] bool
    opps: jax.Array        # [B, A, N, 4H]
    opps_mask: jax.Array   # [B, A, N] bool


@struct.dataclass
class Observation:
    """Actor and critic observations (same quantities, separate noise)."""

    actor: AgentObs
    critic: AgentObs


@struct.dataclass
class ExternalControl:
    """Agents whose motion is computed outside the environment (e.g. by the Sim2D movement model)."""

    agent_mask: jax.Array  # [B, A] bool: these agents ignore their action and do not kick
    agent_vel: jax.Array   # [B, A, 3] world-frame (vx, vy, w) imposed at every substep before the contacts
    ball_dv: jax.Array     # [B, 2] velocity change (m/s) added to the ball once, at the first substep

    @staticmethod
    def none(batch: int, num_agents: int) -> ExternalControl:
        return ExternalControl(agent_mask=jnp.zeros((batch, num_agents), bool),
                               agent_vel=jnp.zeros((batch, num_agents, 3), jnp.float32),
                               ball_dv=jnp.zeros((batch, 2), jnp.float32))
