"""An independent Sim2D test client (its own S-expression reader, no server code) and the server fixtures.

The other ``test_sim2d_*`` modules import :class:`Client`, :func:`sx`, :func:`skeleton`, ``CAPTURED``
(messages of the real rcssserver 19 captured in its traffic with HELIOS players and probe clients) and
:func:`running_server` from here. The tests in this module check the client's reader on that captured traffic,
so the reader the other tests rely on is itself checked.
"""

from __future__ import annotations

import asyncio
import contextlib
import re
import socket
import threading
import time

CAPTURED = {
    "init": "(init l 10 before_kick_off)",
    "player_param": (
        "(player_param (allow_mult_default_type 0)(catchable_area_l_stretch_max "
        "1.3)(catchable_area_l_stretch_min 1)(dash_power_rate_delta_max 0)(dash_power_rate_delta_min "
        "0)(effort_max_delta_factor -0.004)(effort_min_delta_factor -0.004)(extra_stamina_delta_max "
        "50)(extra_stamina_delta_min 0)(foul_detect_probability_delta_factor 0)(inertia_moment_delta_factor "
        "25)(kick_power_rate_delta_max 0)(kick_power_rate_delta_min 0)(kick_rand_delta_factor "
        "1)(kickable_margin_delta_max 0.1)(kickable_margin_delta_min -0.1)(new_dash_power_rate_delta_max "
        "0.0008)(new_dash_power_rate_delta_min -0.0012)(new_stamina_inc_max_delta_factor "
        "-6000)(player_decay_delta_max 0.1)(player_decay_delta_min -0.1)(player_size_delta_factor "
        "-100)(player_speed_max_delta_max 0)(player_speed_max_delta_min 0)(player_types 18)(pt_max "
        "1)(random_seed 1797094431)(stamina_inc_max_delta_factor 0)(subs_max 3))"
    ),
    "player_type_v18": (
        "(player_type (id 0)(player_speed_max 1.05)(stamina_inc_max 45)(player_decay 0.4)(inertia_moment "
        "5)(dash_power_rate 0.006)(player_size 0.3)(kickable_margin 0.7)(kick_rand 0.1)(extra_stamina "
        "50)(effort_max 1)(effort_min 0.6)(kick_power_rate 0.027)(foul_detect_probability "
        "0.5)(catchable_area_l_stretch 1)(unum_far_length 20)(unum_too_far_length 40)(team_far_length "
        "125.096)(team_too_far_length 125.096)(player_max_observation_length 125.096)(ball_vel_far_length "
        "20)(ball_vel_too_far_length 40)(ball_max_observation_length 125.096)(flag_chg_far_length "
        "20)(flag_chg_too_far_length 40)(flag_max_observation_length 125.096))"
    ),
    "player_type_v19": (
        "(player_type (id 0)(player_speed_max 1.05)(stamina_inc_max 45)(player_decay 0.4)(inertia_moment "
        "5)(dash_power_rate 0.006)(player_size 0.3)(kickable_margin 0.7)(kick_rand 0.1)(extra_stamina "
        "50)(effort_max 1)(effort_min 0.6)(kick_power_rate 0.027)(foul_detect_probability "
        "0.5)(catchable_area_l_stretch 1)(unum_far_length 20)(unum_too_far_length 40)(team_far_length "
        "125.096)(team_too_far_length 125.096)(player_max_observation_length 125.096)(ball_vel_far_length "
        "20)(ball_vel_too_far_length 40)(ball_max_observation_length 125.096)(flag_chg_far_length "
        "20)(flag_chg_too_far_length 40)(flag_max_observation_length 125.096)(dist_noise_rate "
        "0.0125)(focus_dist_noise_rate 0.0125)(land_dist_noise_rate 0.00125)(land_focus_dist_noise_rate "
        "0.00125))"
    ),
    "ok_synch_see": "(ok synch_see)",
    "ok_clang": "(ok clang (ver 7 8))",
    "sense_body_v18": (
        "(sense_body 59 (view_mode high wide) (stamina 6980.14 0.94821 127817) (speed 0.26 25) (head_angle "
        "-26) (kick 0) (dash 43) (turn 71) (say 4) (turn_neck 115) (catch 0) (move 1) (change_view 6) "
        "(change_focus 0) (arm (movable 0) (expires 0) (target 0 0) (count 0)) (focus (target l 4) (count "
        "59)) (tackle (expires 0) (count 0)) (collision none) (foul (charged 0) (card none)) (focus_point 0 "
        "0))"
    ),
    "sense_body_v19_probe": (
        "(sense_body 0 (view_mode high wide) (stamina 8000 1 130600) (speed 0 -45) (head_angle 45) (kick 0) "
        "(dash 0) (turn 0) (say 0) (turn_neck 1) (catch 0) (move 1) (change_view 1) (change_focus 0) (arm "
        "(movable 0) (expires 0) (target 0 0) (count 0)) (focus (target none) (count 0)) (tackle (expires 0) "
        "(count 0)) (collision none) (foul (charged 0) (card none)) (focus_point 0 0))"
    ),
    "see_v18": (
        "(see 59 ((f c) 19.7 -4 -0.394 -0.4) ((f c t) 51.9 17) ((f r t) 66 68) ((f l t) 80.6 -23) ((f l b) "
        "65.4 -77) ((f g r t) 48.4 89) ((f g l b) 63.4 -53) ((g l) 65.4 -47) ((f g l t) 67.4 -41) ((f p r c) "
        "30.6 85) ((f p r t) 44.7 63) ((f p l b) 46.5 -66) ((f p l c) 49.4 -42) ((f p l t) 59.1 -23) ((f t 0)"
        " 56.8 18) ((f t r 10) 55.7 28) ((f t r 20) 56.8 38) ((f t r 30) 59.1 48) ((f t r 40) 62.8 56) ((f t "
        "r 50) 68 64) ((f t l 10) 59.1 8) ((f t l 20) 63.4 0) ((f t l 30) 68.7 -8) ((f t l 40) 75.2 -14) ((f "
        "t l 50) 82.3 -19) ((f b l 40) 55.1 -85) ((f b l 50) 64.7 -82) ((f r t 10) 54.1 89) ((f r t 20) 59.7 "
        "80) ((f r t 30) 66 74) ((f l 0) 70.1 -48) ((f l t 10) 73 -40) ((f l t 20) 77.5 -33) ((f l t 30) 82.3"
        ' -27) ((f l b 10) 68 -56) ((f l b 20) 68 -64) ((f l b 30) 69.4 -73) ((b) 49.4 27) ((p "HELIOS_L") '
        '60.3 -44) ((p "HELIOS_L") 40.4 -2) ((p "HELIOS_L") 27.1 -17) ((p "HELIOS_L") 49.4 8) ((p "HELIOS_L" '
        '5) 16.4 -33 -0 -0.7 -45 16) ((p "HELIOS_L" 6) 33.1 8 0 -0.4 -20 70) ((p "HELIOS_L") 36.6 15) ((p '
        '"HELIOS_L" 8) 16.4 17 0 -0.4 0 -4) ((p "HELIOS_L") 44.7 17) ((p "HELIOS_L") 33.1 26) ((p "HELIOS_R" '
        '2) 24.5 42 0 0.1 35 -40) ((p "HELIOS_R") 36.6 37) ((p "HELIOS_R" 4) 6.7 46 0 1.2 53 -22) ((p '
        '"HELIOS_R") 44.7 33) ((p "HELIOS_R" 6) 30 24 0 -0.4 -12 77) ((p "HELIOS_R" 7) 16.4 6 -0.328 -0.3 -73'
        ' 16) ((p "HELIOS_R") 36.6 19) ((p "HELIOS_R" 9) 16.4 -57 0.328 -0.5 -44 31) ((p "HELIOS_R") 49.4 5) '
        '((p "HELIOS_R" 11) 27.1 -4 0 -0.3 -11 78) ((l t) 58 -62))'
    ),
    "see_v19_probe": (
        "(see 0 ((f c) 9.99465 -45 0 0) ((f c b) 35.5135 29) ((f r t) 71.0781 -74) ((f r b) 70.9061 -16) ((f "
        "g r b) 63.0755 -39) ((g r) 62.6237 -45) ((f g r t) 63.2548 -51) ((f p r b) 50.2197 -21) ((f p r c) "
        "45.6941 -45) ((f p r t) 50.0808 -69) ((f t r 30) 55.9111 -89) ((f t r 40) 63.4399 -83) ((f t r 50) "
        "71.6774 -78) ((f b 0) 40.1326 31) ((f b r 10) 43.8838 18) ((f b r 20) 49.1963 7) ((f b r 30) 55.857 "
        "-1) ((f b r 40) 63.4286 -7) ((f b r 50) 71.5161 -12) ((f b l 10) 39.0897 45) ((f b l 20) 40.2349 59)"
        " ((f b l 30) 43.8188 72) ((f b l 40) 49.1259 83) ((f r 0) 67.2534 -45) ((f r t 10) 68.4267 -53) ((f "
        "r t 20) 70.5805 -62) ((f r t 30) 73.822 -69) ((f r b 10) 68.2263 -37) ((f r b 20) 70.25 -28) ((f r b"
        " 30) 74.0348 -21) ((b) 9.60446 -45 0 0) ((l b) 47.9 -45))"
    ),
    "hear_our": '(hear 58 -43 our 3 "Rh6<vUAUEs")',
    "fullstate_v18_probe": (
        "(fullstate 0 (pmode before_kick_off) (vmode high wide) (count 0 0 0 0 1 1 1 0 0) (arm (movable 0) "
        "(expires 0) (target 0 0) (count 0)) (score 0 0) ((b) 0 0 0 0) ((p l 1 0) -10 0 0 0 0 45 (focus_point"
        " 0 0) (stamina 8000 1 1 130600)))"
    ),
    "coach_init": "(init l ok)",
    "coach_clang": '(clang (ver (p "HELIOS_L" 1 goalie) 7 8))',
    "coach_ok_eye": "(ok eye on)",
    "see_global": (
        '(see_global 0 ((g r) 52.5 0) ((g l) -52.5 0) ((b) 0 0 0 0) ((p "HELIOS_L" 1 goalie) -49 0 0 0 -27 0)'
        ' ((p "HELIOS_L" 2) -6 -37 0 0 0 0) ((p "HELIOS_L" 3) -9 -37 0 0 0 0) ((p "HELIOS_L" 4) -12 -37 0 0 0'
        ' 0) ((p "HELIOS_L" 5) -15 -37 0 0 0 0) ((p "HELIOS_L" 6) -18 -37 0 0 0 0) ((p "HELIOS_L" 7) -21 -37 '
        '0 0 0 0) ((p "HELIOS_L" 8) -24 -37 0 0 0 0) ((p "HELIOS_L" 9) -27 -37 0 0 0 0) ((p "HELIOS_L" 10) '
        '-30 -37 0 0 0 0) ((p "HELIOS_L" 11) -33 -37 0 0 0 0))'
    ),
    "ok_change_player_type": "(ok change_player_type 1 0)",
    "change_player_type": "(change_player_type 1 0)",
    "error_illegal": "(error illegal_command_form)",
    "ok_gaussian_see": "(ok gaussian_see)",
}
"""Messages of rcssserver 19.0.0 to HELIOS (helios-base, v18) and to a v19/v18 probe client, captured."""
SERVER_PARAM_KEYS_V19 = frozenset(
    (
        "audio_cut_dist auto_mode back_dash_rate back_passes ball_accel_max ball_decay ball_rand ball_size "
        "ball_speed_max ball_stuck_area ball_weight catch_ban_cycle catch_probability catchable_area_l "
        "catchable_area_w ckick_margin clang_advice_win clang_define_win clang_del_win clang_info_win "
        "clang_mess_delay clang_mess_per_cycle clang_meta_win clang_rule_win clang_win_size coach coach_port "
        "coach_w_referee connect_wait control_radius dash_angle_step dash_power_rate dist_noise_rate "
        "drop_ball_time effort_dec effort_dec_thr effort_inc effort_inc_thr effort_init effort_min "
        "extra_half_time extra_stamina fixed_teamname_l fixed_teamname_r focus_dist_noise_rate "
        "forbid_kick_off_offside foul_cycles foul_detect_probability foul_exponent free_kick_faults "
        "freeform_send_period freeform_wait_period fullstate_l fullstate_r game_log_compression "
        "game_log_dated game_log_dir game_log_fixed game_log_fixed_name game_log_version game_logging "
        "game_over_wait goal_width goalie_max_moves golden_goal half_time hear_decay hear_inc hear_max "
        "illegal_defense_dist_x illegal_defense_duration illegal_defense_number illegal_defense_width "
        "inertia_moment keepaway keepaway_length keepaway_log_dated keepaway_log_dir keepaway_log_fixed "
        "keepaway_log_fixed_name keepaway_logging keepaway_start keepaway_width kick_off_wait "
        "kick_power_rate "
        "kick_rand kick_rand_factor_l kick_rand_factor_r kickable_margin land_dist_noise_rate "
        "land_focus_dist_noise_rate landmark_file log_date_format log_times max_back_tackle_power "
        "max_catch_angle max_dash_angle max_dash_power max_goal_kicks max_tackle_power maxmoment maxneckang "
        "maxneckmoment maxpower min_catch_angle min_dash_angle min_dash_power minmoment minneckang "
        "minneckmoment minpower nr_extra_halfs nr_normal_halfs offside_active_area_size offside_kick_margin "
        "olcoach_port old_coach_hear pen_allow_mult_kicks pen_before_setup_wait pen_coach_moves_players "
        "pen_dist_x pen_max_extra_kicks pen_max_goalie_dist_x pen_nr_kicks pen_random_winner pen_ready_wait "
        "pen_setup_wait pen_taken_wait penalty_shoot_outs player_accel_max player_decay player_rand "
        "player_size player_speed_max player_speed_max_min player_weight point_to_ban point_to_duration port "
        "prand_factor_l prand_factor_r profile proper_goal_kicks quantize_step quantize_step_l "
        "record_messages recover_dec recover_dec_thr recover_init recover_min recv_step red_card_probability "
        "say_coach_cnt_max say_coach_msg_size say_msg_size send_comms send_step send_vi_step sense_body_step "
        "side_dash_rate simulator_step slow_down_factor slowness_on_top_for_left_team "
        "slowness_on_top_for_right_team stamina_capacity stamina_inc_max stamina_max start_goal_l "
        "start_goal_r stopped_ball_vel synch_micro_sleep synch_mode synch_offset synch_see_offset "
        "tackle_back_dist tackle_cycles tackle_dist tackle_exponent tackle_power_rate tackle_rand_factor "
        "tackle_width team_actuator_noise team_l_start team_r_start text_log_compression text_log_dated "
        "text_log_dir text_log_fixed text_log_fixed_name text_logging use_offside verbose visible_angle "
        "visible_distance wind_ang wind_dir wind_force wind_none wind_rand wind_random "
    ).split()
)
"""Keys of the captured v19 ``server_param`` (v18: the same minus the four v19 noise rates)."""

_TOKEN = re.compile(r'\s*(\(|\)|"[^"]*"|[^\s()"]+)')


# ---- S-expressions, written independently of the server ----------------------------------------------------
def sx(text: str):
    """Parse one S-expression into nested lists of strings (quoted strings keep their quotes)."""
    text = text.rstrip("\0")
    stack: list[list] = [[]]
    pos = 0
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if not m:
            if text[pos:].strip() == "":
                break
            raise ValueError(f"bad S-expression at {pos}: {text[pos : pos + 20]!r}")
        tok = m.group(1)
        pos = m.end()
        if tok == "(":
            stack.append([])
        elif tok == ")":
            done = stack.pop()
            stack[-1].append(done)
        else:
            stack[-1].append(tok)
    assert len(stack) == 1 and len(stack[0]) == 1, text[:80]
    return stack[0][0]


def pairs(expr) -> dict:
    """``(head (k v) (k v) ...)`` -> {k: v}."""
    return {e[0]: (e[1] if len(e) == 2 else e[1:]) for e in expr[1:] if isinstance(e, list)}


def skeleton(msg: str) -> str:
    """The message with every number replaced by ``N`` (the structure librcsc parses positionally)."""
    return re.sub(r"(?<![\w.])-?\d+(\.\d+)?(e-?\d+)?(?![\w.])", "N", msg.rstrip("\0"))


# ---- UDP client --------------------------------------------------------------------------------------------
class Client:
    """A blocking Sim2D client on loopback (one socket, like librcsc: it adopts the reply's source as
    peer)."""

    def __init__(self, port: int, host: str = "127.0.0.1"):
        self.init_addr = (host, port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(5.0)
        self.peer = None
        self.inbox: list[str] = []
        self.side = self.unum = None

    def close(self) -> None:
        self.sock.close()

    def send(self, text: str, nul: bool = True) -> None:
        data = text.encode() + (b"\0" if nul else b"")
        self.sock.sendto(data, self.peer or self.init_addr)

    def send_raw(self, data: bytes, to_init: bool = False) -> None:
        self.sock.sendto(data, self.init_addr if to_init else (self.peer or self.init_addr))

    def recv(self, timeout: float = 5.0) -> str:
        self.sock.settimeout(timeout)
        data, addr = self.sock.recvfrom(65536)
        assert data.endswith(b"\0"), f"datagram not NUL-terminated: {data[:60]!r}"
        if addr != self.init_addr:
            self.peer = addr
        msg = data[:-1].decode("ascii")
        self.inbox.append(msg)
        return msg

    def recv_until(self, pred, timeout: float = 10.0, limit: int = 5000) -> str:
        end = time.monotonic() + timeout
        for _ in range(limit):
            left = end - time.monotonic()
            if left <= 0:
                break
            try:
                m = self.recv(left)
            except TimeoutError:
                break
            if pred(m):
                return m
        raise AssertionError(f"no matching message; last: {self.inbox[-3:]}")

    def init(self, team: str, version: int | float = 18, goalie: bool = False) -> str:
        self.send(f"(init {team} (version {version}){' (goalie)' if goalie else ''})")
        reply = self.recv()
        m = re.match(r"\(init ([lr]) (\d+) (\w+)\)$", reply)
        if m:
            self.side, self.unum = m.group(1), int(m.group(2))
        return reply

    def think(self, commands: str = "", timeout: float = 10.0) -> list[str]:
        """Wait for ``(think)``, answer ``commands(done)``; returns the messages of that cycle."""
        start = len(self.inbox)
        self.recv_until(lambda m: m == "(think)", timeout)
        msgs = self.inbox[start:]
        self.send(commands + "(done)")
        return msgs

    def drain(self, wait: float = 0.05) -> list[str]:
        out = []
        with contextlib.suppress(socket.timeout, OSError):
            while True:
                out.append(self.recv(wait))
        return out


def last(msgs: list[str], head: str) -> str | None:
    found = [m for m in msgs if m.startswith(head)]
    return found[-1] if found else None


# ---- a server in a background thread -----------------------------------------------------------------------
class ServerThread:
    """Runs a Sim2DServer in its own event loop thread; ``result`` holds the summary when the game ends."""

    def __init__(self, cfg, world=None):
        from marladona.sim2d.server import Sim2DServer

        self.cfg = cfg
        self.ready = threading.Event()
        self.result = None
        self.error = None
        self.server = None
        self._world = world
        self._make = Sim2DServer
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        async def main():
            self.server = self._make(self.cfg, self._world, log=lambda m: None)
            await self.server.start()
            self.loop = asyncio.get_running_loop()
            self.ready.set()
            try:
                self.result = await self.server.run()
            finally:
                self.server.close()

        try:
            asyncio.run(main())
        except Exception as e:  # pragma: no cover - reported by the test
            self.error = e
            self.ready.set()

    def start(self):
        self.thread.start()
        assert self.ready.wait(120), "server did not start"
        if self.error:
            raise self.error
        return self

    @property
    def port(self) -> int:
        return self.server.port

    @property
    def coach_port(self) -> int:
        return self.server.coach_port

    def stop(self, timeout: float = 10.0):
        if self.server is not None and self.thread.is_alive():
            self.loop.call_soon_threadsafe(self.server.close)
        self.thread.join(timeout)


def kinematic_config(**game):
    from marladona.sim2d.game import GameConfig
    from marladona.sim2d.server import ServerConfig

    synch = game.pop("synch", True)
    noise = game.pop("noise", False)
    world = game.pop("world", "kinematic")
    timeout = game.pop("synch_timeout", 1.0)
    defaults = dict(
        team_size=3, half_time_s=30.0, blue="idle", kick_off_wait=3, connect_wait=10000, goal_wait=5
    )
    defaults.update(game)
    return ServerConfig(
        port=0,
        coach_port=0,
        synch=synch,
        world=world,
        noise=noise,
        idle_sleep=0.002,
        synch_timeout=timeout,
        game=GameConfig(synch=synch, **defaults),
    )


@contextlib.contextmanager
def running_server(**game):
    st = ServerThread(kinematic_config(**game)).start()
    try:
        yield st
    finally:
        st.stop()


# ---- tests of the client's reader on the real server's traffic ---------------------------------------------
def test_reader_parses_every_captured_server_message():
    for name, msg in CAPTURED.items():
        expr = sx(msg)
        assert isinstance(expr, list) and expr, name
    assert len(SERVER_PARAM_KEYS_V19) == 200


def test_reader_reads_captured_sense_body_values():
    msg = CAPTURED["sense_body_v18"]
    d = pairs(sx(msg))
    assert d["stamina"] == ["6980.14", "0.94821", "127817"]
    assert d["speed"] == ["0.26", "25"] and d["dash"] == "43"
    assert skeleton("(speed 0.26 -25) (x -0) (f r 10)") == "(speed N N) (x N) (f r N)"
