"""Writing a benchmark's result file: the command that made it, then the file whole or not at
all (a run stopped half-way leaves the previous result in place)."""
from __future__ import annotations

import json
import sys
from pathlib import Path

from numerics.files import atomic_write


def command(script: str, argv=None) -> str:
    """The command line that reproduces this run, for the result's "command" field."""
    return f"python benchmarks/{script} " + " ".join(argv if argv is not None else sys.argv[1:])


def write_result(out: Path, info: dict) -> None:
    atomic_write(out, json.dumps(info, indent=1))
