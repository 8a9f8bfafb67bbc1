"""Every command explains itself (issue 24, item 1): each option and positional argument of every
subcommand has a help text, an option with a default shows it, a number with a unit names it,
a SCENARIO argument lists the bundled scenarios (read from the scenarios folder), and the
descriptions are written for users (no reST markup, no module names)."""
from __future__ import annotations

import argparse
import re
import subprocess
import sys
from pathlib import Path

import pytest

from scenarios import cli
from scenarios.scenario import BUNDLED

ROOT = Path(__file__).resolve().parents[1]
# a float option's unit in brackets: [s], [m], [N], [%], [-] (dimensionless) ...
UNIT = re.compile(r"\[(s|m|N|%|-|mm/N|km/h|m/s)\]")
# what a text for users must not hold: reST literals/roles, and our package names as module paths
INTERNAL = re.compile(r"``|:\w+:`|\b(simulation|evaluation|numerics|catenary_model|pantograph_model|"
                      r"fmu_builder|cosim|scenarios|sweeps|studies)\.(?!md\b)[a-z_]+")


def commands(parser=None, name: str = "") -> dict[str, argparse.ArgumentParser]:
    """{"run": parser, "study kappa": parser, ...}: every (sub)command's parser, the top one as ""."""
    parser = parser or cli.build_parser()
    out = {name: parser}
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for sub, p in a.choices.items():
                out.update(commands(p, f"{name} {sub}".strip()))
    return out


def _actions(parser):
    return [a for a in parser._actions if not isinstance(a, (argparse._HelpAction, argparse._SubParsersAction))]


def _label(command, a) -> str:
    return f"catenary-cosim {command} {'/'.join(a.option_strings) or a.dest}".replace("  ", " ")


def _shown(parser, a) -> str:
    """The help text as --help prints it (%(default)s and the like expanded)."""
    return parser._get_formatter()._expand_help(a) if a.help else ""


COMMANDS = commands()


def test_the_walk_finds_every_command():
    assert {"run", "validate", "schedule", "build-fmus", "export-ssp", "study", "study kappa",
            "study algorithms", "study only-wire", "evaluate", "elasticity", "sweep"} <= set(COMMANDS)


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_every_option_has_a_text_its_default_and_its_unit(command):
    parser = COMMANDS[command]
    bad = []
    for a in _actions(parser):
        text = _shown(parser, a)
        if len(text.split()) < 3:
            bad.append(f"{_label(command, a)}: no help text (at least a few words)")
            continue
        if a.option_strings and a.default not in (None, False, argparse.SUPPRESS) and str(a.default) not in text:
            bad.append(f"{_label(command, a)}: the default {a.default!r} is not in its text {text!r}")
        if a.type is float and not UNIT.search(text):
            bad.append(f"{_label(command, a)}: a number without its unit in brackets ([s], [m], [N], [%], [-])")
        if a.option_strings and a.default is None and a.nargs != 0 and not a.required and "default" not in text:
            bad.append(f"{_label(command, a)}: does not say what happens without it ('default: ...')")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_every_subcommand_has_a_one_line_help(command):
    for a in COMMANDS[command]._actions:
        if isinstance(a, argparse._SubParsersAction):
            helps = {c.dest: c.help for c in a._choices_actions}
            assert set(helps) == set(a.choices), (command, "a subcommand without help", set(a.choices) - set(helps))
            assert all(h and len(h.split()) >= 3 for h in helps.values()), (command, helps)


def test_a_scenario_argument_lists_every_bundled_scenario():
    # read from the folder, not typed in: a new bundled file shows up in --help by itself
    assert set(BUNDLED) == {p.stem for p in (ROOT / "scenarios").glob("*.toml")} and len(BUNDLED) >= 8
    found = 0
    for command, parser in COMMANDS.items():
        for a in _actions(parser):
            if a.dest == "scenario" and not a.option_strings:
                found += 1
                missing = [n for n in BUNDLED if n not in a.help]
                assert not missing, (command, "SCENARIO's help lacks bundled names", missing)
    assert found >= 4           # run, schedule, export-ssp, elasticity


def test_the_study_defaults_in_the_help_are_the_studies_own():
    from studies import algorithms, kappa
    k = {a.dest: a for a in _actions(COMMANDS["study kappa"])}["kappas"].help
    a = {a.dest: a for a in _actions(COMMANDS["study algorithms"])}["kappas"].help
    assert k.endswith("(default: the paper's " + " ".join(f"{100 * v:g}" for v in kappa.KAPPAS) + ")")
    assert a.endswith("(default: " + " ".join(f"{100 * v:g}" for v in algorithms.KAPPAS) + ")")


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_help_through_a_real_process_is_written_for_users(command):
    p = subprocess.run([sys.executable, "-m", "scenarios", *command.split(), "--help"], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and p.stderr == "", (p.returncode, p.stderr)
    assert p.stdout.startswith("usage: catenary-cosim"), p.stdout[:200]
    leak = INTERNAL.search(p.stdout)
    assert leak is None, (command, "internal markup or a module name in --help", leak and leak.group(0))
    parser = COMMANDS[command]
    for a in _actions(parser):            # each option's text is printed (argparse wraps it: compare words)
        words = " ".join(_shown(parser, a).split())
        assert words in " ".join(p.stdout.split()), (command, a.dest)
