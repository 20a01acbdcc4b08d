"""An rcssserver-compatible UDP server (player protocol 7-19, online coach) that runs the game in our world.

Entry points:

* ``main(argv: list[str] | None = None) -> int``: the ``marladona serve-sim2d`` command line, generated from
  :class:`ServeArgs` (tyro; ``--help`` lists every option). It serves one game and prints a result line and a
  JSON summary.
* :class:`Sim2DServer` (``await server.start()``, ``await server.run()`` -> summary dict, ``server.close()``)
  for programs and tests; :func:`make_world` builds the world a config asks for.

Transport as rcssserver: one ASCII S-expression message per NUL-terminated datagram; a client sends ``(init
...)`` to the player port (default 6000) or the online-coach port (6002) and gets every reply from a socket of
its own, to which it sends everything else. The server binds 127.0.0.1 unless told otherwise. Datagrams over
8192 bytes are dropped, as are datagrams beyond a per-client budget per cycle (floods); malformed input gets
an ``(error ...)`` reply and never stops the game.

Cycle (synch mode): step the world -> ``sense_body`` [``fullstate``] ``hear`` [``see``] to each player,
``see_global`` to coaches with eye on -> ``(think)`` -> wait for ``(done)`` from every client (1.25 s at
most). Real-time mode: the same every 100 ms of wall time, without ``(think)``.
"""

from __future__ import annotations

import asyncio
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from typing import Literal

from marladona.config import check_int, check_range
from marladona.sim2d import bridge, params, sensors
from marladona.sim2d.game import MAX_PLAYERS, TEAM_NAME_RE, Coach, CommandError, Game, GameConfig, Player
from marladona.sim2d.sexp import SexpError, parse_list, to_float, to_int
from marladona.sim2d.world import KinematicWorld, World

MAX_DATAGRAM = 8192
"""Largest datagram accepted (rcssserver's MaxMesg); longer ones are dropped."""
MAX_PER_CYCLE = 32
"""Datagrams a client may send per cycle; more are dropped."""
MAX_INIT_PORT_PER_S = 200
"""Datagrams per second the init ports answer at most (the rest are dropped)."""


@dataclass
class ServerConfig:
    """Everything ``serve-sim2d`` can be told (see ``--help``)."""

    host: str = "127.0.0.1"
    port: int = 6000
    coach_port: int = 6002
    synch: bool = False
    synch_timeout: float = 1.25
    """Seconds to wait for ``(done)`` in synch mode before stepping anyway."""
    idle_sleep: float = 0.05
    """Synch mode: seconds per cycle before the first kick-off while nobody has answered yet."""
    step_s: float = 0.1
    """Real-time mode: wall seconds per cycle (rcssserver's simulator_step)."""
    world: str = "env"
    """``env`` (our JAX environment) or ``kinematic`` (pure Python point kinematics, for protocol tests)."""
    length_scale: float = bridge.SIM2D_LENGTH_SCALE
    time_scale: float = bridge.SIM2D_TIME_SCALE
    noise: bool = True
    capabilities: str = "native"
    """``native`` or ``matched``: the Sim2D players' movement and kick parameters (see
    :func:`bridge.matched_capabilities`)."""
    goal_width: float = bridge.GOAL_WIDTH
    """Sim2D metres between the goal posts (``Scales.goal_width``): advertised as ``goal_width`` and
    simulated; rcssserver's 14.02 by default."""
    verbose: bool = False
    record_dir: str | None = None
    """Write the game to this directory when it is over: an rcssserver game log ``RECORD_NAME.rcg``
    (:func:`marladona.sim2d.rcg.write_rcg`, Sim2D scale) and our replay ``RECORD_NAME.json``
    (:mod:`marladona.viz.replay`, world frame); one frame per cycle from the first kick-off on."""
    record_name: str = "game"
    """File name (without extension) of the recorded game."""
    game: GameConfig = field(default_factory=GameConfig)


def make_world(cfg: ServerConfig) -> World:
    """The world of a game: our environment (``cfg.world == "env"``) or the kinematic test world."""
    scales = bridge.Scales(cfg.length_scale, cfg.time_scale, cfg.goal_width)
    g = cfg.game
    if cfg.world == "env":
        from marladona.sim2d.envworld import EnvWorld

        return EnvWorld(
            team_size=g.team_size,
            scales=scales,
            blue=g.blue,
            noise=cfg.noise,
            seed=g.seed,
            capabilities=cfg.capabilities,
        )
    # The kinematic world takes our environment's default bodies and control period (EnvParams, EnvConfig).
    from marladona.config import EnvConfig
    from marladona.env.params import EnvParams

    substeps = EnvConfig().substeps
    env = EnvParams().replace(dt=cfg.time_scale / substeps)
    limits = bridge.AgentLimits.from_env(env, substeps=substeps) if cfg.capabilities == "matched" else None
    model, ptype = bridge.model_for_our_world(
        agent_radius=env.agent_radius,
        ball_radius=env.ball_radius,
        kick_radius=env.kick_radius,
        ball_damping=0.5 * (env.ball_damping_min + env.ball_damping_max),
        scales=scales,
        noise=cfg.noise,
        capabilities=cfg.capabilities,
        limits=limits,
    )
    internal = frozenset() if g.blue == "sim2d" else frozenset(range(g.team_size))
    return KinematicWorld(g.team_size, scales, model, ptype, internal=internal)


class _Budget:
    """Token bucket: ``rate`` per second, burst ``rate``."""

    def __init__(self, rate: float):
        self.rate = rate
        self.tokens = rate
        self.t = time.monotonic()

    def take(self) -> bool:
        now = time.monotonic()
        self.tokens = min(self.rate, self.tokens + (now - self.t) * self.rate)
        self.t = now
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        return False


class _Endpoint(asyncio.DatagramProtocol):
    def __init__(self, on_datagram, on_error=None):
        self.on_datagram = on_datagram
        self.on_error = on_error
        self.transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport):
        self.transport = transport

    def datagram_received(self, data, addr):
        try:
            self.on_datagram(self, data, addr)
        except Exception as e:  # noqa: BLE001 - malformed input must never stop the server
            if self.on_error:
                self.on_error(e)

    def error_received(self, exc):
        pass


class _Client:
    """A connected player or coach: its own socket, its address and its per-cycle datagram budget."""

    def __init__(self, addr, kind: str, obj: Player | Coach):
        self.addr = addr
        self.kind = kind
        self.obj = obj
        self.endpoint: _Endpoint | None = None
        self.received = 0
        self.dropped = 0

    def send(self, msg: str) -> None:
        if self.endpoint is not None and self.endpoint.transport is not None:
            try:
                self.endpoint.transport.sendto(msg.encode("ascii", "replace") + b"\0")
            except OSError:
                pass


def _decode(data: bytes) -> tuple[str | None, bool]:
    """(text, NUL-terminated?) of a datagram; text is None when it is not ASCII."""
    term = data.endswith(b"\0")
    body = data.rstrip(b"\0")
    if b"\0" in body:
        return None, term
    try:
        return body.decode("ascii"), term
    except UnicodeDecodeError:
        return None, term


class Sim2DServer:
    """One game served over UDP. ``await start()``, then ``await run()`` until the game is over."""

    def __init__(self, config: ServerConfig, world: World | None = None, log=None):
        self.config = config
        self.world = world if world is not None else make_world(config)
        gc = config.game
        self.game = Game(gc, self.world)
        self.clients: dict[tuple, _Client] = {}
        self._pending: set[tuple] = set()
        self._init_budget = _Budget(MAX_INIT_PORT_PER_S)
        self._coach_budget = _Budget(MAX_INIT_PORT_PER_S)
        self._done_event = asyncio.Event()
        self._closed = False
        self.errors = 0
        self.dropped = 0
        self.missed = 0
        """(think) answers that did not come within the synch timeout, over all clients."""
        self.port: int | None = None
        self.coach_port: int | None = None
        self.cycles_per_s: float | None = None
        self._log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
        self._init_ep: _Endpoint | None = None
        self._coach_ep: _Endpoint | None = None
        self.frames: list[tuple[list, tuple, tuple, str]] = []
        """Recorded cycles (``record_dir``): (poses of every slot, ball (x, y), score (blue, red), play mode),
        Sim2D units."""
        self._recorded = {"l": 0, "r": 0}
        """Highest uniform number of each side present in a recorded cycle."""

    # ---- sockets ------------------------------------------------------------------------------------------
    async def start(self) -> None:
        loop = asyncio.get_running_loop()
        c = self.config
        _, self._init_ep = await loop.create_datagram_endpoint(
            lambda: _Endpoint(self._on_init, self._on_error), local_addr=(c.host, c.port)
        )
        self.port = self._init_ep.transport.get_extra_info("sockname")[1]
        _, self._coach_ep = await loop.create_datagram_endpoint(
            lambda: _Endpoint(self._on_coach_init, self._on_error), local_addr=(c.host, c.coach_port)
        )
        self.coach_port = self._coach_ep.transport.get_extra_info("sockname")[1]
        sp = self.game.config
        sp.port, sp.coach_port = self.port, self.coach_port
        self._param_messages = self._make_param_messages()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        for cl in self.clients.values():
            if cl.endpoint and cl.endpoint.transport:
                cl.endpoint.transport.close()
        for ep in (self._init_ep, self._coach_ep):
            if ep and ep.transport:
                ep.transport.close()

    def _on_error(self, e: Exception) -> None:
        self.errors += 1
        if self.config.verbose:
            self._log(f"serve-sim2d: input error ignored: {e!r}")

    def _make_param_messages(self) -> dict[float, list[str]]:
        g = self.game
        gc = g.config
        full = gc.fullstate
        sp = params.server_params(
            g.model,
            g.ptype,
            synch_mode=int(self.config.synch),
            half_time=gc.half_time_s,
            nr_normal_halfs=gc.halves,
            port=self.port,
            olcoach_port=self.coach_port,
            fullstate_l=int(full),
            fullstate_r=int(full),
            kick_off_wait=gc.kick_off_wait,
            connect_wait=gc.connect_wait,
            game_over_wait=gc.game_over_wait,
            drop_ball_time=gc.drop_ball_cycles,
            simulator_step=round(self.config.step_s * 1000),
            sense_body_step=round(self.config.step_s * 1000),
            synch_see_offset=0,
            goal_width=self.world.scales.goal_width,
        )
        out = {}
        for v in (18.0, 19.0):
            out[v] = [
                params.server_param_message(sp, v),
                params.player_param_message(1, gc.seed),
                params.player_type_message(0, g.ptype, v),
            ]
        return out

    def _params_for(self, version: float) -> list[str]:
        return self._param_messages[19.0 if version >= 19 else 18.0]

    # ---- init ports ---------------------------------------------------------------------------------------
    def _reply(self, ep: _Endpoint, addr, msg: str) -> None:
        if ep.transport is not None:
            ep.transport.sendto(msg.encode("ascii") + b"\0", addr)

    def _init_exprs(self, ep: _Endpoint, data: bytes, addr, budget) -> list | None:
        """An init port's datagram as parsed expressions, or None once it is dropped (too long, over ``budget``)
        or answered with an error (a connected address, not ASCII, not an S-expression)."""
        if len(data) > MAX_DATAGRAM or not budget.take():
            self.dropped += 1
            return None
        if addr in self.clients or addr in self._pending:
            self._reply(ep, addr, "(error only_init_allowed_on_init_port)")
            return None
        text, _ = _decode(data)
        try:
            if text is None:
                raise SexpError("not ASCII")
            return parse_list(text)
        except SexpError:
            self._reply(ep, addr, "(error illegal_command_form)")
            return None

    def _on_init(self, ep: _Endpoint, data: bytes, addr) -> None:
        exprs = self._init_exprs(ep, data, addr, self._init_budget)
        if exprs is None:
            return
        if len(exprs) != 1 or not isinstance(exprs[0], list) or not exprs[0]:
            self._reply(ep, addr, "(error illegal_command_form)")
            return
        e = exprs[0]
        head = e[0]
        if head == "init":
            res = self._parse_player_init(e)
            if isinstance(res, str):
                self._reply(ep, addr, res)
                return
            team, version, goalie = res
            p = self.game.join(team, version, goalie)
        elif head == "reconnect":
            try:
                if len(e) < 3 or not isinstance(e[1], str):
                    raise SexpError("reconnect")
                team, unum = e[1], to_int(e[2])
                version = (
                    to_float(e[3][1]) if len(e) > 3 and isinstance(e[3], list) and len(e[3]) == 2 else 3.0
                )
            except SexpError:
                self._reply(ep, addr, "(error illegal_command_form)")
                return
            p = self.game.reconnect(team, unum, version)
        else:
            self._reply(
                ep,
                addr,
                "(error unknown_command)" if isinstance(head, str) else "(error illegal_command_form)",
            )
            return
        if isinstance(p, str):
            self._reply(ep, addr, p)
            return
        self._pending.add(addr)
        asyncio.ensure_future(self._open_client(addr, "player", p, reconnect=(head == "reconnect")))

    @staticmethod
    def _parse_player_init(e: list):
        if len(e) < 2 or not isinstance(e[1], str) or isinstance(e[1], list):
            return "(error illegal_command_form)"
        team = str(e[1])
        version, goalie = 3.0, False
        for opt in e[2:]:
            if not isinstance(opt, list) or not opt:
                return "(error illegal_command_form)"
            if opt[0] == "version" and len(opt) == 2:
                try:
                    version = to_float(opt[1])
                except SexpError:
                    return "(error illegal_command_form)"
            elif opt == ["goalie"]:
                goalie = True
            else:
                return "(error illegal_command_form)"
        return team, version, goalie

    def _on_coach_init(self, ep: _Endpoint, data: bytes, addr) -> None:
        exprs = self._init_exprs(ep, data, addr, self._coach_budget)
        if exprs is None:
            return
        try:
            e = exprs[0] if len(exprs) == 1 else None
            if not isinstance(e, list) or len(e) < 2 or e[0] != "init" or not isinstance(e[1], str):
                raise SexpError("coach init")
            version = None
            for opt in e[2:]:
                if isinstance(opt, list) and len(opt) == 2 and opt[0] == "version":
                    version = to_float(opt[1])
                elif isinstance(opt, list):
                    raise SexpError("coach init option")
            if version is None or version < 5:
                self._reply(ep, addr, "(error illegal_client_version)")
                return
        except SexpError:
            self._reply(ep, addr, "(error illegal_command_form)")
            return
        c = self.game.join_coach(str(e[1]), version)
        if isinstance(c, str):
            self._reply(ep, addr, c)
            return
        self._pending.add(addr)
        asyncio.ensure_future(self._open_client(addr, "coach", c))

    async def _open_client(self, addr, kind: str, obj, reconnect: bool = False) -> None:
        loop = asyncio.get_running_loop()
        cl = _Client(addr, kind, obj)
        try:
            _, ep = await loop.create_datagram_endpoint(
                lambda: _Endpoint(lambda e, d, a: self._on_client(cl, d), self._on_error),
                local_addr=(self.config.host, 0),
                remote_addr=addr,
            )
        except OSError as e:
            self._pending.discard(addr)
            self._log(f"serve-sim2d: cannot open a socket for {addr}: {e}")
            if kind == "player":
                self.game.leave(obj)
            return
        cl.endpoint = ep
        self._pending.discard(addr)
        if self._closed:
            ep.transport.close()
            return
        self.clients[addr] = cl
        mode = self.game.referee.mode
        if kind == "player":
            p: Player = obj
            cl.send(f"(reconnect {p.side} {mode})" if reconnect else f"(init {p.side} {p.unum} {mode})")
            for m in self._params_for(p.version):
                cl.send(m)
            if p.version >= 18:
                cl.send("(ok synch_see)")
            for c in self.game.coaches.values():
                cc = self._client_of(c)
                if cc is not None and c.side == p.side:
                    cc.send(f'(clang (ver (p "{p.team}" {p.unum}{" goalie" if p.goalie else ""}) 7 8))')
            if self.config.verbose:
                self._log(f"serve-sim2d: player {p.team} #{p.unum} ({p.side}) connected, v{p.version:g}")
        else:
            c: Coach = obj
            cl.send(f"(init {c.side} ok)")
            for m in self._params_for(c.version):
                cl.send(m)
            for p in sorted(self.game.players.values(), key=lambda q: q.unum):
                if p.side == c.side and p.external:
                    cl.send(f'(clang (ver (p "{p.team}" {p.unum}{" goalie" if p.goalie else ""}) 7 8))')

    def _client_of(self, obj) -> _Client | None:
        for cl in self.clients.values():
            if cl.obj is obj:
                return cl
        return None

    def _drop_client(self, cl: _Client) -> None:
        self.clients.pop(cl.addr, None)
        if cl.endpoint and cl.endpoint.transport:
            cl.endpoint.transport.close()

    # ---- client sockets -----------------------------------------------------------------------------------
    def _on_client(self, cl: _Client, data: bytes) -> None:
        if len(data) > MAX_DATAGRAM:
            self.dropped += 1
            return
        cl.received += 1
        if cl.received > MAX_PER_CYCLE:
            cl.dropped += 1
            self.dropped += 1
            return
        text, term = _decode(data)
        try:
            if text is None:
                raise SexpError("not ASCII")
            exprs = parse_list(text)
        except SexpError:
            cl.send("(error illegal_command_form)")
            return
        if not term and getattr(cl.obj, "version", 0) >= 8:
            cl.send("(warning message_not_null_terminated)")
        if cl.kind == "player":
            p: Player = cl.obj
            if (p.side, p.unum) not in self.game.players:
                return
            try:
                replies = self.game.command(p, exprs)
            except CommandError:
                cl.send("(error illegal_command_form)")
                return
            for r in replies:
                cl.send(r)
            if (p.side, p.unum) not in self.game.players:  # (bye)
                self._drop_client(cl)
                return
        else:
            c: Coach = cl.obj
            for r in self.game.coach_command(c, exprs):
                cl.send(r)
            if c.side not in self.game.coaches:
                self._drop_client(cl)
                return
        if self._all_done():
            self._done_event.set()

    def _waiting_for(self) -> list[_Client]:
        out = []
        for cl in self.clients.values():
            if cl.kind == "player" and not cl.obj.done:
                out.append(cl)
            elif cl.kind == "coach" and cl.obj.eye and not cl.obj.done:
                out.append(cl)
        return out

    def _all_done(self) -> bool:
        return not self._waiting_for()

    # ---- the game loop ------------------------------------------------------------------------------------
    def _send_sensors(self) -> None:
        g = self.game
        t = g.referee.time
        announcements = list(g.referee.announcements)
        g.referee.announcements.clear()
        heard = g.deliver_say()
        # referee messages go out during the step in rcssserver, i.e. before the sensors of the new cycle
        over = g.referee.over and not announcements
        for cl in list(self.clients.values()):
            if cl.kind == "player":
                p: Player = cl.obj
                for a in announcements:
                    cl.send(f"(hear {t} referee {a})")
                if over:
                    continue
                cl.send(sensors.sense_body(g, p))
                if g.config.fullstate:
                    cl.send(sensors.fullstate(g, p))
                for m in heard.get((p.side, p.unum), ()):
                    cl.send(m)
                if sensors.see_due(p):
                    cl.send(sensors.see(g, p))
            else:
                c: Coach = cl.obj
                for a in announcements:
                    cl.send(f"(hear {t} referee {a})")
                if c.eye:
                    cl.send(sensors.see_global(g))

    def _start_cycle(self) -> None:
        for cl in self.clients.values():
            cl.received = 0
            cl.obj.done = False
        self._done_event.clear()

    async def run(self) -> dict:
        """Play the game to its end (time over + game_over_wait cycles); returns the summary."""
        cfg, g = self.config, self.game
        loop = asyncio.get_running_loop()
        next_tick = loop.time()
        over_cycles = 0
        t0 = None
        play_cycles0 = 0
        while not self._closed:
            self._start_cycle()
            g.step()
            if t0 is None and not g.referee.dead:
                t0, play_cycles0 = time.perf_counter(), g.cycles
            if cfg.record_dir is not None and t0 is not None:
                ref = g.referee
                self.frames.append((self.world.poses(), self.world.ball()[:2], (ref.score["r"], ref.score["l"]),
                                    ref.mode))
                for p in g.players.values():
                    self._recorded[p.side] = max(self._recorded[p.side], g.index_in_team(p) + 1)
            self._send_sensors()
            if g.referee.over:
                over_cycles += 1
                if over_cycles > g.config.game_over_wait:
                    break
            if cfg.synch:
                waiting = [
                    cl
                    for cl in self.clients.values()
                    if cl.kind == "player" or (cl.kind == "coach" and cl.obj.eye)
                ]
                for cl in waiting:
                    cl.send("(think)")
                if not waiting or (g.referee.time == 0 and g.referee.mode == "before_kick_off"):
                    await asyncio.sleep(cfg.idle_sleep)
                if waiting and not self._all_done():
                    try:
                        await asyncio.wait_for(self._done_event.wait(), cfg.synch_timeout)
                    except asyncio.TimeoutError:
                        for cl in self._waiting_for():
                            self.missed += 1
                            if cl.kind == "player":
                                cl.obj.missed += 1
                        if cfg.verbose:
                            self._log(f"serve-sim2d: someone missed a cycle at {g.referee.time}")
            else:
                next_tick += cfg.step_s
                await asyncio.sleep(max(0.0, next_tick - loop.time()))
        if t0 is not None:
            dt = time.perf_counter() - t0
            self.cycles_per_s = (g.cycles - play_cycles0) / dt if dt > 0 else math.inf
        summary = g.summary()
        summary["cycles_per_s"] = self.cycles_per_s
        summary["dropped_datagrams"] = self.dropped
        summary["missed_cycles"] = self.missed
        if cfg.record_dir is not None and self.frames:
            summary.update(self.write_record())
        return summary

    def replay(self) -> dict:
        """The recorded cycles as a replay (:mod:`marladona.viz.replay`: world frame, metres, with the play mode
        of each frame as ``"playmode"``); a side's players are its slots 1 to the highest present in a recorded
        cycle (its uniform numbers unless ``GameConfig.lineup`` renumbers a Sim2D team)."""
        from marladona.viz.replay import FORMAT, VERSION

        g, w = self.game, self.world
        sc = w.scales
        m = g.config.team_size
        counts = [self._recorded["r"], self._recorded["l"]]
        slots = list(range(counts[0])) + list(range(m, m + counts[1]))
        pose = [[[*sc.pos_to_ours(*poses[s][:2]), sc.yaw_to_ours(poses[s][2])] for s in slots]
                for poses, *_ in self.frames]
        return {
            "format": FORMAT, "version": VERSION, "dt": sc.cycle_s, "frames": len(self.frames),
            "field": {"half_length": bridge.PITCH_LENGTH / 2 / sc.length,
                      "half_width": bridge.PITCH_WIDTH / 2 / sc.length,
                      "half_goal_width": sc.goal_width / 2 / sc.length, "wall_margin": 0.0},
            "agent_radius": g.ptype.player_size / sc.length, "ball_radius": g.model.ball_size / sc.length,
            "team_size": counts, "teams": {"blue": g.teams["r"] or "blue", "red": g.teams["l"] or "red"},
            "pose": pose, "ball": [list(sc.pos_to_ours(*f[1])) for f in self.frames],
            "score": [list(f[2]) for f in self.frames], "playmode": [f[3] for f in self.frames], "events": [],
        }

    def write_record(self) -> dict:
        """Write the recorded game (``ServerConfig.record_dir``); returns ``{"rcg": path, "replay": path}``."""
        from marladona.sim2d.rcg import write_rcg
        from marladona.viz.replay import save_replay

        cfg = self.config
        os.makedirs(cfg.record_dir, exist_ok=True)
        base = os.path.join(cfg.record_dir, cfg.record_name)
        replay = self.replay()
        return {"rcg": write_rcg(base + ".rcg", replay, self.world.scales),
                "replay": save_replay(base + ".json", replay)}


# ------------------------------------------------------------------------------------------------------------
def result_line(summary: dict) -> str:
    t, s = summary["teams"], summary["score"]
    return f"result: {t['l'] or '(none)'} {s['l']} - {s['r']} {t['r'] or '(none)'}"


@dataclass(frozen=True)
class ServeArgs:
    """Serve one RoboCup Soccer Simulation 2D game (rcssserver protocol, player versions 7-19 and the online
    coach) whose world is our environment. Sim2D clients (e.g. helios-base's start.sh -h 127.0.0.1 -p PORT -t
    NAME) play side l (our red team); our policy plays side r (blue). Prints a result line and a JSON summary
    when the game is over."""

    host: str = "127.0.0.1"
    """Address to bind (other addresses than 127.0.0.1 expose the server to the network)."""
    port: int = 6000
    """Player port, 0 = any free port."""
    coach_port: int = 6002
    """Online-coach port, 0 = any free port."""
    synch: bool = False
    """Synch mode: step as soon as every client sent (done) after (think), as fast as the clients allow;
    otherwise real time, one cycle per 100 ms."""
    synch_timeout: float = 1.25
    """Synch mode: seconds to wait for (done) before stepping anyway."""
    team_size: int = 3
    """Players per team, 1-11."""
    lineup: tuple[int, ...] = ()
    """Uniform numbers the Sim2D team's players get, in the order they connect (team-size distinct numbers in
    1-11; none: 1 to the team size, as rcssserver numbers them). A Sim2D team plays the roles its formation
    gives these numbers: with helios-base, '--lineup 1 7 11' fields its goalie, an offensive half and its centre
    forward in place of the goalie and the two centre backs."""
    blue: str = "bot"
    """Who plays blue (side r): 'bot' (the heuristic bot), a checkpoint path (a learned policy), 'idle' (our
    agents stand still) or 'sim2d' (a second Sim2D team connects)."""
    blue_name: str = "MARLadona"
    """Team name of blue in Sim2D (1-15 characters of [-+_a-zA-Z0-9])."""
    half_time: float = 15.0
    """Length of a half in seconds of game time (10 cycles per second; the default, 2 halves of 15 s, is a
    Sim2D-style game as long as our evaluation games)."""
    halves: int = 2
    """Number of halves."""
    end_on_goal: bool = False
    """The first goal ends the game, as in our evaluation games and the paper's (with --halves 1 --half-time 30:
    the paper's game, ended by a goal or after 30 s)."""
    fullstate: bool = False
    """Send fullstate (exact global state) to every player with each sense_body."""
    no_noise: bool = False
    """No movement, turn and kick noise for Sim2D players (player_rand = kick_rand = 0)."""
    capabilities: Literal["native", "matched"] = "native"
    """Sim2D players' movement and kick: 'native' (rcssserver's parameters) or 'matched' (their top speed,
    acceleration and kick speed are our agents' limits; advertised and simulated alike)."""
    goal_width: float = bridge.GOAL_WIDTH
    """Goal width in Sim2D metres, advertised (server_param goal_width) and simulated (default rcssserver's
    14.02 m: 0.74 m of ours at --length-scale 19; 18.24 is our full field's 0.96 m goal)."""
    kick_off_wait: int = 20
    """Cycles before the automatic kick-off once every expected player is connected."""
    connect_wait: int = 300
    """Cycles after the first connection before kicking off without a full team."""
    goal_wait: int = 50
    """Cycles after a goal before the next kick-off."""
    game_over_wait: int = 10
    """Cycles of time_over before the server stops."""
    world: Literal["env", "kinematic"] = "env"
    """'env': our JAX environment; 'kinematic': pure Python point kinematics without contacts, for protocol
    tests."""
    length_scale: float = bridge.SIM2D_LENGTH_SCALE
    """Sim2D metres per metre of our field (19: 105 x 68 m is 5.53 x 3.58 m)."""
    time_scale: float = bridge.SIM2D_TIME_SCALE
    """Seconds of our game per Sim2D cycle."""
    seed: int = 0
    """Random seed."""
    scenario: Literal["kick_off", "offensive", "equal", "defensive"] = "kick_off"
    """How play starts: 'kick_off' (Sim2D kick-offs) or an evaluation scenario: every kick-off becomes a drop
    ball at a ball drawn from the scenario's box, every player placed as at a training reset."""
    record_dir: str | None = None
    """Write the game to this directory as an rcssserver log (game.rcg) and a replay (game.json)."""
    summary_json: str | None = None
    """Also write the JSON summary to this file."""
    verbose: bool = False
    """Log connections, missed cycles and ignored input."""

    def __post_init__(self) -> None:
        for name, lo, hi in (
            ("port", 0, 65535),
            ("coach_port", 0, 65535),
            ("team_size", 1, MAX_PLAYERS),
            ("halves", 1, 10),
            ("kick_off_wait", 0, 100000),
            ("connect_wait", 0, 100000),
            ("goal_wait", 0, 10000),
            ("game_over_wait", 0, 10000),
            ("seed", 0, 2**31 - 1),
        ):
            check_int(_option(name), getattr(self, name), lo, hi)
        for name, lo, hi in (
            ("synch_timeout", 0.01, 60.0),
            ("half_time", 0.1, 36000.0),
            ("length_scale", *bridge.LENGTH_SCALE_RANGE),
            ("time_scale", *bridge.TIME_SCALE_RANGE),
        ):
            check_range(_option(name), getattr(self, name), lo, hi)
        bridge.check_goal_width(_option("goal_width"), self.goal_width)
        if not TEAM_NAME_RE.match(self.blue_name):
            raise ValueError(f"--blue-name={self.blue_name!r}: allowed 1-15 characters of [-+_a-zA-Z0-9]")
        if self.blue not in ("bot", "idle", "sim2d"):
            if not os.path.exists(self.blue):
                raise ValueError(
                    f"--blue={self.blue!r}: no such checkpoint; allowed: bot, idle, sim2d or a checkpoint path"
                )
            if self.world == "kinematic":
                raise ValueError(f"--blue={self.blue!r}: a checkpoint needs --world env")

    def server_config(self) -> ServerConfig:
        g = GameConfig(
            team_size=self.team_size,
            half_time_s=self.half_time,
            halves=self.halves,
            end_on_goal=self.end_on_goal,
            synch=self.synch,
            fullstate=self.fullstate,
            blue=self.blue,
            blue_name=self.blue_name,
            goal_wait=self.goal_wait,
            kick_off_wait=self.kick_off_wait,
            connect_wait=self.connect_wait,
            game_over_wait=self.game_over_wait,
            seed=self.seed,
            ball_box=None if self.scenario == "kick_off" else _scenario_box(self.scenario),
            lineup=tuple(self.lineup),
        )
        return ServerConfig(
            host=self.host,
            port=self.port,
            coach_port=self.coach_port,
            synch=self.synch,
            synch_timeout=self.synch_timeout,
            world=self.world,
            length_scale=self.length_scale,
            time_scale=self.time_scale,
            noise=not self.no_noise,
            capabilities=self.capabilities,
            goal_width=self.goal_width,
            verbose=self.verbose,
            record_dir=self.record_dir,
            game=g,
        )


def _scenario_box(name: str) -> tuple[float, float, float, float]:
    from marladona.evaluate.scenarios import SCENARIOS

    return SCENARIOS[name].ball_box


def _option(field_name: str) -> str:
    return "--" + field_name.replace("_", "-")


def parse_args(argv: list[str] | None = None) -> ServeArgs:
    """The ``serve-sim2d`` command line (tyro; bad values exit with status 2 and a message naming the option,
    the value and the allowed range)."""
    import tyro

    return tyro.cli(
        tyro.conf.FlagCreatePairsOff[ServeArgs], args=argv, prog="marladona serve-sim2d"
    )


async def serve(cfg: ServerConfig, on_ready=None) -> dict:
    """Serve one game with ``cfg``; ``on_ready(server)`` is called once the sockets are bound."""
    server = Sim2DServer(cfg)
    await server.start()
    try:
        if on_ready is not None:
            on_ready(server)
        return await server.run()
    finally:
        server.close()


def main(argv: list[str] | None = None) -> int:
    """``marladona serve-sim2d``: serve one game, print the result line and the JSON summary. Returns 0."""
    a = parse_args(argv)
    cfg = a.server_config()

    def ready(s: Sim2DServer) -> None:
        print(
            f"serve-sim2d: players on {cfg.host}:{s.port}, online coaches on {cfg.host}:{s.coach_port}, "
            f"{'synch' if cfg.synch else 'real-time'} mode, {cfg.game.team_size} per team, "
            f"blue={cfg.game.blue}",
            flush=True,
        )

    try:
        summary = asyncio.run(serve(cfg, ready))
    except OSError as e:
        print(f"serve-sim2d: cannot bind {cfg.host}:{cfg.port}/{cfg.coach_port}: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    print(result_line(summary), flush=True)
    text = json.dumps(summary, sort_keys=True)
    print(text, flush=True)
    if a.summary_json:
        with open(a.summary_json, "w") as f:
            f.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
