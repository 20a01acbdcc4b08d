"""Observations (the paper's Table 1) in each agent's team frame, with actor and critic noise.

Red's team frame is the point reflection of the world (:mod:`marladona.env.frames`): normalised positions,
sin / cos of the yaw and linear velocities change sign, yaw rates do not. Layout: docs/architecture.md.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from marladona.config import EnvConfig
from marladona.env.frames import team_sign
from marladona.env.params import EnvParams
from marladona.env.state import LOCAL_OBS_DIM, AgentObs


class ObsInputs(NamedTuple):
    """World-frame quantities the observation is computed from (batch-first)."""

    pose: jax.Array       # [B, A, 3]
    vel: jax.Array        # [B, A, 3]
    pose_hist: jax.Array  # [B, H-1, A, 3]
    ball_pos: jax.Array   # [B, 2]
    ball_vel: jax.Array   # [B, 2]
    active: jax.Array     # [B, A]
    team_size: jax.Array  # [B, 2]
    hl: jax.Array         # [B]
    hw: jax.Array         # [B]
    ghw: jax.Array        # [B]


def _neighbour_tables(config: EnvConfig) -> tuple[np.ndarray, np.ndarray]:
    """Static ``[A, M]`` slot indices of each observer's teammates and opponents."""
    m, a = config.max_team_size, config.num_agents
    team = np.arange(a) // m
    mates = team[:, None] * m + np.arange(m)[None]
    opps = (1 - team)[:, None] * m + np.arange(m)[None]
    return mates, opps


def clean_observation(x: ObsInputs, config: EnvConfig, params: EnvParams) -> AgentObs:
    """The noiseless observation of every agent slot."""
    a, m, n = config.num_agents, config.max_team_size, config.num_neighbours
    sign = jnp.asarray(team_sign(a))                                    # [A]
    hl, hw, ghw = x.hl[:, None], x.hw[:, None], x.ghw[:, None]           # [B, 1]
    px, py, yaw = x.pose[..., 0], x.pose[..., 1], x.pose[..., 2]
    s_yaw, c_yaw = jnp.sin(yaw), jnp.cos(yaw)
    # --- local --------------------------------------------------------------------------------------
    bx, by = x.ball_pos[:, 0:1], x.ball_pos[:, 1:2]
    team = np.arange(a) // m
    own_count = jnp.minimum(x.team_size[:, team], params.count_cap).astype(jnp.float32)
    opp_count = jnp.minimum(x.team_size[:, 1 - team], params.count_cap).astype(jnp.float32)
    ones = jnp.ones_like(px)
    field = [ghw / hw * ones, -ghw / hw * ones, hl / params.ref_half_length * ones,
             hw / params.ref_half_width * ones, ones]
    local = jnp.stack([
        sign * px / hl, sign * py / hw, sign * s_yaw, sign * c_yaw,
        sign * x.vel[..., 0], sign * x.vel[..., 1], x.vel[..., 2],
        sign * bx / hl * ones, sign * by / hw * ones,
        sign * x.ball_vel[:, 0:1] * ones, sign * x.ball_vel[:, 1:2] * ones,
        *field, own_count, opp_count,
    ], axis=-1)
    assert local.shape[-1] == LOCAL_OBS_DIM
    local = jnp.where(x.active[..., None], local, 0.0)
    # --- neighbours ---------------------------------------------------------------------------------
    hist = jnp.concatenate([x.pose[:, None], x.pose_hist], axis=1)       # [B, H, A, 3]
    feat = jnp.stack([hist[..., 0] / hl[:, None], hist[..., 1] / hw[:, None],
                      jnp.sin(hist[..., 2]), jnp.cos(hist[..., 2])], axis=-1)   # [B, H, A, 4] blue frame
    feat = jnp.moveaxis(feat, 1, 2).reshape(feat.shape[0], a, -1)        # [B, A, 4H]
    d = jnp.linalg.norm(x.pose[:, :, None, :2] - x.pose[:, None, :, :2], axis=-1)   # [B, A, A]
    mates_tab, opps_tab = _neighbour_tables(config)
    rows = np.arange(a)[:, None]
    k = min(n, m)

    def select(table: np.ndarray, exclude_self: bool):
        dist = d[:, rows, table]                                          # [B, A, M]
        ok = x.active[:, table] & x.active[:, :, None]
        if exclude_self:
            ok = ok & jnp.asarray(table != rows)[None]
        neg = jnp.where(ok, -dist, -jnp.inf)
        top, order = jax.lax.top_k(neg, k)                               # [B, A, k]
        present = jnp.isfinite(top)
        slots = jnp.asarray(table)[rows, order]                          # [B, A, k] global slots
        nb = jax.vmap(lambda f, g: f[g])(feat, slots)                    # [B, A, k, 4H]
        nb = nb * sign[None, :, None, None]
        nb = jnp.where(present[..., None], nb, 0.0)
        if k < n:
            nb = jnp.pad(nb, ((0, 0), (0, 0), (0, n - k), (0, 0)))
            present = jnp.pad(present, ((0, 0), (0, 0), (0, n - k)))
        return nb, present

    mates, mates_mask = select(mates_tab, True)
    opps, opps_mask = select(opps_tab, False)
    return AgentObs(local=local, mates=mates, mates_mask=mates_mask, opps=opps, opps_mask=opps_mask)


_POS, _VEL = 0, 1
_LOCAL_NOISE_KIND = np.array([_POS] * 4 + [_VEL] * 3 + [_POS] * 2 + [_VEL] * 2 + [-1] * 7)


def add_noise(obs: AgentObs, active: jax.Array, key: jax.Array, pos_amp, vel_amp) -> AgentObs:
    """Uniform noise of amplitude ``pos_amp`` on positions / sin / cos and ``vel_amp`` on velocities; field info
    and counts are exact. Absent neighbours and inactive slots (``active [B, A]`` False) stay exactly zero.
    ``key``: one key per game ``[B]``."""
    amp = jnp.where(_LOCAL_NOISE_KIND == _POS, pos_amp, jnp.where(_LOCAL_NOISE_KIND == _VEL, vel_amp, 0.0))

    def draw(k):
        k1, k2, k3 = jax.random.split(k, 3)
        return (jax.random.uniform(k1, obs.local.shape[1:], minval=-1.0, maxval=1.0),
                jax.random.uniform(k2, obs.mates.shape[1:], minval=-1.0, maxval=1.0),
                jax.random.uniform(k3, obs.opps.shape[1:], minval=-1.0, maxval=1.0))

    u_local, u_mates, u_opps = jax.vmap(draw)(key)
    local = obs.local + jnp.where(active[..., None], u_local * amp, 0.0)
    mates = obs.mates + jnp.where(obs.mates_mask[..., None], u_mates * pos_amp, 0.0)
    opps = obs.opps + jnp.where(obs.opps_mask[..., None], u_opps * pos_amp, 0.0)
    return obs.replace(local=local, mates=mates, opps=opps)
