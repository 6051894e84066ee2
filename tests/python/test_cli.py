"""The ``gpis-grasp`` command line as a new user meets it: every option explained, its default
shown."""

from __future__ import annotations

import argparse

import pytest
from gpis_grasp.cli import COMMANDS, build_parser, main
from gpis_grasp.experiments import fusion_in_the_loop, touch_attribution, view_fit


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(sub.choices)


def _parsers() -> list:
    subs = _subparsers(build_parser(list(COMMANDS)))
    assert sorted(subs) == sorted(COMMANDS)
    pairs = [
        *subs.items(),
        ("fusion_in_the_loop", fusion_in_the_loop.build_parser()),
        ("touch_attribution", touch_attribution.build_parser()),
        ("view_fit", view_fit.build_parser()),
    ]
    return [pytest.param(name, parser, id=name) for name, parser in pairs]


@pytest.mark.parametrize(("name", "parser"), _parsers())
def test_every_option_has_help_that_shows_its_default(
    name: str, parser: argparse.ArgumentParser
) -> None:
    options = [a for a in parser._actions if a.option_strings and a.dest != "help"]
    assert options, name
    formatter = parser._get_formatter()
    for action in options:
        flag = action.option_strings[-1]
        assert action.help and action.help.strip(), f"{name} {flag} has no help"
        shown = formatter._expand_help(action)
        if isinstance(action.default, bool) or action.required:
            continue  # a switch: off unless given; a required option: no default to show
        # A default the user cannot see is either printed by the formatter or, where it is None
        # (decided later, e.g. "60; 300 with --full"), said in the help's own words.
        assert "default" in shown, f"{name} {flag}: the help does not say its default"


def test_help_of_every_command_prints_and_exits_zero(capsys) -> None:
    for name in COMMANDS:
        with pytest.raises(SystemExit) as stop:
            main([name, "--help"])
        assert stop.value.code == 0
        out = capsys.readouterr().out
        assert f"usage: gpis-grasp {name}" in out and "(default: " in out


def test_demo_mode_help_describes_all_four_modes() -> None:
    demo = _subparsers(build_parser(["demo"]))["demo"]
    (mode,) = [a for a in demo._actions if "--mode" in a.option_strings]
    assert tuple(mode.choices) == ("gpis", "primitive", "gpis+primitive", "true-shape")
    text = " ".join(mode.help.split())
    for what in (
        "gpis: a GPIS about a superquadric fitted to one stereo view",
        "primitive: the paper's real-robot mode, a primitive",
        "gpis+primitive: a GPIS whose prior mean is that primitive",
        "true-shape: the exact shape, not perception",
    ):
        assert what in text
