"""The world of a served game: one game (batch 1, jitted) of our environment.

Agents driven by Sim2D clients are ``ExternalControl`` agents: each cycle their world-frame velocity is the
displacement the Sim2D movement model computed (scaled to m/s) and their yaw rate turns them to the Sim2D body
direction; our contacts still act on them. Sim2D kicks reach the ball as ``ball_dv``. Our own team (blue) acts
through normal actions from its policy (the heuristic bot or a learned checkpoint), computed inside the same
jitted function from the environment's observation.

The environment is configured for the Sim2D field: length 105 / scale, width 68 / scale, goal 14.02 / scale
(one field level), one control step per Sim2D cycle (``dt = cycle_s / substeps``), no time limit and no
automatic reset (the server's referee runs the game), and a fixed ball rolling resistance that the server
advertises as ``ball_decay``. Our physics decays the ball at every substep and moves it in between; the ball's
Sim2D velocity is its velocity times :func:`bridge.ball_travel_factor`, so that Sim2D's ``pos += vel; vel *=
ball_decay`` is exactly our ball's motion (reported, advertised and applied to kicks alike).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from marladona.config import EnvConfig
from marladona.env import ExternalControl, SoccerEnv
from marladona.env.layout import ACTION_SIZE
from marladona.sim2d import bridge
from marladona.sim2d.world import World, WorldStep


def load_policy(blue: str):
    """``(policy, EnvConfig overrides)`` for ``--blue``; the policy has the common signature ``(key, obs,
    env_params) -> actions [B, A, ACTION_SIZE]`` (:mod:`marladona.policy.interface`)."""
    if blue == "bot":
        from marladona.policy.bot import bot_policy

        return bot_policy, {}
    if blue in ("idle", "sim2d"):
        return None, {}
    try:
        from marladona.train.checkpoint import load_checkpoint
    except ImportError:
        raise ValueError(f"--blue={blue!r}: loading checkpoints is not available in this installation") from None
    ck = load_checkpoint(blue)
    policy = getattr(ck, "policy", None) or getattr(ck, "act", None) or (ck if callable(ck) else None)
    if policy is None:
        raise ValueError(f"--blue={blue!r}: the checkpoint has no policy")
    cfg = getattr(ck, "env_config", None)
    overrides = {}
    if cfg is not None:
        overrides = {"num_neighbours": cfg.num_neighbours, "history": cfg.history}
    return policy, overrides


class EnvWorld(World):
    """A served game in our JAX environment (see the module docstring)."""

    def __init__(
        self,
        team_size: int,
        scales: bridge.Scales,
        blue: str = "bot",
        noise: bool = True,
        seed: int = 0,
        substeps: int | None = None,
        capabilities: str = "native",
    ):
        substeps = EnvConfig().substeps if substeps is None else substeps
        self.team_size = team_size
        self.scales = scales
        base = SoccerEnv(EnvConfig(max_team_size=team_size)).default_params
        policy, overrides = load_policy(blue)
        self.config = EnvConfig(max_team_size=team_size, substeps=substeps, auto_reset=False, **overrides)
        self.env = SoccerEnv(self.config)
        # the mid-range rolling resistance, adjusted so that its decay per cycle is the advertised ball_decay
        mid = 0.5 * (base.ball_damping_min + base.ball_damping_max)
        damping = -math.log(bridge.advertised(math.exp(-mid * scales.cycle_s))) / scales.cycle_s
        length, width, goal = scales.field()
        self.params = self.env.default_params.replace(
            field_lengths=(length,),
            goal_widths=(goal,),
            field_width=width,
            field_level_min=0,
            field_level_max=0,
            dt=scales.cycle_s / substeps,
            episode_length_s=1.0e6,
            ball_damping_min=damping,
            ball_damping_max=damping,
            team_size_min=1,
            team_size_max=team_size,
        )
        self.params.validate(self.config)
        self.ball_travel = bridge.ball_travel_factor(damping, self.params.dt, substeps)
        """Sim2D ball velocity / our ball velocity (scaled): what our ball moves per cycle, see
        :func:`bridge.ball_travel_factor`."""
        self.model, self.ptype = bridge.model_for_our_world(
            agent_radius=self.params.agent_radius,
            ball_radius=self.params.ball_radius,
            kick_radius=self.params.kick_radius,
            ball_damping=damping,
            scales=scales,
            noise=noise,
            capabilities=capabilities,
            limits=bridge.AgentLimits.from_env(self.params, substeps),
            ball_travel=self.ball_travel,
        )
        self.internal = frozenset() if policy is None or blue == "sim2d" else frozenset(range(team_size))
        self._ext_mask = np.ones((1, self.num_slots), bool)
        for s in self.internal:
            self._ext_mask[0, s] = False
        self._key = jax.random.key(seed)
        self._damping = damping
        env, params, A = self.env, self.params, self.num_slots
        idle = policy is None

        def step_fn(key, state, mask, agent_vel, ball_dv):
            k_obs, k_pol, k_step = jax.random.split(key, 3)
            if idle:
                actions = jnp.zeros((1, A, ACTION_SIZE), jnp.float32)
            else:
                obs = env.observe(k_obs[None], state, params)
                actions = policy(k_pol, obs.actor, params)
            ext = ExternalControl(agent_mask=mask, agent_vel=agent_vel, ball_dv=ball_dv)
            state, _, _, _, _, info = env.step(k_step[None], state, actions, params, external=ext)
            return state, info["events"]

        self._step = jax.jit(step_fn)
        self._active = [False] * A
        self._pose = np.zeros((A, 3))
        self._vel = np.zeros((A, 3))
        self._ball = np.zeros(4)
        self.state = None
        self.reset([False] * A)
        # compile now: a first step that takes seconds would make Sim2D clients give up on the server
        warm, _ = self._step(
            self._key,
            self.state,
            self._ext_mask,
            np.zeros((1, A, 3), np.float32),
            np.zeros((1, 2), np.float32),
        )
        jax.block_until_ready(warm.pose)

    # ---- state <-> Sim2D ----------------------------------------------------------------------------------
    def _build(self, pose_ours: np.ndarray, ball_ours: np.ndarray) -> None:
        m = self.team_size
        ts = [[sum(self._active[:m]), sum(self._active[m:])]]
        order = np.arange(self.num_slots)
        self.state = self.env.make_state(
            pose_ours[None, order].astype(np.float32),
            ball_ours[None, :2].astype(np.float32),
            np.asarray(ts, np.int32),
            ball_vel=ball_ours[None, 2:4].astype(np.float32),
            ball_damping=self._damping,
            params=self.params,
        )
        self._pull()

    def _pull(self) -> None:
        s = jax.device_get(
            (self.state.pose[0], self.state.vel[0], self.state.ball_pos[0], self.state.ball_vel[0])
        )
        self._pose_ours = np.array(s[0], np.float64)
        self._vel_ours = np.array(s[1], np.float64)
        self._ball_ours = np.concatenate([np.array(s[2], np.float64), np.array(s[3], np.float64)])
        sc = self.scales
        for i in range(self.num_slots):
            x, y, th = self._pose_ours[i]
            self._pose[i] = (*sc.pos_to_sim(x, y), sc.yaw_to_sim(th))
            self._vel[i, :2] = sc.vel_to_sim(self._vel_ours[i, 0], self._vel_ours[i, 1])
        self._ball[:2] = sc.pos_to_sim(*self._ball_ours[:2])
        self._ball[2:] = np.array(sc.vel_to_sim(*self._ball_ours[2:])) * self.ball_travel

    def _push(
        self,
        pose_ours: np.ndarray | None = None,
        vel_ours: np.ndarray | None = None,
        ball_ours: np.ndarray | None = None,
    ) -> None:
        st = self.state
        kw = {}
        if pose_ours is not None:
            kw["pose"] = jnp.asarray(pose_ours[None], jnp.float32)
        if vel_ours is not None:
            kw["vel"] = jnp.asarray(vel_ours[None], jnp.float32)
        if ball_ours is not None:
            kw["ball_pos"] = jnp.asarray(ball_ours[None, :2], jnp.float32)
            kw["ball_vel"] = jnp.asarray(ball_ours[None, 2:4], jnp.float32)
        self.state = st.replace(**kw)
        self._pull()

    # ---- World interface ----------------------------------------------------------------------------------
    def reset(self, active: list[bool]) -> None:
        self._active = list(active)
        pose = self._pose_ours.copy() if self.state is not None else np.zeros((self.num_slots, 3))
        ball = self._ball_ours.copy() if self.state is not None else np.zeros(4)
        self._build(pose, ball)

    def poses(self):
        return [tuple(p) for p in self._pose]

    def vels(self):
        return [(v[0], v[1]) for v in self._vel]

    def ball(self):
        return tuple(self._ball)

    def set_poses(self, poses):
        pose, vel = self._pose_ours.copy(), self._vel_ours.copy()
        sc = self.scales
        for s, (x, y, body) in poses.items():
            pose[s] = (*sc.pos_to_ours(x, y), sc.yaw_to_ours(body))
            vel[s] = 0.0
        self._push(pose_ours=pose, vel_ours=vel)

    def set_ball(self, x, y, vx=0.0, vy=0.0):
        sc = self.scales
        k = 1.0 / self.ball_travel
        self._push(ball_ours=np.array([*sc.pos_to_ours(x, y), *sc.vel_to_ours(vx * k, vy * k)]))

    def step(self, ext, ball_vel):
        sc = self.scales
        A = self.num_slots
        agent_vel = np.zeros((1, A, 3), np.float32)
        for s, (dx, dy, body) in ext.items():
            vx, vy = sc.vel_to_ours(dx, dy)
            dyaw = bridge.wrap_rad(sc.yaw_to_ours(body) - self._pose_ours[s, 2])
            agent_vel[0, s] = (vx, vy, dyaw / sc.cycle_s)
        ball_dv = np.zeros((1, 2), np.float32)
        if ball_vel is not None:
            nvx, nvy = sc.vel_to_ours(ball_vel[0] / self.ball_travel, ball_vel[1] / self.ball_travel)
            ball_dv[0] = (nvx - self._ball_ours[2], nvy - self._ball_ours[3])
        before_ball = self._ball_ours.copy()
        self._key, k = jax.random.split(self._key)
        self.state, ev = self._step(k, self.state, self._ext_mask, agent_vel, ball_dv)
        ev, owner, coll = jax.device_get((ev, self.state.owner[0], self.state.in_collision[0]))
        self._pull()
        res = WorldStep()
        goal = np.asarray(ev["goal"][0])
        if goal[0] > 0:
            res.goal = 0
        elif goal[1] > 0:
            res.goal = 1
        if int(ev["ball_out"][0]) > 0 and res.goal is None:
            res.ball_out = True
            res.out_pos = (float(self._ball[0]), float(self._ball[1]))
        owner = int(owner)
        res.owner = -1 if owner < 0 else self.team_of(owner)
        res.passes = tuple(int(x) for x in np.asarray(ev["pass"][0]))
        res.ownership_losses = tuple(int(x) for x in np.asarray(ev["ownership_loss"][0]))
        res.collided = frozenset(int(i) for i in np.nonzero(np.asarray(coll))[0])
        if ball_vel is None and self.internal:
            dv = math.hypot(self._ball_ours[2] - before_ball[2], self._ball_ours[3] - before_ball[3])
            moved = math.hypot(self._ball_ours[0] - before_ball[0], self._ball_ours[1] - before_ball[1])
            if dv > 0.02 or moved > 0.01:
                reach = self.params.kick_radius + 0.05
                best, best_d = None, reach
                for s in self.internal:
                    if not self._active[s]:
                        continue
                    d = math.hypot(*(self._pose_ours[s, :2] - self._ball_ours[:2]))
                    if d < best_d:
                        best, best_d = s, d
                res.internal_touch = best
        return res

    def summary_extra(self) -> dict:
        length, width, goal = self.scales.field()
        return {"world": "env", "field_m": [length, width], "goal_width_m": goal}
