"""Frames and symmetries of the field; one pure function each, used everywhere they are needed.

* **Team frame.** Blue sees the world frame (it defends -x). Red sees the point reflection of the world
  ``(x, y, yaw) -> (-x, -y, yaw + pi)``, so every agent's own goal is at -x. A point reflection is a rotation by
  pi: velocities flip sign, yaw rates keep theirs (the public code negates red's yaw rate; we do not).
* **Side swap.** :func:`swap_sides` exchanges the teams of a state and point-reflects the world; red's view of
  the swapped state equals blue's view of the original (tested).
* **y-mirror.** The field is symmetric under ``y -> -y``; :func:`mirror_obs_y` and :func:`mirror_actions_y` map
  observations and actions to their mirror images, for data augmentation.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from marladona.env.state import AgentObs, GameState


def wrap_angle(a: jax.Array) -> jax.Array:
    """Wrap angles to [-pi, pi] (floor-based: cheaper than a float modulo, which needs a sign fix-up)."""
    return a - (2 * jnp.pi) * jnp.floor((a + jnp.pi) * (0.5 / jnp.pi))


def team_sign(num_agents: int) -> np.ndarray:
    """``[A]`` float: +1 for blue slots, -1 for red slots."""
    m = num_agents // 2
    return np.concatenate([np.ones(m, np.float32), -np.ones(m, np.float32)])


def to_team_frame(xy: jax.Array, sign: jax.Array) -> jax.Array:
    """World-frame positions or velocities ``[..., 2]`` into the team frame (``sign`` = +1 blue, -1 red,
    broadcastable to ``xy[..., 0]``). The transform is its own inverse."""
    return xy * sign[..., None]


def yaw_to_team_frame(yaw: jax.Array, sign: jax.Array) -> jax.Array:
    """World yaw into the team frame: red adds pi."""
    return wrap_angle(yaw + jnp.where(sign < 0, jnp.pi, 0.0))


def swap_sides(state: GameState) -> GameState:
    """Exchange blue and red slots and point-reflect the world (positions, velocities, yaw, ball)."""
    m = state.num_agents // 2

    def swap_agents(x: jax.Array, axis: int) -> jax.Array:
        return jnp.concatenate([jax.lax.slice_in_dim(x, m, 2 * m, axis=axis),
                                jax.lax.slice_in_dim(x, 0, m, axis=axis)], axis=axis)

    def reflect_pose(p: jax.Array) -> jax.Array:
        return jnp.stack([-p[..., 0], -p[..., 1], wrap_angle(p[..., 2] + jnp.pi)], axis=-1)

    def reflect_vel(v: jax.Array) -> jax.Array:
        return jnp.stack([-v[..., 0], -v[..., 1], v[..., 2]], axis=-1)

    def swap_team_axis(x: jax.Array) -> jax.Array:
        return x[..., ::-1]

    s = state.stats
    stats = s.replace(score=swap_team_axis(s.score), passes=swap_team_axis(s.passes),
                      ownership_losses=swap_team_axis(s.ownership_losses),
                      collisions=swap_team_axis(s.collisions), owned_steps=swap_team_axis(s.owned_steps))

    def swap_slot(idx: jax.Array) -> jax.Array:
        return jnp.where(idx < 0, idx, (idx + m) % (2 * m))

    return state.replace(
        pose=reflect_pose(swap_agents(state.pose, 1)),
        vel=reflect_vel(swap_agents(state.vel, 1)),
        ball_pos=-state.ball_pos,
        ball_vel=-state.ball_vel,
        active=swap_agents(state.active, 1),
        team_size=swap_team_axis(state.team_size),
        pose_hist=reflect_pose(swap_agents(state.pose_hist, 2)),
        owner=swap_slot(state.owner),
        last_owner=swap_slot(state.last_owner),
        in_collision=swap_agents(state.in_collision, 1),
        stats=stats,
    )


# Sign patterns of the y-mirror. Local obs: pose (x, y, sin, cos), vel (vx, vy, w), ball (x, y), ball vel
# (vx, vy), field info (symmetric, unchanged), counts (unchanged).
LOCAL_MIRROR_SIGN = np.array([1, -1, -1, 1, 1, -1, -1, 1, -1, 1, -1, 1, 1, 1, 1, 1, 1, 1], np.float32)
NEIGHBOUR_MIRROR_SIGN = np.array([1, -1, -1, 1], np.float32)  # per history step: x, y, sin, cos
ACTION_MIRROR_SIGN = np.array([1, -1, -1, 1, -1], np.float32)  # vx, vy, w, kx, ky


def mirror_obs_y(obs: AgentObs) -> AgentObs:
    """The observation of the y-mirrored world (the neighbour order is unchanged: distances are invariant)."""
    history = obs.mates.shape[-1] // 4
    nb_sign = jnp.asarray(np.tile(NEIGHBOUR_MIRROR_SIGN, history))
    return obs.replace(local=obs.local * jnp.asarray(LOCAL_MIRROR_SIGN), mates=obs.mates * nb_sign,
                       opps=obs.opps * nb_sign)


def mirror_actions_y(actions: jax.Array) -> jax.Array:
    """Actions ``[..., 5]`` of the y-mirrored world."""
    return actions * jnp.asarray(ACTION_MIRROR_SIGN)
