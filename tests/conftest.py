"""Fixtures and session set-up shared by the test files.

The cache.  A test run uses ONE fresh cache folder (``CATENARY_COSIM_CACHE``), made when the
session starts and removed when it ends, so no state leaks between runs and the user's
``~/.cache/catenary-cosim`` is never written.  ``CATENARY_COSIM_TEST_CACHE`` opts out:
``warm`` keeps the cache the product would use (``CATENARY_COSIM_CACHE`` or the default), a
path uses that folder (kept).  The controller of a pytest-xdist run sets the variables before
its workers start; the workers inherit them (and so do the processes the tests start), so every
worker and subprocess shares the one folder.  The fuzzer's sanitized builds (``FMU_FUZZ_CACHE``)
go into the same folder.

Stray files.  When the session ends, ``git status --porcelain --ignored`` of the repository must
show nothing that was not there when it began, outside the caches the README documents (.venv,
__pycache__, .pytest_cache, *.egg-info, build/): a file the suite leaves behind (as the empty
``a.o`` zig once wrote into the current folder) fails the run of the whole suite, with its name
(a run of chosen files lists it).  tests/test_no_stray_files.py checks the same in a clean copy
of the repository for a representative set of commands.
"""
from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import pytest
from fmu_helpers import git_status_entries, is_cache_entry

ROOT = Path(__file__).resolve().parents[1]
SCEN = ROOT / "scenarios"
VENV_BIN = ROOT / ".venv" / "bin"

TEST_CACHE_ENV = "CATENARY_COSIM_TEST_CACHE"
_CREATED_ENV = "CATENARY_COSIM_TEST_CACHE_CREATED"     # set by the process that made the fresh folder


def _is_xdist_worker(config) -> bool:
    return hasattr(config, "workerinput")


def pytest_configure(config):
    choice = os.environ.get(TEST_CACHE_ENV, "")
    if choice == "warm":
        pass
    elif choice:
        os.environ["CATENARY_COSIM_CACHE"] = choice
        os.environ.setdefault("FMU_FUZZ_CACHE", str(Path(choice) / "fuzz"))
    elif not _is_xdist_worker(config):
        fresh = tempfile.mkdtemp(prefix="catenary-cosim-test-cache-")
        # Inherited by the xdist workers, which then take the branch above: one folder per run.
        os.environ[TEST_CACHE_ENV] = fresh
        os.environ[_CREATED_ENV] = str(os.getpid())
        os.environ["CATENARY_COSIM_CACHE"] = fresh
        os.environ["FMU_FUZZ_CACHE"] = str(Path(fresh) / "fuzz")
        config._catenary_fresh_cache = fresh
    if not _is_xdist_worker(config):
        config._catenary_git_before = git_status_entries(ROOT)


def pytest_unconfigure(config):
    fresh = getattr(config, "_catenary_fresh_cache", None)
    if fresh and os.environ.get(_CREATED_ENV) == str(os.getpid()):
        shutil.rmtree(fresh, ignore_errors=True)


# ------------------------------------------------------------------ stray files
def stray_entries(before: set[str] | None, after: set[str] | None) -> list[str]:
    if before is None or after is None:
        return []
    return sorted(e for e in after - before if not is_cache_entry(e))


def pytest_sessionfinish(session, exitstatus):
    config = session.config
    if _is_xdist_worker(config) or not hasattr(config, "_catenary_git_before"):
        return
    stray = stray_entries(config._catenary_git_before, git_status_entries(ROOT))
    config._catenary_stray = stray
    if stray and session.exitstatus == 0 and _whole_suite(config):
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


def _whole_suite(config) -> bool:
    """The run was the whole suite (no paths given: scripts/test), where a new file can only come
    from the tests.  A run of chosen files reports new files but does not fail on them: in a
    working tree someone is editing, a file they add meanwhile is no stray of the suite."""
    return config.args_source == pytest.Config.ArgsSource.TESTPATHS


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    stray = getattr(config, "_catenary_stray", None)
    if stray:
        terminalreporter.section("files that appeared in the repository during the test session", red=True)
        for entry in stray:
            terminalreporter.write_line(f"  {entry}")
        terminalreporter.write_line("the suite must write only into temporary folders and the caches "
                                    "(tests/conftest.py, 'Stray files')")


# ------------------------------------------------------------------ fixtures
@pytest.fixture(scope="session")
def small(tmp_path_factory):
    """en50318_300 shortened to 3 spans on 1 m elements: a 2.2 s passage in about a second."""
    text = (SCEN / "en50318_300.toml").read_text()
    for old, new in (("n_spans = 10 ", "n_spans = 3 "), ("element_length = 0.35 ", "element_length = 1.0 "),
                     ('name = "en50318_300"', 'name = "small3"')):
        assert old in text
        text = text.replace(old, new)
    p = tmp_path_factory.mktemp("scen") / "small3.toml"
    p.write_text(text)
    return p
