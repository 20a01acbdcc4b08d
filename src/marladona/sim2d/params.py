"""The parameter messages of the handshake: ``server_param``, ``player_param`` and ``player_type``.

The key sets are rcssserver 19's (v18 clients get the same minus the four v19 noise rates). Values are the
Sim2D defaults except where our world differs: every value a client can use to predict motion, kicks or the
rules is the one this server really simulates (see :func:`server_params`). The pitch (105 x 68 m) is not sent
in Sim2D, the goal is (``goal_width``: 14.02 m unless ``Scales.goal_width`` says otherwise); our field is that
geometry divided by the length scale.
"""

from __future__ import annotations

from marladona.sim2d.bridge import ModelParams, PlayerType
from marladona.sim2d.sexp import fmt

_SERVER_DEFAULTS = """
audio_cut_dist=50 auto_mode=0 back_dash_rate=0.7 back_passes=1 ball_accel_max=2.7 ball_decay=0.94
ball_rand=0.05 ball_size=0.085 ball_speed_max=3 ball_stuck_area=3 ball_weight=0.2 catch_ban_cycle=5
catch_probability=1 catchable_area_l=1.2 catchable_area_w=1 ckick_margin=1 clang_advice_win=1
clang_define_win=1 clang_del_win=1 clang_info_win=1 clang_mess_delay=50 clang_mess_per_cycle=1
clang_meta_win=1 clang_rule_win=1 clang_win_size=300 coach=0 coach_port=6001 coach_w_referee=0
connect_wait=300 control_radius=2 dash_angle_step=1 dash_power_rate=0.006 dist_noise_rate=0.0125
drop_ball_time=100 effort_dec=0.005 effort_dec_thr=0.3 effort_inc=0.01 effort_inc_thr=0.6 effort_init=1
effort_min=0.6 extra_half_time=100 extra_stamina=50 fixed_teamname_l="" fixed_teamname_r=""
focus_dist_noise_rate=0.0125 forbid_kick_off_offside=1 foul_cycles=5 foul_detect_probability=0.5
foul_exponent=10 free_kick_faults=1 freeform_send_period=20 freeform_wait_period=600 fullstate_l=0
fullstate_r=0 game_log_compression=0 game_log_dated=1 game_log_dir="./" game_log_fixed=0
game_log_fixed_name="rcssserver" game_log_version=6 game_logging=0 game_over_wait=100 goal_width=14.02
goalie_max_moves=2 golden_goal=0 half_time=300 hear_decay=1 hear_inc=1 hear_max=1
illegal_defense_dist_x=16.5 illegal_defense_duration=20 illegal_defense_number=0
illegal_defense_width=40.32 inertia_moment=5 keepaway=0 keepaway_length=20 keepaway_log_dated=1
keepaway_log_dir="./" keepaway_log_fixed=0 keepaway_log_fixed_name="rcssserver" keepaway_logging=0
keepaway_start=-1 keepaway_width=20 kick_off_wait=100 kick_power_rate=0.027 kick_rand=0.1
kick_rand_factor_l=1 kick_rand_factor_r=1 kickable_margin=0.7 land_dist_noise_rate=0.00125
land_focus_dist_noise_rate=0.00125 landmark_file="~/.rcssserver-landmark.xml"
log_date_format="%Y%m%d%H%M%S-" log_times=0 max_back_tackle_power=0 max_catch_angle=90
max_dash_angle=180 max_dash_power=100 max_goal_kicks=3 max_tackle_power=100 maxmoment=180 maxneckang=90
maxneckmoment=180 maxpower=100 min_catch_angle=-90 min_dash_angle=-180 min_dash_power=0 minmoment=-180
minneckang=-90 minneckmoment=-180 minpower=-100 nr_extra_halfs=2 nr_normal_halfs=2
offside_active_area_size=2.5 offside_kick_margin=9.15 olcoach_port=6002 old_coach_hear=0
pen_allow_mult_kicks=1 pen_before_setup_wait=10 pen_coach_moves_players=1 pen_dist_x=42.5
pen_max_extra_kicks=5 pen_max_goalie_dist_x=14 pen_nr_kicks=5 pen_random_winner=0 pen_ready_wait=10
pen_setup_wait=70 pen_taken_wait=150 penalty_shoot_outs=1 player_accel_max=1 player_decay=0.4
player_rand=0.1 player_size=0.3 player_speed_max=1.05 player_speed_max_min=0.75 player_weight=60
point_to_ban=5 point_to_duration=20 port=6000 prand_factor_l=1 prand_factor_r=1 profile=0
proper_goal_kicks=0 quantize_step=0.1 quantize_step_l=0.01 record_messages=0 recover_dec=0.002
recover_dec_thr=0.3 recover_init=1 recover_min=0.5 recv_step=10 red_card_probability=0
say_coach_cnt_max=128 say_coach_msg_size=128 say_msg_size=10 send_comms=0 send_step=150 send_vi_step=100
sense_body_step=100 side_dash_rate=0.4 simulator_step=100 slow_down_factor=1
slowness_on_top_for_left_team=1 slowness_on_top_for_right_team=1 stamina_capacity=130600
stamina_inc_max=45 stamina_max=8000 start_goal_l=0 start_goal_r=0 stopped_ball_vel=0.01
synch_micro_sleep=1 synch_mode=0 synch_offset=60 synch_see_offset=0 tackle_back_dist=0 tackle_cycles=10
tackle_dist=2 tackle_exponent=6 tackle_power_rate=0.027 tackle_rand_factor=2 tackle_width=1.25
team_actuator_noise=0 team_l_start="" team_r_start="" text_log_compression=0 text_log_dated=1
text_log_dir="./" text_log_fixed=0 text_log_fixed_name="rcssserver" text_logging=0 use_offside=1
verbose=0 visible_angle=90 visible_distance=3 wind_ang=0 wind_dir=0 wind_force=0 wind_none=0 wind_rand=0
wind_random=0
"""
V19_ONLY = frozenset({"dist_noise_rate", "focus_dist_noise_rate", "land_dist_noise_rate",
                      "land_focus_dist_noise_rate"})

_PLAYER_PARAM_DEFAULTS = """
allow_mult_default_type=0 catchable_area_l_stretch_max=1.3 catchable_area_l_stretch_min=1
dash_power_rate_delta_max=0 dash_power_rate_delta_min=0 effort_max_delta_factor=-0.004
effort_min_delta_factor=-0.004 extra_stamina_delta_max=50 extra_stamina_delta_min=0
foul_detect_probability_delta_factor=0 inertia_moment_delta_factor=25 kick_power_rate_delta_max=0
kick_power_rate_delta_min=0 kick_rand_delta_factor=1 kickable_margin_delta_max=0.1
kickable_margin_delta_min=-0.1 new_dash_power_rate_delta_max=0.0008
new_dash_power_rate_delta_min=-0.0012 new_stamina_inc_max_delta_factor=-6000 player_decay_delta_max=0.1
player_decay_delta_min=-0.1 player_size_delta_factor=-100 player_speed_max_delta_max=0
player_speed_max_delta_min=0 player_types=18 pt_max=1 random_seed=1797094649
stamina_inc_max_delta_factor=0 subs_max=3
"""


def _table(text: str) -> dict[str, str]:
    out = {}
    for tok in text.split():
        k, v = tok.split("=", 1)
        out[k] = v
    return out


SERVER_PARAM_DEFAULTS: dict[str, str] = _table(_SERVER_DEFAULTS)
"""rcssserver 19 defaults, as sent (strings already quoted)."""
PLAYER_PARAM_DEFAULTS: dict[str, str] = _table(_PLAYER_PARAM_DEFAULTS)


def _val(v) -> str:
    if isinstance(v, str):
        return '"' + v + '"'
    return fmt(v)


def server_params(model: ModelParams, ptype: PlayerType, **game) -> dict[str, str]:
    """Every server parameter with the values of our world. ``game`` holds the game settings (``synch_mode``,
    ``half_time`` in seconds, ``port``, ``olcoach_port``, ``fullstate_l``/``_r``, ``kick_off_wait``,
    ``connect_wait``, ``game_over_wait``, ``drop_ball_time``, ...), given as Python values."""
    p = dict(SERVER_PARAM_DEFAULTS)
    modelled = {
        # movement, stamina, kick: the Sim2D models this server runs for Sim2D-driven players
        "player_accel_max": model.player_accel_max,
        "player_rand": model.player_rand,
        "player_decay": ptype.player_decay,
        "player_speed_max": ptype.player_speed_max,
        "player_size": ptype.player_size,
        "inertia_moment": ptype.inertia_moment,
        "dash_power_rate": ptype.dash_power_rate,
        "kickable_margin": ptype.kickable_margin,
        "kick_power_rate": ptype.kick_power_rate,
        "kick_rand": ptype.kick_rand,
        "extra_stamina": ptype.extra_stamina,
        "effort_min": ptype.effort_min,
        "stamina_inc_max": ptype.stamina_inc_max,
        "stamina_max": model.stamina_max,
        "stamina_capacity": model.stamina_capacity,
        "side_dash_rate": model.side_dash_rate,
        "back_dash_rate": model.back_dash_rate,
        "ball_size": model.ball_size,
        "ball_decay": model.ball_decay,
        "ball_speed_max": model.ball_speed_max,
        "ball_accel_max": model.ball_accel_max,
        "catchable_area_l": model.catchable_area_l,
        "catchable_area_w": model.catchable_area_w,
        "tackle_dist": model.tackle_dist,
        "tackle_width": model.tackle_width,
        "visible_distance": model.visible_distance,
        # our ball has no random walk and there is no wind
        "ball_rand": 0,
        "wind_force": 0,
        "wind_rand": 0,
        "wind_none": 1,
        "wind_random": 0,
        # rules not modelled by this server
        "use_offside": 0,
        "free_kick_faults": 0,
        "back_passes": 0,
        "forbid_kick_off_offside": 0,
        "foul_detect_probability": 0,
        "red_card_probability": 0,
        "illegal_defense_number": 0,
        "penalty_shoot_outs": 0,
        "nr_extra_halfs": 0,
        "golden_goal": 0,
        "keepaway": 0,
        "coach": 0,
        "coach_w_referee": 0,
        "auto_mode": 1,
        "game_logging": 0,
        "text_logging": 0,
        "profile": 0,
        "record_messages": 0,
        "team_actuator_noise": 0,
    }
    for k, v in {**modelled, **game}.items():
        p[k] = _val(v)
    return p


def server_param_message(params: dict[str, str], version: float) -> str:
    keys = sorted(k for k in params if version >= 19 or k not in V19_ONLY)
    return "(server_param " + "".join(f"({k} {params[k]})" for k in keys) + ")"


def player_param_message(num_types: int, seed: int) -> str:
    p = dict(PLAYER_PARAM_DEFAULTS)
    # every player type is the default type: no heterogeneous players are simulated
    for k in p:
        if k.endswith(("_delta_max", "_delta_min", "_delta_factor")):
            p[k] = "0"
    p.update(
        player_types=str(num_types),
        allow_mult_default_type="1",
        pt_max="11",
        subs_max="3",
        random_seed=str(seed),
        catchable_area_l_stretch_max="1",
        catchable_area_l_stretch_min="1",
    )
    return "(player_param " + "".join(f"({k} {p[k]})" for k in sorted(p)) + ")"


def player_type_message(type_id: int, ptype: PlayerType, version: float) -> str:
    v = [
        ("id", type_id),
        ("player_speed_max", ptype.player_speed_max),
        ("stamina_inc_max", ptype.stamina_inc_max),
        ("player_decay", ptype.player_decay),
        ("inertia_moment", ptype.inertia_moment),
        ("dash_power_rate", ptype.dash_power_rate),
        ("player_size", ptype.player_size),
        ("kickable_margin", ptype.kickable_margin),
        ("kick_rand", ptype.kick_rand),
        ("extra_stamina", ptype.extra_stamina),
        ("effort_max", ptype.effort_max),
        ("effort_min", ptype.effort_min),
        ("kick_power_rate", ptype.kick_power_rate),
        ("foul_detect_probability", ptype.foul_detect_probability),
        ("catchable_area_l_stretch", ptype.catchable_area_l_stretch),
        ("unum_far_length", 20),
        ("unum_too_far_length", 40),
        ("team_far_length", 125.096),
        ("team_too_far_length", 125.096),
        ("player_max_observation_length", 125.096),
        ("ball_vel_far_length", 20),
        ("ball_vel_too_far_length", 40),
        ("ball_max_observation_length", 125.096),
        ("flag_chg_far_length", 20),
        ("flag_chg_too_far_length", 40),
        ("flag_max_observation_length", 125.096),
    ]
    if version >= 19:
        v += [
            ("dist_noise_rate", 0.0125),
            ("focus_dist_noise_rate", 0.0125),
            ("land_dist_noise_rate", 0.00125),
            ("land_focus_dist_noise_rate", 0.00125),
        ]
    return "(player_type " + "".join(f"({k} {fmt(x)})" for k, x in v) + ")"
