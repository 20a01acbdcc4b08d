"""Every numeric knob of the soccer environment, as a pytree passed to ``reset`` and ``step``.

Units are SI (m, kg, s, rad). Positions in the tables below are normalised by the half field length / half
width and given in the *team frame* (own goal at -x, opponent goal at +x); see :mod:`marladona.env.frames`.
Defaults are the paper's and the public MARLadona code's values; where those disagree the paper wins and the
docstring says so.
"""

from __future__ import annotations

import numpy as np
from flax import struct

from marladona.config import EnvConfig, check_int, check_range

# Per-slot spawn areas (x_min, x_max, y_min, y_max), normalised, team frame (own goal at -x).
# Slot 0 spawns deep in its own half (the goalkeeper slot of the bot).
_SPAWN_BLUE = (
    (-0.95, -0.1, -0.5, 0.5),
    (-0.5, 0.1, -0.95, 0.0),
    (-0.5, 0.1, 0.0, 0.95),
    (-0.3, 0.0, -0.95, -0.1),
    (-0.3, 0.0, 0.1, 0.95),
    (-0.9, 0.0, -0.95, 0.0),
    (-0.9, 0.0, 0.0, 0.95),
    (-0.9, 0.0, -0.95, 0.0),
    (-0.9, 0.0, 0.0, 0.95),
    (-0.9, 0.0, -0.95, 0.0),
    (-0.9, 0.0, 0.0, 0.95),
)
_SPAWN_RED = (
    (-0.95, -0.1, -0.5, 0.5),
    (-0.5, -0.1, -0.95, 0.0),
    (-0.5, -0.1, 0.0, 0.95),
    (-0.3, 0.0, -0.95, -0.1),
    (-0.3, 0.0, 0.1, 0.95),
    (-0.9, 0.0, -0.65, 0.0),
    (-0.9, 0.0, 0.0, 0.65),
    (-0.9, 0.0, -0.55, 0.0),
    (-0.9, 0.0, 0.0, 0.55),
    (-0.9, 0.0, -0.55, 0.0),
    (-0.9, 0.0, 0.0, 0.55),
)
# Ball spawn per curriculum level (x_min, x_max, y_min, y_max), normalised, *blue's* frame: low levels put the
# ball deep in blue's half (blue owns it first), level 10 is close to the centre.
_BALL_SPAWN = (
    (-0.75, -0.25, -0.75, 0.75),
    (-0.75, -0.15, -0.75, 0.75),
    (-0.75, -0.05, -0.75, 0.75),
    (-0.75, 0.05, -0.75, 0.75),
    (-0.75, 0.15, -0.75, 0.75),
    (-0.75, 0.25, -0.75, 0.75),
    (-0.65, 0.25, -0.75, 0.75),
    (-0.55, 0.25, -0.75, 0.75),
    (-0.45, 0.25, -0.75, 0.75),
    (-0.35, 0.25, -0.75, 0.75),
    (-0.25, 0.25, -0.75, 0.75),
)


TEAM_CHOICES: dict[str, tuple[bool, bool]] = {"none": (False, False), "red": (False, True), "blue": (True, False),
                                              "both": (True, True)}
"""Named settings of the per-team switches (blue, red) for command lines: ``EnvParams.goalie_catch`` ("red": the
adversary's keeper catches) and ``EnvParams.sim2d_kick`` ("red": the adversary's agents kick as Sim2D players)."""


@struct.dataclass
class EnvParams:
    """Numeric parameters of the soccer environment (a pytree; vmap over it for domain randomisation)."""

    # --- field, per curriculum level -------------------------------------------------------------------
    field_lengths: tuple[float, ...] = (4.32, 5.4, 5.4, 5.4)
    """Field length L (goal line to goal line, m) of each field level."""
    goal_widths: tuple[float, ...] = (2.04, 2.04, 1.44, 0.96)
    """Goal width (between the post centres, m) of each field level (same length as ``field_lengths``)."""
    field_width: float = 3.6
    """Field width W (side line to side line, m)."""
    wall_margin: float = 0.42
    """Distance of the surrounding walls outside the lines (m); at least ``physics.min_wall_margin`` (0.349 m with
    the default radii), so that no disc reaches a goal post and the end wall at once."""
    post_radius: float = 0.049
    """Goal post radius (m); posts stand at (+-L/2, +-goal_width/2)."""
    field_level_min: int = 0
    """Lowest field level drawn at ``reset`` (games then keep their level across auto-resets)."""
    field_level_max: int = 3
    """Highest field level drawn at ``reset`` (and the top of the field curriculum)."""
    field_curriculum: bool = False
    """Game-outcome curriculum of the field level (legged_gym's terrain curriculum, as the paper): when a game
    ends, its next game is one level up after a blue win, one down after a loss, the same after a draw, within
    ``[field_level_min, field_level_max]``; a win at the top level sends the game to a level drawn uniformly in
    that range (so that easy levels are not forgotten). Off: a game keeps its level."""
    field_top_stay: float = 0.0
    """Probability that a win at the top field level keeps the next game at the top level instead of drawing
    its level uniformly (0: always draw, legged_gym's rule; 1: a game leaves the top level only by a loss, the
    training recipe's value in ``TrainConfig.env_params``). With 0, once most games are won about half of them
    are played below the top level."""
    # --- bodies -----------------------------------------------------------------------------------------
    agent_radius: float = 0.1
    """Agent disc radius (m)."""
    agent_mass: float = 5.48
    """Agent mass (kg)."""
    agent_inertia: float = 0.0101
    """Agent moment of inertia about the vertical axis (kg m^2)."""
    ball_radius: float = 0.05
    """Ball radius (m)."""
    ball_mass: float = 0.044
    """Ball mass (kg)."""
    contact_model: int = struct.field(pytree_node=False, default=2)
    """Revision of the contact model, saved with every configuration so that a checkpoint states the physics it
    was trained with. 2 (the current physics): the ball's contacts are solved together, at the ball's own mass
    (``physics._exact_ball_rows``), and a bounce off a goal post takes the normal at the contact point. 1: the
    physics before, in which a squeezed ball was a rigid spacer of ``ball_coupled_mass`` in every direction
    (configurations saved before this field existed load with 1)."""
    ball_solver_steps: int = struct.field(pytree_node=False, default=3)
    """Newton steps of the ball's contact solve per solver iteration (contact model 2). One is exact for a ball
    with one contact; a ball squeezed between two bodies or pushed along a wall needs two or three
    (docs/fidelity.md, "Coupled contacts")."""
    ball_solver_trust: float = 2.0
    """Trust region of the ball's contact solve (contact model 2): its velocity changes within a solver
    iteration by at most this many times the fastest normal approach of a body it touches (a safeguard of the
    Newton steps; a rigid inelastic contact changes it by at most 1 times)."""
    wall_solver_mass: float = 1000.0
    """Mass (kg) the ball's contact solve gives walls and posts, a stiff stand-in for their infinite mass: a ball
    pressed into a wall by an agent gives way at ``agent_mass / wall_solver_mass`` of the agent's speed until the
    penetration correction pushes it back (contact model 2)."""
    ball_coupled_mass: float = 27.4
    """Contact model 1 only: mass (kg) the contact solver gave the ball, in every direction, while two or more of
    its contacts were touching or close within the substep (a rigid spacer). Contact model 2 solves the ball's
    contacts together and does not use it."""
    ball_damping_min: float = 0.29
    """Lower bound of the ball's rolling-resistance decay rate (1/s), drawn per game at reset. The public code's
    rolling torque c in (6e-5, 1e-4) N m s on a rolling 0.044 kg ball is this linear decay in (0.29, 0.48)."""
    ball_damping_max: float = 0.48
    """Upper bound of the ball's rolling-resistance decay rate (1/s)."""
    # --- actuation --------------------------------------------------------------------------------------
    dt: float = 0.02
    """Physics substep (s); the control period is ``EnvConfig.substeps * dt`` (0.08 s by default)."""
    max_speed_forward: float = 0.35
    """Speed limit forward (body +x, m/s)."""
    max_speed_backward: float = 0.25
    """Speed limit backward (body -x, m/s)."""
    max_speed_lateral: float = 0.25
    """Speed limit sideways (body +-y, m/s)."""
    max_yaw_rate: float = 2.5
    """Yaw-rate limit (rad/s)."""
    force_gain: float = 10.0
    """Velocity controller: body-frame force = force_gain * (v_cmd - v) (N per m/s)."""
    torque_gain: float = 0.2
    """Velocity controller: torque = torque_gain * (w_cmd - w) (N m per rad/s)."""
    # --- kick -------------------------------------------------------------------------------------------
    kick_radius: float = 0.2
    """Kickable area: ball centre closer than this to the agent centre (m), in front (x_body > 0) ..."""
    kick_half_width: float = 0.1
    """... and within +-kick_half_width laterally (m)."""
    kick_gain: float = 0.5
    """While kickable, force on the ball = kick_gain * (v_kick - v_ball) (N per m/s), summed over kickers."""
    kick_speed_forward: float = 0.5
    """Commanded ball speed at k_x = +-1 (body x, m/s), after the disc remap."""
    kick_speed_lateral: float = 1.0
    """Commanded ball speed at k_y = +-1 (body y, m/s), after the disc remap."""
    # --- contacts ---------------------------------------------------------------------------------------
    restitution_agent_agent: float = 0.0
    """Restitution of agent-agent contacts."""
    restitution_agent_ball: float = 0.0
    """Restitution of agent-ball contacts."""
    restitution_static: float = 0.0
    """Restitution of contacts with walls and goal posts."""
    friction_agent_agent: float = 1.0
    """Coulomb friction coefficient of agent-agent contacts."""
    friction_ball: float = 0.3
    """Coulomb friction coefficient of contacts involving the ball."""
    friction_static: float = 1.0
    """Coulomb friction coefficient of agent contacts with walls and posts."""
    restitution_threshold: float = 0.02
    """Contacts approached slower than this (m/s) do not bounce (keeps resting contacts quiet)."""
    contact_erp: float = 0.2
    """Fraction of the penetration removed per substep by the velocity bias (Baumgarte)."""
    contact_slop: float = 0.002
    """Penetration tolerated without correction (m)."""
    # --- referee ----------------------------------------------------------------------------------------
    episode_length_s: float = 30.0
    """Time limit of a game (s); reaching it truncates the episode."""
    ownership_radius: float = 0.25
    """A team owns the ball when its closest agent is within this distance and no opponent is (m)."""
    out_respawn_inset: float = 0.005
    """A ball over a line respawns this far inside it, at rest (m)."""
    out_respawn_clear: bool = struct.field(pytree_node=False, default=True)
    """Slide a respawned ball along its line to the nearest point clear of the agents and posts
    (``referee.clear_respawn``). Off: it respawns where it crossed, also inside an agent standing there, which
    pushes it over the line again every substep. Configurations that do not name this field load with it on."""
    goalie_catch: tuple[bool, bool] = struct.field(pytree_node=False, default=(False, False))
    """Teams (blue, red) whose goalie catches the ball, as a Sim2D goalie does (``referee.goalie_catch``): the
    goalie is the team's slot 0 (Sim2D's uniform number 1); when the ball is in its own penalty area
    (``catch_area_length`` x 2 ``catch_area_half_width``), within ``catch_reach`` of it and not last owned by
    its own team (Sim2D's back-pass rule), it is caught: it comes to rest just in front of the goalie, toward the
    other goal, and every opponent within ``catch_clear_radius`` of it is moved out to that distance, at rest
    (Sim2D's free kick). Off for both (the default): no catch, and the step computes nothing for it. Static."""
    sim2d_kick: tuple[bool, bool] = struct.field(pytree_node=False, default=(False, False))
    """Teams (blue, red) whose agents kick as Sim2D players do: the ball is kickable anywhere within
    ``kick_radius`` of the agent's centre (Sim2D's kickable area is a disc; ours a box in front,
    ``kick_half_width``), and a kick sets the ball's velocity to the command in one substep instead of pulling it
    there with ``kick_gain`` (a Sim2D kick is one impulse). The command itself is the same (body frame, the
    same speeds). A training opponent that contests the ball as HELIOS does in our Sim2D games; off for both
    (the default). Static."""
    catch_reach: float = 0.193
    """Centre-to-centre distance (m) within which a goalie catches: Sim2D's catchable area (1.2 m) beyond the
    bodies' surfaces at our sizes (3.67 m in Sim2D units, 1/19 scale; docs/sim2d.md)."""
    catch_area_length: float = 0.868
    """Depth (m) of the penalty area in front of the goal line in which a goalie catches (Sim2D's 16.5 m)."""
    catch_area_half_width: float = 1.061
    """Half width (m) of that penalty area (Sim2D's 40.32 m / 2), clipped to the field."""
    catch_clear_radius: float = 0.482
    """After a catch, opponents closer to the ball than this (m) are moved out to it (Sim2D's 9.15 m)."""
    # --- team sizes -------------------------------------------------------------------------------------
    team_size_min: int = 1
    """Fewest active players per team, drawn per game and team at reset."""
    team_size_max: int = 3
    """Most active players per team (<= EnvConfig.max_team_size)."""
    # --- spawning ---------------------------------------------------------------------------------------
    spawn_blue: tuple[tuple[float, float, float, float], ...] = _SPAWN_BLUE
    """Per-slot spawn box (x_min, x_max, y_min, y_max) of blue, normalised, team frame."""
    spawn_red: tuple[tuple[float, float, float, float], ...] = _SPAWN_RED
    """Per-slot spawn box of red, normalised, red's team frame."""
    ball_spawn: tuple[tuple[float, float, float, float], ...] = _BALL_SPAWN
    """Ball spawn box per ball-spawn level, normalised, blue's frame (low levels: deep in blue's half)."""
    ball_level_min: int = 10
    """Lowest ball-spawn level drawn at reset (10: around the centre, the unbiased game)."""
    ball_level_max: int = 10
    """Highest ball-spawn level drawn at reset (and the top of the ball-spawn curriculum)."""
    ball_curriculum: bool = False
    """Game-outcome curriculum of the ball-spawn level (the paper's initial-position curriculum): a game's next
    ball level is one up (towards the centre) after a blue win, one down (deeper into blue's half) after a loss,
    the same after a draw, within ``[ball_level_min, ball_level_max]``. Off: a game keeps its level."""
    # --- observations -----------------------------------------------------------------------------------
    noise_pos_actor: float = 0.002
    """Uniform noise amplitude on normalised positions seen by the actor (own pose, ball, neighbours)."""
    noise_vel_actor: float = 0.005
    """Uniform noise amplitude on velocities seen by the actor (m/s, rad/s)."""
    noise_pos_critic: float = 0.0
    """Uniform noise amplitude on normalised positions seen by the critic."""
    noise_vel_critic: float = 0.0
    """Uniform noise amplitude on velocities seen by the critic."""
    count_cap: int = 3
    """The observed numbers of active teammates / opponents are capped at this (paper: 3 for large teams)."""
    ref_half_length: float = 2.7
    """Reference half length (m) for the field-size entries of the field info."""
    ref_half_width: float = 1.8
    """Reference half width (m) for the field-size entries of the field info."""
    # --- rewards ----------------------------------------------------------------------------------------
    w_score: float = 100.0
    """Score: +1 to every agent of the scoring team, -1 to the other team (shared)."""
    w_ball_out: float = 1.0
    """Ball outside field: -1 to every agent when the ball leaves the field (shared)."""
    w_collision: float = 1.0
    """Collision: -1 per agent closer than collision_radius to another agent, near a post or off the field."""
    w_ball_to_goal: float = 2.0
    """Dense: ball velocity toward the opponent goal centre (m/s, shared by the team)."""
    w_base_to_ball: float = 0.5
    """Dense: agent velocity toward the ball while its team does not own the ball (m/s, individual)."""
    w_ball_direction: float = 0.025
    """Dense: exp(-(bearing to the ball / ball_direction_std)^2) (individual)."""
    ball_direction_std: float = 0.4
    """Width of the ball-direction term (rad)."""
    dense_scale: float = 1.0
    """Multiplier of the three dense terms; the curriculum sets it to 0 to remove them."""
    reward_scale: float = 0.08
    """Every weighted term is multiplied by this (the control period, as the public code's reward manager
    does), so one goal is worth w_score * reward_scale = 8."""
    collision_radius: float = 0.2
    """Agent centres closer than this count as a collision (m)."""
    post_collision_radius: float = 0.17
    """An agent centre closer than this to a goal post counts as a collision (m)."""
    collision_out_margin: float = 0.3
    """An agent more than this beyond a goal line counts as a collision (m)."""

    # ----------------------------------------------------------------------------------------------------
    @property
    def num_levels(self) -> int:
        return len(self.field_lengths)

    def with_top_level(self, field_length: float, goal_width: float) -> EnvParams:
        """These params with one more field level above the others, ``field_length`` long with a goal
        ``goal_width`` wide (between the post centres, m), which becomes ``field_level_max`` (for instance the
        Sim2D pitch, :meth:`marladona.sim2d.bridge.Scales.field`). ``field_width`` is shared by all levels and
        stays as it is. Checked by :meth:`validate`."""
        return self.replace(field_lengths=(*self.field_lengths, float(field_length)),
                            goal_widths=(*self.goal_widths, float(goal_width)),
                            field_level_max=len(self.field_lengths))

    def validate(self, config: EnvConfig) -> EnvParams:
        """Check every value (Python values only; skipped for traced params). Returns ``self``."""
        if len(self.goal_widths) != len(self.field_lengths):
            raise ValueError(f"EnvParams.goal_widths has {len(self.goal_widths)} levels but field_lengths has "
                             f"{len(self.field_lengths)}; they must match")
        for i, (fl, gw) in enumerate(zip(self.field_lengths, self.goal_widths, strict=True)):
            check_range(f"EnvParams.field_lengths[{i}]", fl, 0.5, 100.0)
            check_range(f"EnvParams.goal_widths[{i}]", gw, 2 * self.ball_radius, self.field_width)
        check_range("EnvParams.field_width", self.field_width, 0.5, 100.0)
        from marladona.env.physics import min_wall_margin  # physics imports this module

        # The end wall must stand far enough behind the posts that no disc reaches both (min_wall_margin).
        check_range("EnvParams.wall_margin", self.wall_margin, round(min_wall_margin(self), 6), 10.0)
        check_int("EnvParams.field_level_min", self.field_level_min, 0, self.num_levels - 1)
        check_int("EnvParams.field_level_max", self.field_level_max, self.field_level_min, self.num_levels - 1)
        check_range("EnvParams.field_top_stay", self.field_top_stay, 0.0, 1.0)
        for name in ("agent_radius", "agent_mass", "agent_inertia", "ball_radius", "ball_mass",
                     "ball_coupled_mass", "ball_solver_trust", "dt", "max_speed_forward",
                     "max_speed_backward", "max_speed_lateral",
                     "max_yaw_rate",
                     "episode_length_s", "ownership_radius", "kick_radius", "kick_half_width", "post_radius",
                     "ref_half_length", "ref_half_width", "ball_direction_std"):
            check_range(f"EnvParams.{name}", getattr(self, name), 0.0, None, lo_open=True)
        for name in ("force_gain", "torque_gain", "kick_gain", "kick_speed_forward", "kick_speed_lateral",
                     "noise_pos_actor", "noise_vel_actor", "noise_pos_critic", "noise_vel_critic",
                     "friction_agent_agent", "friction_ball", "friction_static", "contact_slop",
                     "restitution_threshold",
                     "collision_radius", "post_collision_radius", "collision_out_margin", "out_respawn_inset",
                     "catch_reach", "catch_area_length", "catch_area_half_width"):
            check_range(f"EnvParams.{name}", getattr(self, name), 0.0, None)
        for name in ("goalie_catch", "sim2d_kick"):
            value = getattr(self, name)
            if len(value) != 2 or not all(isinstance(v, (bool, np.bool_)) for v in value):
                raise ValueError(f"EnvParams.{name}={value!r} must be two booleans (blue, red)")
        # the caught ball rests in front of the goalie, outside every opponent moved to the clear radius
        check_range("EnvParams.catch_clear_radius", self.catch_clear_radius, self.agent_radius + self.ball_radius,
                    None)
        check_int("EnvParams.contact_model", self.contact_model, 1, 2)
        # a stand-in for an infinite mass: no lighter than the agents it stops (its inverse enters the solve)
        check_range("EnvParams.wall_solver_mass", self.wall_solver_mass, self.agent_mass, None)
        check_int("EnvParams.ball_solver_steps", self.ball_solver_steps, 1, 8)
        for name in ("restitution_agent_agent", "restitution_agent_ball", "restitution_static", "contact_erp"):
            check_range(f"EnvParams.{name}", getattr(self, name), 0.0, 1.0)
        check_range("EnvParams.ball_damping_min", self.ball_damping_min, 0.0, None)
        check_range("EnvParams.ball_damping_max", self.ball_damping_max, self.ball_damping_min, None)
        check_range("EnvParams.kick_radius", self.kick_radius, self.agent_radius + self.ball_radius, None,
                    lo_open=True)
        # Stability of the explicit controller integration.
        check_range("EnvParams.force_gain * dt / agent_mass", self.force_gain * self.dt / self.agent_mass,
                    0.0, 1.0)
        check_range("EnvParams.torque_gain * dt / agent_inertia",
                    self.torque_gain * self.dt / self.agent_inertia, 0.0, 1.0)
        check_range("EnvParams.kick_gain * dt / ball_mass", self.kick_gain * self.dt / self.ball_mass, 0.0, 1.0)
        check_int("EnvParams.team_size_min", self.team_size_min, 1, config.max_team_size)
        check_int("EnvParams.team_size_max", self.team_size_max, self.team_size_min, config.max_team_size)
        check_int("EnvParams.count_cap", self.count_cap, 1, 11)
        for tname in ("spawn_blue", "spawn_red"):
            table = getattr(self, tname)
            if len(table) < config.max_team_size:
                raise ValueError(f"EnvParams.{tname} has {len(table)} slots; EnvConfig.max_team_size="
                                 f"{config.max_team_size} needs at least that many")
            self._check_boxes(tname, table)
        self._check_boxes("ball_spawn", self.ball_spawn)
        check_int("EnvParams.ball_level_min", self.ball_level_min, 0, len(self.ball_spawn) - 1)
        check_int("EnvParams.ball_level_max", self.ball_level_max, self.ball_level_min, len(self.ball_spawn) - 1)
        return self

    @staticmethod
    def _check_boxes(name: str, table) -> None:
        for i, box in enumerate(table):
            if len(box) != 4:
                raise ValueError(f"EnvParams.{name}[{i}]={box!r} must be (x_min, x_max, y_min, y_max)")
            for j, v in enumerate(box):
                check_range(f"EnvParams.{name}[{i}][{j}]", v, -1.0, 1.0)
            if box[0] > box[1] or box[2] > box[3]:
                raise ValueError(f"EnvParams.{name}[{i}]={box!r} has min > max")
