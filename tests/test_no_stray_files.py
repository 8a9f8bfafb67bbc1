"""No stray files: a representative set of commands, run in a clean copy of the repository (its
tracked files as they are in the working tree, committed into a private git repository), leaves
`git status --porcelain --ignored` showing nothing new outside the caches the README documents
(.venv, __pycache__, .pytest_cache, *.egg-info, build/).  The empty ``a.o`` that
``zig cc -target …-macos --version`` wrote into the current folder was such a file.

tests/conftest.py checks the same for the whole suite in the repository itself, at the end of the
session; this test does it for the commands a user types, each from the copy's root, so a file a
command drops into its current folder shows up here whatever else is going on in the tree."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from fmu_helpers import is_cache_entry

ROOT = Path(__file__).resolve().parents[1]


def git(cwd, *args, timeout=120):
    return subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, timeout=timeout, check=True).stdout


@pytest.fixture(scope="module")
def clean_copy(tmp_path_factory):
    """The working tree's tracked files in a fresh git repository (one commit, .gitignore included)."""
    copy = tmp_path_factory.mktemp("clean") / "repo"
    copy.mkdir()
    tracked = git(ROOT, "ls-files", "-z").split("\0")
    for name in filter(None, tracked):
        src = ROOT / name
        if not src.is_file():            # deleted in the working tree
            continue
        dst = copy / name
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, dst)
    git(copy, "init", "-q")
    git(copy, "add", "-A")
    git(copy, "-c", "user.name=test", "-c", "user.email=test@localhost", "commit", "-q", "-m", "copy")
    assert git(copy, "status", "--porcelain", "--ignored") == ""
    return copy


def test_commands_leave_nothing_in_the_repository(clean_copy, small, tmp_path):
    out = tmp_path / "out"
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)           # the copy's packages, from its root (sys.path[0])
    commands = [
        [sys.executable, "-c", "import scenarios, sys; assert scenarios.__file__.startswith(sys.argv[1]), scenarios.__file__",
         str(clean_copy)],
        [sys.executable, "-m", "scenarios", "--help"],
        [sys.executable, "-m", "scenarios", "schedule", "en50318_300"],
        [sys.executable, "-m", "scenarios", "run", str(small), "--mode", "monolithic", "--out", str(out / "mono")],
        [sys.executable, "-m", "scenarios", "run", str(small), "--mode", "cosim", "--out", str(out / "cosim")],
        [sys.executable, "-m", "scenarios", "evaluate", str(out / "cosim" / "timeseries.csv"), "--scenario", str(small),
         "--out", str(out / "evaluated")],
        [sys.executable, "-m", "scenarios", "build-fmus", "--scenario", str(small), "--platforms", "all",
         "--out", str(out / "fmus")],
        [sys.executable, "-m", "fmu_builder", "pantograph", "--fmi", "2"],      # into build/, a documented cache
    ]
    for cmd in commands:
        proc = subprocess.run(cmd, cwd=clean_copy, env=env, capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, (cmd, proc.stderr[-3000:])
    new = [line for line in git(clean_copy, "status", "--porcelain", "--ignored").splitlines()
           if not is_cache_entry(line)]
    assert new == [], f"files the commands left in the repository: {new}"
