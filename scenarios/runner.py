"""The scenario runner: what ``catenary-cosim run`` does with a checked scenario — run it
(``simulation.run``) with a progress bar, summarise it, and write summary.json,
timeseries.csv and the plots into the output folder whole or not at all."""
from __future__ import annotations

import json
import os
import shutil
import sys
import tempfile
from pathlib import Path


from simulation.case import Scenario, end_time
from simulation.run import run
from simulation.summary import statistics_table, summarize, timeseries_columns, write_csv

__all__ = ["run_scenario", "progress_bar", "check_output_dir", "check_output_file", "write_outputs", "statistics_table"]


class OutputError(ValueError):
    """The output folder cannot be used (said before any work)."""


def progress_bar(total: float, label: str):
    """tqdm on stderr: simulated time and real-time factor.  Returns (bar, callback); (None,
    None) when stderr is not a terminal (tqdm would draw nothing, and costs its import)."""
    if not sys.stderr.isatty():
        return None, None
    from tqdm import tqdm
    bar = tqdm(total=round(total, 3), unit="s sim", desc=label, file=sys.stderr, leave=False,
               bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:.2f} s {postfix}",
               disable=None)

    def update(t, t_end, wall):
        bar.n = round(t, 3)
        bar.set_postfix_str(f"RTF {t / max(wall, 1e-9):.1f}x", refresh=False)
        bar.refresh()
    return bar, update


def check_output_dir(out: Path, option: str = "--out") -> Path:
    """The output folder is usable: a folder (or not there yet) whose nearest existing
    ancestor is a writable folder.  Raises OutputError naming the option and the path."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{option} {str(out)!r}: exists and is not a folder (allowed: a folder, new or existing)")
    _check_writable_ancestor(out, out if out.exists() else out.parent, option)
    return out


def check_output_file(out: Path, option: str) -> Path:
    """The output file can be written: not a folder, and the nearest existing ancestor of its
    folder is a writable folder.  Raises OutputError naming the option and the path."""
    out = Path(out)
    if out.is_dir():
        raise OutputError(f"{option} {str(out)!r}: is a folder (allowed: a file path)")
    _check_writable_ancestor(out, out.parent, option)
    return out


def _check_writable_ancestor(out: Path, p: Path, option: str) -> None:
    while not p.exists():
        p = p.parent
    if not p.is_dir():
        raise OutputError(f"{option} {str(out)!r}: {str(p)!r} is a file, so the folder cannot be made there")
    # Make and remove a folder there: permission bits do not tell (root, read-only or
    # virtual file systems such as /proc), a real attempt does.
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".catenary-cosim-check-", dir=p))
    except OSError as exc:
        raise OutputError(f"{option} {str(out)!r}: {str(p)!r} is not writable ({exc.strerror or exc})") from None


def write_outputs(out_dir: Path, summary: dict, columns: dict, plots=None) -> Path:
    """summary.json, timeseries.csv and the plots into ``out_dir``, whole or not at all."""
    def write(tmp: Path):
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2))
        write_csv(tmp / "timeseries.csv", columns)
        if plots is not None:
            plots(tmp)
    return write_folder(out_dir, write)


def write_folder(out_dir: Path, write) -> Path:
    """``write(folder)`` into a new folder beside ``out_dir``, which then replaces it: on any
    failure or interruption ``out_dir`` keeps its previous content and no partial folder is
    left."""
    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.partial-", dir=out_dir.parent))
    try:
        write(tmp)
        old = None
        if out_dir.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.old-", dir=out_dir.parent))
            os.rmdir(old)
            os.rename(out_dir, old)
        os.rename(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    return out_dir


def run_scenario(sc: Scenario, mode: str = "cosim", progress: bool = True, checked: bool = True, **options):
    """Run a scenario that came out of the gate, with a progress bar on stderr; returns
    (result, summary)."""
    bar = cb = None
    if progress:
        label = sc.name if mode == "monolithic" else f"{sc.name} [{options.get('coupling') or sc.cosim.coupling}]"
        bar, cb = progress_bar(end_time(sc), label)
    try:
        r = run(sc, mode, progress=cb, checked=checked, **options)
    finally:
        if bar is not None:
            bar.close()
    return r, summarize(sc, r)


def save_run(out: Path, sc: Scenario, r, summary: dict) -> int:
    """summary.json, timeseries.csv and the plots of a run into ``out``; returns the exit code:
    0, or 1 with one line on stderr when writing failed (``out`` keeps its previous content,
    the statistics were printed before)."""
    from .plots import plot_run
    try:
        write_outputs(out, summary, timeseries_columns(sc, r), plots=lambda d: plot_run(d, sc, r))
    except OSError as e:
        print(f"error: writing the results to --out {str(out)!r} failed ({e}); its previous "
              f"content is unchanged (the statistics are above)", file=sys.stderr)
        return 1
    return 0
