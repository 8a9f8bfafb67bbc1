"""Input files read with a bound: the bytes of a scenario or sweep file (a regular file of at
most a given size, refused before reading otherwise) and its TOML data; every refusal is one
``ScenarioError``.  Shared by the scenario reader (``scenarios.scenario``) and the sweeps."""
from __future__ import annotations

import os
import stat
import tomllib
from pathlib import Path

from .schema import ScenarioError

__all__ = ["MAX_FILE_BYTES", "read_input", "parse_toml"]

MAX_FILE_BYTES = 16 * 2 ** 20   # a scenario file is a few kB; 16 MiB bounds the memory of reading one


def read_input(path: str | Path, what: str = "TOML file", limit: int = MAX_FILE_BYTES, missing_hint: str = "") -> bytes:
    """The bytes of an input file, read with a bound: a regular file (not a FIFO, device or
    folder, refused before reading: /dev/zero would be read until memory runs out) of at most
    ``limit`` bytes; otherwise ScenarioError(path, "(file)").  ``missing_hint`` is added to the
    error of a file that is not there (e.g. the bundled names)."""
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))   # a FIFO must not block the open
    except FileNotFoundError:
        raise ScenarioError(path, "(file)", str(path), f"an existing {what}{missing_hint}") from None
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
