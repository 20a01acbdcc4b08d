"""Between the Sim2D world and ours: coordinates and scales, and the Sim2D movement, stamina and kick models.

**Coordinates.** Sim2D uses one global frame: x to the right (the left team attacks +x), y *down*, angles in
degrees from +x toward +y, in (-180, 180]. Our world frame has blue attacking +x, y to the left and yaw from
+x toward +y. The Sim2D team that connects first (side ``l``) is our *red* team (it defends our +x goal), so
the map is a point reflection plus a scale, which keeps the sense of rotation::

    p_ours = -p_sim / length_scale          yaw_ours = radians(dir_sim) + pi
    v_ours [m/s] = -v_sim [m/cycle] / length_scale / cycle_s

``length_scale`` is 19 Sim2D metres per metre (the public MARLadona code's constant: 105 / 19 = 5.53 m and
68 / 19 = 3.58 m, our 5.4 x 3.6 m field) and ``cycle_s`` is the time of our game per Sim2D cycle, 0.1 s (the
public code's time factor 10, also Sim2D's own 100 ms step), so one second is the same in both worlds.

**Models** (all in Sim2D units: m, m/cycle, degrees, cycles), after rcssserver 19 (see ``docs/sim2d.md``):

* dash (rcssserver 19's two legs): each leg ``accel = effort * power * dir_rate(dir) * dash_power_rate`` in
  direction ``body + dir`` from its share of the stamina use ``power`` (at most ``stamina + extra_stamina``);
  the mean of the legs' accelerations is queued and their difference turns the body;
* step: accel clipped to ``player_accel_max``, ``vel += accel`` clipped to ``player_speed_max``, noise
  ``polar(U(0, player_rand * |vel|), U(-pi, pi))``, ``pos += vel``, ``vel *= player_decay``;
* turn: ``body += (1 + U(-player_rand, player_rand)) * moment / (1 + inertia_moment * |vel|)``;
* stamina: recovery / effort decay below thresholds, regeneration ``recovery * stamina_inc_max`` bounded by
  the capacity;
* kick: ``eff = power * kick_power_rate * (1 - 0.25 dir_diff / 180 - 0.25 dist_ball / kickable_margin)``,
  accel ``polar(eff, body + dir)`` plus noise, clipped to ``ball_accel_max``, ball speed clipped to
  ``ball_speed_max``;
* tackle and goalie catch with their probability models.

Every function here is plain Python on floats, so the tests can check each formula directly.
"""

from __future__ import annotations

import dataclasses
import math
import random
import re

from marladona.sim2d.sexp import fmt

SIM2D_LENGTH_SCALE = 19.0
"""Sim2D metres per metre of our field (public MARLadona constant ``SIMULATION2D_SCALER``)."""
SIM2D_TIME_SCALE = 0.1
"""Seconds of our game per Sim2D cycle (1 / the public constant ``SIMULATION2D_TIME_FACTOR`` = 10)."""
LENGTH_SCALE_RANGE = (1.0, 1000.0)
"""Length scales a bridge accepts (``Scales.length``, ``serve-sim2d --length-scale``)."""
TIME_SCALE_RANGE = (0.01, 1.0)
"""Time scales a bridge accepts (``Scales.cycle_s``, ``serve-sim2d --time-scale``)."""

PITCH_LENGTH = 105.0
PITCH_WIDTH = 68.0
GOAL_WIDTH = 14.02
MIN_GOAL_WIDTH = 2.0
"""Narrowest goal a server may be told to play (``Scales.goal_width``, Sim2D metres)."""

GOAL_DEPTH = 2.44
PENALTY_AREA_LENGTH = 16.5
PENALTY_AREA_WIDTH = 40.32
GOAL_AREA_LENGTH = 5.5
GOAL_AREA_WIDTH = 18.32
CENTER_CIRCLE_R = 9.15
PITCH_MARGIN = 5.0

TEAM_NAME_CHARS = "-+_a-zA-Z0-9"
"""Characters of a team name in ``init`` (``-``, ``+``, ``_``, letters and digits), at most 15 of them; the server
refuses others, and game logs write names with these only."""
TEAM_NAME_RE = re.compile(rf"^[{TEAM_NAME_CHARS}]{{1,15}}$")


def check_goal_width(name: str, value: float) -> None:
    """Raise ``ValueError`` naming ``name``, ``value`` and the allowed range unless ``value`` is a goal width
    (Sim2D metres) a server can play: from :data:`MIN_GOAL_WIDTH` to the pitch width."""
    from marladona.config import check_range

    check_range(name, value, MIN_GOAL_WIDTH, PITCH_WIDTH)


def team_name(text: str) -> str:
    """``text`` as a valid team name: other characters become ``_``, cut to 15; empty gives ``null``."""
    return re.sub(rf"[^{TEAM_NAME_CHARS}]", "_", text)[:15] or "null"


def wrap_deg(a: float) -> float:
    """Normalise an angle in degrees to (-180, 180]."""
    a = math.fmod(a, 360.0)
    if a <= -180.0:
        a += 360.0
    elif a > 180.0:
        a -= 360.0
    return a


def wrap_rad(a: float) -> float:
    """Normalise an angle in radians to (-pi, pi]."""
    return math.radians(wrap_deg(math.degrees(a)))


def normalize_rad(a: float) -> float:
    """rcssserver's ``normalize_angle``: radians to [-pi, pi] (both ends kept as they come)."""
    if abs(a) > 2.0 * math.pi:
        a = math.fmod(a, 2.0 * math.pi)
    if a < -math.pi:
        a += 2.0 * math.pi
    if a > math.pi:
        a -= 2.0 * math.pi
    return a


def rcss_deg(rad: float) -> int:
    """An angle as rcssserver prints it in ``sense_body`` and v8+ ``hear`` (``Rad2IDeg`` of the normalised
    angle): whole degrees, truncated toward zero (-15.9 -> -15, 9.99 -> 9; -pi -> -180, pi -> 180)."""
    return int(math.degrees(normalize_rad(rad)))


def rcss_deg_round(rad: float) -> int:
    """rcssserver's ``Rad2IDegRound`` of the normalised angle (``see`` v7+, ``see_global``, v7 ``hear``): whole
    degrees, rounded to the nearest, halves to even (C's ``rint``)."""
    return int(round(math.degrees(normalize_rad(rad))))


def advertised(x: float) -> float:
    """``x`` as the parameter messages print it (``%g``, 6 significant digits): the server simulates the
    values it sends."""
    return float(fmt(float(x)))


def polar(r: float, deg: float) -> tuple[float, float]:
    t = math.radians(deg)
    return r * math.cos(t), r * math.sin(t)


# ------------------------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Scales:
    """The map between Sim2D and our world frame (see the module docstring)."""

    length: float = SIM2D_LENGTH_SCALE
    """Sim2D metres per metre of our field."""
    cycle_s: float = SIM2D_TIME_SCALE
    """Seconds of our game per Sim2D cycle."""
    goal_width: float = GOAL_WIDTH
    """Sim2D metres between the goal posts' centres: rcssserver's ``goal_width`` (14.02 m, 0.74 m of ours at
    the default scale), advertised in ``server_param`` and simulated. The flags stay where librcsc's
    landmark table has them, which it builds with the default width before ``server_param`` arrives."""

    def __post_init__(self) -> None:
        from marladona.config import check_range

        check_range("Scales.length", self.length, *LENGTH_SCALE_RANGE)
        check_range("Scales.cycle_s", self.cycle_s, *TIME_SCALE_RANGE)
        check_goal_width("Scales.goal_width", self.goal_width)

    def pos_to_ours(self, x: float, y: float) -> tuple[float, float]:
        return -x / self.length, -y / self.length

    def pos_to_sim(self, x: float, y: float) -> tuple[float, float]:
        return -x * self.length, -y * self.length

    def vel_to_ours(self, vx: float, vy: float) -> tuple[float, float]:
        """Sim2D m/cycle -> our m/s."""
        k = -1.0 / (self.length * self.cycle_s)
        return vx * k, vy * k

    def vel_to_sim(self, vx: float, vy: float) -> tuple[float, float]:
        """Our m/s -> Sim2D m/cycle."""
        k = -self.length * self.cycle_s
        return vx * k, vy * k

    def field(self) -> tuple[float, float, float]:
        """The Sim2D pitch in our metres: ``(length, width, goal width)`` (goal width between the post
        centres), each Sim2D length divided by :attr:`length` (105 x 68 m, goal 14.02 m: 5.53 x 3.58 m, goal
        0.74 m at the default scale; the goal is :attr:`goal_width`)."""
        return PITCH_LENGTH / self.length, PITCH_WIDTH / self.length, self.goal_width / self.length

    def yaw_to_ours(self, deg: float) -> float:
        """Sim2D direction (degrees) -> our yaw (radians, (-pi, pi])."""
        return wrap_rad(math.radians(deg) + math.pi)

    def yaw_to_sim(self, yaw: float) -> float:
        """Our yaw (radians) -> Sim2D direction (degrees, (-180, 180])."""
        return wrap_deg(math.degrees(yaw) - 180.0)


# ------------------------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class PlayerType:
    """A Sim2D player type (the values sent in ``player_type``)."""

    player_speed_max: float = 1.05
    stamina_inc_max: float = 45.0
    player_decay: float = 0.4
    inertia_moment: float = 5.0
    dash_power_rate: float = 0.006
    player_size: float = 0.3
    kickable_margin: float = 0.7
    kick_rand: float = 0.1
    extra_stamina: float = 50.0
    effort_max: float = 1.0
    effort_min: float = 0.6
    kick_power_rate: float = 0.027
    foul_detect_probability: float = 0.5
    catchable_area_l_stretch: float = 1.0


@dataclasses.dataclass(frozen=True)
class ModelParams:
    """The Sim2D server parameters that the movement, kick, catch and tackle models use."""

    player_accel_max: float = 1.0
    player_rand: float = 0.1
    max_dash_power: float = 100.0
    min_dash_power: float = 0.0
    max_dash_angle: float = 180.0
    min_dash_angle: float = -180.0
    dash_angle_step: float = 1.0
    side_dash_rate: float = 0.4
    back_dash_rate: float = 0.7
    maxmoment: float = 180.0
    minmoment: float = -180.0
    maxneckmoment: float = 180.0
    minneckmoment: float = -180.0
    maxneckang: float = 90.0
    minneckang: float = -90.0
    maxpower: float = 100.0
    minpower: float = -100.0
    stamina_max: float = 8000.0
    stamina_capacity: float = 130600.0
    recover_dec_thr: float = 0.3
    recover_dec: float = 0.002
    recover_min: float = 0.5
    effort_dec_thr: float = 0.3
    effort_dec: float = 0.005
    effort_inc_thr: float = 0.6
    effort_inc: float = 0.01
    ball_size: float = 0.085
    ball_decay: float = 0.94
    ball_speed_max: float = 3.0
    ball_accel_max: float = 2.7
    catchable_area_l: float = 1.2
    catchable_area_w: float = 1.0
    catch_probability: float = 1.0
    max_catch_angle: float = 90.0
    min_catch_angle: float = -90.0
    tackle_dist: float = 2.0
    tackle_back_dist: float = 0.0
    tackle_width: float = 1.25
    tackle_exponent: float = 6.0
    tackle_power_rate: float = 0.027
    max_tackle_power: float = 100.0
    max_back_tackle_power: float = 0.0
    tackle_cycles: int = 10
    visible_distance: float = 3.0


def ball_travel_factor(damping: float, dt: float, substeps: int) -> float:
    """Our ball's displacement over one cycle divided by ``velocity * cycle``.

    Our physics decays the ball's velocity at every substep (factor ``q = exp(-damping * dt)``) and then
    moves it, so over ``n`` substeps a ball of velocity ``v`` at the start of a cycle moves
    ``v * dt * (q + q^2 + ... + q^n)`` and ends the cycle with ``v * q^n``. Sim2D moves the ball by its full
    velocity and then decays it by ``ball_decay = q^n``. The Sim2D velocity of our ball is therefore its
    velocity times this factor (``(q + ... + q^n) / n``, 0.976 for the served game's ball): with it a client's
    ``pos += vel; vel *= ball_decay`` is exactly the motion of our ball.
    """
    q = math.exp(-damping * dt)
    return sum(q**i for i in range(1, substeps + 1)) / substeps


COLLISION_BOUNCE = -0.1
"""rcssserver's ``updateCollisionVel``: a colliding body's velocity is multiplied by this."""

CAPABILITIES = ("native", "matched")
"""``native``: rcssserver's player and kick parameters; ``matched``: the Sim2D team's top speed,
acceleration and kick speed are our agents' (see :func:`matched_capabilities`)."""


@dataclasses.dataclass(frozen=True)
class AgentLimits:
    """Our agents' motion and kick limits (from ``EnvParams``), in our units."""

    max_speed_forward: float
    """m/s, body +x."""
    max_speed_backward: float
    """m/s, body -x."""
    max_speed_lateral: float
    """m/s, body +-y."""
    velocity_gain: float
    """1/s: the velocity controller's ``force_gain / agent_mass``."""
    dt: float
    """Physics substep (s)."""
    substeps: int
    """Substeps per cycle."""
    max_kick_speed: float
    """m/s: the fastest ball a kick commands (``max(kick_speed_forward, kick_speed_lateral)``)."""

    @classmethod
    def from_env(cls, params, substeps: int) -> AgentLimits:
        return cls(
            max_speed_forward=float(params.max_speed_forward),
            max_speed_backward=float(params.max_speed_backward),
            max_speed_lateral=float(params.max_speed_lateral),
            velocity_gain=float(params.force_gain) / float(params.agent_mass),
            dt=float(params.dt),
            substeps=int(substeps),
            max_kick_speed=max(float(params.kick_speed_forward), float(params.kick_speed_lateral)),
        )


def matched_capabilities(
    model: ModelParams, ptype: PlayerType, limits: AgentLimits, scales: Scales, ball_travel: float
) -> tuple[ModelParams, PlayerType]:
    """The Sim2D parameters under which a Sim2D player's top speed, acceleration and kick speed are our
    agents'.

    Our agents follow a velocity controller: over one cycle the gap to the commanded velocity shrinks by
    ``r = (1 - velocity_gain * dt) ** substeps``, so from velocity ``v`` at full command ``v' = r v + (1 - r)
    v_max``. Sim2D's dash gives ``u' = player_decay * u + accel``: the same sequence with ``player_decay = r``
    and a full-power dash's ``accel = (1 - r) * v_max`` (``dash_power_rate = accel / max_dash_power``,
    ``player_accel_max = accel``), capped at ``player_speed_max = v_max``. Side and back dashes reach our
    lateral and backward limits (``side_dash_rate``, ``back_dash_rate`` = their ratio to the forward limit).
    A full-power kick of a ball at rest from the best position reaches our fastest kick:
    ``kick_power_rate * maxpower = ball_accel_max = ball_speed_max`` = that speed in Sim2D units (times
    ``ball_travel``, see :func:`ball_travel_factor`). Every other parameter keeps its value.
    """
    per_cycle = scales.length * scales.cycle_s  # m/s -> Sim2D m/cycle
    keep = (1.0 - limits.velocity_gain * limits.dt) ** limits.substeps
    v_max = limits.max_speed_forward * per_cycle
    accel = (1.0 - keep) * v_max
    kick = limits.max_kick_speed * per_cycle * ball_travel
    a = advertised
    model = dataclasses.replace(
        model,
        player_accel_max=a(accel),
        side_dash_rate=a(limits.max_speed_lateral / limits.max_speed_forward),
        back_dash_rate=a(limits.max_speed_backward / limits.max_speed_forward),
        ball_accel_max=a(kick),
        ball_speed_max=a(kick),
    )
    ptype = dataclasses.replace(
        ptype,
        player_speed_max=a(v_max),
        player_decay=a(keep),
        dash_power_rate=a(accel / model.max_dash_power),
        kick_power_rate=a(kick / model.maxpower),
    )
    return model, ptype


def model_for_our_world(
    *,
    agent_radius: float,
    ball_radius: float,
    kick_radius: float,
    ball_damping: float,
    scales: Scales,
    noise: bool = True,
    capabilities: str = "native",
    limits: AgentLimits | None = None,
    ball_travel: float = 1.0,
) -> tuple[ModelParams, PlayerType]:
    """The Sim2D model parameters that match our world at the given scales.

    Sizes come from our bodies (an agent of radius 0.1 m is a Sim2D player of size 1.9 m); the kickable area
    is our kick radius; catch, tackle and feel distances keep their Sim2D reach *beyond the bodies'
    surfaces*; the ball decay per cycle is our rolling resistance over one cycle. Movement, kick and stamina
    keep the Sim2D values (``capabilities="native"``), or movement and kick take our agents' ``limits``
    (``"matched"``, see :func:`matched_capabilities`).
    """
    if capabilities not in CAPABILITIES:
        raise ValueError(f"capabilities={capabilities!r} is not allowed; allowed: {', '.join(CAPABILITIES)}")
    a = advertised
    player_size = a(agent_radius * scales.length)
    ball_size = a(ball_radius * scales.length)
    kickable_margin = a(max(kick_radius * scales.length - player_size - ball_size, 1e-3))
    grow = (player_size + ball_size) - (0.3 + 0.085)  # extra reach because our bodies are bigger
    model = ModelParams(
        player_rand=0.1 if noise else 0.0,
        ball_size=ball_size,
        ball_decay=a(math.exp(-ball_damping * scales.cycle_s)),
        catchable_area_l=a(1.2 + grow),
        tackle_dist=a(2.0 + grow),
        visible_distance=a(3.0 + grow),
    )
    ptype = PlayerType(
        player_size=player_size, kickable_margin=kickable_margin, kick_rand=0.1 if noise else 0.0
    )
    if capabilities == "matched":
        if limits is None:
            raise ValueError("capabilities='matched' needs our agents' limits")
        model, ptype = matched_capabilities(model, ptype, limits, scales, ball_travel)
    return model, ptype


# ------------------------------------------------------------------------------------------------------------
@dataclasses.dataclass
class Body:
    """The Sim2D state of one player driven by a Sim2D client (Sim2D units)."""

    x: float = 0.0
    y: float = 0.0
    vx: float = 0.0
    vy: float = 0.0
    body: float = 0.0
    """Body direction (degrees, global)."""
    neck: float = 0.0
    """Neck angle relative to the body (degrees)."""
    ax: float = 0.0
    ay: float = 0.0
    """Acceleration queued by a dash, applied at the next step."""
    stamina: float = 8000.0
    effort: float = 1.0
    recovery: float = 1.0
    capacity: float = 130600.0

    @property
    def speed(self) -> float:
        return math.hypot(self.vx, self.vy)

    def reset_stamina(self, model: ModelParams, ptype: PlayerType) -> None:
        self.stamina = model.stamina_max
        self.effort = ptype.effort_max
        self.recovery = 1.0
        self.capacity = model.stamina_capacity


def dash_dir_rate(direction: float, model: ModelParams) -> float:
    """Efficiency of a dash in ``direction`` (degrees relative to the body): 1 at 0, 0.4 at +-90, 0.7 at
    180."""
    d = abs(direction)
    if d <= 90.0:
        return model.side_dash_rate + (1.0 - model.side_dash_rate) * (1.0 - d / 90.0)
    return model.back_dash_rate - (model.back_dash_rate - model.side_dash_rate) * (1.0 - (d - 90.0) / 90.0)


def clip(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


def _leg(power: float, direction: float, model: ModelParams) -> tuple[float, float]:
    """One leg's dash command as rcssserver's ``Leg::dash`` keeps it: power and direction clipped, the
    direction rounded to ``dash_angle_step``."""
    power = clip(power, model.min_dash_power, model.max_dash_power)
    direction = clip(direction, model.min_dash_angle, model.max_dash_angle)
    if model.dash_angle_step > 0:
        direction = model.dash_angle_step * round(direction / model.dash_angle_step)
    return power, direction


def _leg_accel(b: Body, leg: tuple[float, float], consumed: float, model: ModelParams, ptype: PlayerType):
    """rcssserver's ``Leg::calcDashAccel``: the acceleration of one leg that used ``consumed`` stamina."""
    power = clip(-consumed if leg[0] < 0 else 2.0 * consumed, model.min_dash_power, model.max_dash_power)
    rate = clip(dash_dir_rate(leg[1], model), 0.0, 1.0)
    mag = abs(b.effort * power * rate * ptype.dash_power_rate)
    t = normalize_rad(math.radians(b.body) + math.radians(leg[1]))  # rcssserver's angles are radians
    ax, ay = mag * math.cos(t), mag * math.sin(t)
    return (-ax, -ay) if power < 0 else (ax, ay)


def dash(
    b: Body,
    left: tuple[float, float],
    right: tuple[float, float],
    model: ModelParams,
    ptype: PlayerType,
    rng: random.Random | None = None,
) -> tuple[float, float]:
    """Execute a dash, rcssserver 19's ``applyDashEffect``: ``left`` and ``right`` are the legs' ``(power,
    dir)`` (``(dash POWER DIR)`` gives both legs the same). Uses stamina, queues the mean of the legs'
    accelerations and turns the body by the difference of the legs' forward velocities over the player's
    width. Returns the queued acceleration.

    Each leg needs ``power / 2`` stamina (``-power`` backward); the total is capped at ``stamina +
    extra_stamina`` and shared as rcssserver shares it: the left leg gets ``c * l / (l + r)``, the right leg
    ``c * r / (l' + r)`` with the already rescaled left share ``l'``. Below ``stamina + extra_stamina = 100``
    equal legs therefore get unequal power and the body turns.
    """
    legs = (_leg(*left, model), _leg(*right, model))
    need = [-p if p < 0 else 0.5 * p for p, _ in legs]
    total = need[0] + need[1]
    if total < 1.0e-5:
        return 0.0, 0.0
    total = min(total, b.stamina + ptype.extra_stamina)
    left_use = total * need[0] / (need[0] + need[1])
    right_use = total * need[1] / (left_use + need[1])
    al = _leg_accel(b, legs[0], left_use, model, ptype)
    ar = _leg_accel(b, legs[1], right_use, model, ptype)
    ux, uy = math.cos(math.radians(b.body)), math.sin(math.radians(b.body))
    forward_l = ux * (b.vx + al[0]) + uy * (b.vy + al[1])
    forward_r = ux * (b.vx + ar[0]) + uy * (b.vy + ar[1])
    ax, ay = (al[0] + ar[0]) / 2.0, (al[1] + ar[1]) / 2.0
    b.ax += ax
    b.ay += ay
    omega = (forward_l - forward_r) / (ptype.player_size * 2.0)
    if omega != 0.0:
        noise = rng.uniform(-model.player_rand, model.player_rand) if (rng and model.player_rand > 0) else 0.0
        b.body = wrap_deg(b.body + math.degrees((1.0 + noise) * omega))
    b.stamina = max(0.0, b.stamina - total)
    return ax, ay


def turn(b: Body, moment: float, model: ModelParams, ptype: PlayerType, rng: random.Random | None) -> float:
    """Execute ``(turn MOMENT)``; returns the body change in degrees."""
    moment = clip(moment, model.minmoment, model.maxmoment)
    r = rng.uniform(-model.player_rand, model.player_rand) if (rng and model.player_rand > 0) else 0.0
    delta = (1.0 + r) * moment / (1.0 + ptype.inertia_moment * b.speed)
    b.body = wrap_deg(b.body + delta)
    return delta


def turn_neck(b: Body, moment: float, model: ModelParams) -> None:
    """Execute ``(turn_neck MOMENT)``."""
    moment = clip(moment, model.minneckmoment, model.maxneckmoment)
    b.neck = clip(b.neck + moment, model.minneckang, model.maxneckang)


def integrate(
    b: Body, model: ModelParams, ptype: PlayerType, rng: random.Random | None
) -> tuple[float, float]:
    """Apply the queued acceleration and return this cycle's intended displacement (= the new velocity).

    The caller moves the player (our physics may block it), then calls :func:`after_move`.
    """
    a = math.hypot(b.ax, b.ay)
    if a > model.player_accel_max:
        b.ax *= model.player_accel_max / a
        b.ay *= model.player_accel_max / a
    b.vx += b.ax
    b.vy += b.ay
    b.ax = b.ay = 0.0
    s = b.speed
    if s > ptype.player_speed_max:
        b.vx *= ptype.player_speed_max / s
        b.vy *= ptype.player_speed_max / s
        s = ptype.player_speed_max
    if rng is not None and model.player_rand > 0 and s > 0:
        nx, ny = polar(rng.uniform(0.0, model.player_rand * s), rng.uniform(-180.0, 180.0))
        b.vx += nx
        b.vy += ny
    return b.vx, b.vy


def after_move(
    b: Body, dx: float, dy: float, ptype: PlayerType, vel: tuple[float, float] | None = None
) -> None:
    """Record the displacement the player really made this cycle and decay its velocity: ``vel`` (the
    velocity it moved with, when nothing changed its move; exact, free of our world's float32 rounding) or
    the displacement."""
    b.x += dx
    b.y += dy
    vx, vy = vel if vel is not None else (dx, dy)
    b.vx = vx * ptype.player_decay
    b.vy = vy * ptype.player_decay


def update_stamina(b: Body, model: ModelParams, ptype: PlayerType) -> None:
    """The per-cycle stamina, recovery and effort update."""
    if b.stamina <= model.recover_dec_thr * model.stamina_max:
        if b.recovery > model.recover_min:
            b.recovery = max(model.recover_min, b.recovery - model.recover_dec)
    if b.stamina <= model.effort_dec_thr * model.stamina_max:
        if b.effort > ptype.effort_min:
            b.effort = max(ptype.effort_min, b.effort - model.effort_dec)
    if b.stamina >= model.effort_inc_thr * model.stamina_max:
        if b.effort < ptype.effort_max:
            b.effort = min(ptype.effort_max, b.effort + model.effort_inc)
    inc = min(b.recovery * ptype.stamina_inc_max, model.stamina_max - b.stamina)
    if model.stamina_capacity >= 0:
        inc = min(inc, b.capacity)
        b.capacity = max(0.0, b.capacity - max(inc, 0.0))
    b.stamina = min(model.stamina_max, b.stamina + max(inc, 0.0))


def kickable_dist(model: ModelParams, ptype: PlayerType) -> float:
    return ptype.player_size + model.ball_size + ptype.kickable_margin


def kick(
    b: Body,
    ball: tuple[float, float],
    ball_vel: tuple[float, float],
    power: float,
    direction: float,
    model: ModelParams,
    ptype: PlayerType,
    rng: random.Random | None,
) -> tuple[float, float] | None:
    """The ball acceleration of ``(kick POWER DIR)``, or None when the ball is not kickable."""
    rx, ry = ball[0] - b.x, ball[1] - b.y
    d = math.hypot(rx, ry)
    if d > kickable_dist(model, ptype):
        return None
    power = clip(power, model.minpower, model.maxpower)
    direction = clip(direction, model.minmoment, model.maxmoment)
    dir_diff = abs(wrap_deg(math.degrees(math.atan2(ry, rx)) - b.body)) if d > 0 else 0.0
    dist_ball = max(0.0, d - ptype.player_size - model.ball_size)
    eff = (
        power
        * ptype.kick_power_rate
        * (1.0 - 0.25 * dir_diff / 180.0 - 0.25 * dist_ball / ptype.kickable_margin)
    )
    ax, ay = polar(eff, b.body + direction)
    if rng is not None and ptype.kick_rand > 0:
        pos_rate = 0.5 + 0.25 * (dir_diff / 180.0 + dist_ball / ptype.kickable_margin)
        speed_rate = 0.5 + 0.5 * (math.hypot(*ball_vel) / (model.ball_speed_max * model.ball_decay))
        max_rand = ptype.kick_rand * (power / model.maxpower) * (pos_rate + speed_rate)
        nx, ny = polar(rng.uniform(0.0, abs(max_rand)), rng.uniform(-180.0, 180.0))
        ax += nx
        ay += ny
    return ax, ay


def apply_ball_accel(
    ball_vel: tuple[float, float], accel: tuple[float, float], model: ModelParams
) -> tuple[float, float]:
    """New ball velocity after an acceleration: accel clipped to ball_accel_max, speed to ball_speed_max."""
    ax, ay = accel
    a = math.hypot(ax, ay)
    if a > model.ball_accel_max:
        ax, ay = ax * model.ball_accel_max / a, ay * model.ball_accel_max / a
    vx, vy = ball_vel[0] + ax, ball_vel[1] + ay
    s = math.hypot(vx, vy)
    if s > model.ball_speed_max:
        vx, vy = vx * model.ball_speed_max / s, vy * model.ball_speed_max / s
    return vx, vy


def tackle(
    b: Body, ball: tuple[float, float], power_or_dir: float, model: ModelParams, rng: random.Random | None
) -> tuple[float, float] | None:
    """The ball acceleration of a successful ``(tackle DIR)`` (v12+ meaning: a direction), or None on
    failure."""
    rx, ry = ball[0] - b.x, ball[1] - b.y
    t = math.radians(-b.body)
    fx = rx * math.cos(t) - ry * math.sin(t)  # ball in body frame: x forward
    fy = rx * math.sin(t) + ry * math.cos(t)
    if fx > 0:
        fail = (fx / model.tackle_dist) ** model.tackle_exponent
    elif model.tackle_back_dist > 0:
        fail = (abs(fx) / model.tackle_back_dist) ** model.tackle_exponent
    else:
        fail = 1.0
    fail += (abs(fy) / model.tackle_width) ** model.tackle_exponent
    if fail >= 1.0:
        return None
    if rng is not None and rng.random() < fail:
        return None
    direction = clip(power_or_dir, model.minmoment, model.maxmoment)
    ball_dir = abs(wrap_deg(math.degrees(math.atan2(ry, rx)) - b.body))
    power = model.max_back_tackle_power + (model.max_tackle_power - model.max_back_tackle_power) * (
        1.0 - abs(direction) / 180.0
    )
    eff = power * model.tackle_power_rate * (1.0 - 0.5 * ball_dir / 180.0)
    return polar(eff, b.body + direction)


def catch_probability(
    b: Body, ball: tuple[float, float], direction: float, model: ModelParams, ptype: PlayerType
) -> float:
    """Probability that ``(catch DIR)`` holds the ball: 1 in the core rectangle, falling off in the
    stretch."""
    direction = clip(direction, model.min_catch_angle, model.max_catch_angle)
    rx, ry = ball[0] - b.x, ball[1] - b.y
    t = math.radians(-(b.body + direction))
    fx = rx * math.cos(t) - ry * math.sin(t)
    fy = rx * math.sin(t) + ry * math.cos(t)
    if abs(fy) > model.catchable_area_w * 0.5 or fx < 0:
        return 0.0
    core = model.catchable_area_l
    stretch = model.catchable_area_l * ptype.catchable_area_l_stretch
    if fx <= core:
        return model.catch_probability
    if fx <= stretch and stretch > core:
        return model.catch_probability * (1.0 - (fx - core) / (stretch - core))
    return 0.0
