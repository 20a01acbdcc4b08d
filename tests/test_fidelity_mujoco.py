"""Fidelity of the planar physics against MuJoCo on the same scenes.

Each scene is simulated twice: by :func:`marladona.env.physics.substep` (0.02 s substeps, as in training)
and by MuJoCo with an equivalent MJCF model at a 200x finer time step (0.1 ms), which stands in for the
continuous dynamics. Masses, inertias, the velocity controller, the ball's rolling resistance and the
restitution are matched as described in docs/fidelity.md. The error of a body is the largest distance between
the two trajectories at equal times, divided by the path length MuJoCo's body travels in the scene; each scene
asserts the bound docs/fidelity.md justifies (2 % unless explained there).

Run this file as a script to print the comparison table of docs/fidelity.md.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marladona import EnvConfig, EnvParams
from marladona.env import physics

mujoco = pytest.importorskip("mujoco", reason="the MuJoCo fidelity tests need the `mujoco` package")

MJ_DT = 0.0001                # MuJoCo time step (s): 200 per substep of ours
CONTACT_TIMECONST = 0.002     # MuJoCo soft-contact time constant (s), 20 MuJoCo steps
FIELD_LEVEL = 3               # 5.4 x 3.6 m, goal 0.96 m: side walls at y = +-2.22, end walls at x = +-3.12
PARK = (0.0, -3.0)            # where an unused agent slot waits (inactive: no physics at all)
MIN_PATH = 0.3                # m; shorter paths are measured against the scene's longest (see Scene.bound)


@dataclass
class Scene:
    """Initial state and commands of one comparison scene (world frame, SI units)."""

    name: str
    duration: float
    agent_pose: list[tuple[float, float, float]] = field(default_factory=list)
    agent_vel: list[tuple[float, float, float]] = field(default_factory=list)
    # Piecewise-constant body-frame commands (v_x, v_y, w) per agent: [(t_start, (vx, vy, w)), ...].
    agent_cmd: list[list[tuple[float, tuple[float, float, float]]]] = field(default_factory=list)
    ball_pos: tuple[float, float] | None = None
    ball_vel: tuple[float, float] = (0.0, 0.0)
    ball_damping: float = 0.0
    overrides: dict = field(default_factory=dict)
    ball_model: str = "planar"    # "rolling": a 3-D sphere rolling on the ground in MuJoCo
    impact_speed: float = 0.5     # normal approach speed (m/s) at which MuJoCo's restitution is calibrated
    bound: float = 0.02           # asserted bound on the relative error (docs/fidelity.md)
    yaw_bound: float | None = None  # bound on the yaw error against the yaw turned (default: bound)
    # A body moved less than MIN_PATH (a standing agent shoved aside) is held to the bound times the scene's
    # longest path instead of its own.
    known_issue: str | None = None  # a disagreement traced to our physics (strict xfail until it is fixed)


SCENES = [
    Scene("ball_roll", duration=4.0, ball_pos=(-2.0, -0.5), ball_vel=(0.9, 0.3), ball_damping=0.4,
          ball_model="rolling"),
    Scene("agent_tracking", duration=4.0, agent_pose=[(0.0, 0.0, 0.0)], agent_vel=[(0.0, 0.0, 0.0)],
          agent_cmd=[[(0.0, (0.3, 0.1, 1.0)), (3.0, (-0.2, 0.0, -2.0))]]),
    Scene("head_on", duration=3.0, agent_pose=[(-0.5, 0.0, 0.0), (0.3, 0.0, math.pi)],
          agent_vel=[(0.35, 0.0, 0.0), (-0.2, 0.0, 0.0)],
          agent_cmd=[[(0.0, (0.35, 0.0, 0.0))], [(0.0, (0.2, 0.0, 0.0))]], impact_speed=0.55),
    Scene("head_on_bouncy", duration=3.0, agent_pose=[(-0.5, 0.0, 0.0), (0.3, 0.0, math.pi)],
          agent_vel=[(0.35, 0.0, 0.0), (-0.2, 0.0, 0.0)],
          agent_cmd=[[(0.0, (0.35, 0.0, 0.0))], [(0.0, (0.2, 0.0, 0.0))]],
          overrides={"restitution_agent_agent": 0.5}, impact_speed=0.55),
    Scene("ball_wall", duration=3.0, ball_pos=(0.5, 1.5), ball_vel=(0.4, 0.8), ball_damping=0.3,
          overrides={"restitution_static": 0.5, "friction_ball": 0.0}, impact_speed=0.6),
    # With wall friction the two contact models part: ours applies the Coulomb impulse of a rigid contact
    # (the tangential velocity drops by up to mu * (1 + e) * v_n in one substep), MuJoCo's soft contact spreads
    # the impact over ~10 ms and its regularised friction cone stays below the Coulomb limit, so the ball keeps
    # more tangential speed there (docs/fidelity.md).
    Scene("ball_wall_friction", duration=3.0, ball_pos=(0.5, 1.5), ball_vel=(0.4, 0.8), ball_damping=0.3,
          overrides={"restitution_static": 0.5}, impact_speed=0.6, bound=0.09),
    # MuJoCo's frictional soft contact cannot be made inelastic: the ball leaves the wall at ~5 % of its
    # normal approach speed and drifts ~5 cm from it over the remaining 2 s (docs/fidelity.md).
    Scene("ball_wall_inelastic", duration=3.0, ball_pos=(0.5, 1.5), ball_vel=(0.4, 0.8), ball_damping=0.3,
          impact_speed=0.6, bound=0.07),
    # Multi-contact scenes (docs/fidelity.md, "Coupled contacts"): agent A pushes agent B into the end wall;
    # A pushes B, which pushes C, slightly off-axis.
    Scene("push_into_wall", duration=3.0, agent_pose=[(1.8, 0.3, 0.0), (2.3, 0.3, 0.0)],
          agent_vel=[(0.0, 0.0, 0.0)] * 2, agent_cmd=[[(0.0, (0.6, 0.0, 0.0))], [(0.0, (0.0, 0.0, 0.0))]]),
    Scene("chain", duration=3.0, agent_pose=[(-1.0, 0.0, 0.0), (-0.6, 0.0, 0.0), (-0.39, 0.01, 0.0)],
          agent_vel=[(0.0, 0.0, 0.0)] * 3,
          agent_cmd=[[(0.0, (0.6, 0.0, 0.0))], [(0.0, (0.0, 0.0, 0.0))], [(0.0, (0.0, 0.0, 0.0))]]),
    # The light ball between heavy bodies (docs/fidelity.md, "Coupled contacts"). An agent drives the ball into
    # the side wall and keeps pushing.
    Scene("pin_ball_wall", duration=3.0, agent_pose=[(0.5, 1.2, math.pi / 2)], agent_vel=[(0.0, 0.0, 0.0)],
          agent_cmd=[[(0.0, (0.5, 0.0, 0.0))]], ball_pos=(0.5, 1.352)),
    # Two agents run at the ball from opposite sides, 3 cm off-centre, until it squirts out: an unstable scene,
    # in which MuJoCo itself moves the ball by 7 mm when the offset changes by 1 mm. Ours is 1.5 cm off at the
    # squirt, which a 2 mm change of the offset gives (docs/fidelity.md): bound 3 % of the longest path.
    Scene("ball_squeeze", duration=3.0, agent_pose=[(-0.6, 0.0, 0.0), (0.6, 0.03, math.pi)],
          agent_vel=[(0.0, 0.0, 0.0)] * 2, agent_cmd=[[(0.0, (0.5, 0.0, 0.0))], [(0.0, (0.4, 0.0, 0.0))]],
          ball_pos=(0.0, 0.0), bound=0.03, yaw_bound=0.1),
    # An agent pushes the ball along the end wall, heading slightly into it (the ball behind the goal line):
    # the ball wedged between the agent and the wall slides along the wall.
    Scene("push_ball_along_wall", duration=1.9, agent_pose=[(2.95, -1.2, math.pi / 2 - 0.35)],
          agent_vel=[(0.0, 0.0, 0.0)], agent_cmd=[[(0.0, (0.35, 0.0, 0.0))]], ball_pos=(3.07, -1.107)),
    # An agent dribbles the ball past a standing agent whose disc overlaps the ball's path.
    Scene("ball_past_agent", duration=3.0, agent_pose=[(-1.0, 0.0, 0.0), (-0.3, 0.12, 0.0)],
          agent_vel=[(0.0, 0.0, 0.0)] * 2, agent_cmd=[[(0.0, (0.35, 0.0, 0.0))], [(0.0, (0.0, 0.0, 0.0))]],
          ball_pos=(-0.848, 0.0)),
    # An agent pushes the ball into a goal post off-centre; the ball slides round it, and the friction at the
    # ball turns the agent: 0.05 of 0.56 rad apart from MuJoCo's (docs/fidelity.md), bound 10 % of the yaw turned.
    Scene("ball_post", duration=3.0, agent_pose=[(2.0, 0.42, 0.0)], agent_vel=[(0.0, 0.0, 0.0)],
          agent_cmd=[[(0.0, (0.35, 0.0, 0.0))]], ball_pos=(2.152, 0.42), yaw_bound=0.1),
    # The ball bounces off a goal post off-centre (restitution 0.5, no friction).
    Scene("ball_post_bouncy", duration=2.0, ball_pos=(2.0, 0.4), ball_vel=(0.8, 0.0), ball_damping=0.3,
          overrides={"restitution_static": 0.5, "friction_ball": 0.0}, impact_speed=0.6),
]


def _params(scene: Scene) -> EnvParams:
    return EnvParams(**scene.overrides)


def _cmd_at(schedule, t: float) -> tuple[float, float, float]:
    current = (0.0, 0.0, 0.0)
    for t0, cmd in schedule:
        if t >= t0 - 1e-9:
            current = cmd
    return current


# --- ours -----------------------------------------------------------------------------------------------

def run_ours(scene: Scene, iterations: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Agent poses ``[n, A, 3]`` and ball positions ``[n, 2]`` after each of the ``n`` substeps (``iterations``
    contact iterations per substep; default: ``EnvConfig``'s)."""
    params = _params(scene)
    dt = params.dt
    n = int(round(scene.duration / dt))
    num_a = max(len(scene.agent_pose), 1)
    pose = np.array(scene.agent_pose or [(*PARK, 0.0)], np.float32)
    vel = np.array(scene.agent_vel or [(0.0, 0.0, 0.0)], np.float32)
    active = np.array([bool(scene.agent_pose)] * num_a)[:, None]
    ball = scene.ball_pos if scene.ball_pos is not None else (0.0, -1.5)
    cmds = np.array([[_cmd_at(sch, k * dt) for sch in scene.agent_cmd] or [(0.0, 0.0, 0.0)]
                     for k in range(n)], np.float32)                              # [n, A, 3]
    hl = 0.5 * params.field_lengths[FIELD_LEVEL]
    ghw = 0.5 * params.goal_widths[FIELD_LEVEL]
    geo = physics.Geometry(hl=jnp.array([hl]), hw=jnp.array([0.5 * params.field_width]), ghw=jnp.array([ghw]))
    col = lambda a: jnp.asarray(a, jnp.float32)[:, None]                          # [A] -> [A, B=1]
    bodies = physics.Bodies(x=col(pose[:, 0]), y=col(pose[:, 1]), th=col(pose[:, 2]),
                            vx=col(vel[:, 0]), vy=col(vel[:, 1]), w=col(vel[:, 2]),
                            bx=jnp.array([ball[0]]), by=jnp.array([ball[1]]),
                            bvx=jnp.array([scene.ball_vel[0]]), bvy=jnp.array([scene.ball_vel[1]]))
    zeros = jnp.zeros((num_a, 1))
    iterations = EnvConfig().contact_iterations if iterations is None else iterations
    damping = jnp.array([scene.ball_damping], jnp.float32)

    @jax.jit
    def run(bodies, cmds):
        def body(b, c):
            cmd = physics.Commands(vx=c[:, 0:1], vy=c[:, 1:2], w=c[:, 2:3], kx=zeros, ky=zeros,
                                   ext=zeros > 0, ext_vx=zeros, ext_vy=zeros, ext_w=zeros)
            b = physics.substep(b, cmd, jnp.asarray(active), damping, geo, params, iterations)
            return b, (jnp.stack([b.x[:, 0], b.y[:, 0], b.th[:, 0]], -1), jnp.stack([b.bx[0], b.by[0]]))

        return jax.lax.scan(body, bodies, cmds)[1]

    agents, balls = run(bodies, jnp.asarray(cmds))
    return np.asarray(agents, np.float64), np.asarray(balls, np.float64)


# --- MuJoCo ---------------------------------------------------------------------------------------------

@functools.cache
def mujoco_dampratio(restitution: float, speed: float) -> float:
    """The solref damping ratio with which a MuJoCo contact (time constant CONTACT_TIMECONST, constant
    impedance SOLIMP, time step MJ_DT) bounces with ``restitution`` at normal approach ``speed``, found by
    bisection on a 1-D impact. MuJoCo's unilateral spring-damper contact does not follow the
    linear-oscillator formula, and a contact never gets exactly inelastic, so e = 0 is taken as e = 0.001."""
    target = max(restitution, 1e-3)
    xml = f"""<mujoco><option timestep="{MJ_DT}" gravity="0 0 0" integrator="Euler"/>
  <worldbody><geom name="wall" type="box" pos="0 0.5 0" size="1 0.5 1" contype="0" conaffinity="0"/>
    <body pos="0 -0.101 0"><joint type="slide" axis="0 1 0"/>
      <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
      <geom name="ball" type="sphere" size="0.1" contype="0" conaffinity="0"/></body></worldbody>
  <contact><pair geom1="ball" geom2="wall" condim="1" solref="{{}} {{}}" solimp="{SOLIMP}"/></contact>
</mujoco>"""

    def bounce(zeta: float) -> float:
        model = mujoco.MjModel.from_xml_string(xml.format(CONTACT_TIMECONST, zeta))
        data = mujoco.MjData(model)
        data.qvel[0] = speed
        for _ in range(int(round(0.1 / MJ_DT))):
            mujoco.mj_step(model, data)
        return -data.qvel[0] / speed

    lo, hi = math.log(0.02), math.log(100.0)          # e decreases with the damping ratio
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if bounce(math.exp(mid)) > target else (lo, mid)
    return math.exp(0.5 * (lo + hi))


# Constant impedance: the contact is a linear spring-damper while it pushes.
SOLIMP = "0.99 0.99 0.001"
GROUND_SOLREF = "0.02 1"      # MuJoCo's default, for the ball resting on the ground (rolling scene)


def build_mjcf(scene: Scene) -> str:
    """The MJCF model of a scene. Agents: planar (slide x, slide y, hinge yaw) spheres of the agent radius
    floating at one height, velocity actuators on a body-frame site (force = force_gain * (v_cmd - v_body))
    and on the yaw hinge (torque = torque_gain * (w_cmd - w)). Ball: planar disc (slide x, y) with slide
    damping giving the decay rate, or a 3-D sphere rolling on a plane with a rolling-resistance torque
    -c * omega. Contacts are explicit pairs carrying the friction and the (calibrated) restitution of each
    pair type."""
    p = _params(scene)
    hl = 0.5 * p.field_lengths[FIELD_LEVEL]
    hw = 0.5 * p.field_width
    wall_x, wall_y = hl + p.wall_margin, hw + p.wall_margin
    rolling = scene.ball_model == "rolling"
    ball_inertia = 1e-4                       # the public code's ball inertia (kg m^2)
    z = p.ball_radius                          # every planar body sits at the ball's centre height
    inert = 'contype="0" conaffinity="0"'
    parts = [f"""<mujoco model="{scene.name}">
  <option timestep="{MJ_DT}" gravity="0 0 {-9.81 if rolling else 0.0}" integrator="Euler" cone="elliptic"/>
  <worldbody>"""]
    statics = []
    if rolling:
        parts.append(f'    <geom name="ground" type="plane" size="10 10 0.1" {inert}/>')
    for i, (along_x, sgn) in enumerate([(True, 1), (True, -1), (False, 1), (False, -1)]):
        # Walls 0.5 m thick just outside wall_x / wall_y.
        cx, cy = (0.0, sgn * (wall_y + 0.25)) if along_x else (sgn * (wall_x + 0.25), 0.0)
        hx, hy = (wall_x + 0.5, 0.25) if along_x else (0.25, wall_y + 0.5)
        parts.append(f'    <geom name="wall{i}" type="box" pos="{cx} {cy} {z}" size="{hx} {hy} 0.5" '
                     f'{inert}/>')
        statics.append(f"wall{i}")
    ghw = 0.5 * p.goal_widths[FIELD_LEVEL]
    for i, (sx, sy) in enumerate([(1, 1), (1, -1), (-1, 1), (-1, -1)]):
        parts.append(f'    <geom name="post{i}" type="cylinder" pos="{sx * hl} {sy * ghw} {z}" '
                     f'size="{p.post_radius} 0.5" {inert}/>')
        statics.append(f"post{i}")
    agents = []
    for i, (ax, ay, _) in enumerate(scene.agent_pose):
        inertia = f"{p.agent_inertia} {p.agent_inertia} {p.agent_inertia}"
        parts.append(f"""    <body name="agent{i}" pos="{ax} {ay} {z}">
      <joint name="a{i}x" type="slide" axis="1 0 0"/>
      <joint name="a{i}y" type="slide" axis="0 1 0"/>
      <joint name="a{i}yaw" type="hinge" axis="0 0 1"/>
      <inertial pos="0 0 0" mass="{p.agent_mass}" diaginertia="{inertia}"/>
      <geom name="agent{i}" type="sphere" size="{p.agent_radius}" {inert}/>
      <site name="agent{i}"/>
    </body>""")
        agents.append(f"agent{i}")
    if scene.ball_pos is not None:
        bx, by = scene.ball_pos
        if rolling:
            c = scene.ball_damping * (p.ball_mass * p.ball_radius ** 2 + ball_inertia)
            joints = f"""      <joint name="bx" type="slide" axis="1 0 0"/>
      <joint name="by" type="slide" axis="0 1 0"/>
      <joint name="bz" type="slide" axis="0 0 1"/>
      <joint name="brot" type="ball" damping="{c}"/>"""
        else:
            d = scene.ball_damping * p.ball_mass
            joints = f"""      <joint name="bx" type="slide" axis="1 0 0" damping="{d}"/>
      <joint name="by" type="slide" axis="0 1 0" damping="{d}"/>"""
        parts.append(f"""    <body name="ball" pos="{bx} {by} {z}">
{joints}
      <inertial pos="0 0 0" mass="{p.ball_mass}" diaginertia="{ball_inertia} {ball_inertia} {ball_inertia}"/>
      <geom name="ball" type="sphere" size="{p.ball_radius}" {inert}/>
    </body>""")
    parts.append("  </worldbody>\n  <contact>")

    def pair(g1: str, g2: str, mu: float, restitution: float | None) -> None:
        ref = (GROUND_SOLREF if restitution is None
               else f"{CONTACT_TIMECONST} {mujoco_dampratio(restitution, scene.impact_speed):.6f}")
        parts.append(f'    <pair geom1="{g1}" geom2="{g2}" condim="3" '
                     f'friction="{mu} {mu} 0.005 0.0001 0.0001" solref="{ref}" solimp="{SOLIMP}"/>')

    for i, a in enumerate(agents):
        for b in agents[i + 1:]:
            pair(a, b, p.friction_agent_agent, p.restitution_agent_agent)
        for w in statics:
            pair(a, w, p.friction_static, p.restitution_static)
        if scene.ball_pos is not None:
            pair(a, "ball", p.friction_ball, p.restitution_agent_ball)
    if scene.ball_pos is not None:
        for w in statics:
            pair("ball", w, p.friction_ball, p.restitution_static)
        if rolling:
            pair("ball", "ground", p.friction_ball, None)
    parts.append("  </contact>\n  <actuator>")
    for i in range(len(scene.agent_pose)):
        for gear in ("1 0 0 0 0 0", "0 1 0 0 0 0"):     # body-frame x and y force on the agent's site
            parts.append(f'    <velocity site="agent{i}" gear="{gear}" kv="{p.force_gain}" '
                         f'ctrllimited="false"/>')
        parts.append(f'    <velocity joint="a{i}yaw" kv="{p.torque_gain}" ctrllimited="false"/>')
    parts.append("  </actuator>\n</mujoco>")
    return "\n".join(parts)


def run_mujoco(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """Agent poses ``[n, A, 3]`` and ball positions ``[n, 2]`` at the times of :func:`run_ours`."""
    p = _params(scene)
    model = mujoco.MjModel.from_xml_string(build_mjcf(scene))
    data = mujoco.MjData(model)
    per_sub = int(round(p.dt / MJ_DT))
    n = int(round(scene.duration / p.dt))
    num_a = len(scene.agent_pose)
    dof = {model.joint(j).name: model.jnt_dofadr[j] for j in range(model.njnt)}
    adr = {model.joint(j).name: model.jnt_qposadr[j] for j in range(model.njnt)}
    # The slide joints precede the hinge, so they move along the world axes; the hinge angle is the yaw.
    for i, (vx, vy, w) in enumerate(scene.agent_vel):
        data.qvel[[dof[f"a{i}x"], dof[f"a{i}y"], dof[f"a{i}yaw"]]] = (vx, vy, w)
        data.qpos[adr[f"a{i}yaw"]] = scene.agent_pose[i][2]
    if scene.ball_pos is not None:
        data.qvel[[dof["bx"], dof["by"]]] = scene.ball_vel
        if scene.ball_model == "rolling":
            # Rolling without slipping from the start: v = omega x (r e_z).
            r = p.ball_radius
            data.qvel[dof["brot"]:dof["brot"] + 3] = (-scene.ball_vel[1] / r, scene.ball_vel[0] / r, 0.0)
    agents = np.zeros((n, max(num_a, 1), 3))
    balls = np.zeros((n, 2))
    kick = _mujoco_kick(scene, model, data, adr, dof) if num_a and scene.ball_pos is not None else None
    for k in range(n):
        data.ctrl[:] = np.array([_cmd_at(sch, k * p.dt) for sch in scene.agent_cmd]).ravel() if num_a else []
        for _ in range(per_sub):
            if kick is not None:
                kick()
            mujoco.mj_step(model, data)
        for i in range(num_a):
            agents[k, i] = (scene.agent_pose[i][0] + data.qpos[adr[f"a{i}x"]],
                            scene.agent_pose[i][1] + data.qpos[adr[f"a{i}y"]],
                            data.qpos[adr[f"a{i}yaw"]])
        if scene.ball_pos is not None:
            balls[k] = (scene.ball_pos[0] + data.qpos[adr["bx"]], scene.ball_pos[1] + data.qpos[adr["by"]])
    return agents, balls


def _mujoco_kick(scene: Scene, model, data, adr: dict, dof: dict):
    """The kick law on the MuJoCo side, as ours applies it: while the ball centre lies in an agent's kickable
    area (closer than ``kick_radius``, in front, within ``kick_half_width`` laterally), that agent pushes the
    ball with ``kick_gain * (v_kick - v_ball)``, summed over kickers; the scenes command no kick (v_kick = 0),
    so a kickable ball is braked. Returns a function that sets the force before each MuJoCo step."""
    p = _params(scene)
    ball = model.body("ball").id
    x0 = [(pose[0], pose[1]) for pose in scene.agent_pose]
    b0 = scene.ball_pos

    def apply() -> None:
        bx, by = b0[0] + data.qpos[adr["bx"]], b0[1] + data.qpos[adr["by"]]
        bvx, bvy = data.qvel[dof["bx"]], data.qvel[dof["by"]]
        fx = fy = 0.0
        for i, (ax0, ay0) in enumerate(x0):
            dx, dy = bx - ax0 - data.qpos[adr[f"a{i}x"]], by - ay0 - data.qpos[adr[f"a{i}y"]]
            th = data.qpos[adr[f"a{i}yaw"]]
            c, s = math.cos(th), math.sin(th)
            if (dx * dx + dy * dy < p.kick_radius ** 2 and c * dx + s * dy > 0
                    and abs(-s * dx + c * dy) < p.kick_half_width):
                fx -= p.kick_gain * bvx
                fy -= p.kick_gain * bvy
        data.xfrc_applied[ball, :2] = (fx, fy)

    return apply


# --- comparison -----------------------------------------------------------------------------------------

def _path_length(xy: np.ndarray, start: np.ndarray) -> float:
    pts = np.concatenate([start[None], xy])
    return float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=-1)))


def compare(scene: Scene, iterations: int | None = None, mujoco_run=None) -> dict:
    """Per moving body: path length (MuJoCo), max position error, relative error; plus the yaw error
    (``iterations`` contact iterations for ours; ``mujoco_run``: a :func:`run_mujoco` result to reuse)."""
    ours_a, ours_b = run_ours(scene, iterations)
    mj_a, mj_b = run_mujoco(scene) if mujoco_run is None else mujoco_run
    rows = {}
    for i, pose0 in enumerate(scene.agent_pose):
        length = _path_length(mj_a[:, i, :2], np.array(pose0[:2]))
        err = float(np.max(np.linalg.norm(ours_a[:, i, :2] - mj_a[:, i, :2], axis=-1)))
        d_yaw = np.angle(np.exp(1j * (ours_a[:, i, 2] - mj_a[:, i, 2])))
        turned = float(np.sum(np.abs(np.diff(np.concatenate([[pose0[2]], mj_a[:, i, 2]])))))
        rows[f"agent{i}"] = {"path_m": length, "max_err_m": err, "rel_err": err / length,
                             "yaw_err_rad": float(np.max(np.abs(d_yaw))), "turned_rad": turned,
                             "end_ours": ours_a[-1, i, :2].tolist(), "end_mujoco": mj_a[-1, i, :2].tolist()}
    if scene.ball_pos is not None:
        length = _path_length(mj_b, np.array(scene.ball_pos))
        err = float(np.max(np.linalg.norm(ours_b - mj_b, axis=-1)))
        rows["ball"] = {"path_m": length, "max_err_m": err, "rel_err": err / length,
                        "end_ours": ours_b[-1].tolist(), "end_mujoco": mj_b[-1].tolist()}
    return rows


def _marks(scene: Scene) -> list:
    return [pytest.mark.xfail(strict=True, reason=scene.known_issue)] if scene.known_issue else []


@pytest.mark.parametrize("scene", [pytest.param(s, id=s.name, marks=_marks(s)) for s in SCENES])
def test_trajectories_agree_with_mujoco(scene):
    rows = compare(scene)
    longest = max(r["path_m"] for r in rows.values())
    assert longest > MIN_PATH, f"{scene.name}: the scene must move its bodies"
    for body, r in rows.items():
        assert r["max_err_m"] < scene.bound * max(r["path_m"], longest if r["path_m"] < MIN_PATH else 0.0), \
            f"{scene.name}/{body}: {r}"
        if "turned_rad" in r and r["turned_rad"] > 0.5:
            yaw_bound = scene.bound if scene.yaw_bound is None else scene.yaw_bound
            assert r["yaw_err_rad"] < yaw_bound * r["turned_rad"], f"{scene.name}/{body}: {r}"


@pytest.mark.parametrize("name", ["pin_ball_wall", "ball_squeeze", "push_ball_along_wall", "ball_post"])
def test_squeezed_ball_stays_outside_the_agents(name):
    """The ball between a pushing agent and a wall, a post or a second agent overlaps the agents by less than
    2 mm (MuJoCo: about 1 mm); with every ball row solved alone at the ball's own mass (contact model 1 without
    its rigid spacer) the agents overran the ball between two agents by more than 3 cm."""
    scene = next(s for s in SCENES if s.name == name)
    assert max_penetration(scene, *run_ours(scene)) < 0.002
    if name == "ball_squeeze":
        light = Scene(**{**scene.__dict__,
                         "overrides": {"contact_model": 1, "ball_coupled_mass": EnvParams().ball_mass}})
        assert max_penetration(light, *run_ours(light)) > 0.03

def _old_physics(scene: Scene) -> Scene:
    return Scene(**{**scene.__dict__, "overrides": {**scene.overrides, "contact_model": 1, "ball_coupled_mass": 27.4}})


def test_ball_pushed_along_the_wall_moves_as_in_mujoco_only_with_the_current_contact_model():
    """Contact model 1 (the squeezed ball 27.4 kg in every direction) held the ball pushed along the wall almost
    still; the current model follows MuJoCo (the scene's bound), the old one is off by more than 30 %."""
    scene = next(s for s in SCENES if s.name == "push_ball_along_wall")
    mj = run_mujoco(scene)
    assert compare(scene, mujoco_run=mj)["ball"]["rel_err"] < scene.bound
    assert compare(_old_physics(scene), mujoco_run=mj)["ball"]["rel_err"] > 0.3


def _exit_direction(balls: np.ndarray) -> float:
    d = balls[-1] - balls[-25]
    return math.degrees(math.atan2(d[1], d[0]))


def test_post_bounce_leaves_in_mujocos_direction():
    """With restitution, the ball bounced off a post leaves in MuJoCo's direction (within 2 degrees), because the
    bounce takes the normal at the impact point; contact model 1 took it up to a substep's travel earlier."""
    scene = next(s for s in SCENES if s.name == "ball_post_bouncy")
    mj = _exit_direction(run_mujoco(scene)[1])
    assert abs(_exit_direction(run_ours(scene)[1]) - mj) < 2.0
    assert abs(_exit_direction(run_ours(_old_physics(scene))[1]) - mj) > 4.0


def test_mujoco_scene_is_sensitive_to_the_physics():
    """The comparison fails when the physics is wrong: a 20 % heavier agent breaks the tracking bound."""
    scene = next(s for s in SCENES if s.name == "agent_tracking")
    wrong = Scene(**{**scene.__dict__, "overrides": {"agent_mass": 1.2 * EnvParams().agent_mass}})
    ours_a, _ = run_ours(wrong)
    mj_a, _ = run_mujoco(scene)
    err = np.max(np.linalg.norm(ours_a[:, 0, :2] - mj_a[:, 0, :2], axis=-1))
    assert err / _path_length(mj_a[:, 0, :2], np.zeros(2)) > scene.bound


def max_penetration(scene: Scene, agents: np.ndarray, balls: np.ndarray) -> float:
    """Largest overlap (m) of two agents or of an agent and the ball over a trajectory of the scene."""
    p = _params(scene)
    worst = 0.0
    for i in range(len(scene.agent_pose)):
        for j in range(i + 1, len(scene.agent_pose)):
            d = np.linalg.norm(agents[:, i, :2] - agents[:, j, :2], axis=-1)
            worst = max(worst, float(np.max(2 * p.agent_radius - d)))
        if scene.ball_pos is not None:
            d = np.linalg.norm(agents[:, i, :2] - balls, axis=-1)
            worst = max(worst, float(np.max(p.agent_radius + p.ball_radius - d)))
    return worst


def _main(argv: list[str]) -> None:
    import argparse

    ap = argparse.ArgumentParser(description="Print the comparison table of docs/fidelity.md.")
    ap.add_argument("--iterations", type=int, nargs="+", default=None,
                    help="contact iterations to compare (default: EnvConfig's); several give one column each")
    args = ap.parse_args(argv)
    its = args.iterations or [EnvConfig().contact_iterations]
    head = " | ".join(f"error / path ({k} it.)" for k in its)
    print(f"| scene | body | path (m) | max error (m) | {head} | yaw error (rad) | bound |")
    print("|---|---|---|---|" + "---|" * len(its) + "---|---|")
    pens = []
    for s in SCENES:
        mj = run_mujoco(s)
        rows = [compare(s, k, mj) for k in its]
        for body, r in rows[0].items():
            yaw = f"{r['yaw_err_rad']:.4f} of {r['turned_rad']:.2f}" if "yaw_err_rad" in r else "-"
            errs = " | ".join(f"{100 * rk[body]['rel_err']:.2f} %" for rk in rows)
            print(f"| {s.name} | {body} | {r['path_m']:.3f} | {r['max_err_m']:.4f} | {errs} | {yaw} | "
                  f"{100 * s.bound:.0f} %{' (known issue)' if s.known_issue else ''} |")
        if len(s.agent_pose) + (s.ball_pos is not None) > 1:
            pens.append((s.name, max_penetration(s, *mj), [max_penetration(s, *run_ours(s, k)) for k in its]))
    print("\n| scene | max overlap MuJoCo (mm) | " + " | ".join(f"ours, {k} it. (mm)" for k in its) + " |")
    print("|---|---|" + "---|" * len(its))
    for name, mj_pen, ours_pen in pens:
        print(f"| {name} | {1000 * mj_pen:.1f} | " + " | ".join(f"{1000 * x:.1f}" for x in ours_pen) + " |")


if __name__ == "__main__":
    import sys

    _main(sys.argv[1:])
