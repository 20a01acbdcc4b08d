"""The world a Sim2D game runs in, seen from the server in Sim2D units.

:class:`World` is the interface the game uses: agent slots (blue ``[0, M)``, red ``[M, 2M)``, as in our
environment), poses and velocities in Sim2D units, teleports for dead-ball situations, and one ``step`` per
Sim2D cycle in which the agents driven by Sim2D clients make the displacement the Sim2D movement model
computed and the ball gets the velocity the Sim2D kick model computed, while our own agents act by themselves.

Two implementations:

* :class:`marladona.sim2d.envworld.EnvWorld`: one game (batch 1, jitted) of our JAX environment; our policy
  drives the internal agents. This is what ``serve-sim2d`` runs.
* :class:`KinematicWorld`: pure Python point kinematics (no contacts, Sim2D ball decay, internal agents stand
  still). It needs no JAX and is used to test the protocol layers and by ``--world kinematic``.
"""

from __future__ import annotations

import abc
import dataclasses
import math

from marladona.sim2d.bridge import (
    PITCH_LENGTH,
    PITCH_WIDTH,
    ModelParams,
    PlayerType,
    Scales,
    wrap_deg,
)

BLUE, RED = 0, 1


@dataclasses.dataclass
class WorldStep:
    """What happened in one world step."""

    goal: int | None = None
    """Team that scored (0 blue, 1 red), or None."""
    ball_out: bool = False
    """The ball crossed a line outside the goal (the world has put it back inside the line, at rest)."""
    out_pos: tuple[float, float] | None = None
    """Where the ball was put back (Sim2D units)."""
    owner: int = -1
    """Team owning the ball after the step (0 blue, 1 red, -1 none)."""
    passes: tuple[int, int] = (0, 0)
    ownership_losses: tuple[int, int] = (0, 0)
    collided: frozenset[int] = frozenset()
    """Slots whose motion a contact changed."""
    internal_touch: int | None = None
    """An internal agent slot that touched / kicked the ball this step, if any."""


class World(abc.ABC):
    """Interface of a world (see the module docstring). All values in Sim2D units."""

    team_size: int
    scales: Scales
    model: ModelParams
    ptype: PlayerType
    internal: frozenset[int]
    """Slots driven by the world's own policy."""

    @property
    def num_slots(self) -> int:
        return 2 * self.team_size

    def team_of(self, slot: int) -> int:
        return BLUE if slot < self.team_size else RED

    @abc.abstractmethod
    def reset(self, active: list[bool]) -> None:
        ...

    @abc.abstractmethod
    def poses(self) -> list[tuple[float, float, float]]:
        """(x, y, body direction in degrees) of every slot."""
        ...

    @abc.abstractmethod
    def vels(self) -> list[tuple[float, float]]:
        """Velocity of every slot (m/cycle)."""
        ...

    @abc.abstractmethod
    def ball(self) -> tuple[float, float, float, float]:
        """(x, y, vx, vy) of the ball."""
        ...

    @abc.abstractmethod
    def set_poses(self, poses: dict[int, tuple[float, float, float]]) -> None:
        """Teleport agents to (x, y, body) at rest."""
        ...

    @abc.abstractmethod
    def set_ball(self, x: float, y: float, vx: float = 0.0, vy: float = 0.0) -> None:
        ...

    @abc.abstractmethod
    def step(
        self, ext: dict[int, tuple[float, float, float]], ball_vel: tuple[float, float] | None
    ) -> WorldStep:
        """One Sim2D cycle. ``ext[slot] = (dx, dy, body)``: displacement (m) and body direction of the
        externally
        driven agents; ``ball_vel``: the ball's new velocity after Sim2D kicks (None: no kick)."""
        ...

    def summary_extra(self) -> dict:
        return {}


def _out_of_field(x: float, y: float) -> bool:
    return abs(x) > PITCH_LENGTH / 2 or abs(y) > PITCH_WIDTH / 2


class KinematicWorld(World):
    """Point kinematics without contacts; internal agents stand where they are put."""

    def __init__(
        self,
        team_size: int,
        scales: Scales,
        model: ModelParams,
        ptype: PlayerType,
        internal: frozenset[int] = frozenset(),
        ownership_radius: float = 0.25,
    ):
        self.team_size = team_size
        self.scales = scales
        self.model = model
        self.ptype = ptype
        self.internal = internal
        self.ownership_radius = ownership_radius * scales.length
        self._pose = [(0.0, 0.0, 0.0)] * self.num_slots
        self._vel = [(0.0, 0.0)] * self.num_slots
        self._active = [False] * self.num_slots
        self._ball = [0.0, 0.0, 0.0, 0.0]
        self._owner = -1

    def reset(self, active: list[bool]) -> None:
        self._active = list(active)

    def poses(self):
        return list(self._pose)

    def vels(self):
        return list(self._vel)

    def ball(self):
        return tuple(self._ball)

    def set_poses(self, poses):
        for s, p in poses.items():
            self._pose[s] = (float(p[0]), float(p[1]), wrap_deg(float(p[2])))
            self._vel[s] = (0.0, 0.0)

    def set_ball(self, x, y, vx=0.0, vy=0.0):
        self._ball = [float(x), float(y), float(vx), float(vy)]

    def step(self, ext, ball_vel):
        for s, (dx, dy, body) in ext.items():
            x, y, _ = self._pose[s]
            self._pose[s] = (x + dx, y + dy, wrap_deg(body))
            self._vel[s] = (dx, dy)
        bx, by, bvx, bvy = self._ball
        if ball_vel is not None:
            bvx, bvy = ball_vel
        nx, ny = bx + bvx, by + bvy
        res = WorldStep()
        half_l, half_w = PITCH_LENGTH / 2, PITCH_WIDTH / 2
        if abs(nx) > half_l and abs(ny) < self.scales.goal_width / 2:
            res.goal = RED if nx > 0 else BLUE  # Sim2D +x is blue's goal
            nx, ny, bvx, bvy = 0.0, 0.0, 0.0, 0.0
        elif _out_of_field(nx, ny):
            inset = 0.005 * self.scales.length
            nx = max(-half_l + inset, min(half_l - inset, nx))
            ny = max(-half_w + inset, min(half_w - inset, ny))
            bvx = bvy = 0.0
            res.ball_out = True
            res.out_pos = (nx, ny)
        else:
            bvx *= self.model.ball_decay
            bvy *= self.model.ball_decay
        self._ball = [nx, ny, bvx, bvy]
        best, best_d = -1, self.ownership_radius
        for s in range(self.num_slots):
            if not self._active[s]:
                continue
            d = math.hypot(self._pose[s][0] - nx, self._pose[s][1] - ny)
            if d < best_d:
                best, best_d = s, d
        res.owner = -1 if best < 0 else self.team_of(best)
        return res
