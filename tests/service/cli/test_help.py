"""Every command's --help: an example of the command, and each option's default."""

from __future__ import annotations

import argparse

import pytest

from service.cli.main import build_parser


def leaf_parsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    """Every runnable command's parser, by its prog (`ceci dataset build`)."""
    found: dict[str, argparse.ArgumentParser] = {}
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    for action in subs:
        for child in action.choices.values():
            found |= leaf_parsers(child)
    if not subs:
        found[parser.prog] = parser
    return found


LEAVES = leaf_parsers(build_parser())


def test_every_command_is_covered() -> None:
    assert set(LEAVES) == {
        "ceci dataset build",
        "ceci dataset info",
        "ceci train",
        "ceci evaluate",
        "ceci model-card",
        "ceci serve",
        "ceci affordance",
        "ceci plan",
        "ceci import",
        "ceci taxonomy report",
    }


@pytest.mark.parametrize("prog", sorted(LEAVES))
def test_help_ends_with_an_example_of_the_command(
    prog: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as info:
        build_parser().parse_args([*prog.split()[1:], "--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    epilog = out.split("Example", 1)[1]
    assert f"{prog} " in epilog


@pytest.mark.parametrize("prog", sorted(LEAVES))
def test_every_option_states_its_default(prog: str) -> None:
    for action in LEAVES[prog]._actions:
        flag = isinstance(action, argparse._StoreTrueAction | argparse._HelpAction)
        if flag or not action.option_strings or action.required:
            continue
        if action.help == argparse.SUPPRESS:  # an old spelling, kept hidden
            continue
        assert action.help and "default" in action.help, f"{prog} {action.option_strings[0]}"


def test_plan_options_give_units_and_defaults(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        build_parser().parse_args(["plan", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "W per metre" in out and "(default: 0.1" in out
    assert "in [0, 1] (default: 0.0)" in out
    assert "at least 1 (default: 5)" in out
    assert "x,y,z in metres" in out
