"""The critic's value as a heat map over the field (the paper's Fig. 4).

:func:`value_map` evaluates one agent's critic value on a ``resolution x resolution`` grid of the field for a
fixed scene, varying either the ball's position (``over="ball"``, every player held fixed) or that agent's own
position (``over="agent"``, the ball and the others held fixed). :func:`value_figure` draws it with the scene:
blue and red dots, the ball in white, a black ring around the agent the map belongs to.
"""

from __future__ import annotations

import functools
import os
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from marladona.env.params import EnvParams
from marladona.env.soccer import SoccerEnv
from marladona.policy.gee import ActorCritic
from marladona.viz.topdown import draw_field, draw_frame, plt, save_figure

RESOLUTION = 80
"""Grid points per axis of the paper's heat maps."""


@functools.partial(jax.jit, static_argnames=("env", "network", "over"))
def _values(params: Any, env_params: EnvParams, pose: jax.Array, ball: jax.Array, team_size: jax.Array,
            field_level: jax.Array, gx: jax.Array, gy: jax.Array, agent: jax.Array, *, env: SoccerEnv,
            network: ActorCritic, over: str) -> jax.Array:
    g = gx.shape[0]
    poses = jnp.broadcast_to(pose, (g,) + pose.shape)
    balls = jnp.broadcast_to(ball, (g, 2))
    if over == "ball":
        balls = jnp.stack([gx, gy], -1)
    else:
        poses = poses.at[:, agent, 0].set(gx).at[:, agent, 1].set(gy)
    state = env.make_state(poses, balls, jnp.broadcast_to(team_size, (g, 2)), field_level=field_level,
                           params=env_params)
    obs = env.observe(jax.random.split(jax.random.PRNGKey(0), g), state, env_params).critic
    obs = jax.tree.map(lambda x: jnp.take(x, agent, axis=1), obs)
    return network.value(params, obs)


def value_map(params: Any, network: ActorCritic, env: SoccerEnv, env_params: EnvParams, pose: np.ndarray,
              ball: np.ndarray, team_size: tuple[int, int], *, agent: int = 0, over: str = "ball",
              field_level: int | None = None, resolution: int = RESOLUTION) -> np.ndarray:
    """``[resolution, resolution]`` critic values of agent slot ``agent`` (rows: y from -half width up; columns:
    x from -half length), the ball (``over="ball"``) or the agent itself (``over="agent"``) placed at each
    grid point inside the field lines. ``pose [A, 3]`` and ``ball [2]`` are the fixed scene (world frame)."""
    if over not in ("ball", "agent"):
        raise ValueError(f"over={over!r} must be 'ball' or 'agent'")
    if not 0 <= agent < env.num_agents:
        raise ValueError(f"agent={agent} is out of range; allowed 0..{env.num_agents - 1}")
    level = env_params.field_level_max if field_level is None else field_level
    hl, hw, _ = (float(v) for v in env.geometry(jnp.asarray(level), env_params))
    xs, ys = grid_axes(hl, hw, resolution)
    gx, gy = np.meshgrid(xs, ys)
    noiseless = env_params.replace(noise_pos_critic=0.0, noise_vel_critic=0.0)
    v = _values(params, noiseless, jnp.asarray(pose, jnp.float32), jnp.asarray(ball, jnp.float32),
                jnp.asarray(team_size, jnp.int32), jnp.asarray(level, jnp.int32),
                jnp.asarray(gx.ravel(), jnp.float32), jnp.asarray(gy.ravel(), jnp.float32),
                jnp.asarray(agent, jnp.int32), env=env, network=network, over=over)
    return np.asarray(v).reshape(resolution, resolution)


def grid_axes(hl: float, hw: float, resolution: int = RESOLUTION) -> tuple[np.ndarray, np.ndarray]:
    """Cell centres along x and y of a ``resolution``-point grid over the field inside the lines."""
    if resolution < 2:
        raise ValueError(f"resolution={resolution} is out of range; allowed >= 2")
    edge_x, edge_y = np.linspace(-hl, hl, resolution + 1), np.linspace(-hw, hw, resolution + 1)
    return 0.5 * (edge_x[1:] + edge_x[:-1]), 0.5 * (edge_y[1:] + edge_y[:-1])


def value_figure(path: str | os.PathLike, values: np.ndarray, pose: np.ndarray, ball: np.ndarray,
                 active: np.ndarray, field: tuple[float, float, float], params: EnvParams, agent: int,
                 title: str = "") -> str:
    """The heat map under the scene (blue high, red low), a black ring around ``agent``; writes ``path``."""
    hl, hw, ghw = field
    fig, ax = plt.subplots(figsize=(8, 8 * (hw + params.wall_margin) / (hl + params.wall_margin) + 0.4), dpi=100)
    draw_field(ax, hl, hw, ghw, params)
    im = ax.imshow(values, extent=(-hl, hl, -hw, hw), origin="lower", cmap="RdBu", alpha=0.85, zorder=2,
                   interpolation="nearest")
    draw_frame(ax, np.asarray(pose), np.asarray(active), np.asarray(ball), params)
    from matplotlib.patches import Circle

    ax.add_patch(Circle(tuple(pose[agent, :2]), 2.2 * params.agent_radius, fill=False, edgecolor="black",
                        linewidth=2.0, zorder=9))
    fig.colorbar(im, ax=ax, shrink=0.7, label="critic value")
    if title:
        ax.set_title(title)
    fig.tight_layout()
    return save_figure(fig, [path])[0]
