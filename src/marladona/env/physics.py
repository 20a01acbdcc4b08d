"""Planar rigid-body physics of the soccer game, one substep at a time.

Layout: structure of arrays with the batch as the **last** axis (``[A, B]`` per agent component, ``[B]`` for the
ball, contact terms ``[P, B]`` / ``[A, B]`` / ``[2, A, B]``), so that XLA vectorises along the batch on CPU.

One substep (``dt``):

1. Actuation. The velocity controller of every active agent applies a body-frame force
   ``force_gain * (v_cmd - v)`` and a torque ``torque_gain * (w_cmd - w)``. Agents under external control get their
   velocity imposed instead. Agents whose kickable area holds the ball push it with
   ``kick_gain * (v_kick - v_ball)`` (summed over kickers; the agents of a team in ``EnvParams.sim2d_kick``
   reach the whole kick disc and set the ball to their command in one substep). Velocities are integrated
   (explicit Euler).
2. Rolling resistance: the ball's velocity decays at rate ``ball_damping`` (exact exponential).
3. Contacts: agent-agent, agent-ball, disc-wall and disc-post, solved as rigid contacts on the velocity level
   by projected Jacobi iterations with accumulated impulses: non-penetration (speculative for approaching
   bodies, a Baumgarte bias for residual penetration beyond ``contact_slop``), restitution and Coulomb friction
   (with the agents' spin). The ball's own rows (agents, its nearest wall and post) are solved together in
   every iteration, at the ball's own mass (contact model 2, :func:`_exact_ball_rows`), so that a ball squeezed
   between two bodies moves as the contacts allow together. Positions are never teleported.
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
    """:func:`kickable` given the agents' ``cos`` and ``sin`` of yaw ``c``, ``s`` (computed once per substep).
    Agents of a team in ``params.sim2d_kick`` reach the whole disc of ``kick_radius``."""
    dx = bodies.bx[None] - bodies.x
    dy = bodies.by[None] - bodies.y
    xb = c * dx + s * dy
    yb = -s * dx + c * dy
    front = (xb > 0) & (jnp.abs(yb) < params.kick_half_width)
    if any(params.sim2d_kick):
        front = front | _sim2d_kickers(bodies.x.shape[0], params)
    return active & (dx * dx + dy * dy < params.kick_radius ** 2) & front


def _sim2d_kickers(num_agents: int, params: EnvParams) -> np.ndarray:
    """``[A, 1]`` bool (static): the agents of the teams in ``params.sim2d_kick`` (blue the first half)."""
    return np.repeat(np.asarray(params.sim2d_kick, bool), num_agents // 2)[:, None]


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
    # A Sim2D kick reaches the command in one substep. Off, the sum is scaled once as it always was, so runs
    # without the rule stay bit-identical.
    if any(params.sim2d_kick):
        gain = jnp.where(_sim2d_kickers(b.x.shape[0], params), 1.0, gain)
        fx = jnp.sum(jnp.where(kick, gain * (kvx - b.bvx[None]), 0.0), axis=0)
        fy = jnp.sum(jnp.where(kick, gain * (kvy - b.bvy[None]), 0.0), axis=0)
    else:
        fx = gain * jnp.sum(jnp.where(kick, kvx - b.bvx[None], 0.0), axis=0)
        fy = gain * jnp.sum(jnp.where(kick, kvy - b.bvy[None], 0.0), axis=0)
    decay = jnp.exp(-ball_damping * dt)
    bvx = (b.bvx + fx) * decay
    bvy = (b.bvy + fy) * decay
    return b._replace(vx=vx, vy=vy, w=w, bvx=bvx, bvy=bvy)


def _pair_tables(n_bodies: int):
    """Static pair list ``(i, j)``, i < j, and the signed incidence matrix ``[N, P]`` (+1 on j, -1 on i)."""
    i, j = np.triu_indices(n_bodies, 1)
    inc = np.zeros((n_bodies, len(i)), np.float32)
    inc[j, np.arange(len(i))] = 1.0
    inc[i, np.arange(len(i))] = -1.0
    return i, j, inc


def min_wall_margin(params: EnvParams) -> float:
    """The smallest ``wall_margin`` for which no disc can be within the solver's reach
    (:data:`SPECULATIVE_MARGIN`) of a goal post and of the end wall behind it at once: twice the larger disc
    radius (the agents') plus ``post_radius`` plus ``2 * SPECULATIVE_MARGIN`` (0.349 m by default; the walls
    stand 0.42 m outside the lines).
    :func:`_static_contacts` relies on it to give the post and the end wall one contact row."""
    return 2.0 * max(params.agent_radius, params.ball_radius) + params.post_radius + 2.0 * SPECULATIVE_MARGIN


def _static_contacts(px, py, vx, vy, radius, geo: Geometry, params: EnvParams):
    """A disc's two possible static contacts ``[2, ...]``, with the normal from the obstacle into the disc: its
    nearest goal post or the end wall behind it, whichever is nearer, and its nearest side wall. Returns ``(nx,
    ny, sep, vn0)``.

    The post and the end wall share a row because a disc can never be in reach of both: the end wall stands
    ``wall_margin`` behind the goal line, more than a disc's diameter plus a post and twice the speculative
    margin (:func:`min_wall_margin`, checked by ``EnvParams.validate``). That leaves 2 rows instead of 3 per disc
    for every substep's set-up and solver iterations."""
    sx = jnp.where(px >= 0, 1.0, -1.0)
    sy = jnp.where(py >= 0, 1.0, -1.0)
    pdx = px - sx * geo.hl
    pdy = py - sy * geo.ghw
    pd2 = pdx * pdx + pdy * pdy + 1e-12
    inv_pdist = jax.lax.rsqrt(pd2)
    sep_end = geo.hl + params.wall_margin - sx * px - radius
    sep_post = pd2 * inv_pdist - radius - params.post_radius
    post = sep_post < sep_end
    pnx, pny = pdx * inv_pdist, pdy * inv_pdist
    e = params.restitution_static
    if params.contact_model >= 2 and not (isinstance(e, (int, float)) and e == 0):   # a constant 0: no bounce
        pnx, pny, sep_post = _post_impact_normal(pdx, pdy, vx, vy, pnx, pny, sep_post, radius, params)
    nx = jnp.stack([jnp.where(post, pnx, -sx), jnp.zeros_like(px)])
    ny = jnp.stack([jnp.where(post, pny, 0.0), -sy])
    sep = jnp.stack([jnp.where(post, sep_post, sep_end), geo.hw + params.wall_margin - sy * py - radius])
    return nx, ny, sep, vx[None] * nx + vy[None] * ny


def _post_impact_normal(dx, dy, vx, vy, nx, ny, sep, radius, params: EnvParams):
    """The post contact's normal and gap at the point of impact for a disc that would bounce off the post
    within this substep (``dx, dy``: disc centre minus post centre; ``nx, ny, sep``: normal and gap now).

    A bounce is applied up to one substep's travel before the touch (:func:`_normal_target`); on a round post
    the normal there differs from the one at the touch, so the disc would leave in the wrong direction. The
    touch is where the straight path ``d + v t`` first reaches the distance ``radius + post_radius`` (within
    this substep); its direction is the normal, the current gap along it the row's gap. Contacts that do not
    bounce, or whose path misses the post, keep ``(nx, ny, sep)``."""
    reach = radius + params.post_radius
    vn = vx * nx + vy * ny
    bounce = ((sep + params.dt * jnp.minimum(vn, 0.0) < params.contact_slop) & (vn < -params.restitution_threshold)
              & (params.restitution_static > 0))
    dv = dx * vx + dy * vy
    vv = vx * vx + vy * vy + 1e-12
    disc = dv * dv - vv * (dx * dx + dy * dy - reach * reach)
    t = jnp.clip((-dv - jnp.sqrt(jnp.maximum(disc, 0.0))) / vv, 0.0, params.dt)
    hx, hy = dx + t * vx, dy + t * vy
    inv = jax.lax.rsqrt(hx * hx + hy * hy + 1e-12)
    use = bounce & (disc > 0)
    hnx, hny = jnp.where(use, hx * inv, nx), jnp.where(use, hy * inv, ny)
    return hnx, hny, jnp.where(use, dx * hnx + dy * hny - reach, sep)


class Impulses(NamedTuple):
    """Accumulated normal (``*lam``) and friction (``*mu``) impulses of the four contact blocks of
    :func:`_solve_contacts`: agent pairs ``[P, B]``, agent-ball ``[A, B]``, agents' static ``[2, A, B]``, the
    ball's static ``[2, B]``."""

    lam: jax.Array
    mu: jax.Array
    blam: jax.Array
    bmu: jax.Array
    s_lam: jax.Array
    s_mu: jax.Array
    o_lam: jax.Array
    o_mu: jax.Array


def _row_update(lam, mu, act, vn, vt, target, kn, kt, friction):
    """One projected update of a block of contact rows: the normal impulse accumulated to reach ``target``
    separating velocity (``vn`` now, effective mass ``kn``), clamped at 0; the friction impulse against the
    tangential velocity ``vt`` (effective mass ``kt``) within the Coulomb cone ``friction * normal``. Inactive
    rows carry 0. Returns the new accumulated impulses and their increments ``(lam, mu, d_lam, d_mu)``."""
    lam_new = jnp.where(act, jnp.maximum(lam + (target - vn) * kn, 0.0), 0.0)
    lim = friction * lam_new
    mu_new = jnp.where(act, jnp.clip(mu - vt * kt, -lim, lim), 0.0)
    return lam_new, mu_new, lam_new - lam, mu_new - mu


def _solve_contacts(b: Bodies, active: jax.Array, geo: Geometry, params: EnvParams,
                    iterations: int) -> Bodies:
    """Projected Jacobi iterations over all contacts; returns bodies with contact-corrected velocities. The
    ball's rows are solved together in each iteration (:func:`_exact_ball_rows`; contact model 1:
    :func:`_spacer_ball_rows`).

    Contacts come in four blocks, each with its own layout: agent-agent pairs (once per unordered pair,
    ``[P, B]``, gathered by static indices and scattered back by an incidence product), agent-ball pairs (row k
    = agent k and the ball, ``[A, B]``: no gather, the ball's share is a sum over the rows), and the static
    contacts of the agents (``[2, A, B]``) and of the ball (``[2, B]``): every disc meets only its nearest side
    wall and its nearest goal post or end wall (:func:`_static_contacts`). Normals of pairs point from the first
    body to the second (agent -> ball), of static contacts from the obstacle into the disc."""
    num_a, batch = b.x.shape
    ra, rb = params.agent_radius, params.ball_radius
    inv_ma = 1.0 / params.agent_mass
    inv_ia = 1.0 / params.agent_inertia
    r2i = ra * ra * inv_ia
    x, y, vx, vy, w = b.x, b.y, b.vx, b.vy, b.w

    # ---- agent-agent pairs [P, B]; n from i to j ------------------------------------------------------
    pi, pj, inc_np = _pair_tables(num_a)
    inc = jnp.asarray(inc_np)
    inc_abs = jnp.asarray(np.abs(inc_np))
    dx = x[pj] - x[pi]
    dy = y[pj] - y[pi]
    d2 = dx * dx + dy * dy + 1e-12
    inv_dist = jax.lax.rsqrt(d2)
    nx, ny = dx * inv_dist, dy * inv_dist
    sep = d2 * inv_dist - 2.0 * ra
    pair = active[pi] & active[pj] & (sep < SPECULATIVE_MARGIN)
    vn0 = (vx[pj] - vx[pi]) * nx + (vy[pj] - vy[pi]) * ny
    target = _normal_target(sep, vn0, params.restitution_agent_agent, params)

    # ---- agent-ball pairs [A, B]; n from the agent to the ball ------------------------------------------
    bdx = b.bx[None] - x
    bdy = b.by[None] - y
    bd2 = bdx * bdx + bdy * bdy + 1e-12
    b_inv_dist = jax.lax.rsqrt(bd2)
    bnx, bny = bdx * b_inv_dist, bdy * b_inv_dist
    bsep = bd2 * b_inv_dist - (ra + rb)
    bpair = active & (bsep < SPECULATIVE_MARGIN)
    bvn0 = (b.bvx[None] - vx) * bnx + (b.bvy[None] - vy) * bny
    btarget = _normal_target(bsep, bvn0, params.restitution_agent_ball, params)

    # ---- static contacts: agents [2, A, B], ball [2, B] -----------------------------------------------
    s_nx, s_ny, s_sep, s_vn0 = _static_contacts(x, y, vx, vy, ra, geo, params)
    s_act = active[None] & (s_sep < SPECULATIVE_MARGIN)
    s_target = _normal_target(s_sep, s_vn0, params.restitution_static, params)
    o_nx, o_ny, o_sep, o_vn0 = _static_contacts(b.bx, b.by, b.bvx, b.bvy, rb, geo, params)
    o_act = o_sep < SPECULATIVE_MARGIN
    o_target = _normal_target(o_sep, o_vn0, params.restitution_static, params)

    mu_aa, mu_s = params.friction_agent_agent, params.friction_static
    kn, kt = 1.0 / (2.0 * inv_ma), 1.0 / (2.0 * inv_ma + 2.0 * r2i)
    s_kn, s_kt = params.agent_mass, 1.0 / (inv_ma + r2i)
    if params.contact_model == 1:
        ball_rows = _spacer_ball_rows(bsep, bvn0, bpair, bnx, bny, btarget, o_sep, o_vn0, o_act, o_nx, o_ny,
                                      o_target, params)
    else:
        ball_rows = _exact_ball_rows(bpair, bnx, bny, btarget, o_act, o_nx, o_ny, o_target, params)

    def body(_, carry):
        vx, vy, w, bvx, bvy, imp = carry
        # agent-agent; tangent t = (-ny, nx); relative tangential velocity at the contact point (agents spin)
        rvx = vx[pj] - vx[pi]
        rvy = vy[pj] - vy[pi]
        lam, mu_acc, d_lam, d_mu = _row_update(imp.lam, imp.mu, pair, rvx * nx + rvy * ny,
                                               -rvx * ny + rvy * nx - (w[pi] + w[pj]) * ra, target, kn, kt, mu_aa)
        # impulse on j (and minus it on i): d_lam * n + d_mu * t; both bodies spin by -r * d_mu
        dvx = inc @ (d_lam * nx - d_mu * ny)
        dvy = inc @ (d_lam * ny + d_mu * nx)
        dw = -(inc_abs @ d_mu) * ra
        # the ball's rows (agent-ball, ball-wall, ball-post): the ball's new velocity and the increments of the
        # agent-ball impulses (acting on the ball; minus them on the agent)
        bvx, bvy, blam, bmu, o_lam, o_mu, b_dlam, b_dmu = ball_rows(vx, vy, w, bvx, bvy, imp)
        dvx = dvx - (b_dlam * bnx - b_dmu * bny)
        dvy = dvy - (b_dlam * bny + b_dmu * bnx)
        dw = dw - b_dmu * ra
        # agents' static contacts
        s_lam, s_mu, s_dlam, s_dmu = _row_update(imp.s_lam, imp.s_mu, s_act, vx[None] * s_nx + vy[None] * s_ny,
                                                 -vx[None] * s_ny + vy[None] * s_nx - w[None] * ra, s_target,
                                                 s_kn, s_kt, mu_s)
        dvx = dvx + jnp.sum(s_dlam * s_nx - s_dmu * s_ny, axis=0)
        dvy = dvy + jnp.sum(s_dlam * s_ny + s_dmu * s_nx, axis=0)
        dw = dw - jnp.sum(s_dmu, axis=0) * ra
        vx = vx + inv_ma * dvx
        vy = vy + inv_ma * dvy
        w = w + inv_ia * dw
        return vx, vy, w, bvx, bvy, Impulses(lam, mu_acc, blam, bmu, s_lam, s_mu, o_lam, o_mu)

    z_pair, z_ball, z_s, z_o = (jnp.zeros_like(v) for v in (dx, bdx, s_sep, o_sep))
    start = Impulses(z_pair, z_pair, z_ball, z_ball, z_s, z_s, z_o, z_o)
    vx, vy, w, bvx, bvy, _ = jax.lax.fori_loop(0, iterations, body, (vx, vy, w, b.bvx, b.bvy, start), unroll=True)
    return b._replace(vx=vx, vy=vy, w=w, bvx=bvx, bvy=bvy)


def _exact_ball_rows(bpair, bnx, bny, btarget, o_act, o_nx, o_ny, o_target, params: EnvParams):
    """The ball's rows of one solver iteration, solved together (contact model 2): a function of the agents'
    velocities ``vx, vy, w`` ``[A, B]``, the ball's ``bvx, bvy`` ``[B]`` and the accumulated impulses, returning
    the ball's new velocity, the new accumulated impulses of its agent and static rows and the increments of the
    agent rows.

    Every contact of the ball, with the agents (``bpair``, normals ``bnx, bny`` from the agent to the ball) and
    with its nearest wall and post (``o_act``, normals into the ball), is a projected normal-plus-friction row
    against a partner of fixed velocity and its own effective mass: an agent's mass for the normal, its mass
    and spin for the friction; a wall or post ``wall_solver_mass``. Given the ball's velocity ``v`` every row's
    impulse follows, so the ball's momentum balance ``m (v - v0) = sum of the impulses (v)`` is a 2-D
    piecewise-linear equation in ``v``, solved by ``ball_solver_steps`` semi-smooth Newton steps from ``v0``
    (the first with every touching row taken as active). A ball between two agents, or an agent and a wall,
    moves as the contacts allow together: heavy along a blocked direction, at its own mass along a free one.
    Exact for one contact in one step; no row is solved at a mass it does not have."""
    inv_ma = 1.0 / params.agent_mass
    ra = params.agent_radius
    m = params.ball_mass
    mu_b = params.friction_ball
    a_kn = params.agent_mass
    a_kt = 1.0 / (inv_ma + ra * ra / params.agent_inertia)
    ms = params.wall_solver_mass
    num_a = bnx.shape[0]
    nx = jnp.concatenate([bnx, o_nx])
    ny = jnp.concatenate([bny, o_ny])
    act = jnp.concatenate([bpair, o_act])
    target = jnp.concatenate([btarget, o_target])
    # Effective masses, 0 on inactive rows (whose accumulated impulses stay 0 with them).
    kn = jnp.where(act, jnp.concatenate([jnp.full((num_a, 1), a_kn), jnp.full((2, 1), ms)]), 0.0)
    kt = jnp.where(act, jnp.concatenate([jnp.full((num_a, 1), a_kt), jnp.full((2, 1), ms)]), 0.0)
    kt_per_kn = jnp.concatenate([jnp.full((num_a, 1), a_kt / a_kn), jnp.ones((2, 1))])
    inv_kn = jnp.concatenate([jnp.full((num_a, 1), 1.0 / a_kn), jnp.full((2, 1), 1.0 / ms)])
    touch = act & (target > -params.contact_slop / params.dt)
    nxx, nxy, nyy = nx * nx, nx * ny, ny * ny
    steps = params.ball_solver_steps

    def rows(ux, uy, uw, vbx, vby, lam0, mu0):
        rvx = vbx[None] - ux
        rvy = vby[None] - uy
        lam_try = lam0 + kn * (target - (rvx * nx + rvy * ny))
        lam = jnp.maximum(lam_try, 0.0)
        mu_try = mu0 - kt * (-rvx * ny + rvy * nx - uw)
        lim = mu_b * lam
        mu = jnp.clip(mu_try, -lim, lim)
        return lam_try, lam, mu_try, mu

    def ball_rows(vx, vy, w, bvx, bvy, imp: Impulses):
        zeros = jnp.zeros((2,) + bvx.shape)
        ux, uy, uw = (jnp.concatenate([vx, zeros]), jnp.concatenate([vy, zeros]),
                      jnp.concatenate([w * ra, zeros]))
        lam0 = jnp.concatenate([imp.blam, imp.o_lam])
        mu0 = jnp.concatenate([imp.bmu, imp.o_mu])
        vbx, vby = bvx, bvy
        # Trust region of the Newton steps: the ball's velocity changes by at most ``ball_solver_trust`` times
        # the fastest approach of a partner it touches, so that a step into a region where the linearisation
        # does not hold (two opposite contacts sliding: the ball's own mass across them) cannot shoot it out.
        radius = None
        for k in range(steps):
            lam_try, lam, mu_try, mu = rows(ux, uy, uw, vbx, vby, lam0, mu0)
            if k == 0:   # |target - v_n| of every active row at the start: lam_try / kn there
                radius = params.ball_solver_trust * jnp.max(jnp.abs(lam_try - lam0) * inv_kn, axis=0) + 1e-6
            d_lam, d_mu = lam - lam0, mu - mu0
            fx = m * (vbx - bvx) - jnp.sum(d_lam * nx - d_mu * ny, axis=0)
            fy = m * (vby - bvy) - jnp.sum(d_lam * ny + d_mu * nx, axis=0)
            on = lam_try > 0.0
            if k == 0:   # the first step also takes the rows in touch (gap below the slop) as active
                on = on | touch
            stick = jnp.abs(mu_try) <= mu_b * lam
            c_n = jnp.where(on, kn, 0.0)
            c_t = jnp.where(stick, c_n * kt_per_kn, 0.0)
            c_s = jnp.where(stick, 0.0, jnp.where(mu_try < 0, -mu_b, mu_b) * c_n)
            # d(-impulse)/dv: normal kn n n^T, sticking friction kt t t^T, sliding friction +-mu kn t n^T
            jxx = m + jnp.sum(c_n * nxx + c_t * nyy - c_s * nxy, axis=0)
            jxy = jnp.sum((c_n - c_t) * nxy - c_s * nyy, axis=0)
            jyx = jnp.sum((c_n - c_t) * nxy + c_s * nxx, axis=0)
            jyy = m + jnp.sum(c_n * nyy + c_t * nxx + c_s * nxy, axis=0)
            inv_det = 1.0 / (jxx * jyy - jxy * jyx)
            vbx = vbx - inv_det * (jyy * fx - jxy * fy)
            vby = vby - inv_det * (jxx * fy - jyx * fx)
            dx, dy = vbx - bvx, vby - bvy
            shrink = jnp.minimum(1.0, radius * jax.lax.rsqrt(dx * dx + dy * dy + 1e-12))
            vbx, vby = bvx + shrink * dx, bvy + shrink * dy
        _, lam, _, mu = rows(ux, uy, uw, vbx, vby, lam0, mu0)
        return (vbx, vby, lam[:num_a], mu[:num_a], lam[num_a:], mu[num_a:], lam[:num_a] - imp.blam,
                mu[:num_a] - imp.bmu)

    return ball_rows


def _spacer_ball_rows(bsep, bvn0, bpair, bnx, bny, btarget, o_sep, o_vn0, o_act, o_nx, o_ny, o_target,
                      params: EnvParams):
    """The ball's rows of one solver iteration in contact model 1 (the physics of configurations saved before
    contact model 2; same interface as :func:`_exact_ball_rows`): every row solved alone, one Jacobi update,
    and while two or more of the ball's contacts are touching or close within this substep the ball is a rigid
    spacer of ``ball_coupled_mass`` in every direction (a Jacobi sweep passes momentum through a body at most
    at that body's mass, so the agents would overrun the light ball)."""
    dt = params.dt
    inv_ma = 1.0 / params.agent_mass
    ra = params.agent_radius
    r2i = ra * ra / params.agent_inertia
    mu_b = params.friction_ball
    closing = lambda gap, vn: gap + dt * jnp.minimum(vn, 0.0) < params.contact_slop
    touches = (jnp.sum(bpair & closing(bsep, bvn0), axis=0)
               + jnp.sum(o_act & closing(o_sep, o_vn0), axis=0))                                # [B]
    m_ball = jnp.where(touches >= 2, params.ball_coupled_mass, params.ball_mass)                 # [B]
    inv_mb = 1.0 / m_ball
    b_kn, b_kt = (1.0 / (inv_ma + inv_mb))[None], (1.0 / (inv_ma + inv_mb + r2i))[None]       # [1, B]
    o_k = m_ball[None]                                                                         # ball: no spin

    def ball_rows(vx, vy, w, bvx, bvy, imp: Impulses):
        brvx = bvx[None] - vx
        brvy = bvy[None] - vy
        blam, bmu, b_dlam, b_dmu = _row_update(imp.blam, imp.bmu, bpair, brvx * bnx + brvy * bny,
                                               -brvx * bny + brvy * bnx - w * ra, btarget, b_kn, b_kt, mu_b)
        o_lam, o_mu, o_dlam, o_dmu = _row_update(imp.o_lam, imp.o_mu, o_act, bvx[None] * o_nx + bvy[None] * o_ny,
                                                 -bvx[None] * o_ny + bvy[None] * o_nx, o_target, o_k, o_k, mu_b)
        dbx = jnp.sum(b_dlam * bnx - b_dmu * bny, axis=0) + jnp.sum(o_dlam * o_nx - o_dmu * o_ny, axis=0)
        dby = jnp.sum(b_dlam * bny + b_dmu * bnx, axis=0) + jnp.sum(o_dlam * o_ny + o_dmu * o_nx, axis=0)
        return bvx + inv_mb * dbx, bvy + inv_mb * dby, blam, bmu, o_lam, o_mu, b_dlam, b_dmu

    return ball_rows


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
