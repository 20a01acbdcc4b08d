"""``marladona demo``: its tyro options, the summary it prints and the picture it writes."""

from __future__ import annotations

import json

import pytest

from marladona import cli


def test_demo_plays_the_games_and_writes_the_picture(tmp_path, capsys):
    out = tmp_path / "demo.png"
    assert cli.main(["demo", "--games", "2", "--team-size", "1", "--seconds", "0.4", "--blue", "random",
                     "--red", "static", "--field-level", "0", "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert (summary["games"], summary["team_size"], summary["blue"], summary["red"]) == (2, 1, "random", "static")
    assert summary["steps"] == 5  # 0.4 s of 0.08 s control steps
    assert summary["image"] == str(out) and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_demo_options_are_documented_and_bad_values_named(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["demo", "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for opt in ("--games", "--team-size", "--seconds", "--blue", "--red", "--seed", "--field-level", "--out",
                "--json"):
        assert opt in text, opt
    assert "Games simulated in parallel" in text
    for argv, message in ((["--team-size", "12"], "DemoArgs.team_size=12 is outside the allowed range"),
                          (["--field-level", "9"], "DemoArgs.field_level=9 is outside the allowed range"),
                          (["--blue", "nobody"], "nobody")):
        with pytest.raises(SystemExit) as exc:
            cli.main(["demo", *argv])
        assert exc.value.code == 2
        captured = capsys.readouterr()
        assert message in " ".join((captured.out + captured.err).split()), argv
