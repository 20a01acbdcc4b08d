"""Play modes of a Sim2D game: the referee's state machine, in Sim2D sides (``"l"`` / ``"r"``).

Modes modelled (the names librcsc understands): ``before_kick_off``, ``kick_off_l/r``, ``play_on``,
``goal_l/r`` (announced as ``goal_l_N``), ``kick_in_l/r``, ``corner_kick_l/r``, ``goal_kick_l/r``,
``free_kick_l/r`` (after a goalie catch, announced first as ``goalie_catch_ball_l/r``), ``drop_ball``
(announced, then play_on), ``half_time`` (announced, then before_kick_off) and ``time_over`` (announced as
``time_up``; with ``RefereeConfig.end_on_goal`` also right after the first goal).

The game clock (``time``, in cycles) stands still in before_kick_off, after a goal and in time_over, as in
rcssserver; ``stopped`` counts the cycles spent in such a stop. As in rcssserver (``Stadium::step``), the mode a
cycle starts in decides: a cycle that starts in play advances the clock even when a goal stops play in it, and
the cycle that ends the stop after a goal advances it too. The first half kicks off left, the second right.
"""

from __future__ import annotations

import dataclasses

DEAD_MODES = frozenset({"before_kick_off", "goal_l", "goal_r", "time_over"})
"""Modes in which the ball is dead, players may ``move`` and the clock stands still."""
SET_PLAYS = ("kick_off", "kick_in", "corner_kick", "goal_kick", "free_kick")


def other(side: str) -> str:
    return "r" if side == "l" else "l"


@dataclasses.dataclass
class RefereeConfig:
    half_time_cycles: int = 150
    """Cycles per half."""
    halves: int = 2
    """Number of halves."""
    goal_wait: int = 50
    """Cycles in goal_l/r before the conceding team's kick-off."""
    drop_ball_cycles: int = 100
    """A set play not taken within this many cycles becomes a drop ball (play_on)."""
    kick_off_wait: int = 20
    """Cycles in before_kick_off, once every expected player is connected, before the automatic kick-off."""
    connect_wait: int = 300
    """Cycles in before_kick_off after the first connection before kicking off without a full team."""
    end_on_goal: bool = False
    """The first goal ends the game (``goal_l/r`` announced, then ``time_over``): the game of our evaluation
    suite and of the paper, which ends at a goal or at the time limit."""
    drop_ball_start: bool = False
    """Every kick-off is a drop ball instead (announced ``drop_ball``, then ``play_on``): the scenario starts of
    :class:`marladona.sim2d.game.GameConfig` (``ball_box``)."""


class Referee:
    """Play-mode state machine. Call the event methods, then :meth:`end_cycle` once per simulation cycle."""

    def __init__(self, config: RefereeConfig):
        self.config = config
        self.mode = "before_kick_off"
        self.time = 0
        self.stopped = 0
        self.score = {"l": 0, "r": 0}
        self.half = 1
        self.mode_cycles = 0
        self.wait_cycles = 0
        """Cycles spent in before_kick_off with the teams ready (auto kick-off counter)."""
        self.announcements: list[str] = []
        """Referee messages of the current cycle, in order (sent as ``(hear T referee MSG)``)."""
        self.first_kick_off = "l"
        self.cycle_start_mode = self.mode
        """The mode the current cycle started in (what :meth:`end_cycle` clocks it by)."""

    # ---- queries ------------------------------------------------------------------------------------------
    @property
    def dead(self) -> bool:
        return self.mode in DEAD_MODES

    @property
    def over(self) -> bool:
        return self.mode == "time_over"

    def set_play_side(self) -> str | None:
        """The side taking the current set play (kick-off, kick-in, ...), else None."""
        for kind in SET_PLAYS:
            if self.mode.startswith(kind + "_"):
                return self.mode[-1]
        return None

    def kick_allowed(self, side: str) -> bool:
        """Whether a player of ``side`` may kick now: rcssserver refuses kicks only in the dead modes (the
        opponents of a set play are kept 9.15 m away from the ball instead)."""
        return not self.dead

    def move_allowed(self) -> bool:
        return self.mode in ("before_kick_off", "goal_l", "goal_r")

    # ---- events -------------------------------------------------------------------------------------------
    def _set(self, mode: str, announce: str | None = None) -> None:
        self.mode = mode
        self.mode_cycles = 0
        self.announcements.append(announce or mode)

    def kick_off(self, side: str | None = None) -> None:
        if self.mode != "before_kick_off":
            return
        if self.config.drop_ball_start:
            self.announcements.append("drop_ball")
            self._set("play_on")
            return
        if side is None:
            side = self.first_kick_off if self.half % 2 == 1 else other(self.first_kick_off)
        self._set(f"kick_off_{side}")

    def goal(self, side: str) -> None:
        """``side`` scored."""
        if self.dead:
            return
        self.score[side] += 1
        self._set(f"goal_{side}", f"goal_{side}_{self.score[side]}")
        if self.config.end_on_goal:
            self._set("time_over", "time_up")

    def ball_out(self, kind: str, side: str) -> None:
        """The ball left the field: ``kind`` in kick_in / corner_kick / goal_kick, awarded to ``side``."""
        if self.dead:
            return
        self._set(f"{kind}_{side}")

    def goalie_catch(self, side: str) -> None:
        if self.dead:
            return
        self.announcements.append(f"goalie_catch_ball_{side}")
        self._set(f"free_kick_{side}")

    def ball_played(self) -> None:
        """The ball was kicked (or moved) in a set play: play on."""
        if self.set_play_side() is not None:
            self._set("play_on")

    # ---- clock --------------------------------------------------------------------------------------------
    def end_cycle(self, teams_ready: bool, any_connected: bool, since_first_connect: int) -> None:
        """Advance the clock and the timed transitions after one simulation step."""
        self._clock(self.cycle_start_mode, teams_ready, any_connected, since_first_connect)
        self.cycle_start_mode = self.mode

    def _clock(self, start: str, teams_ready: bool, any_connected: bool, since_first_connect: int) -> None:
        c = self.config
        self.mode_cycles += 1
        if start == "before_kick_off":
            self.stopped += 1
            if self.mode != "before_kick_off":
                return
            if teams_ready:
                self.wait_cycles += 1
            if (teams_ready and self.wait_cycles >= c.kick_off_wait) or (
                any_connected and since_first_connect >= c.connect_wait
            ):
                self.wait_cycles = 0
                self.kick_off()
            return
        if start in ("goal_l", "goal_r"):
            self.stopped += 1
            if self.mode == start and self.mode_cycles >= c.goal_wait:
                conceding = other(self.mode[-1])
                self.mode = "before_kick_off"
                self.kick_off(conceding)
            if self.mode != start:  # rcssserver: the cycle that ends the stop advances the clock
                self.time += 1
                self.stopped = 0
            return
        if start == "time_over":
            self.stopped += 1
            return
        self.time += 1  # a cycle that started in play, even if a goal stopped it
        self.stopped = 0
        if self.dead:
            return
        if (
            self.set_play_side() is not None
            and not self.mode.startswith("kick_off")
            and self.mode_cycles >= c.drop_ball_cycles
        ):
            self.announcements.append("drop_ball")
            self._set("play_on")
        if self.time >= c.half_time_cycles * self.half:
            if self.half >= c.halves:
                self._set("time_over", "time_up")
                self.mode = "time_over"
            else:
                self.half += 1
                self.announcements.append("half_time")
                self._set("before_kick_off")
                self.wait_cycles = 0
