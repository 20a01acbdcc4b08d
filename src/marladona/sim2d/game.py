"""One Sim2D game: connected players, their commands, the per-cycle step, the referee and the set plays.

The network layer (:mod:`marladona.sim2d.server`) hands parsed commands to :meth:`Game.command` and calls
:meth:`Game.step` once per cycle; the sensor messages are built from the game by
:mod:`marladona.sim2d.sensors`.

Sides and teams: the first Sim2D team to connect plays side ``l`` and is our red team (agent slots
``[M, 2M)``); side ``r`` is our blue team (slots ``[0, M)``), played by our own policy unless the game was
created with ``blue="sim2d"``, in which case a second Sim2D team connects for it. Uniform number ``u``
drives slot ``u - 1`` of its team.
"""

from __future__ import annotations

import dataclasses
import math
import random
import re

from marladona.sim2d import bridge
from marladona.sim2d.bridge import (
    CENTER_CIRCLE_R,
    GOAL_AREA_LENGTH,
    GOAL_AREA_WIDTH,
    PENALTY_AREA_LENGTH,
    PENALTY_AREA_WIDTH,
    PITCH_LENGTH,
    PITCH_WIDTH,
    Body,
)
from marladona.sim2d.referee import Referee, RefereeConfig, other
from marladona.sim2d.sexp import Quoted, SexpError, to_float, to_int
from marladona.sim2d.world import BLUE, RED, World, WorldStep

TEAM_NAME_RE = bridge.TEAM_NAME_RE
SAY_RE = re.compile(r"^[0-9A-Za-z().+\-*/?<>_ ]*$")
MAX_PLAYERS = 11
MIN_VERSION = 7.0
MAX_VERSION = 19.0
SIDE_SIGN = {"l": 1.0, "r": -1.0}

# Kick-off formation, Sim2D team frame (own goal at -x); entry 0 is the goalie. All outside the centre circle.
KICKOFF_FORMATION = (
    (-49.0, 0.0),
    (-12.0, -6.0),
    (-12.0, 6.0),
    (-25.0, -12.0),
    (-25.0, 12.0),
    (-36.0, -6.0),
    (-36.0, 6.0),
    (-18.0, -24.0),
    (-18.0, 24.0),
    (-8.0, -28.0),
    (-8.0, 28.0),
)
COUNT_KEYS = (
    "kick",
    "dash",
    "turn",
    "say",
    "turn_neck",
    "catch",
    "move",
    "change_view",
    "change_focus",
    "tackle",
    "pointto",
    "attentionto",
)
VIEW_WIDTHS = {"narrow": 60.0, "normal": 120.0, "wide": 180.0}
VIEW_INTERVAL = {"narrow": 1, "normal": 2, "wide": 3}
"""Synch-see mode: view angle (degrees) and the number of cycles between two ``see`` messages."""


class CommandError(Exception):
    """A command that is not well formed: the whole datagram is rejected with ``(error
    illegal_command_form)``."""


@dataclasses.dataclass
class Player:
    """A player as Sim2D sees it: either driven by a Sim2D client (``external``) or by our policy."""

    side: str
    unum: int
    team: str
    slot: int
    external: bool
    goalie: bool = False
    version: float = 18.0
    b: Body = dataclasses.field(default_factory=Body)
    type_id: int = 0
    counts: dict = dataclasses.field(default_factory=lambda: dict.fromkeys(COUNT_KEYS, 0))
    view_width: str = "normal"
    view_quality: str = "high"
    body_done: bool = False
    neck_done: bool = False
    kicked: bool = False
    tackle_cycles: int = 0
    collision: tuple[str, ...] = ()
    attention: tuple[str, int] | None = None
    ear_opp: bool = True
    ear_our: bool = True
    focus_dist: float = 0.0
    focus_dir: float = 0.0
    see_wait: int = 0
    gaussian_see: bool = False
    catch_ban: int = 0
    goalie_moves: int = 0
    done: bool = False
    said: str | None = None
    missed: int = 0

    @property
    def face(self) -> float:
        return bridge.wrap_deg(self.b.body + self.b.neck)


@dataclasses.dataclass
class Coach:
    side: str
    team: str
    version: float = 18.0
    eye: bool = False
    done: bool = False


@dataclasses.dataclass
class GameConfig:
    """Settings of one game (see ``serve-sim2d --help``)."""

    team_size: int = 3
    half_time_s: float = 15.0
    halves: int = 2
    end_on_goal: bool = False
    """The first goal ends the game (:class:`marladona.sim2d.referee.RefereeConfig` ``end_on_goal``)."""
    synch: bool = True
    fullstate: bool = False
    blue: str = "bot"
    """``bot``, a checkpoint path, ``idle`` (our agents stand still) or ``sim2d`` (a second Sim2D team)."""
    blue_name: str = "MARLadona"
    goal_wait: int = 50
    kick_off_wait: int = 20
    connect_wait: int = 300
    game_over_wait: int = 10
    drop_ball_cycles: int = 100
    seed: int = 0
    port: int = 6000
    coach_port: int = 6002
    ball_box: tuple[float, float, float, float] | None = None
    """Scenario starts: every kick-off (each half's and after each goal) becomes a drop ball at a position drawn
    uniformly from this box (x_min, x_max, y_min, y_max; normalised by the half field length / width, blue's
    frame, as :class:`marladona.evaluate.scenarios.Scenario`), with every player placed as at a training reset.
    None: Sim2D kick-offs."""
    spawn_blue: tuple[tuple[float, float, float, float], ...] = ()
    """Scenario starts: blue's per-slot spawn boxes (normalised, team frame); empty: the training's
    (``EnvParams.spawn_blue``)."""
    spawn_red: tuple[tuple[float, float, float, float], ...] = ()
    """Scenario starts: red's per-slot spawn boxes (normalised, red's team frame); empty: the training's."""
    lineup: tuple[int, ...] = ()
    """Uniform numbers a Sim2D team's players get, in the order they connect; the k-th is the team's k-th slot.
    Empty: 1 to ``team_size``, as rcssserver numbers them. A Sim2D team gives each player the role its number
    has in the team's formation (helios-base: 1 the goalie, 2-3 centre backs, 4-5 side backs, 6 the defensive
    half, 7-8 offensive halves, 9-10 side forwards, 11 the centre forward), so in a game of fewer than 11 this
    picks which of its roles play."""

    def __post_init__(self) -> None:
        if not self.lineup:
            return
        self.lineup = tuple(self.lineup)
        if (len(self.lineup) != self.team_size or len(set(self.lineup)) != len(self.lineup)
                or not all(isinstance(u, int) and not isinstance(u, bool) and 1 <= u <= MAX_PLAYERS
                           for u in self.lineup)):
            raise ValueError(f"GameConfig.lineup={self.lineup!r}: allowed {self.team_size} distinct uniform "
                             f"numbers in 1..{MAX_PLAYERS} (team_size={self.team_size}), or none")


def _scenario_spawn(config: GameConfig):
    """(ball box, blue's boxes, red's boxes) of the scenario starts, the training's player boxes by default."""
    if config.ball_box is None:
        return None, (), ()
    blue, red = config.spawn_blue, config.spawn_red
    if not blue or not red:
        from marladona.env.params import EnvParams

        blue, red = blue or EnvParams().spawn_blue, red or EnvParams().spawn_red
    for name, boxes in (("spawn_blue", blue), ("spawn_red", red)):
        if len(boxes) < config.team_size:
            raise ValueError(f"GameConfig.{name} has {len(boxes)} boxes; the team size needs {config.team_size}")
    from marladona.config import check_range

    box = tuple(config.ball_box)
    for i, v in enumerate(box):
        check_range(f"GameConfig.ball_box[{i}]", v, -1.0, 1.0)
    if len(box) != 4 or box[0] > box[1] or box[2] > box[3]:
        raise ValueError(f"GameConfig.ball_box={box!r}: allowed (x_min, x_max, y_min, y_max) with min <= max")
    return box, tuple(blue), tuple(red)


class Game:
    """State and rules of one game (Sim2D units throughout)."""

    def __init__(self, config: GameConfig, world: World):
        self.config = config
        self.world = world
        self.model = world.model
        self.ptype = world.ptype
        self.rng = random.Random(config.seed)
        cycles = max(1, round(config.half_time_s / world.scales.cycle_s))
        self.referee = Referee(
            RefereeConfig(
                half_time_cycles=cycles,
                halves=config.halves,
                end_on_goal=config.end_on_goal,
                goal_wait=config.goal_wait,
                drop_ball_cycles=config.drop_ball_cycles,
                kick_off_wait=config.kick_off_wait,
                connect_wait=config.connect_wait,
                drop_ball_start=config.ball_box is not None,
            )
        )
        self._spawn = _scenario_spawn(config)
        self._spawn_rng = random.Random(f"scenario-{config.seed}")
        self.starts: list[tuple[float, float]] = []
        """Ball positions (Sim2D units) of the scenario starts, in order."""
        self.teams: dict[str, str | None] = {"l": None, "r": None}
        self.players: dict[tuple[str, int], Player] = {}
        self.coaches: dict[str, Coach] = {}
        self.ball_accel = [0.0, 0.0]
        self.kick_side: str | None = None
        self.last_touch: str | None = None
        self.holder: Player | None = None
        self.placed_ball: tuple[float, float] | None = None
        """Where the referee placed the ball for the current set play."""
        self.first_connect_cycle: int | None = None
        self.cycles = 0
        """Simulation steps done (the game clock stands still in stopped modes; this does not)."""
        self.pending_say: list[tuple[Player, str]] = []
        self.heard: dict[tuple[str, int], list[str]] = {}
        self.stats = {
            "owned_cycles": [0, 0],
            "passes": [0, 0],
            "ownership_losses": [0, 0],
            "ball_out": 0,
            "goals": [0, 0],
            "play_cycles": 0,
            "catches": [0, 0],
            "tackles": [0, 0],
            "tackle_hits": [0, 0],
            "ball_thirds": [0, 0, 0],
            "spread_sum": [0.0, 0.0],
            "spread_cycles": [0, 0],
        }
        self._active_dirty = True
        if config.blue != "sim2d":
            self.teams["r"] = config.blue_name
            for u in range(1, config.team_size + 1):
                p = Player(
                    side="r", unum=u, team=config.blue_name, slot=u - 1, external=False, goalie=(u == 1)
                )
                p.b.reset_stamina(self.model, self.ptype)
                self.players[("r", u)] = p
        self._place_for_kick_off(everyone=True)

    # ---- teams and players --------------------------------------------------------------------------------
    def side_of_team(self, team: int) -> str:
        return "r" if team == BLUE else "l"

    def team_of_side(self, side: str) -> int:
        return BLUE if side == "r" else RED

    def numbers(self, side: str) -> tuple[int, ...]:
        """The uniform numbers of ``side``'s slots, in slot order: ``GameConfig.lineup`` for a Sim2D team, 1 to
        the team size for ours."""
        n = self.config.team_size
        ours = side == "r" and self.config.blue != "sim2d"
        return tuple(range(1, n + 1)) if ours or not self.config.lineup else self.config.lineup

    def slot_of(self, side: str, unum: int) -> int:
        base = 0 if side == "r" else self.config.team_size
        return base + self.numbers(side).index(unum)

    def index_in_team(self, p: Player) -> int:
        """``p``'s slot within its team (0 to the team size - 1)."""
        return p.slot - (0 if p.side == "r" else self.config.team_size)

    def external_players(self) -> list[Player]:
        return [p for p in self.players.values() if p.external]

    def expected_external(self) -> int:
        return self.config.team_size * (2 if self.config.blue == "sim2d" else 1)

    def teams_ready(self) -> bool:
        return len(self.external_players()) >= self.expected_external()

    def join(self, team: str, version: float, goalie: bool) -> Player | str:
        """Add a player; returns it, or the error message to send back."""
        if not TEAM_NAME_RE.match(team):
            return "(error illegal_teamname)"
        if version < MIN_VERSION:
            return "(error no_more_player_or_goalie_or_illegal_client_version)"
        side = next((s for s, n in self.teams.items() if n == team), None)
        if side is None:
            side = next((s for s, n in self.teams.items() if n is None), None)
            if side is None:
                return "(error no_more_team)"
        mates = [p for p in self.players.values() if p.side == side]
        if len(mates) >= self.config.team_size or (goalie and any(p.goalie for p in mates)):
            return "(error no_more_player_or_goalie_or_illegal_client_version)"
        used = {p.unum for p in mates}
        unum = next(u for u in self.numbers(side) if u not in used)
        self.teams[side] = team
        p = Player(
            side=side,
            unum=unum,
            team=team,
            slot=self.slot_of(side, unum),
            external=True,
            goalie=goalie,
            version=min(version, MAX_VERSION),
        )
        p.b.reset_stamina(self.model, self.ptype)
        # not-yet-moved players stand outside the top touchline, as in rcssserver
        p.b.x, p.b.y = -3.0 * unum * SIDE_SIGN[side], -(PITCH_WIDTH / 2 + 3.0)
        p.b.body = 0.0 if side == "l" else 180.0
        self.players[(side, unum)] = p
        if self.first_connect_cycle is None:
            self.first_connect_cycle = self.cycles
        self._active_dirty = True
        return p

    def reconnect(self, team: str, unum: int, version: float) -> Player | str:
        side = next((s for s, n in self.teams.items() if n == team), None)
        if side is None or self.referee.mode == "play_on":
            return "(error reconnect)"
        if (side, unum) in self.players or unum not in self.numbers(side):
            return "(error reconnect)"
        p = Player(
            side=side,
            unum=unum,
            team=team,
            slot=self.slot_of(side, unum),
            external=True,
            version=min(version, MAX_VERSION),
        )
        p.b.reset_stamina(self.model, self.ptype)
        p.b.x, p.b.y = -3.0 * unum * SIDE_SIGN[side], -(PITCH_WIDTH / 2 + 3.0)
        self.players[(side, unum)] = p
        self._active_dirty = True
        return p

    def leave(self, p: Player) -> None:
        if self.players.get((p.side, p.unum)) is p:
            del self.players[(p.side, p.unum)]
            if self.holder is p:
                self.holder = None
            self._active_dirty = True

    def join_coach(self, team: str, version: float) -> Coach | str:
        side = next((s for s, n in self.teams.items() if n == team), None)
        if side is None:
            if not TEAM_NAME_RE.match(team):
                return "(error illegal_teamname)"
            side = next((s for s, n in self.teams.items() if n is None), None)
            if side is None:
                return "(error no_more_team)"
            self.teams[side] = team
        if side in self.coaches:
            return "(error already_have_coach)"
        if self.config.blue != "sim2d" and side == "r":
            return "(error no_more_team)"
        c = Coach(side=side, team=team, version=version)
        self.coaches[side] = c
        return c

    # ---- player commands ----------------------------------------------------------------------------------
    def command(self, p: Player, cmds: list) -> list[str]:
        """Execute a parsed command list of one player; returns the direct replies.

        Raises :class:`CommandError` before executing anything if any command is malformed.
        """
        plan = [self._check(c) for c in cmds]
        out: list[str] = []
        for name, args in plan:
            r = getattr(self, "_cmd_" + name)(p, *args)
            if r:
                out.append(r)
        return out

    def _check(self, c) -> tuple[str, tuple]:
        """Validate one command; returns (name, converted args)."""
        if not isinstance(c, list) or not c or not isinstance(c[0], str) or isinstance(c[0], Quoted):
            raise CommandError
        name, a = c[0], c[1:]
        try:
            if name in ("turn", "turn_neck", "catch") and len(a) == 1:
                return name, (to_float(a[0]),)
            if name == "dash":
                if len(a) in (1, 2) and not any(isinstance(x, list) for x in a):
                    leg = (to_float(a[0]), to_float(a[1]) if len(a) == 2 else 0.0)
                    return name, (leg, leg)
                if len(a) == 2 and all(isinstance(x, list) and len(x) == 3 and x[0] in ("l", "r") for x in a):
                    legs = {x[0]: (to_float(x[1]), to_float(x[2])) for x in a}
                    if len(legs) == 2:  # v19 two-leg dash
                        return name, (legs["l"], legs["r"])
                raise CommandError
            if name in ("kick", "move", "change_focus") and len(a) == 2:
                return name, (to_float(a[0]), to_float(a[1]))
            if name == "tackle" and len(a) in (1, 2):
                if len(a) == 2 and a[1] not in ("on", "off", "true", "false"):
                    raise CommandError
                return name, (to_float(a[0]),)
            if name == "change_view" and 1 <= len(a) <= 2:
                if a[0] not in VIEW_WIDTHS or (len(a) == 2 and a[1] not in ("high", "low")):
                    raise CommandError
                return name, (a[0], a[1] if len(a) == 2 else None)
            if name == "say" and len(a) == 1 and isinstance(a[0], str):
                return name, (str(a[0]),)
            if name == "pointto":
                if a == ["off"]:
                    return name, (None,)
                if len(a) == 2:
                    return name, ((to_float(a[0]), to_float(a[1])),)
                raise CommandError
            if name == "attentionto":
                if a == ["off"]:
                    return name, (None,)
                if len(a) == 2 and isinstance(a[0], str) and not isinstance(a[0], list):
                    return name, ((a[0], to_int(a[1])),)
                raise CommandError
            if name == "ear" and len(a) == 1 and isinstance(a[0], list) and a[0] and a[0][0] in ("on", "off"):
                rest = a[0][1:]
                if any(not isinstance(x, str) for x in rest):
                    raise CommandError
                return name, (a[0][0] == "on", tuple(rest))
            if (
                name == "clang"
                and len(a) == 1
                and isinstance(a[0], list)
                and len(a[0]) == 3
                and a[0][0] == "ver"
            ):
                return name, (to_int(a[0][1]), to_int(a[0][2]))
            if name == "compression" and len(a) == 1:
                return name, (to_int(a[0]),)
            if name in ("sense_body", "score", "synch_see", "gaussian_see", "done", "bye") and not a:
                return name, ()
        except SexpError:
            raise CommandError from None
        raise CommandError

    def _body_free(self, p: Player) -> bool:
        if p.body_done or p.tackle_cycles > 0:
            return False
        p.body_done = True
        return True

    def _cmd_dash(self, p: Player, left: tuple[float, float], right: tuple[float, float]):
        if self._body_free(p):
            bridge.dash(p.b, left, right, self.model, self.ptype, self.rng)
            p.counts["dash"] += 1

    def _cmd_turn(self, p: Player, moment: float):
        if self._body_free(p):
            bridge.turn(p.b, moment, self.model, self.ptype, self.rng)
            p.counts["turn"] += 1

    def _cmd_turn_neck(self, p: Player, moment: float):
        if not p.neck_done:
            p.neck_done = True
            bridge.turn_neck(p.b, moment, self.model)
            p.counts["turn_neck"] += 1

    def _cmd_kick(self, p: Player, power: float, direction: float):
        if not self._body_free(p):
            return
        if not self.referee.kick_allowed(p.side) or (self.holder is not None and self.holder is not p):
            return
        bx, by, bvx, bvy = self.world.ball()
        acc = bridge.kick(p.b, (bx, by), (bvx, bvy), power, direction, self.model, self.ptype, self.rng)
        if acc is None:
            return
        self.ball_accel[0] += acc[0]
        self.ball_accel[1] += acc[1]
        p.kicked = True
        p.counts["kick"] += 1
        self.kick_side = p.side
        self.last_touch = p.side
        if self.holder is p:
            self.holder = None

    def _cmd_tackle(self, p: Player, direction: float):
        if not self._body_free(p):
            return
        p.tackle_cycles = self.model.tackle_cycles
        p.counts["tackle"] += 1
        if not self.referee.kick_allowed(p.side) or self.holder is not None:
            return
        bx, by, _, _ = self.world.ball()
        acc = bridge.tackle(p.b, (bx, by), direction, self.model, self.rng)
        team = self.team_of_side(p.side)
        self.stats["tackles"][team] += 1
        if acc is not None:
            self.stats["tackle_hits"][team] += 1
            self.ball_accel[0] += acc[0]
            self.ball_accel[1] += acc[1]
            self.kick_side = p.side
            self.last_touch = p.side

    def _cmd_catch(self, p: Player, direction: float):
        if not p.goalie or not self._body_free(p):
            return
        if self.referee.mode != "play_on" or p.catch_ban > 0:
            return
        p.catch_ban = 5
        p.counts["catch"] += 1
        bx, by, _, _ = self.world.ball()
        own_goal_x = -PITCH_LENGTH / 2 * SIDE_SIGN[p.side]
        in_area = abs(bx - own_goal_x) <= PENALTY_AREA_LENGTH and abs(by) <= PENALTY_AREA_WIDTH / 2
        prob = bridge.catch_probability(p.b, (bx, by), direction, self.model, self.ptype) if in_area else 0.0
        if prob > 0 and self.rng.random() < prob:
            self.holder = p
            p.goalie_moves = 0
            self.last_touch = p.side
            self.stats["catches"][self.team_of_side(p.side)] += 1
            self.referee.goalie_catch(p.side)
            self._hold_ball()

    def _cmd_move(self, p: Player, x: float, y: float):
        if p.body_done or p.tackle_cycles > 0:
            return None
        warn = None
        if self.referee.move_allowed():
            if self.referee.mode == "before_kick_off" and x >= -self.ptype.player_size:
                warn = "(warning moving_to_opponent_field)"
        elif self.holder is p and self.referee.mode == f"free_kick_{p.side}":
            if p.goalie_moves >= 2:
                return "(error too_many_moves)"
            p.goalie_moves += 1
        else:
            return None
        p.body_done = True
        s = SIDE_SIGN[p.side]
        p.b.x, p.b.y = x * s, y * s
        p.counts["move"] += 1
        self._off_the_ball(p)
        if not self.referee.dead:
            self.world.set_poses({p.slot: (p.b.x, p.b.y, p.b.body)})
            p.b.vx = p.b.vy = 0.0
        if self.holder is p:
            self._hold_ball()
        return warn

    def _cmd_change_view(self, p: Player, width: str, quality: str | None):
        p.view_width = width
        p.counts["change_view"] += 1

    def _cmd_change_focus(self, p: Player, dist: float, direction: float):
        p.focus_dist = bridge.clip(p.focus_dist + dist, 0.0, 40.0)
        half = VIEW_WIDTHS[p.view_width] / 2
        p.focus_dir = bridge.clip(p.focus_dir + direction, -half, half)
        p.counts["change_focus"] += 1

    def _cmd_say(self, p: Player, msg: str):
        if len(msg) > 10 or not SAY_RE.match(msg):
            return "(error illegal_command_form)"
        self.pending_say.append((p, msg))
        p.counts["say"] += 1
        return None

    def _cmd_pointto(self, p: Player, target):
        p.counts["pointto"] += 1

    def _cmd_attentionto(self, p: Player, target):
        if target is None:
            p.attention = None
        else:
            who, unum = target
            side = {"our": p.side, "opp": other(p.side), "l": "l", "r": "r"}.get(who)
            if side is None:
                side = next((s for s, n in self.teams.items() if n == who), None)
            if side != p.side or not (1 <= unum <= MAX_PLAYERS) or unum == p.unum:
                return None
            p.attention = (side, unum)
        p.counts["attentionto"] += 1
        return None

    def _cmd_ear(self, p: Player, on: bool, rest: tuple):
        who = [x for x in rest if x in ("our", "opp", "l", "r")]
        sides = {"our": p.side, "opp": other(p.side), "l": "l", "r": "r"}
        for w in who or ["our", "opp"]:
            if sides[w] == p.side:
                p.ear_our = on
            else:
                p.ear_opp = on
        return None

    def _cmd_clang(self, p: Player, lo: int, hi: int):
        return f"(ok clang (ver {lo} {hi}))"

    def _cmd_compression(self, p: Player, level: int):
        return "(ok compression 0)" if level == 0 else "(error compression_not_supported)"

    def _cmd_sense_body(self, p: Player):
        from marladona.sim2d.sensors import sense_body

        return sense_body(self, p)

    def _cmd_score(self, p: Player):
        s = self.referee.score
        return f"(score {self.referee.time} {s[p.side]} {s[other(p.side)]})"

    def _cmd_synch_see(self, p: Player):
        return "(ok synch_see)"

    def _cmd_gaussian_see(self, p: Player):
        p.gaussian_see = True
        return "(ok gaussian_see)"

    def _cmd_done(self, p: Player):
        p.done = True

    def _cmd_bye(self, p: Player):
        self.leave(p)

    # ---- coach commands -----------------------------------------------------------------------------------
    def coach_command(self, c: Coach, cmds: list) -> list[str]:
        out = []
        for cmd in cmds:
            if not isinstance(cmd, list) or not cmd or not isinstance(cmd[0], str):
                return ["(error illegal_command_form)"]
            name, a = cmd[0], cmd[1:]
            try:
                if name == "eye" and a in (["on"], ["off"]):
                    c.eye = a[0] == "on"
                    out.append(f"(ok eye {a[0]})")
                elif name == "change_player_type" and len(a) == 2:
                    unum, tid = to_int(a[0]), to_int(a[1])
                    p = self.players.get((c.side, unum))
                    if p is None or tid != 0:
                        out.append("(error illegal_command_form)")
                        continue
                    p.type_id = tid
                    out.append(f"(ok change_player_type {unum} {tid})")
                    for q in self.external_players():
                        self.heard.setdefault((q.side, q.unum), []).append(
                            f"(change_player_type {unum} {tid})"
                            if q.side == c.side
                            else f"(change_player_type {unum})"
                        )
                elif name == "say" and len(a) == 1:
                    out.append("(ok say)")
                elif name == "team_names" and not a:
                    parts = "".join(f" (team {s} {n})" for s, n in self.teams.items() if n)
                    out.append(f"(ok team_names{parts})")
                elif name == "look" and not a:
                    from marladona.sim2d.sensors import see_global

                    out.append("(ok look" + see_global(self)[len("(see_global") :])
                elif name == "done" and not a:
                    c.done = True
                elif name == "bye" and not a:
                    self.coaches.pop(c.side, None)
                elif name == "compression" and len(a) == 1:
                    out.append(
                        "(ok compression 0)" if to_int(a[0]) == 0 else "(error compression_not_supported)"
                    )
                elif name in ("team_graphic", "clang"):
                    out.append(f"(ok {name})")
                else:
                    out.append("(error illegal_command_form)")
            except SexpError:
                out.append("(error illegal_command_form)")
        return out

    # ---- the cycle ----------------------------------------------------------------------------------------
    def _sync_active(self) -> None:
        if not self._active_dirty:
            return
        active = [False] * self.world.num_slots
        for p in self.players.values():
            active[p.slot] = True
        self.world.reset(active)
        self.world.set_poses({p.slot: (p.b.x, p.b.y, p.b.body) for p in self.players.values()})
        self._active_dirty = False

    def _keep_placed_ball(self) -> None:
        """Until a set play is taken the ball stays where the referee put it; players that ran into it are
        moved off it (rcssserver moves the player, not the ball, outside play_on)."""
        if self.placed_ball is None:
            self.placed_ball = self.world.ball()[:2]
        self.world.set_ball(*self.placed_ball)
        moved = {}
        for p in self.players.values():
            x, y = p.b.x, p.b.y
            self._off_the_ball(p)
            if (x, y) != (p.b.x, p.b.y):
                moved[p.slot] = (p.b.x, p.b.y, p.b.body)
        if moved:
            self.world.set_poses(moved)

    def _off_the_ball(self, p: Player) -> None:
        """Outside play, a player overlapping the ball is moved off it (rcssserver's collision rule)."""
        if self.holder is p:
            return
        bx, by, _, _ = self.world.ball()
        dx, dy = p.b.x - bx, p.b.y - by
        d = math.hypot(dx, dy)
        r = self.ptype.player_size + self.model.ball_size + 0.01
        if d < r:
            if d < 1e-9:
                dx, dy, d = -SIDE_SIGN[p.side], 0.0, 1.0
            p.b.x, p.b.y = bx + dx * r / d, by + dy * r / d

    def _hold_ball(self) -> None:
        g = self.holder
        d = self.ptype.player_size + self.model.ball_size + 0.05
        x, y = bridge.polar(d, g.b.body)
        self.world.set_ball(g.b.x + x, g.b.y + y)

    def _place_for_kick_off(self, everyone: bool = False) -> None:
        """Internal agents to their kick-off formation; the ball to the centre."""
        kicking = self.referee.mode[-1] if self.referee.mode.startswith("kick_off_") else None
        poses = {}
        for p in self.players.values():
            if p.external and not everyone:
                continue
            if p.external:
                continue
            s = SIDE_SIGN[p.side]
            fx, fy = KICKOFF_FORMATION[p.unum - 1]
            p.b.x, p.b.y = fx * s, fy * s
            p.b.vx = p.b.vy = 0.0
            p.b.body = 0.0 if p.side == "l" else 180.0
            poses[p.slot] = (p.b.x, p.b.y, p.b.body)
        if kicking is not None:
            kicker = self._kicker(kicking)
            if kicker is not None and not kicker.external:
                s = SIDE_SIGN[kicking]
                kicker.b.x = -(self.ptype.player_size + self.model.ball_size + 0.3) * s
                kicker.b.y = 0.0
                poses[kicker.slot] = (kicker.b.x, kicker.b.y, kicker.b.body)
        if poses:
            self.world.set_poses(poses)
        self.world.set_ball(0.0, 0.0)

    def _kicker(self, side: str) -> Player | None:
        mates = sorted((p for p in self.players.values() if p.side == side), key=lambda p: p.unum)
        field = [p for p in mates if not p.goalie] or mates
        return field[0] if field else None

    def _enforce_kick_off(self, side: str) -> None:
        """At a kick-off every player stands in its own half and the defenders outside the centre circle."""
        moved = {}
        for p in self.players.values():
            s = SIDE_SIGN[p.side]
            if p.b.x * s > 0:
                p.b.x = -0.1 * s
                moved[p.slot] = p
            if p.side != side:
                d = math.hypot(p.b.x, p.b.y)
                if d < CENTER_CIRCLE_R:
                    if d < 1e-6:
                        p.b.x, p.b.y = -(CENTER_CIRCLE_R + 0.1) * s, 0.0
                    else:
                        k = (CENTER_CIRCLE_R + 0.1) / d
                        p.b.x, p.b.y = p.b.x * k, p.b.y * k
                    moved[p.slot] = p
        if moved:
            self.world.set_poses({s: (p.b.x, p.b.y, p.b.body) for s, p in moved.items()})

    def _clear_from_ball(self, side: str) -> None:
        """In a set play of ``side`` the opponents stand at least 9.15 m from the ball (rcssserver moves
        them)."""
        bx, by, _, _ = self.world.ball()
        r = CENTER_CIRCLE_R + self.ptype.player_size
        moved = {}
        for p in self.players.values():
            if p.side == side:
                continue
            dx, dy = p.b.x - bx, p.b.y - by
            d = math.hypot(dx, dy)
            if d < r:
                if d < 1e-6:
                    dx, dy, d = -SIDE_SIGN[side], 0.0, 1.0
                p.b.x, p.b.y = bx + dx * r / d, by + dy * r / d
                p.b.vx = p.b.vy = 0.0
                moved[p.slot] = (p.b.x, p.b.y, p.b.body)
        if moved:
            self.world.set_poses(moved)

    def _ball_out(self, pos: tuple[float, float]) -> None:
        x, y = pos
        last = self.last_touch or "l"
        hl, hw = PITCH_LENGTH / 2, PITCH_WIDTH / 2
        if abs(x) >= hl - 0.5:
            defending = "l" if x < 0 else "r"  # the left team defends -x
            gx = math.copysign(hl, x)
            sy = 1.0 if y >= 0 else -1.0
            if last == defending:
                self.referee.ball_out("corner_kick", other(defending))
                self.world.set_ball(gx - math.copysign(1.0, x), sy * (hw - 1.0))
            else:
                self.referee.ball_out("goal_kick", defending)
                self.world.set_ball(gx - math.copysign(GOAL_AREA_LENGTH, x), sy * GOAL_AREA_WIDTH / 2)
        else:
            self.referee.ball_out("kick_in", other(last))
            self.world.set_ball(x, math.copysign(hw - 0.1, y))
        self.stats["ball_out"] += 1

    def step(self) -> None:
        """One simulation cycle: motion, ball, referee, stamina."""
        ref = self.referee
        mode_before = ref.mode
        self._sync_active()
        if ref.mode in ("before_kick_off", "time_over"):
            # rcssserver: before the kick-off players only turn, their velocity and acceleration are zeroed;
            # at time over nothing moves
            for p in self.external_players():
                p.b.ax = p.b.ay = 0.0
                if ref.mode == "before_kick_off":
                    p.b.vx = p.b.vy = 0.0
            res, collided, ball_hit = WorldStep(), frozenset(), frozenset()
        else:
            res, collided, ball_hit = self._move()
        self.ball_accel = [0.0, 0.0]
        self._refresh_internal()
        for p in self.players.values():
            p.collision = tuple(
                kind for kind, hit in (("ball", p.slot in ball_hit), ("player", p.slot in collided)) if hit
            )
            if p.tackle_cycles > 0:
                p.tackle_cycles -= 1
            if p.catch_ban > 0:
                p.catch_ban -= 1
        # referee events
        if not ref.dead:
            self.stats["play_cycles"] += 1
            # blue (side r) attacks the goal at -x: its own third is x > L/6, its attacking third x < -L/6
            bx = self.world.ball()[0]
            self.stats["ball_thirds"][0 if bx > PITCH_LENGTH / 6 else 2 if bx < -PITCH_LENGTH / 6 else 1] += 1
            self._track_spread()
            if res.owner >= 0:
                self.stats["owned_cycles"][res.owner] += 1
            for t in (0, 1):
                self.stats["passes"][t] += res.passes[t]
                self.stats["ownership_losses"][t] += res.ownership_losses[t]
            self._track_touch(res)
            if res.goal is not None:
                self.stats["goals"][res.goal] += 1
                ref.goal(self.side_of_team(res.goal))
                self.holder = None
            elif res.ball_out and res.out_pos is not None:
                self.holder = None
                self._ball_out(res.out_pos)
            elif ref.set_play_side() is not None:
                if self.kick_side == ref.set_play_side() or (
                    res.internal_touch is not None
                    and self.side_of_team(self.world.team_of(res.internal_touch)) == ref.set_play_side()
                ):
                    ref.ball_played()
                elif self.holder is None:
                    self._keep_placed_ball()
        if self.holder is not None:
            if ref.mode.startswith("free_kick_") and (self.holder.side, self.holder.unum) in self.players:
                self._hold_ball()
            else:
                self.holder = None
        self.kick_side = None
        for p in self.external_players():
            bridge.update_stamina(p.b, self.model, self.ptype)
        since = self.cycles - self.first_connect_cycle if self.first_connect_cycle is not None else 0
        ref.end_cycle(self.teams_ready(), self.first_connect_cycle is not None, since)
        self.cycles += 1
        if ref.mode != mode_before:
            self._mode_changed(mode_before)
        sp = ref.set_play_side()
        if sp is not None and not ref.mode.startswith("kick_off"):
            self._clear_from_ball(sp)
        if sp is not None and self.placed_ball is None:
            self.placed_ball = self.world.ball()[:2]
        for p in self.players.values():
            p.body_done = p.neck_done = p.kicked = False

    def _move(self) -> tuple[WorldStep, frozenset[int], frozenset[int]]:
        """Move the Sim2D players (and, in play, the world). Returns the world step, the slots whose move a
        contact changed and the slots that ran into the ball."""
        ref = self.referee
        planned = {}
        for p in self.external_players():
            dx, dy = bridge.integrate(p.b, self.model, self.ptype, self.rng)
            planned[p.slot] = (p, dx, dy)
        bx, by, bvx, bvy = self.world.ball()
        bvel = None
        if not ref.dead and self.ball_accel != [0.0, 0.0]:
            bvel = bridge.apply_ball_accel((bvx, bvy), tuple(self.ball_accel), self.model)
        # rcssserver's ball collision: after both moved the player overlaps the ball
        reach = self.ptype.player_size + self.model.ball_size
        bv = bvel or (bvx, bvy)
        bnx, bny = (bx, by) if ref.dead else (bx + bv[0], by + bv[1])
        ball_hit = frozenset(
            s
            for s, (p, dx, dy) in planned.items()
            if p is not self.holder and math.hypot(p.b.x + dx - bnx, p.b.y + dy - bny) < reach
        )
        coll: set[int] = set()
        if ref.dead:
            for p, dx, dy in planned.values():
                bridge.after_move(p.b, dx, dy, self.ptype)
                self._off_the_ball(p)
            if planned:
                self.world.set_poses({p.slot: (p.b.x, p.b.y, p.b.body) for p, _, _ in planned.values()})
            res = WorldStep()
        else:
            before = {s: (p.b.x, p.b.y) for s, (p, _, _) in planned.items()}
            res = self.world.step({s: (dx, dy, p.b.body) for s, (p, dx, dy) in planned.items()}, bvel)
            poses = self.world.poses()
            coll = set(res.collided)
            for s, (p, dx, dy) in planned.items():
                ax, ay = poses[s][0] - before[s][0], poses[s][1] - before[s][1]
                blocked = math.hypot(ax - dx, ay - dy) > 1e-3
                if blocked and s not in ball_hit:
                    coll.add(s)
                bridge.after_move(p.b, ax, ay, self.ptype, vel=None if blocked else (dx, dy))
        for s in ball_hit:
            # rcssserver multiplies a colliding player's velocity by -0.1 (our world pushed the ball)
            p, dx, dy = planned[s]
            k = bridge.COLLISION_BOUNCE * self.ptype.player_decay
            p.b.vx, p.b.vy = k * dx, k * dy
        return res, frozenset(coll), ball_hit

    def _scenario_start(self) -> None:
        """Place the ball and every player as at a training reset in the scenario (see ``GameConfig.ball_box``);
        play goes on from there (the referee announced a drop ball)."""
        rng, (ball_box, blue, red) = self._spawn_rng, self._spawn
        hl, hw = PITCH_LENGTH / 2, PITCH_WIDTH / 2

        def draw(box, sign: float) -> tuple[float, float]:
            return sign * rng.uniform(box[0], box[1]) * hl, sign * rng.uniform(box[2], box[3]) * hw

        poses = {}
        for p in sorted(self.players.values(), key=lambda q: (q.side, q.unum)):
            box = (blue if p.side == "r" else red)[self.index_in_team(p)]
            x, y = draw(box, SIDE_SIGN[p.side])
            lim = self.ptype.player_size
            p.b.x, p.b.y = max(-hl + lim, min(hl - lim, x)), max(-hw + lim, min(hw - lim, y))
            p.b.vx = p.b.vy = p.b.ax = p.b.ay = 0.0
            p.b.body = rng.uniform(-180.0, 180.0)
        bx, by = draw(ball_box, SIDE_SIGN["r"])  # the box is in blue's frame; blue plays side r
        self.world.set_ball(bx, by)
        self.holder, self.last_touch = None, None
        for p in self.players.values():
            self._off_the_ball(p)
            poses[p.slot] = (p.b.x, p.b.y, p.b.body)
        if poses:
            self.world.set_poses(poses)
        self.starts.append((bx, by))

    def _mode_changed(self, before: str) -> None:
        mode = self.referee.mode
        self.placed_ball = None
        if self._spawn[0] is not None and mode == "play_on" and before in ("before_kick_off", "goal_l", "goal_r"):
            self._scenario_start()
            return
        if mode in ("goal_l", "goal_r", "before_kick_off"):
            self._place_for_kick_off()
            self.world.set_ball(0.0, 0.0)
        if mode.startswith("kick_off_"):
            self._place_for_kick_off()
            self._enforce_kick_off(mode[-1])
            self.world.set_ball(0.0, 0.0)
        if mode in ("goal_l", "goal_r", "before_kick_off") or mode.startswith("kick_off_"):
            ext = self.external_players()
            for p in ext:
                self._off_the_ball(p)
            if ext:
                self.world.set_poses({p.slot: (p.b.x, p.b.y, p.b.body) for p in ext})

    def _track_touch(self, res: WorldStep) -> None:
        if res.internal_touch is not None:
            self.last_touch = self.side_of_team(self.world.team_of(res.internal_touch))
        bx, by, _, _ = self.world.ball()
        reach = self.ptype.player_size + self.model.ball_size + 0.5
        best, best_d = None, reach
        for p in self.players.values():
            d = math.hypot(p.b.x - bx, p.b.y - by)
            if d < best_d:
                best, best_d = p, d
        if best is not None:
            self.last_touch = best.side

    def _refresh_internal(self) -> None:
        poses, vels = self.world.poses(), self.world.vels()
        for p in self.players.values():
            if not p.external:
                p.b.x, p.b.y, p.b.body = poses[p.slot]
                p.b.vx, p.b.vy = vels[p.slot]

    # ---- say / hear ---------------------------------------------------------------------------------------
    def deliver_say(self) -> dict[tuple[str, int], list[str]]:
        """Hear messages for each external player this cycle (said last cycle), at most one per team."""
        out: dict[tuple[str, int], list[str]] = {k: list(v) for k, v in self.heard.items()}
        self.heard.clear()
        t = self.referee.time
        said = self.pending_say
        self.pending_say = []
        if not said:
            return out
        for q in self.external_players():
            key = (q.side, q.unum)
            msgs = []
            best: dict[bool, tuple[Player, str]] = {}
            for sp, msg in said:
                if sp is q:
                    msgs.append(f'(hear {t} self "{msg}")')
                    continue
                if math.hypot(sp.b.x - q.b.x, sp.b.y - q.b.y) > 50.0:
                    continue
                mate = sp.side == q.side
                if (mate and not q.ear_our) or (not mate and not q.ear_opp):
                    continue
                if mate and q.attention == (sp.side, sp.unum):
                    best[mate] = (sp, msg)
                elif mate not in best:
                    best[mate] = (sp, msg)
            for mate, (sp, msg) in best.items():
                d = (bridge.rcss_deg if q.version >= 8 else bridge.rcss_deg_round)(
                    math.atan2(sp.b.y - q.b.y, sp.b.x - q.b.x) - math.radians(q.b.body)
                )
                msgs.append(
                    f'(hear {t} {d} our {sp.unum} "{msg}")' if mate else f'(hear {t} {d} opp "{msg}")'
                )
            if msgs:
                out.setdefault(key, []).extend(msgs)
        return out

    # ---- summary ------------------------------------------------------------------------------------------
    def _track_spread(self) -> None:
        """Add this cycle's spread of each team with two or more players: the mean over its players of the
        distance to the nearest teammate (m)."""
        for team, side in ((BLUE, "r"), (RED, "l")):
            xy = [(p.b.x, p.b.y) for p in self.players.values() if p.side == side]
            if len(xy) < 2:
                continue
            nearest = [min(math.hypot(ax - bx, ay - by) for j, (bx, by) in enumerate(xy) if j != i)
                       for i, (ax, ay) in enumerate(xy)]
            self.stats["spread_sum"][team] += sum(nearest) / len(nearest)
            self.stats["spread_cycles"][team] += 1

    def summary(self) -> dict:
        ref = self.referee
        owned = self.stats["owned_cycles"]
        tot = max(1, self.stats["play_cycles"])
        blue, red = self.teams.get("r") or "", self.teams.get("l") or ""
        s_blue, s_red = ref.score["r"], ref.score["l"]
        outcome = "win" if s_blue > s_red else "loss" if s_blue < s_red else "draw"
        counts = ("passes", "ownership_losses", "catches", "tackles", "tackle_hits")

        def team(t: int, name: str, side: str) -> dict:
            return {"name": name, "side": side, "goals": ref.score[side], "ownership": owned[t] / tot,
                    **{k: self.stats[k][t] for k in counts}}

        return {
            "teams": {"l": red, "r": blue},
            "score": {"l": s_red, "r": s_blue},
            "blue": team(BLUE, blue, "r"),
            "red": team(RED, red, "l"),
            "outcome_blue": outcome,
            "ball_out": self.stats["ball_out"],
            "duration_cycles": ref.time,
            "duration_s": ref.time * self.world.scales.cycle_s,
            # the game played: halves of this many seconds, ended by the first goal or not, on this goal
            # (Sim2D metres between the posts)
            "format": {"halves": ref.config.halves,
                       "half_time_s": round(ref.config.half_time_cycles * self.world.scales.cycle_s, 6),
                       "end_on_goal": ref.config.end_on_goal, "goal_width": self.world.scales.goal_width},
            "play_cycles": self.stats["play_cycles"],
            "ball_thirds": [c / tot for c in self.stats["ball_thirds"]],
            # per team (blue, red): mean distance (m) of a player to its nearest teammate over the play cycles
            "spread": [self.stats["spread_sum"][t] / c if (c := self.stats["spread_cycles"][t]) else None
                       for t in (BLUE, RED)],
            "starts": [list(b) for b in self.starts],
            **self.world.summary_extra(),
        }
