"""``SoccerEnv``: reset / step / make_state over a batch of games. Composes physics, referee, observations,
rewards and spawning; auto-reset happens here, in one place, at the end of :meth:`SoccerEnv.step`."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from marladona.config import EnvConfig
from marladona.env import observation as obs_lib
from marladona.env import physics, referee, reward, spawn
from marladona.env.layout import ACTION_SIZE
from marladona.env.params import EnvParams
from marladona.env.state import AgentObs, ExternalControl, GameState, GameStats, Observation


def as_keys(keys: Any, batch: int | None = None) -> jax.Array:
    """Typed PRNG keys ``[B]`` from typed keys ``[B]`` or raw ``uint32`` keys ``[B, 2]``."""
    keys = jnp.asarray(keys) if not isinstance(keys, jax.Array) else keys
    if jnp.issubdtype(keys.dtype, jax.dtypes.prng_key):
        out = keys
    elif keys.dtype == jnp.uint32 and keys.ndim == 2 and keys.shape[-1] == 2:
        out = jax.random.wrap_key_data(keys)
    else:
        raise ValueError(f"keys must be typed PRNG keys of shape [B] or raw uint32 keys of shape [B, 2]; got "
                         f"dtype {keys.dtype} shape {tuple(keys.shape)}")
    if out.ndim != 1:
        raise ValueError(f"keys must have one key per game (shape [B]); got shape {tuple(out.shape)}")
    if batch is not None and out.shape[0] != batch:
        raise ValueError(f"keys has {out.shape[0]} keys but the batch has {batch} games")
    return out


class SoccerEnv:
    """A batch of 2-D multi-agent soccer games (see docs/architecture.md for the full contract).

    The object only holds the static :class:`EnvConfig`; it is hashable and can be a static jit argument.
    """

    def __init__(self, config: EnvConfig | None = None):
        self.config = config if config is not None else EnvConfig()

    def __hash__(self) -> int:
        return hash(self.config)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, SoccerEnv) and other.config == self.config

    def __repr__(self) -> str:
        return f"SoccerEnv({self.config})"

    # ----------------------------------------------------------------------------------------------------
    @property
    def num_agents(self) -> int:
        """Agent slots of both teams (blue first)."""
        return self.config.num_agents

    @property
    def max_team_size(self) -> int:
        return self.config.max_team_size

    @property
    def action_dim(self) -> int:
        return ACTION_SIZE

    @property
    def default_params(self) -> EnvParams:
        """Paper defaults, with team sizes drawn in ``[1, max_team_size]``."""
        return EnvParams(team_size_min=1, team_size_max=self.config.max_team_size)

    def control_dt(self, params: EnvParams):
        """Seconds per control step."""
        return self.config.substeps * params.dt

    def max_steps(self, params: EnvParams) -> int:
        """Control steps of a full game (time limit), as a Python int; needs concrete ``params``.

        Computed with NumPy, not jnp, so it also works while tracing a jitted function that closes over
        ``params`` (jnp would stage the arithmetic into the trace and return a tracer)."""
        try:
            length, dt = float(params.episode_length_s), float(params.dt)
        except jax.errors.ConcretizationTypeError as exc:
            raise TypeError("SoccerEnv.max_steps needs concrete params (episode_length_s, dt); inside jit use the "
                            "traced time limit of the state instead") from exc
        return int(self._time_limit(np, length, dt))

    def _max_steps_traced(self, params: EnvParams) -> jax.Array:
        return self._time_limit(jnp, params.episode_length_s, params.dt).astype(jnp.int32)

    def _time_limit(self, xp, length, dt):
        """The one time-limit formula, in float32 with NumPy (``xp=np``) or traced (``xp=jnp``)."""
        return xp.ceil(xp.round(xp.float32(length) / (self.config.substeps * xp.float32(dt)), 4))

    def geometry(self, level: jax.Array, params: EnvParams):
        """Half length, half width, half goal width (m) of field levels."""
        return spawn.field_geometry(params, level)

    # ----------------------------------------------------------------------------------------------------
    def reset(self, keys, params: EnvParams, *, field_level=None, ball_level=None,
              team_size=None) -> tuple[GameState, Observation]:
        """Start ``B`` fresh games, one per key. Field level, ball-spawn level and team sizes are drawn from the
        ranges in ``params`` unless given (``[B]``, ``[B]``, ``[B, 2]``)."""
        keys = as_keys(keys)
        k_state, k_obs = _split2(keys)
        state = self._reset_state(k_state, params, field_level, ball_level, team_size)
        return state, self.observe(k_obs, state, params)

    def _reset_state(self, keys, params: EnvParams, field_level, ball_level, team_size) -> GameState:
        cfg = self.config
        batch = keys.shape[0]
        a = cfg.num_agents
        # One draw per game, everything a reset needs: 3A + 2 spawn numbers, then damping, ball level, field
        # level and the two team sizes.
        u = spawn.uniforms(keys, 3 * a + 7)
        if team_size is None:
            team_size = jnp.stack([spawn.uniform_int(u[-1], params.team_size_min, params.team_size_max),
                                   spawn.uniform_int(u[-2], params.team_size_min, params.team_size_max)], -1)
        drawn_field = spawn.uniform_int(u[-3], params.field_level_min, params.field_level_max)
        if field_level is None:
            field_level = drawn_field
        field_level = jnp.asarray(field_level, jnp.int32)
        # -1: the curriculum's wrap-around after a win at the top level. It stays at the top with probability
        # field_top_stay, else draws a level; one uniform number serves both (rescaled, the same draw for 0).
        stay = params.field_top_stay
        u_wrap = jnp.clip((u[-3] - stay) / jnp.maximum(1.0 - stay, 1e-6), 0.0, 1.0)
        wrapped = jnp.where(u[-3] < stay, params.field_level_max,
                            spawn.uniform_int(u_wrap, params.field_level_min, params.field_level_max))
        field_level = jnp.where(field_level < 0, wrapped, field_level)
        if ball_level is None:
            ball_level = spawn.uniform_int(u[-4], params.ball_level_min, params.ball_level_max)
        team_size = jnp.asarray(team_size, jnp.int32)
        ball_level = jnp.asarray(ball_level, jnp.int32)
        pose, ball_pos = spawn.spawn(u[: 3 * a + 2], cfg, params, team_size, field_level, ball_level)
        damping = params.ball_damping_min + u[3 * a + 2] * (params.ball_damping_max - params.ball_damping_min)
        return self._assemble(pose, jnp.zeros_like(pose), ball_pos, jnp.zeros((batch, 2), jnp.float32),
                              team_size, field_level, ball_level, damping, jnp.zeros((batch,), jnp.int32), params)

    def _assemble(self, pose, vel, ball_pos, ball_vel, team_size, field_level, ball_level, damping, time,
                  params: EnvParams) -> GameState:
        cfg = self.config
        batch = pose.shape[0]
        active = spawn.active_mask(team_size, cfg.max_team_size)
        hl, hw, ghw = spawn.field_geometry(params, field_level)
        pose = jnp.where(active[..., None], pose, spawn.parking_pose(cfg, hw, params))
        vel = jnp.where(active[..., None], vel, 0.0)
        owner = referee.ownership(pose, active, ball_pos, params.ownership_radius)
        return GameState(
            pose=pose, vel=vel, ball_pos=ball_pos, ball_vel=ball_vel, active=active, team_size=team_size,
            field_level=field_level, ball_level=ball_level, next_field_level=field_level,
            next_ball_level=ball_level, ball_damping=damping.astype(jnp.float32), time=time,
            pose_hist=jnp.repeat(pose[:, None], cfg.history - 1, axis=1),
            owner=owner, last_owner=owner,
            in_collision=referee.collisions(pose, active, hl, ghw, params),
            stats=GameStats.zeros(batch),
        )

    def make_state(self, agent_pose, ball_pos, team_size, *, field_level=0, agent_vel=None, ball_vel=None,
                   ball_level=None, ball_damping=None, time=0, params: EnvParams | None = None) -> GameState:
        """A batch of states from explicit world-frame values.

        ``agent_pose [B, A, 3]`` (x, y, yaw), ``ball_pos [B, 2]``, ``team_size [B, 2]`` (the first
        ``team_size`` slots of each team are active; other slots are parked and ignored), ``field_level``
        (int or ``[B]``), ``agent_vel [B, A, 3]``, ``ball_vel [B, 2]`` (default 0), ``ball_damping`` (1/s,
        default the middle of the params' range), ``time`` (control steps already played).
        """
        params = params if params is not None else self.default_params
        pose = jnp.asarray(agent_pose, jnp.float32)
        if pose.ndim != 3 or pose.shape[1:] != (self.num_agents, 3):
            raise ValueError(f"agent_pose must have shape [B, {self.num_agents}, 3]; got {tuple(pose.shape)}")
        batch = pose.shape[0]
        ball_pos = _shaped("ball_pos", ball_pos, (batch, 2))
        team_size = _shaped("team_size", team_size, (batch, 2), jnp.int32)
        if not isinstance(team_size, jax.core.Tracer):
            ts = jax.device_get(team_size)
            if ts.min() < 0 or ts.max() > self.max_team_size:
                raise ValueError(f"team_size values must be in [0, {self.max_team_size}]; got {ts.tolist()}")
        vel = jnp.zeros_like(pose) if agent_vel is None else _shaped("agent_vel", agent_vel, pose.shape)
        ball_vel = jnp.zeros((batch, 2)) if ball_vel is None else _shaped("ball_vel", ball_vel, (batch, 2))
        field_level = jnp.broadcast_to(jnp.asarray(field_level, jnp.int32), (batch,))
        ball_level = jnp.broadcast_to(jnp.asarray(params.ball_level_max if ball_level is None else ball_level,
                                                  jnp.int32), (batch,))
        if ball_damping is None:
            ball_damping = 0.5 * (params.ball_damping_min + params.ball_damping_max)
        damping = jnp.broadcast_to(jnp.asarray(ball_damping, jnp.float32), (batch,))
        time = jnp.broadcast_to(jnp.asarray(time, jnp.int32), (batch,))
        return self._assemble(pose, vel, ball_pos, ball_vel, team_size, field_level, ball_level, damping, time,
                              params)

    # ----------------------------------------------------------------------------------------------------
    def observe(self, keys, state: GameState, params: EnvParams) -> Observation:
        """Actor and critic observations of ``state`` (noise drawn from ``keys [B]``)."""
        keys = as_keys(keys, state.batch_size)
        clean = self._clean_obs(state, params)
        k_actor, k_critic = _split2(keys)
        actor = obs_lib.add_noise(clean, state.active, k_actor, params.noise_pos_actor, params.noise_vel_actor)
        critic = obs_lib.add_noise(clean, state.active, k_critic, params.noise_pos_critic,
                                   params.noise_vel_critic)
        return Observation(actor=actor, critic=critic)

    def _clean_obs(self, state: GameState, params: EnvParams, yaw_trig=None) -> AgentObs:
        hl, hw, ghw = spawn.field_geometry(params, state.field_level)
        x = obs_lib.ObsInputs(pose=state.pose, vel=state.vel, pose_hist=state.pose_hist, ball_pos=state.ball_pos,
                              ball_vel=state.ball_vel, active=state.active, team_size=state.team_size,
                              hl=hl, hw=hw, ghw=ghw, yaw_trig=yaw_trig)
        return obs_lib.clean_observation(x, self.config, params)

    # ----------------------------------------------------------------------------------------------------
    def step(self, keys, state: GameState, actions, params: EnvParams, external: ExternalControl | None = None):
        """Advance every game by one control step.

        Returns ``(state, obs, reward [B, A], terminated [B], truncated [B], info)``; games that ended are reset
        (``info["final_obs"]`` and ``info["episode"]`` describe them before the reset).
        """
        batch, a = state.batch_size, self.num_agents
        keys = as_keys(keys, batch)
        actions = jnp.asarray(actions, jnp.float32)
        if actions.shape != (batch, a, ACTION_SIZE):
            raise ValueError(f"actions must have shape [B, A, ACTION_SIZE] = {(batch, a, ACTION_SIZE)}; got "
                             f"{tuple(actions.shape)}")
        if external is None:
            external = ExternalControl.none(batch, a)
        return self._step(keys, state, actions, external, params)

    def _physics(self, state: GameState, actions, external: ExternalControl, params: EnvParams):
        """The physics of one control step (all substeps, with the ball ruling of each), batch-last.

        Games are independent: a batch larger than ``EnvConfig.batch_chunk`` (and a multiple of it) runs as a
        ``lax.map`` over chunks of that many games, which keeps the substeps' working set in the CPU cache
        (same result). The rest of the step runs on the whole batch."""
        batch = state.batch_size
        chunks = self._num_chunks(batch)
        if chunks > 1:
            def split(x):
                return x.reshape((chunks, batch // chunks) + x.shape[1:])

            def one(args):
                bodies, ruling = self._physics_chunk(*args, params)
                return jax.tree.map(lambda x: jnp.moveaxis(x, -1, 0), (bodies, ruling))     # batch first

            out = jax.lax.map(one, jax.tree.map(split, (state, actions, external)))
            return jax.tree.map(lambda x: jnp.moveaxis(x.reshape((batch,) + x.shape[2:]), 0, -1), out)
        return self._physics_chunk(state, actions, external, params)

    def _num_chunks(self, batch: int) -> int:
        """Chunks of ``EnvConfig.batch_chunk`` games the physics of a ``batch`` runs in (1: not chunked)."""
        chunk = self.config.batch_chunk
        return batch // chunk if chunk and batch > chunk and batch % chunk == 0 else 1

    def _physics_chunk(self, state: GameState, actions, external: ExternalControl, params: EnvParams):
        cfg = self.config
        batch = state.batch_size
        hl, hw, ghw = spawn.field_geometry(params, state.field_level)
        act = jnp.clip(actions, -1.0, 1.0)
        vx, vy = physics.disc_remap(act[..., 0], act[..., 1])
        vx = jnp.where(vx >= 0, vx * params.max_speed_forward, vx * params.max_speed_backward)
        vy = vy * params.max_speed_lateral
        w = act[..., 2] * params.max_yaw_rate
        kx, ky = physics.disc_remap(act[..., 3], act[..., 4])
        cmd = physics.Commands(vx=vx.T, vy=vy.T, w=w.T, kx=(kx * params.kick_speed_forward).T,
                               ky=(ky * params.kick_speed_lateral).T, ext=external.agent_mask.T,
                               ext_vx=external.agent_vel[..., 0].T, ext_vy=external.agent_vel[..., 1].T,
                               ext_w=external.agent_vel[..., 2].T)
        bodies = physics.Bodies(
            x=state.pose[..., 0].T, y=state.pose[..., 1].T, th=state.pose[..., 2].T,
            vx=state.vel[..., 0].T, vy=state.vel[..., 1].T, w=state.vel[..., 2].T,
            bx=state.ball_pos[:, 0], by=state.ball_pos[:, 1],
            bvx=state.ball_vel[:, 0] + external.ball_dv[:, 0], bvy=state.ball_vel[:, 1] + external.ball_dv[:, 1])
        geo = physics.Geometry(hl=hl, hw=hw, ghw=ghw)
        active_t = state.active.T

        def sub(_, carry):
            b, ruling = carry
            b = physics.substep(b, cmd, active_t, state.ball_damping, geo, params, cfg.contact_iterations)
            return referee.rule_ball(b, geo, ruling, params, active_t if params.out_respawn_clear else None)

        ruling0 = referee.BallRuling(goal=jnp.full((batch,), referee.NO_GOAL, jnp.int32),
                                     out=jnp.zeros((batch,), jnp.int32))
        return jax.lax.fori_loop(0, cfg.substeps, sub, (physics.with_trig(bodies), ruling0))

    def _step(self, keys, state: GameState, actions, external: ExternalControl, params: EnvParams):
        cfg = self.config
        a = self.num_agents
        k_obs, k_reset = _split2(keys)
        hl, hw, ghw = spawn.field_geometry(params, state.field_level)
        bodies, ruling = self._physics(state, actions, external, params)
        active_t = state.active.T
        catches = jnp.zeros((state.batch_size, 2), jnp.int32)
        if any(params.goalie_catch):
            bodies, catches = referee.goalie_catch(bodies, physics.Geometry(hl=hl, hw=hw, ghw=ghw), active_t,
                                                   state.last_owner, ruling.goal, params)
        pose = jnp.stack([bodies.x.T, bodies.y.T, bodies.th.T], -1)
        vel = jnp.stack([bodies.vx.T, bodies.vy.T, bodies.w.T], -1)
        pose = jnp.where(state.active[..., None], pose, state.pose)
        ball_pos = jnp.stack([bodies.bx, bodies.by], -1)
        ball_vel = jnp.stack([bodies.bvx, bodies.bvy], -1)

        # --- referee, control-step level ----------------------------------------------------------------
        owner = referee.ownership(pose, state.active, ball_pos, params.ownership_radius)
        went_out = ruling.out > 0
        last_owner = jnp.where(went_out, -1, state.last_owner)
        passes, losses, last_owner = referee.possession_events(owner, last_owner, a)
        in_coll = referee.collisions(pose, state.active, hl, ghw, params)
        onset = in_coll & ~state.in_collision
        m = cfg.max_team_size
        coll_events = jnp.stack([onset[:, :m].sum(1), onset[:, m:].sum(1)], -1).astype(jnp.int32)
        goal_events = (ruling.goal[:, None] == jnp.arange(2)).astype(jnp.int32)
        owner_team = referee.team_of(owner, a)
        owned = (owner_team[:, None] == jnp.arange(2)).astype(jnp.int32)
        time = state.time + 1
        terminated = ruling.goal >= 0
        truncated = (time >= self._max_steps_traced(params)) & ~terminated
        s = state.stats
        stats = GameStats(score=s.score + goal_events, length=s.length + 1, ball_out=s.ball_out + ruling.out,
                          passes=s.passes + passes, ownership_losses=s.ownership_losses + losses,
                          collisions=s.collisions + coll_events, owned_steps=s.owned_steps + owned,
                          catches=s.catches + catches)

        # --- rewards ------------------------------------------------------------------------------------
        rew, terms = reward.compute_rewards(reward.RewardInputs(
            x=bodies.x, y=bodies.y, sin=bodies.sin, cos=bodies.cos, vx=bodies.vx, vy=bodies.vy,
            bx=bodies.bx, by=bodies.by, bvx=bodies.bvx, bvy=bodies.bvy, active=active_t, hl=hl,
            goal=ruling.goal, ball_out=went_out, owner_team=owner_team, in_collision=in_coll.T), params)

        pose_hist = jnp.concatenate([state.pose[:, None], state.pose_hist], axis=1)[:, : cfg.history - 1]
        stepped = state.replace(pose=pose, vel=vel, ball_pos=ball_pos, ball_vel=ball_vel, time=time,
                                pose_hist=pose_hist, owner=owner, last_owner=last_owner, in_collision=in_coll,
                                stats=stats)
        done = terminated | truncated
        stepped = self._curriculum(stepped, done, params)
        final_obs = self._clean_obs(stepped, params, yaw_trig=(bodies.sin.T, bodies.cos.T))
        if cfg.auto_reset:
            new_state, clean = self._auto_reset(k_reset, stepped, final_obs, done, params)
        else:
            new_state, clean = stepped, final_obs
        k_actor, k_critic = _split2(k_obs)
        obs = Observation(
            actor=obs_lib.add_noise(clean, new_state.active, k_actor, params.noise_pos_actor,
                                    params.noise_vel_actor),
            critic=obs_lib.add_noise(clean, new_state.active, k_critic, params.noise_pos_critic,
                                     params.noise_vel_critic))
        info = {
            "reward_terms": terms,
            "final_obs": final_obs,
            "episode": stats,
            "events": {"goal": goal_events, "ball_out": ruling.out, "pass": passes, "ownership_loss": losses,
                       "collision": coll_events},
        }
        return new_state, obs, rew, terminated, truncated, info

    def _auto_reset(self, keys, stepped: GameState, final_obs, done: jax.Array, params: EnvParams):
        """Replace the games that ended (``done [B]``) by fresh ones drawn from their keys; returns the new state
        and its clean observation.

        A game's fresh start depends only on its own key and next levels, so only the games that ended need
        one. When at most ``EnvConfig.reset_slots`` games of the batch (chunk) ended, which is the common case,
        only that many fresh starts are computed, for the ended games' indices, and scattered into the batch;
        otherwise every game gets a fresh start and the ended ones take it. Both branches give the same result.
        """
        batch = stepped.batch_size

        def reset_all(_):
            fresh = self._reset_state(keys, params, stepped.next_field_level, stepped.next_ball_level, None)
            state = jax.tree.map(lambda f, x: jnp.where(_bcast(done, x), f, x), fresh, stepped)
            clean = jax.tree.map(lambda f, x: jnp.where(_bcast(done, x), f, x), self._clean_obs(fresh, params),
                                 final_obs)
            return state, clean

        slots = self.config.reset_slots * self._num_chunks(batch)            # reset_slots per chunk of games
        if slots == 0 or slots >= batch:
            return reset_all(None)

        def reset_few(_):
            idx = jnp.nonzero(done, size=slots, fill_value=batch)[0]         # ended games, then out-of-range fill
            src = jnp.minimum(idx, batch - 1)
            fresh = self._reset_state(keys[src], params, stepped.next_field_level[src],
                                      stepped.next_ball_level[src], None)
            put = lambda x, f: x.at[idx].set(f, mode="drop")                  # noqa: E731 (fill indices dropped)
            return (jax.tree.map(put, stepped, fresh),
                    jax.tree.map(put, final_obs, self._clean_obs(fresh, params)))

        return jax.lax.cond(jnp.sum(done) <= slots, reset_few, reset_all, None)

    @staticmethod
    def _curriculum(state: GameState, done: jax.Array, params: EnvParams) -> GameState:
        """Next field and ball-spawn levels of the games that just ended, from blue's result (see
        ``EnvParams.field_curriculum`` / ``ball_curriculum``). A field level of -1 means "draw one at reset"."""
        score = state.stats.score
        outcome = jnp.sign(score[:, 0] - score[:, 1]).astype(jnp.int32)          # +1 win, 0 draw, -1 loss
        field = state.field_level + outcome
        field = jnp.where(field > params.field_level_max, -1, jnp.maximum(field, params.field_level_min))
        ball = jnp.clip(state.ball_level + outcome, params.ball_level_min, params.ball_level_max)
        return state.replace(
            next_field_level=jnp.where(done & params.field_curriculum, field, state.next_field_level),
            next_ball_level=jnp.where(done & params.ball_curriculum, ball, state.next_ball_level))


def _split2(keys: jax.Array) -> tuple[jax.Array, jax.Array]:
    k = jax.vmap(jax.random.split)(keys)
    return k[:, 0], k[:, 1]


def _bcast(mask: jax.Array, x: jax.Array) -> jax.Array:
    return mask.reshape(mask.shape + (1,) * (x.ndim - 1))


def _shaped(name: str, value, shape, dtype=jnp.float32) -> jax.Array:
    arr = jnp.asarray(value, dtype)
    if arr.shape != tuple(shape):
        raise ValueError(f"{name} must have shape {list(shape)}; got {list(arr.shape)}")
    return arr
