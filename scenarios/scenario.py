"""Scenario files: TOML on disk (or a bundled name) → a checked ``simulation.Scenario``.

The file is read here (existence, encoding, TOML syntax); every field is then checked by
``simulation.schema``, the one gate that also serves overrides, sweeps and the Python API.
"""
from __future__ import annotations

from pathlib import Path

from simulation.case import Scenario
from simulation.input_files import MAX_FILE_BYTES, parse_toml
from simulation.input_files import read_input as _read_input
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


def read_input(path: str | Path, what: str = "TOML file", limit: int = MAX_FILE_BYTES) -> bytes:
    """``simulation.input_files.read_input``, naming the bundled scenarios when a file is missing."""
    hint = f" or a bundled name {list(BUNDLED)}" if Path(path).suffix != ".toml" else ""
    return _read_input(path, what, limit, hint)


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
