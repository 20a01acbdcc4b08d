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

from marladona.env.layout import ACTION_LAYOUT, LOCAL_LAYOUT, NEIGHBOUR_LAYOUT, NEIGHBOUR_STEP_SIZE, layout_array
from marladona.env.state import AgentObs, GameState


def wrap_angle(a: jax.Array) -> jax.Array:
    """Wrap angles to [-pi, pi] (floor-based: cheaper than a float modulo, which needs a sign fix-up)."""
    return a - (2 * jnp.pi) * jnp.floor((a + jnp.pi) * (0.5 / jnp.pi))


# Cody-Waite split of pi/2 (the first part has 8 significant bits, so k * part is exact for |k| < 2^16) and the
# minimax polynomials of single-precision sin and cos on [-pi/4, pi/4] (Cephes sinf / cosf).
_PIO2 = (1.5703125, 4.837512969970703125e-4, 7.54978995489188216e-8)
_SIN = (-1.9515295891e-4, 8.3321608736e-3, -1.6666654611e-1)
_COS = (2.443315711809948e-5, -1.388731625493765e-3, 4.166664568298827e-2)


def sincos(a: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``(sin a, cos a)`` in single precision, within 1e-7 of the exact values for ``|a| < 1e4`` (tested;
    XLA's own are within 4e-8).

    Written with multiply-adds and one rounding so that XLA vectorises it: on a CPU, XLA's own ``sin`` and
    ``cos`` cost many additions per element (figures in docs/performance.md). The angle is reduced to ``r`` in
    [-pi/4, pi/4] around the nearest multiple ``k`` of pi/2; the quadrant ``k mod 4`` then picks and signs the
    two polynomials."""
    a = jnp.asarray(a, jnp.float32)
    k = jnp.round(a * np.float32(2.0 / np.pi))
    r = ((a - k * _PIO2[0]) - k * _PIO2[1]) - k * _PIO2[2]
    z = r * r
    s = ((_SIN[0] * z + _SIN[1]) * z + _SIN[2]) * z * r + r
    c = ((_COS[0] * z + _COS[1]) * z + _COS[2]) * z * z - 0.5 * z + 1.0
    q = k - 4.0 * jnp.floor(k * 0.25)                         # k mod 4, in {0, 1, 2, 3}
    swap = (q == 1.0) | (q == 3.0)
    sin = jnp.where(swap, c, s)
    cos = jnp.where(swap, s, c)
    return jnp.where(q >= 2.0, -sin, sin), jnp.where((q == 1.0) | (q == 2.0), -cos, cos)


_ATAN = (8.05374449538e-2, -1.38776856032e-1, 1.99777106478e-1, -3.33329491539e-1)   # Cephes atanf
_TAN_PI_8 = 0.4142135623730950


def arctan2(y: jax.Array, x: jax.Array) -> jax.Array:
    """``atan2(y, x)`` in single precision, within 3e-7 rad of the exact value (tested), and 0 at the origin.

    Multiply-adds and selects, for the reason given in :func:`sincos` (XLA's own ``atan2`` costs more still).
    ``|y| / |x|`` or its inverse, whichever is at most 1, is reduced once more around 1 (``(t - 1) / (t + 1)``,
    offset pi/4) above tan(pi/8); the octant then restores the angle."""
    ax, ay = jnp.abs(x), jnp.abs(y)
    hi, lo = jnp.maximum(ax, ay), jnp.minimum(ax, ay)
    t = lo / jnp.where(hi > 0, hi, 1.0)                          # in [0, 1]
    big = t > _TAN_PI_8
    u = jnp.where(big, (t - 1.0) / (t + 1.0), t)
    z = u * u
    r = (((_ATAN[0] * z + _ATAN[1]) * z + _ATAN[2]) * z + _ATAN[3]) * z * u + u
    r = jnp.where(big, r + 0.25 * np.pi, r)
    r = jnp.where(ay > ax, 0.5 * np.pi - r, r)
    r = jnp.where(x < 0, np.pi - r, r)
    return jnp.where(y < 0, -r, r)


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
                      collisions=swap_team_axis(s.collisions), owned_steps=swap_team_axis(s.owned_steps),
                      catches=swap_team_axis(s.catches))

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


# Sign patterns of the y-mirror, from the layout tables.
LOCAL_MIRROR_SIGN = layout_array(LOCAL_LAYOUT, "mirror")
NEIGHBOUR_MIRROR_SIGN = layout_array(NEIGHBOUR_LAYOUT, "mirror")  # per history step
ACTION_MIRROR_SIGN = layout_array(ACTION_LAYOUT, "mirror")


def mirror_obs_y(obs: AgentObs) -> AgentObs:
    """The observation of the y-mirrored world (the neighbour order is unchanged: distances are invariant)."""
    history = obs.mates.shape[-1] // NEIGHBOUR_STEP_SIZE
    nb_sign = jnp.asarray(np.tile(NEIGHBOUR_MIRROR_SIGN, history))
    return obs.replace(local=obs.local * jnp.asarray(LOCAL_MIRROR_SIGN), mates=obs.mates * nb_sign,
                       opps=obs.opps * nb_sign)


def mirror_actions_y(actions: jax.Array) -> jax.Array:
    """Actions ``[..., ACTION_SIZE]`` of the y-mirrored world."""
    return actions * jnp.asarray(ACTION_MIRROR_SIGN)
