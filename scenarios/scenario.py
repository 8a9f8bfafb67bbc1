"""Scenario files: TOML on disk (or a bundled name) → a checked ``simulation.Scenario``.

The file is read here (existence, encoding, TOML syntax); every field is then checked by
``simulation.schema``, the one gate that also serves overrides, sweeps and the Python API.
"""
from __future__ import annotations

import tomllib
from pathlib import Path

from simulation.case import Scenario
from simulation.schema import SCHEMA, ScenarioError, scenario_from_data

__all__ = ["SCHEMA", "Scenario", "ScenarioError", "load_scenario", "load_scenario_data",
           "scenario_path", "read_input", "parse_toml", "BUNDLED", "MAX_FILE_BYTES"]

HERE = Path(__file__).resolve().parent
BUNDLED = tuple(sorted(p.stem for p in HERE.glob("*.toml")))
load_scenario_data = scenario_from_data


def scenario_path(name: str | Path) -> Path:
    """A path as given, or the bundled scenario of that name."""
    p = Path(name)
    if p.exists() or p.suffix == ".toml" or str(name) not in BUNDLED:
        return p
    return HERE / f"{name}.toml"


MAX_FILE_BYTES = 16 * 2 ** 20   # a scenario file is a few kB; 16 MiB bounds the memory of reading one


def read_input(path: str | Path, what: str = "TOML file", limit: int = MAX_FILE_BYTES) -> bytes:
    """The bytes of an input file, read with a bound: a regular file (not a FIFO, device or
    folder, refused before reading: /dev/zero would be read until memory runs out) of at most
    ``limit`` bytes; otherwise ScenarioError(path, "(file)").  Shared by the sweep spec."""
    import os
    import stat
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))   # a FIFO must not block the open
    except FileNotFoundError:
        hint = f" or a bundled name {list(BUNDLED)}" if path.suffix != ".toml" else ""
        raise ScenarioError(path, "(file)", str(path), f"an existing {what}{hint}") from None
    except IsADirectoryError:
        raise ScenarioError(path, "(file)", str(path), f"a {what}, not a folder") from None
    except PermissionError:
        raise ScenarioError(path, "(file)", str(path), "a readable file (permission denied)") from None
    except OSError as e:
        raise ScenarioError(path, "(file)", str(path), f"a readable {what} ({e.strerror or e})") from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise ScenarioError(path, "(file)", str(path), f"a {what}, not a folder")
        if not stat.S_ISREG(st.st_mode):
            raise ScenarioError(path, "(file)", str(path), f"a regular {what} (not a device, FIFO or socket)")
        if st.st_size > limit:
            raise ScenarioError(path, "(file)", f"{st.st_size} bytes", f"a {what} of at most {limit // 2 ** 20} MiB")
        with os.fdopen(fd, "rb", closefd=False) as f:
            data = f.read(limit + 1)          # the file may grow while read: still bounded
        if len(data) > limit:
            raise ScenarioError(path, "(file)", f"more than {limit} bytes", f"a {what} of at most {limit // 2 ** 20} MiB")
        return data
    except OSError as e:
        raise ScenarioError(path, "(file)", str(path), f"a readable {what} ({e.strerror or e})") from None
    finally:
        os.close(fd)


def parse_toml(path: str | Path, data: bytes) -> dict:
    """The TOML data of a file's bytes; ScenarioError for the encoding, the syntax or nesting too
    deep for the parser (tomllib recurses once per level: a 3000-deep array)."""
    try:
        return tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError as e:
        raise ScenarioError(path, "(encoding)", f"byte {e.start}", "a UTF-8 text file") from None
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(path, "(syntax)", str(e), "valid TOML") from None
    except RecursionError:
        raise ScenarioError(path, "(syntax)", "arrays or tables nested too deeply",
                            "TOML nested as a scenario is (3 levels deep; the parser stops at a few hundred)") from None


def load_scenario(path: str | Path, overrides: dict | None = None, **gate) -> Scenario:
    """The checked scenario of a TOML file; ``overrides``: {field path: (value, origin)};
    ``gate``: mode, max_memory, memory_origin of the resource budget (simulation.schema)."""
    path = Path(path)
    raw = parse_toml(path, read_input(path))
    try:
        return scenario_from_data(raw, path, overrides, **gate)
    except RecursionError:          # data nested deeper than the checks go (a value's copy or repr)
        raise ScenarioError(path, "(syntax)", "values nested too deeply",
                            "numbers or lists of numbers, nested as the fields say") from None
