"""Sensor messages: ``sense_body``, ``see``, ``fullstate`` (players) and ``see_global`` (online coach).

Formats and field order are those of rcssserver 19 for protocol versions 18/19 (librcsc reads ``sense_body``
positionally), with the fields older versions lack left out. ``see`` uses synch-see timing (narrow 60 deg
every cycle, normal 120 deg every 2 cycles, wide 180 deg every 3 cycles) and the default quantisation::

    q(d)     = exp(round(ln(d + eps) / step) * step)       step 0.1 (ball, players), 0.01 (flags, lines)
    d'       = round(max(0, d - ((f - q(f)) + (d - q(d))) / 2), 0.1)     f: distance to the v18 focus point
    dist_chg = d' * round(v_radial / d, 0.02),   dir_chg = round(deg(v_tangential / d), 0.1)

or, after ``(gaussian_see)`` (v19), ``d' ~ N(d, d * rate + f * focus_rate)``.
"""

from __future__ import annotations

import math

from marladona.sim2d.bridge import GOAL_WIDTH, PITCH_LENGTH, PITCH_WIDTH, rcss_deg, rcss_deg_round, wrap_deg
from marladona.sim2d.game import VIEW_INTERVAL, VIEW_WIDTHS, Game, Player
from marladona.sim2d.sexp import fmt

EPS = 1.0e-10
MAX_OBSERVATION = 125.096


def _landmarks() -> list[tuple[str, float, float]]:
    """The 55 landmarks (53 flags and 2 goals) in rcssserver's order, with their global positions. The goal
    flags stay at the default goal width whatever ``Scales.goal_width`` says: librcsc builds its landmark
    table with the default before ``server_param`` arrives, and localises from it."""
    hl, hw = PITCH_LENGTH / 2, PITCH_WIDTH / 2
    gw = GOAL_WIDTH / 2
    px, pw = hl - 16.5, 40.32 / 2
    out = [
        ("f c", 0, 0),
        ("f c t", 0, -hw),
        ("f c b", 0, hw),
        ("f r t", hl, -hw),
        ("f r b", hl, hw),
        ("f l t", -hl, -hw),
        ("f l b", -hl, hw),
        ("f g r b", hl, gw),
        ("g r", hl, 0),
        ("f g r t", hl, -gw),
        ("f g l b", -hl, gw),
        ("g l", -hl, 0),
        ("f g l t", -hl, -gw),
        ("f p r b", px, pw),
        ("f p r c", px, 0),
        ("f p r t", px, -pw),
        ("f p l b", -px, pw),
        ("f p l c", -px, 0),
        ("f p l t", -px, -pw),
    ]
    for edge, y in (("t", -hw - 5), ("b", hw + 5)):
        out.append((f"f {edge} 0", 0, y))
        out += [(f"f {edge} r {d}", d, y) for d in (10, 20, 30, 40, 50)]
        out += [(f"f {edge} l {d}", -d, y) for d in (10, 20, 30, 40, 50)]
    for edge, x in (("r", hl + 5), ("l", -hl - 5)):
        out.append((f"f {edge} 0", x, 0))
        out += [(f"f {edge} t {d}", x, -d) for d in (10, 20, 30)]
        out += [(f"f {edge} b {d}", x, d) for d in (10, 20, 30)]
    return [(n, float(x), float(y)) for n, x, y in out]


LANDMARKS = _landmarks()


def quantize(x: float, q: float) -> float:
    return round(x / q) * q


def _q(v: float, q: float) -> float:
    """Quantise and clean the float (so %g prints 19.7, not 19.700000000000003)."""
    return float(f"{quantize(v, q):.10g}")


# ------------------------------------------------------------------------------------------------------------
def sense_body(game: Game, p: Player) -> str:
    b, c, v = p.b, p.counts, p.version
    speed = _q(math.hypot(b.vx, b.vy), 0.01)
    # rcssserver: Rad2IDeg(normalize_angle(vel.th() - body - neck)), truncated; atan2(0, 0) = 0 at rest
    vdir = rcss_deg(math.atan2(b.vy, b.vx) - math.radians(b.body) - math.radians(b.neck))
    parts = [f"(sense_body {game.referee.time}", f"(view_mode {p.view_quality} {p.view_width})"]
    if v >= 13:
        parts.append(
            f"(stamina {fmt(_q(b.stamina, 0.01))} {fmt(_q(b.effort, 1e-6))} {fmt(_q(b.capacity, 0.01))})"
        )
    else:
        parts.append(f"(stamina {fmt(_q(b.stamina, 0.01))} {fmt(_q(b.effort, 1e-6))})")
    parts += [
        f"(speed {fmt(speed)} {vdir})",
        f"(head_angle {rcss_deg(math.radians(b.neck))})",
        f"(kick {c['kick']})",
        f"(dash {c['dash']})",
        f"(turn {c['turn']})",
        f"(say {c['say']})",
        f"(turn_neck {c['turn_neck']})",
        f"(catch {c['catch']})",
        f"(move {c['move']})",
        f"(change_view {c['change_view']})",
    ]
    if v >= 18:
        parts.append(f"(change_focus {c['change_focus']})")
    if v >= 8:
        focus = f"(target {p.attention[0]} {p.attention[1]})" if p.attention else "(target none)"
        parts += [
            f"(arm (movable 0) (expires 0) (target 0 0) (count {c['pointto']}))",
            f"(focus {focus} (count {c['attentionto']}))",
            f"(tackle (expires {p.tackle_cycles}) (count {c['tackle']}))",
        ]
    if v >= 12:
        coll = " ".join(f"({x})" for x in p.collision) if p.collision else "none"
        parts.append(f"(collision {coll})")
    if v >= 14:
        parts.append("(foul (charged 0) (card none))")
    if v >= 18:
        parts.append(f"(focus_point {fmt(_q(p.focus_dist, 0.01))} {fmt(_q(p.focus_dir, 0.01))})")
    return " ".join(parts) + ")"


# ------------------------------------------------------------------------------------------------------------
class _Viewer:
    """Per-see cache of the observer's pose and noise settings."""

    def __init__(self, game: Game, p: Player):
        self.game = game
        self.p = p
        self.x, self.y = p.b.x, p.b.y
        self.vx, self.vy = p.b.vx, p.b.vy
        self.face = p.face
        self.half_angle = VIEW_WIDTHS[p.view_width] / 2
        fx = math.cos(math.radians(self.face + p.focus_dir)) * p.focus_dist
        fy = math.sin(math.radians(self.face + p.focus_dir)) * p.focus_dist
        self.fx, self.fy = self.x + fx, self.y + fy
        self.rng = game.rng
        self.gauss = p.gaussian_see
        self.visible_distance = game.model.visible_distance

    def rel(self, x: float, y: float) -> tuple[float, float]:
        """(distance, direction relative to the head in radians)."""
        dx, dy = x - self.x, y - self.y
        d = math.hypot(dx, dy)
        ang = math.radians(wrap_deg(math.degrees(math.atan2(dy, dx)) - self.face)) if d > 0 else 0.0
        return d, ang

    def noisy(self, d: float, x: float, y: float, landmark: bool) -> float:
        f = math.hypot(x - self.fx, y - self.fy)
        if self.gauss:
            rate, frate = (0.00125, 0.00125) if landmark else (0.0125, 0.0125)
            return max(0.0, self.rng.gauss(d, d * rate + f * frate))
        q = 0.01 if landmark else 0.1
        qd = math.exp(quantize(math.log(d + EPS), q))
        qf = math.exp(quantize(math.log(f + EPS), q))
        return _q(max(0.0, d - ((f - qf) + (d - qd)) / 2.0), 0.1)

    def vel(self, d: float, nd: float, x: float, y: float, vx: float, vy: float) -> tuple[float, float]:
        if d == 0.0:
            return 0.0, 0.0
        rvx, rvy = vx - self.vx, vy - self.vy
        ex, ey = (x - self.x) / d, (y - self.y) / d
        dist_chg = rvx * ex + rvy * ey
        dir_chg = math.degrees((rvy * ex - rvx * ey) / d)
        dir_chg = 0.0 if dir_chg == 0.0 else _q(dir_chg, 0.1)
        if self.gauss:
            return _q(dist_chg, 0.01), dir_chg
        return float(f"{nd * quantize(dist_chg / d, 0.02):.6g}"), dir_chg

    def drop(self, nd: float, far: float = 20.0, too_far: float = 40.0) -> bool:
        prob = (nd - far) / (too_far - far)
        if prob >= 1.0:
            return True
        if prob <= 0.0:
            return False
        return self.rng.random() < prob


def _num(x: float) -> str:
    return fmt(x)


def see(game: Game, p: Player) -> str:
    """The ``see`` message of player ``p`` (call only when it is due, see :func:`see_due`)."""
    v = _Viewer(game, p)
    items = []
    for name, x, y in LANDMARKS:
        d, ang = v.rel(x, y)
        nd = v.noisy(d, x, y, True)
        if abs(math.degrees(ang)) < v.half_angle and d < MAX_OBSERVATION:
            if v.drop(nd):
                items.append(f"(({name}) {_num(nd)} {rcss_deg_round(ang)})")
            else:
                dc, rc = v.vel(d, nd, x, y, 0.0, 0.0)
                items.append(f"(({name}) {_num(nd)} {rcss_deg_round(ang)} {_num(dc)} {_num(rc)})")
        elif d <= v.visible_distance:
            items.append(f"(({'G' if name.startswith('g') else 'F'}) {_num(nd)} {rcss_deg_round(ang)})")
    bx, by, bvx, bvy = game.world.ball()
    d, ang = v.rel(bx, by)
    nd = v.noisy(d, bx, by, False)
    if abs(math.degrees(ang)) < v.half_angle and d < MAX_OBSERVATION:
        if v.drop(nd):
            items.append(f"((b) {_num(nd)} {rcss_deg_round(ang)})")
        else:
            dc, rc = v.vel(d, nd, bx, by, bvx, bvy)
            items.append(f"((b) {_num(nd)} {rcss_deg_round(ang)} {_num(dc)} {_num(rc)})")
    elif d <= v.visible_distance:
        items.append(f"((B) {_num(nd)} {rcss_deg_round(ang)})")
    for q in sorted(game.players.values(), key=lambda q: (q.side != "l", q.unum)):
        if q is p:
            continue
        d, ang = v.rel(q.b.x, q.b.y)
        nd = v.noisy(d, q.b.x, q.b.y, False)
        if abs(math.degrees(ang)) < v.half_angle and d < MAX_OBSERVATION:
            if v.drop(nd):
                items.append(f'((p "{q.team}") {_num(nd)} {rcss_deg_round(ang)})')
            else:
                name = f'p "{q.team}" {q.unum}' + (" goalie" if q.goalie else "")
                dc, rc = v.vel(d, nd, q.b.x, q.b.y, q.b.vx, q.b.vy)
                body = rcss_deg_round(math.radians(wrap_deg(q.b.body - v.face)))
                head = rcss_deg_round(math.radians(wrap_deg(q.face - v.face)))
                flag = " t" if q.tackle_cycles > 0 else (" k" if q.kicked else "")
                items.append(
                    f"(({name}) {_num(nd)} {rcss_deg_round(ang)} {_num(dc)} {_num(rc)} {body} {head}{flag})"
                )
        elif d <= v.visible_distance:
            items.append(f"((P) {_num(nd)} {rcss_deg_round(ang)})")
    items += _lines(v, p)
    return f"(see {game.referee.time} " + " ".join(items) + ")"


def _lines(v: _Viewer, p: Player) -> list[str]:
    hl, hw = PITCH_LENGTH / 2, PITCH_WIDTH / 2
    inside = abs(v.x) < hl and abs(v.y) < hw
    max_lines = 1 if inside else 2
    out = []
    # (name, coordinate of the line, vertical?, outward normal direction seen from inside)
    for name, pos, vert in (("l l", -hl, True), ("l r", hl, True), ("l t", -hw, False), ("l b", hw, False)):
        if len(out) >= max_lines:
            break
        if vert:
            normal = math.pi if pos < 0 else 0.0
            if (pos < 0 and v.x < pos) or (pos > 0 and v.x > pos):
                normal = 0.0 if pos < 0 else math.pi
            to_line = pos - v.x
            start, stop = -hw, hw
        else:
            normal = -math.pi / 2 if pos < 0 else math.pi / 2
            if (pos < 0 and v.y < pos) or (pos > 0 and v.y > pos):
                normal = math.pi / 2 if pos < 0 else -math.pi / 2
            to_line = pos - v.y
            start, stop = -hl, hl
        sight = math.radians(wrap_deg(math.degrees(normal) - v.face))
        if abs(sight) >= math.pi / 2:
            continue
        inter = to_line * math.tan(sight)
        inter = v.y - inter if vert else inter + v.x
        if inter < start or inter > stop:
            continue
        dist = _q(math.exp(quantize(math.log(abs(to_line / math.cos(sight)) + EPS), 0.01)), 0.1)
        ldir = rcss_deg_round(sight - math.pi / 2 if sight > 0 else sight + math.pi / 2)
        out.append(f"(({name}) {_num(dist)} {ldir})")
    return out


def see_due(p: Player) -> bool:
    """Advance the player's view timer; True when a ``see`` is due this cycle (synch-see timing)."""
    p.see_wait += 1
    if p.see_wait >= VIEW_INTERVAL[p.view_width]:
        p.see_wait = 0
        return True
    return False


# ------------------------------------------------------------------------------------------------------------
def fullstate(game: Game, p: Player) -> str:
    ref = game.referee
    c = p.counts
    score = (ref.score[p.side], ref.score["r" if p.side == "l" else "l"])
    bx, by, bvx, bvy = game.world.ball()
    counts = [
        c["kick"],
        c["dash"],
        c["turn"],
        c["catch"],
        c["move"],
        c["turn_neck"],
        c["change_view"],
        c["say"],
    ]
    if p.version >= 18:
        counts.append(c["change_focus"])
    parts = [
        f"(fullstate {ref.time} (pmode {ref.mode}) (vmode {p.view_quality} {p.view_width})",
        "(count " + " ".join(str(x) for x in counts) + ")",
        f"(arm (movable 0) (expires 0) (target 0 0) (count {c['pointto']}))",
        f"(score {score[0]} {score[1]})",
        f"((b) {_num(_q(bx, 1e-4))} {_num(_q(by, 1e-4))} {_num(_q(bvx, 1e-4))} {_num(_q(bvy, 1e-4))})",
    ]
    for q in sorted(game.players.values(), key=lambda q: (q.side != "l", q.unum)):
        head = f"(p {q.side} {q.unum}" + (" g" if q.goalie else "") + f" {q.type_id})"
        s = (
            f"({head} {_num(_q(q.b.x, 1e-4))} {_num(_q(q.b.y, 1e-4))} {_num(_q(q.b.vx, 1e-4))} "
            f"{_num(_q(q.b.vy, 1e-4))} {_num(_q(q.b.body, 1e-3))} {_num(_q(q.b.neck, 1e-3))}"
        )
        if p.version >= 18:
            s += f" (focus_point {_num(_q(q.focus_dist, 0.01))} {_num(_q(q.focus_dir, 0.01))})"
        s += (
            f" (stamina {_num(_q(q.b.stamina, 0.01))} {_num(_q(q.b.effort, 1e-4))} "
            f"{_num(_q(q.b.recovery, 1e-4))} {_num(_q(q.b.capacity, 0.01))})"
        )
        if q.tackle_cycles > 0:
            s += " t"
        elif q.kicked:
            s += " k"
        parts.append(s + ")")
    return " ".join(parts) + ")"


def see_global(game: Game) -> str:
    bx, by, bvx, bvy = game.world.ball()
    parts = [
        f"(see_global {game.referee.time} ((g r) 52.5 0) ((g l) -52.5 0)",
        f"((b) {_num(_q(bx, 1e-4))} {_num(_q(by, 1e-4))} {_num(_q(bvx, 1e-4))} {_num(_q(bvy, 1e-4))})",
    ]
    for q in sorted(game.players.values(), key=lambda q: (q.side != "l", q.unum)):
        name = f'p "{q.team}" {q.unum}' + (" goalie" if q.goalie else "")
        flag = " t" if q.tackle_cycles > 0 else (" k" if q.kicked else "")
        parts.append(
            f"(({name}) {_num(_q(q.b.x, 1e-4))} {_num(_q(q.b.y, 1e-4))} {_num(_q(q.b.vx, 1e-4))} "
            f"{_num(_q(q.b.vy, 1e-4))} {rcss_deg_round(math.radians(q.b.body))} "
            f"{rcss_deg_round(math.radians(q.b.neck))}{flag})"
        )
    return " ".join(parts) + ")"
