"""Planar rigid-body physics of the soccer game, one substep at a time.

Layout: structure of arrays with the batch as the **last** axis (``[A, B]`` per agent component, ``[B]`` for the
ball, pairwise terms ``[N, N, B]``), so that XLA vectorises along the batch on CPU.

One substep (``dt``):

1. Actuation. The velocity controller of every active agent applies a body-frame force
   ``force_gain * (v_cmd - v)`` and a torque ``torque_gain * (w_cmd - w)``. Agents under external control get their
   velocity imposed instead. Agents whose kickable area holds the ball push it with
   ``kick_gain * (v_kick - v_ball)`` (summed over kickers). Velocities are integrated (explicit Euler).
2. Rolling resistance: the ball's velocity decays at rate ``ball_damping`` (exact exponential).
3. Contacts: disc-disc (agents and ball), disc-wall and disc-post, solved as rigid contacts on the velocity level
   by projected Jacobi iterations with accumulated impulses: non-penetration (speculative for approaching
   bodies, a Baumgarte bias for residual penetration beyond ``contact_slop``), restitution and Coulomb friction
   (with the agents' spin). Positions are never teleported.
4. Positions and yaw are integrated with the new velocities (semi-implicit Euler).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from marladona.env.frames import sincos, wrap_angle
from marladona.env.params import EnvParams

SPECULATIVE_MARGIN = 0.05
"""Contacts closer than this (m) enter the solver (speculative contacts; far larger than one substep's travel)."""


class Bodies(NamedTuple):
    """Physics state in batch-last layout."""

    x: jax.Array    # [A, B]
    y: jax.Array    # [A, B]
    th: jax.Array   # [A, B]
    vx: jax.Array   # [A, B]
    vy: jax.Array   # [A, B]
    w: jax.Array    # [A, B]
    bx: jax.Array   # [B]
    by: jax.Array   # [B]
    bvx: jax.Array  # [B]
    bvy: jax.Array  # [B]
    sin: jax.Array | None = None  # [A, B] sin(th), cos(th): carried through the substeps of a control step
    cos: jax.Array | None = None  # (computed from th when None; see :func:`substep`)


class Geometry(NamedTuple):
    """Per-game field geometry, batch-last."""

    hl: jax.Array   # [B] half field length
    hw: jax.Array   # [B] half field width
    ghw: jax.Array  # [B] half goal width (post centres at y = +-ghw)


class Commands(NamedTuple):
    """Per-agent commands for one control step, batch-last."""

    vx: jax.Array      # [A, B] body-frame forward velocity command (m/s)
    vy: jax.Array      # [A, B] body-frame lateral velocity command (m/s)
    w: jax.Array       # [A, B] yaw-rate command (rad/s)
    kx: jax.Array      # [A, B] body-frame ball velocity command (m/s)
    ky: jax.Array      # [A, B]
    ext: jax.Array     # [A, B] bool: externally driven agents
    ext_vx: jax.Array  # [A, B] imposed world-frame velocity of external agents
    ext_vy: jax.Array  # [A, B]
    ext_w: jax.Array   # [A, B]


def kickable(bodies: Bodies, active: jax.Array, params: EnvParams) -> jax.Array:
    """``[A, B]`` bool: the ball centre lies in the agent's kickable area (front, within ``kick_radius``,
    within ``kick_half_width`` laterally)."""
    s, c = sincos(bodies.th)
    return _kickable(bodies, c, s, active, params)


def _kickable(bodies: Bodies, c: jax.Array, s: jax.Array, active: jax.Array, params: EnvParams) -> jax.Array:
    """:func:`kickable` given the agents' ``cos`` and ``sin`` of yaw ``c``, ``s`` (computed once per substep)."""
    dx = bodies.bx[None] - bodies.x
    dy = bodies.by[None] - bodies.y
    xb = c * dx + s * dy
    yb = -s * dx + c * dy
    return active & (dx * dx + dy * dy < params.kick_radius ** 2) & (xb > 0) & (jnp.abs(yb) < params.kick_half_width)


def with_trig(b: Bodies) -> Bodies:
    """``b`` with ``sin`` / ``cos`` of the yaw filled in (computed from ``th`` if absent)."""
    if b.sin is not None and b.cos is not None:
        return b
    s, c = sincos(b.th)
    return b._replace(sin=s, cos=c)


def _actuate(b: Bodies, cmd: Commands, active: jax.Array, ball_damping: jax.Array, params: EnvParams) -> Bodies:
    dt = params.dt
    s, c = b.sin, b.cos
    # World-frame velocity command; the body-frame P controller equals k * (R v_cmd - v) in the world frame.
    cvx = c * cmd.vx - s * cmd.vy
    cvy = s * cmd.vx + c * cmd.vy
    a_lin = params.force_gain / params.agent_mass * dt
    a_rot = params.torque_gain / params.agent_inertia * dt
    vx = b.vx + a_lin * (cvx - b.vx)
    vy = b.vy + a_lin * (cvy - b.vy)
    w = b.w + a_rot * (cmd.w - b.w)
    vx = jnp.where(cmd.ext, cmd.ext_vx, vx)
    vy = jnp.where(cmd.ext, cmd.ext_vy, vy)
    w = jnp.where(cmd.ext, cmd.ext_w, w)
    vx = jnp.where(active, vx, 0.0)
    vy = jnp.where(active, vy, 0.0)
    w = jnp.where(active, w, 0.0)
    # Kick: force toward the commanded ball velocity while the ball is kickable.
    kick = _kickable(b, c, s, active & ~cmd.ext, params)
    kvx = c * cmd.kx - s * cmd.ky
    kvy = s * cmd.kx + c * cmd.ky
    gain = params.kick_gain / params.ball_mass * dt
    fx = jnp.sum(jnp.where(kick, kvx - b.bvx[None], 0.0), axis=0)
    fy = jnp.sum(jnp.where(kick, kvy - b.bvy[None], 0.0), axis=0)
    decay = jnp.exp(-ball_damping * dt)
    bvx = (b.bvx + gain * fx) * decay
    bvy = (b.bvy + gain * fy) * decay
    return b._replace(vx=vx, vy=vy, w=w, bvx=bvx, bvy=bvy)


def _pair_tables(n_bodies: int):
    """Static pair list ``(i, j)``, i < j, and the signed incidence matrix ``[N, P]`` (+1 on j, -1 on i)."""
    i, j = np.triu_indices(n_bodies, 1)
    inc = np.zeros((n_bodies, len(i)), np.float32)
    inc[j, np.arange(len(i))] = 1.0
    inc[i, np.arange(len(i))] = -1.0
    return i, j, inc


def _solve_contacts(b: Bodies, active: jax.Array, geo: Geometry, params: EnvParams,
                    iterations: int) -> Bodies:
    """Projected Jacobi iterations over all contacts; returns bodies with contact-corrected velocities.

    Disc-disc contacts are enumerated once per unordered pair (``[P, B]``); every disc also meets its nearest
    side wall, its nearest end wall and its nearest goal post (``[3, N, B]``): the others cannot be touched."""
    num_a, batch = b.x.shape
    n_bodies = num_a + 1
    # Stack agents and ball: [N, B].
    px = jnp.concatenate([b.x, b.bx[None]], 0)
    py = jnp.concatenate([b.y, b.by[None]], 0)
    vx = jnp.concatenate([b.vx, b.bvx[None]], 0)
    vy = jnp.concatenate([b.vy, b.bvy[None]], 0)
    w = jnp.concatenate([b.w, jnp.zeros((1, batch), b.w.dtype)], 0)
    act = jnp.concatenate([active, jnp.ones((1, batch), bool)], 0)
    is_ball = np.arange(n_bodies) == num_a                                             # [N] static
    radius = jnp.where(jnp.asarray(is_ball), params.ball_radius, params.agent_radius)[:, None]  # [N, 1]
    # Inverse inertias are constants per body type (inactive bodies have no contacts at all); so are the inverse
    # masses, but for the ball's while it is squeezed (below).
    inv_i = jnp.where(jnp.asarray(is_ball), 0.0, 1.0 / params.agent_inertia)[:, None]     # ball: no spin
    dt = params.dt

    # ---- disc-disc contacts [P, B]; n points from i to j ---------------------------------------------
    pi, pj, inc_np = _pair_tables(n_bodies)
    inc = jnp.asarray(inc_np)
    inc_abs = jnp.asarray(np.abs(inc_np))
    dx = px[pj] - px[pi]
    dy = py[pj] - py[pi]
    d2 = dx * dx + dy * dy + 1e-12
    inv_dist = jax.lax.rsqrt(d2)
    dist = d2 * inv_dist
    nx, ny = dx * inv_dist, dy * inv_dist
    ri, rj = radius[pi], radius[pj]
    sep = dist - (ri + rj)
    pair = act[pi] & act[pj] & (sep < SPECULATIVE_MARGIN)
    ball_pair = jnp.asarray(is_ball[pi] | is_ball[pj])[:, None]
    rest = jnp.where(ball_pair, params.restitution_agent_ball, params.restitution_agent_agent)
    mu = jnp.where(ball_pair, params.friction_ball, params.friction_agent_agent)
    vn0 = (vx[pj] - vx[pi]) * nx + (vy[pj] - vy[pi]) * ny
    target = _normal_target(sep, vn0, rest, params)

    # ---- static contacts [3, N, B]: nearest end wall, side wall, goal post; n from obstacle into body ----
    sx = jnp.where(px >= 0, 1.0, -1.0)
    sy = jnp.where(py >= 0, 1.0, -1.0)
    wall_x = (geo.hl + params.wall_margin)[None]
    wall_y = (geo.hw + params.wall_margin)[None]
    pdx = px - sx * geo.hl[None]
    pdy = py - sy * geo.ghw[None]
    pd2 = pdx * pdx + pdy * pdy + 1e-12
    inv_pdist = jax.lax.rsqrt(pd2)
    pdist = pd2 * inv_pdist
    zeros = jnp.zeros_like(px)
    s_nx = jnp.stack([-sx, zeros, pdx * inv_pdist])
    s_ny = jnp.stack([zeros, -sy, pdy * inv_pdist])
    s_sep = jnp.stack([wall_x - sx * px - radius, wall_y - sy * py - radius, pdist - radius - params.post_radius])
    s_act = act[None] & (s_sep < SPECULATIVE_MARGIN)
    s_mu = jnp.where(jnp.asarray(is_ball), params.friction_ball, params.friction_static)[None, :, None]
    s_vn0 = vx[None] * s_nx + vy[None] * s_ny
    s_target = _normal_target(s_sep, s_vn0, params.restitution_static, params)

    # ---- the squeezed ball: a rigid spacer -----------------------------------------------------------
    # A Jacobi sweep passes momentum through a body at most at that body's mass, so heavy agents pushing on
    # the light ball from two sides (or against a wall) would overrun it. While two or more of the ball's
    # contacts are touching or close within this substep, the solver gives it ``ball_coupled_mass``.
    ball_row = pj == num_a                                                                # [P] static
    closing = lambda gap, vn: gap + dt * jnp.minimum(vn, 0.0) < params.contact_slop
    touches = (jnp.sum((pair & closing(sep, vn0))[ball_row], axis=0)
               + jnp.sum((s_act & closing(s_sep, s_vn0))[:, num_a], axis=0))               # [B]
    m_ball = jnp.where(touches >= 2, params.ball_coupled_mass, params.ball_mass)            # [B]
    inv_m_ball = 1.0 / m_ball
    inv_m = jnp.concatenate([jnp.full((num_a, batch), 1.0 / params.agent_mass), inv_m_ball[None]], 0)  # [N, B]
    # Effective masses: constants for agent pairs, one value per game for the ball's rows (no [P, B] division).
    inv_ma, r2i = 1.0 / params.agent_mass, params.agent_radius ** 2 / params.agent_inertia
    is_ball_row = jnp.asarray(ball_row)[:, None]                                           # [P, 1]
    inv_kn = jnp.where(is_ball_row, (1.0 / (inv_ma + inv_m_ball))[None], 1.0 / (2.0 * inv_ma))      # [P, B]
    inv_kt = jnp.where(is_ball_row, (1.0 / (inv_ma + inv_m_ball + r2i))[None], 1.0 / (2.0 * inv_ma + 2.0 * r2i))
    agent_kt = 1.0 / (inv_ma + r2i)
    s_inv_kn = jnp.concatenate([jnp.full((num_a, batch), params.agent_mass), m_ball[None]], 0)[None]   # [1, N, B]
    s_inv_kt = jnp.concatenate([jnp.full((num_a, batch), agent_kt), m_ball[None]], 0)[None]

    def body(_, carry):
        vx, vy, w, lam, mu_acc, s_lam, s_mu_acc = carry
        # disc-disc
        rvx = vx[pj] - vx[pi]
        rvy = vy[pj] - vy[pi]
        vn = rvx * nx + rvy * ny
        lam_new = jnp.where(pair, jnp.maximum(lam + (target - vn) * inv_kn, 0.0), 0.0)
        d_lam = lam_new - lam
        # tangent t = (-ny, nx); relative tangential velocity at the contact point (agents spin)
        vt = -rvx * ny + rvy * nx - w[pi] * ri - w[pj] * rj
        lim = mu * lam_new
        mu_new = jnp.where(pair, jnp.clip(mu_acc - vt * inv_kt, -lim, lim), 0.0)
        d_mu = mu_new - mu_acc
        # impulse on j (and minus it on i): d_lam * n + d_mu * t; both bodies spin by -r * d_mu
        dvx = inc @ (d_lam * nx - d_mu * ny)
        dvy = inc @ (d_lam * ny + d_mu * nx)
        dw = -(inc_abs @ d_mu) * radius
        # static
        s_vn = vx[None] * s_nx + vy[None] * s_ny
        s_lam_new = jnp.where(s_act, jnp.maximum(s_lam + (s_target - s_vn) * s_inv_kn, 0.0), 0.0)
        s_dlam = s_lam_new - s_lam
        s_vt = -vx[None] * s_ny + vy[None] * s_nx - w[None] * radius[None]
        s_lim = s_mu * s_lam_new
        s_mu_new = jnp.where(s_act, jnp.clip(s_mu_acc - s_vt * s_inv_kt, -s_lim, s_lim), 0.0)
        s_dmu = s_mu_new - s_mu_acc
        dvx = dvx + jnp.sum(s_dlam * s_nx - s_dmu * s_ny, axis=0)
        dvy = dvy + jnp.sum(s_dlam * s_ny + s_dmu * s_nx, axis=0)
        dw = dw - jnp.sum(s_dmu, axis=0) * radius
        vx = vx + inv_m * dvx
        vy = vy + inv_m * dvy
        w = w + inv_i * dw
        return vx, vy, w, lam_new, mu_new, s_lam_new, s_mu_new

    zero_pair = jnp.zeros_like(dx)
    zero_static = jnp.zeros_like(s_sep)
    vx, vy, w, *_ = jax.lax.fori_loop(0, iterations, body,
                                      (vx, vy, w, zero_pair, zero_pair, zero_static, zero_static),
                                      unroll=True)
    return b._replace(vx=vx[:num_a], vy=vy[:num_a], w=w[:num_a], bvx=vx[num_a], bvy=vy[num_a])


def _normal_target(sep: jax.Array, vn0: jax.Array, restitution, params: EnvParams) -> jax.Array:
    """Lowest admissible separating velocity of a contact (``sep`` = gap, negative when penetrating; ``vn0`` =
    separating velocity before the solve).

    Without a bounce: close at most the gap this substep, and push residual penetration beyond the slop out at
    ``contact_erp`` per substep. With restitution ``e > 0``, a contact approached faster than
    ``restitution_threshold`` that would close within this substep leaves at ``-e * vn0`` (the approach speed
    before any clamping), so the bounce does not depend on where in the substep the impact falls; the body then
    turns up to one substep's travel before touching."""
    dt = params.dt
    inv_dt = 1.0 / dt
    gap_target = -sep * inv_dt
    push_target = (params.contact_erp * inv_dt) * jnp.maximum(-sep - params.contact_slop, 0.0)
    target = jnp.where(sep >= 0, gap_target, push_target)
    closing = (sep + vn0 * dt < params.contact_slop) & (vn0 < -params.restitution_threshold)
    bounce = closing & (restitution > 0)
    return jnp.where(bounce, jnp.maximum(target, -restitution * vn0), target)


def substep(b: Bodies, cmd: Commands, active: jax.Array, ball_damping: jax.Array, geo: Geometry,
            params: EnvParams, iterations: int) -> Bodies:
    """Advance the bodies by one physics substep ``params.dt``.

    The yaw's sine and cosine are carried in ``b.sin`` / ``b.cos``: computed from ``th`` when absent, then
    rotated by each substep's yaw increment ``d = dt * w`` (a short series, exact in single precision for
    ``|d| < 0.3``, i.e. yaw rates below 15 rad/s; the yaw-rate limit is 2.5). Trigonometric functions cost
    about 15 elementwise operations each on a CPU; this leaves one evaluation per control step. The result has
    the structure of ``b``: without a carried sine and cosine in, none comes out."""
    carried = b.sin is not None and b.cos is not None
    b = _actuate(with_trig(b), cmd, active, ball_damping, params)
    b = _solve_contacts(b, active, geo, params, iterations)
    dt = params.dt
    d = dt * b.w
    th = wrap_angle(b.th + d)
    b = b._replace(x=b.x + dt * b.vx, y=b.y + dt * b.vy, th=th, bx=b.bx + dt * b.bvx, by=b.by + dt * b.bvy)
    if not carried:
        return b._replace(sin=None, cos=None)
    sd, cd = _small_sincos(d)
    return b._replace(sin=b.sin * cd + b.cos * sd, cos=b.cos * cd - b.sin * sd)


def _small_sincos(d: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Taylor series of ``(sin d, cos d)`` to degree 7 / 8: error below ``|d|^9 / 9!`` (5e-11 for 0.3)."""
    z = d * d
    s = d * (1.0 - z / 6.0 * (1.0 - z / 20.0 * (1.0 - z / 42.0)))
    c = 1.0 - z / 2.0 * (1.0 - z / 12.0 * (1.0 - z / 30.0 * (1.0 - z / 56.0)))
    return s, c


def disc_remap(x: jax.Array, y: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The paper's eq. 1: map the square [-1, 1]^2 onto the unit disc."""
    return x * jnp.sqrt(1.0 - 0.5 * y * y), y * jnp.sqrt(1.0 - 0.5 * x * x)
