"""The README's command table is the command line (issue 24, item 2): every command of
``scenarios.cli.build_parser()`` has a row, every option of a command is in its row, and a row
names no option its command does not have.  And the README states no number that nothing here
produces: no test count and no suite timing (they went stale within a day)."""
from __future__ import annotations

import argparse
import re
from pathlib import Path

from scenarios import cli

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
STUDY_OPTIONS = "the study options"      # a row of the options every `study` command shares


def _commands(parser=None, name: str = "") -> dict[str, argparse.ArgumentParser]:
    parser = parser or cli.build_parser()
    out = {name: parser}
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for sub, p in a.choices.items():
                out.update(_commands(p, f"{name} {sub}".strip()))
    return out


def _leaves() -> dict[str, set[str]]:
    """{command: its option strings} of every command that runs something (not `study` itself)."""
    out = {}
    for name, p in _commands().items():
        if not name or any(isinstance(a, argparse._SubParsersAction) for a in p._actions):
            continue
        out[name] = {s for a in p._actions if not isinstance(a, argparse._HelpAction) for s in a.option_strings}
    return out


def _table() -> list[str]:
    section = README[README.index("## Command line"):]
    section = section[:section.index("\n## ", 1)]
    return [ln for ln in section.splitlines() if ln.startswith("| ") and not ln.startswith("| command |")]


def _first_cell(row: str) -> str:
    return re.split(r"(?<!\\)\|", row)[1].replace("\\|", "|")


def _row_of(command: str) -> str:
    rows = [r for r in _table() if re.match(rf"`catenary-cosim {re.escape(command)}(`| )", _first_cell(r).strip())]
    assert len(rows) == 1, (command, "rows in the README's command table", rows)
    cell = _first_cell(rows[0])
    if command.startswith("study ") and STUDY_OPTIONS in cell:
        shared = [r for r in _table() if _first_cell(r).strip().startswith(STUDY_OPTIONS)]
        assert len(shared) == 1, "the README's row of the study options"
        cell += " " + _first_cell(shared[0])
    return cell


def _options_in(cell: str) -> set[str]:
    return set(re.findall(r"(?<![\w-])(--[a-z][\w-]*|-[a-z])(?![\w-])", cell))


def test_every_option_of_every_command_is_in_its_readme_row():
    missing = {c: sorted(opts - _options_in(_row_of(c))) for c, opts in _leaves().items()}
    missing = {c: m for c, m in missing.items() if m}
    assert not missing, f"options missing from the README's command table: {missing}"


def test_no_readme_row_names_an_option_its_command_lacks():
    stale = {c: sorted(_options_in(_row_of(c)) - opts) for c, opts in _leaves().items()}
    stale = {c: s for c, s in stale.items() if s}
    assert not stale, f"the README's command table names options that do not exist: {stale}"


def test_every_row_is_a_command():
    leaves = set(_leaves())
    for row in _table():
        cell = _first_cell(row).strip()
        if cell.startswith(STUDY_OPTIONS) or cell == "`catenary-cosim --version`":
            continue
        m = re.match(r"`catenary-cosim ([a-z-]+(?: [a-z-]+)?)", cell)
        assert m, row
        words = m.group(1).split()
        assert " ".join(words) in leaves or words[0] in leaves, (row, "not a command of the parser")


def test_the_top_level_options_are_in_the_table():
    top = {s for a in cli.build_parser()._actions if not isinstance(a, (argparse._HelpAction, argparse._SubParsersAction))
           for s in a.option_strings}
    assert top == {"--version"} and "`catenary-cosim --version`" in README


def test_the_readme_states_no_test_count_or_suite_time():
    # a count or a duration of the suite is true for one day; pytest prints both at its end
    assert not re.search(r"\b\d{3,}\s+tests\b", README), re.search(r"\b\d{3,}\s+tests\b", README).group(0)
    assert not re.search(r"\d+\s*min\s+\d+\s*s\b", README)


def test_the_python_m_line_says_where_it_is_true():
    # `python -m scenarios` works only with the project installed: the README names that Python
    flat = " ".join(README.split())
    assert "`python -m scenarios …` is the same as" not in flat
    assert "Inside the project's environment (the `.venv` the scripts make), `.venv/bin/python -m scenarios …`" in flat
