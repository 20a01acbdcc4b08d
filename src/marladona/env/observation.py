"""Observations (the paper's Table 1) in each agent's team frame, with actor and critic noise.

Red's team frame is the point reflection of the world (:mod:`marladona.env.frames`): normalised positions,
sin / cos of the yaw and linear velocities change sign, yaw rates do not. The layout of ``AgentObs.local``
is the table :data:`LOCAL_LAYOUT` (:mod:`marladona.env.layout`): :func:`clean_observation` stacks its entries
in the table's order and the actor noise of each entry is the table's noise kind.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from marladona.config import EnvConfig
from marladona.env.frames import sincos, team_sign
from marladona.env.layout import LOCAL_LAYOUT, LOCAL_SIZE, layout_array, slice_of
from marladona.env.params import EnvParams
from marladona.env.state import AgentObs

__all__ = ["LOCAL_LAYOUT", "ObsInputs", "add_noise", "clean_observation", "slice_of", "uniform_pm1"]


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
    yaw_trig: tuple | None = None  # (sin, cos) of pose's yaw, [B, A] each, when already known (else computed)


def _neighbour_tables(config: EnvConfig) -> tuple[np.ndarray, np.ndarray]:
    """Static ``[A, M]`` slot indices of each observer's teammates and opponents."""
    m, a = config.max_team_size, config.num_agents
    team = np.arange(a) // m
    mates = team[:, None] * m + np.arange(m)[None]
    opps = (1 - team)[:, None] * m + np.arange(m)[None]
    return mates, opps


def clean_observation(x: ObsInputs, config: EnvConfig, params: EnvParams) -> AgentObs:
    """The noiseless observation of every agent slot.

    Computed batch-last (``[..., B]``) so that XLA vectorises along the batch; the neighbour choice is a
    rank-and-select over the (few) candidate slots instead of a sort, then the result is transposed to the
    batch-first layout of :class:`AgentObs`.
    """
    a, m, n = config.num_agents, config.max_team_size, config.num_neighbours
    sign = jnp.asarray(team_sign(a))[:, None]                            # [A, 1]
    hl, hw, ghw = x.hl[None], x.hw[None], x.ghw[None]                    # [1, B]
    px, py, yaw = x.pose[..., 0].T, x.pose[..., 1].T, x.pose[..., 2].T   # [A, B]
    vx, vy, w = x.vel[..., 0].T, x.vel[..., 1].T, x.vel[..., 2].T
    active = x.active.T
    # --- local --------------------------------------------------------------------------------------
    ones = jnp.ones_like(px)
    bx, by = x.ball_pos[:, 0][None], x.ball_pos[:, 1][None]
    bvx, bvy = x.ball_vel[:, 0][None], x.ball_vel[:, 1][None]
    team = np.arange(a) // m
    size = x.team_size.T.astype(jnp.float32)                            # [2, B]
    cap = params.count_cap
    own_count = jnp.minimum(size[team], cap)
    opp_count = jnp.minimum(size[1 - team], cap)
    sin_yaw, cos_yaw = sincos(yaw) if x.yaw_trig is None else (x.yaw_trig[0].T, x.yaw_trig[1].T)
    entries = {
        "position": (sign * px / hl, sign * py / hw),
        "heading": (sign * sin_yaw, sign * cos_yaw),
        "velocity": (sign * vx, sign * vy),
        "yaw_rate": (w,),
        "ball_position": (sign * bx / hl * ones, sign * by / hw * ones),
        "ball_velocity": (sign * bvx * ones, sign * bvy * ones),
        "goal_posts": (ghw / hw * ones, -ghw / hw * ones),
        "field_size": (hl / params.ref_half_length * ones, hw / params.ref_half_width * ones),
        "active": (ones,),
        "team_counts": (own_count, opp_count),
    }
    local = jnp.stack([component for entry in LOCAL_LAYOUT for component in entries[entry.name]])  # [L, A, B]
    assert local.shape[0] == LOCAL_SIZE
    local = jnp.where(active[None], local, 0.0)
    # --- neighbours ---------------------------------------------------------------------------------
    hist = jnp.concatenate([x.pose[:, None], x.pose_hist], axis=1)       # [B, H, A, 3]
    hx, hy, hth = (jnp.moveaxis(hist[..., c], 0, -1) for c in range(3))  # [H, A, B]
    sin_past, cos_past = sincos(hth[1:])                                 # hth[0] is the current yaw
    sin_h = jnp.concatenate([sin_yaw[None], sin_past])
    cos_h = jnp.concatenate([cos_yaw[None], cos_past])
    feat = jnp.stack([hx / hl, hy / hw, sin_h, cos_h], 1)                # [H, 4, A, B] (blue frame)
    feat = feat.reshape(-1, a, feat.shape[-1])                           # [4H, A, B]
    mates_tab, opps_tab = _neighbour_tables(config)

    def select(table: np.ndarray, exclude_self: bool):
        ddx = px[table] - px[:, None]                                    # [A, M, B]
        ddy = py[table] - py[:, None]
        d2 = ddx * ddx + ddy * ddy
        ok = active[table] & active[:, None]
        if exclude_self:
            ok = ok & jnp.asarray(table != np.arange(a)[:, None])[..., None]
        d2 = jnp.where(ok, d2, jnp.inf)
        # rank of candidate c among the valid candidates (ties broken by slot order)
        before = (d2[:, :, None] < d2[:, None, :]) | (
            (d2[:, :, None] == d2[:, None, :]) & jnp.asarray(np.tri(m, m, -1, bool).T)[None, :, :, None])
        rank = jnp.sum(before & ok[:, :, None], axis=1)                  # [A, M(c), B]
        pick = ok[:, None] & (rank[:, None] == jnp.arange(n)[None, :, None, None])  # [A, N, M, B]
        present = jnp.any(pick, axis=2)                                  # [A, N, B]
        cand = feat[:, table]                                            # [F, A, M, B]
        nb = jnp.sum(jnp.where(pick[None], cand[:, :, None], 0.0), axis=3)  # [F, A, N, B]
        nb = nb * sign[None, :, None]
        return jnp.transpose(nb, (3, 1, 2, 0)), jnp.transpose(present, (2, 0, 1))

    mates, mates_mask = select(mates_tab, True)
    opps, opps_mask = select(opps_tab, False)
    return AgentObs(local=jnp.transpose(local, (2, 1, 0)), mates=mates, mates_mask=mates_mask, opps=opps,
                    opps_mask=opps_mask)


_LOCAL_NOISE_KIND = layout_array(LOCAL_LAYOUT, "noise")


def _fmix32(h: jax.Array) -> jax.Array:
    """MurmurHash3's 32-bit finaliser (a bijective avalanche mix)."""
    h = h ^ (h >> 16)
    h = h * jnp.uint32(0x85EBCA6B)
    h = h ^ (h >> 13)
    h = h * jnp.uint32(0xC2B2AE35)
    return h ^ (h >> 16)


def uniform_pm1(keys: jax.Array, shape: tuple[int, ...]) -> jax.Array:
    """``[B, *shape]`` uniform noise in [-1, 1): one threefry draw per game seeds a counter-based hash.

    Observation noise needs millions of numbers per step; the per-game key keeps games independent and
    reproducible while the hash keeps the cost at a few integer operations per number."""
    seed = jax.vmap(lambda k: jax.random.bits(k, (2,), jnp.uint32))(keys)          # [B, 2]
    count = int(np.prod(shape))
    ctr = jnp.arange(count, dtype=jnp.uint32)[None]
    h = _fmix32(ctr * jnp.uint32(0x9E3779B9) + seed[:, :1])
    h = _fmix32(h ^ seed[:, 1:])
    u = (h >> 8).astype(jnp.float32) * (2.0 / (1 << 24)) - 1.0
    return u.reshape((keys.shape[0],) + tuple(shape))


def add_noise(obs: AgentObs, active: jax.Array, key: jax.Array, pos_amp, vel_amp) -> AgentObs:
    """Uniform noise of amplitude ``pos_amp`` on positions / sin / cos and ``vel_amp`` on velocities; field info
    and counts are exact. Absent neighbours and inactive slots (``active [B, A]`` False) stay exactly zero.
    ``key``: one key per game ``[B]``. With both amplitudes zero (the critic's default) nothing is drawn."""
    if isinstance(pos_amp, (int, float)) and isinstance(vel_amp, (int, float)):
        return obs if pos_amp == 0 and vel_amp == 0 else _noisy(obs, active, key, pos_amp, vel_amp)
    silent = (jnp.asarray(pos_amp) == 0) & (jnp.asarray(vel_amp) == 0)
    return jax.lax.cond(silent, lambda: obs, lambda: _noisy(obs, active, key, pos_amp, vel_amp))


def _noisy(obs: AgentObs, active: jax.Array, key: jax.Array, pos_amp, vel_amp) -> AgentObs:
    amp = jnp.where(_LOCAL_NOISE_KIND == "position", pos_amp,
                    jnp.where(_LOCAL_NOISE_KIND == "velocity", vel_amp, 0.0))
    n_local = int(np.prod(obs.local.shape[1:]))
    n_nb = int(np.prod(obs.mates.shape[1:]))
    u = uniform_pm1(key, (n_local + 2 * n_nb,))
    u_local = u[:, :n_local].reshape(obs.local.shape)
    u_mates = u[:, n_local:n_local + n_nb].reshape(obs.mates.shape)
    u_opps = u[:, n_local + n_nb:].reshape(obs.opps.shape)
    local = obs.local + jnp.where(active[..., None], u_local * amp, 0.0)
    mates = obs.mates + jnp.where(obs.mates_mask[..., None], u_mates * pos_amp, 0.0)
    opps = obs.opps + jnp.where(obs.opps_mask[..., None], u_opps * pos_amp, 0.0)
    return obs.replace(local=local, mates=mates, opps=opps)
