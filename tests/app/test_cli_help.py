"""Every command has a description and every option a help text; long runs take --quiet."""

import argparse

from motskit.cli.main import build_parser

# commands that show a progress bar
LONG_RUNS = {"track", "associate", "demo", "eval", "eval-seg", "synth", "train embed", "train seg", "weights get"}


def _commands(parser, prefix=""):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                full = f"{prefix} {name}".strip()
                yield full, sub
                yield from _commands(sub, full)


def _is_group(sub) -> bool:
    return any(isinstance(a, argparse._SubParsersAction) for a in sub._actions)


def test_every_command_has_a_description_and_every_option_help():
    missing = []
    for name, sub in _commands(build_parser()):
        if not _is_group(sub) and not (sub.description or "").strip():
            missing.append(f"{name}: no description")
        for a in sub._actions:
            if isinstance(a, (argparse._HelpAction, argparse._SubParsersAction)):
                continue
            if not (a.help or "").strip():
                missing.append(f"{name}: {'/'.join(a.option_strings) or a.dest} has no help")
    assert missing == []


def test_long_runs_take_quiet():
    cmds = dict(_commands(build_parser()))
    assert LONG_RUNS <= set(cmds)
    without = sorted(n for n in LONG_RUNS if "--quiet" not in {o for a in cmds[n]._actions for o in a.option_strings})
    assert without == []
