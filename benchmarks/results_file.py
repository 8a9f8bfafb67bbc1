"""Writing a benchmark's result file: the command that made it, then the file whole or not at
all (a run stopped half-way leaves the previous result in place); running its jobs."""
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


def map_jobs(fn, jobs: list, workers: int) -> list:
    """``[fn(j) for j in jobs]``, on ``workers`` processes when more than one."""
    if workers > 1:
        from concurrent.futures import ProcessPoolExecutor
        with ProcessPoolExecutor(workers) as ex:
            return list(ex.map(fn, jobs))
    return [fn(j) for j in jobs]
