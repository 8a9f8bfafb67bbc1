"""The scenario runner: what ``catenary-cosim run`` does with a checked scenario — run it
(``simulation.run``) with a progress bar, summarise it, and write summary.json,
timeseries.csv and the plots into the output folder whole or not at all.

The output folder is checked before any work (``check_result_dir``): new, empty, or a result
folder of ours, replaced whole (``numerics.folders``); anything else is refused in one line.
A run that did not finish (``run_failure``) or whose results are not finite (``not_finite``)
is one line and exit code 1, and nothing is written."""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

from numerics import folders
from simulation.case import Scenario, end_time
from simulation.run import run
from simulation.summary import statistics_table, summarize, timeseries_columns, write_csv

__all__ = ["run_scenario", "progress_bar", "check_output_dir", "check_result_dir", "check_output_file",
           "write_outputs", "write_folder", "run_failure", "not_finite", "statistics_table"]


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
    """A folder written into (build-fmus): a folder (or not there yet) whose nearest existing
    ancestor is a writable folder.  Raises OutputError naming the option and the path."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{option} {str(out)!r}: exists and is not a folder (allowed: a folder, new or existing)")
    _writable(out, option, into=True)
    return out


# what a result folder (run, evaluate, study --out) may be; numerics.folders says why
RESULT_FOLDERS = ("a new folder, an empty one, or a folder catenary-cosim wrote a result to "
                  "and nobody changed since")


def check_result_dir(out: Path, option: str = "--out") -> Path:
    """The result folder of run / evaluate / study (before any work): new, empty, or a result
    of ours to be replaced whole; never a folder that holds anything else.  Raises OutputError
    naming the option, the path and what is in the way; nothing is touched."""
    out = Path(out)
    try:
        folders.result_folder_state(out)
    except folders.FolderError as e:
        if out.exists() and not out.is_dir():
            raise OutputError(f"{option} {str(out)!r}: exists and is not a folder (allowed: {RESULT_FOLDERS})") from None
        raise OutputError(f"{option} {str(out)!r}: {e}; nothing was changed (allowed: {RESULT_FOLDERS})") from None
    _writable(out, option)
    return out


def check_output_file(out: Path, option: str) -> Path:
    """The output file can be written: not a folder, and the nearest existing ancestor of its
    folder is a writable folder.  Raises OutputError naming the option and the path."""
    out = Path(out)
    if out.is_dir():
        raise OutputError(f"{option} {str(out)!r}: is a folder (allowed: a file path)")
    _writable(out, option)
    return out


def _writable(out: Path, option: str, into: bool = False) -> None:
    try:
        folders.check_writable(out, into=into)
    except folders.FolderError as e:
        raise OutputError(f"{option} {str(out)!r}: {e}") from None


def write_outputs(out_dir: Path, summary: dict, columns: dict, plots=None,
                  written_by: str = "catenary-cosim run") -> Path:
    """summary.json, timeseries.csv and the plots into ``out_dir``, whole or not at all."""
    def write(tmp: Path):
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2))
        write_csv(tmp / "timeseries.csv", columns)
        if plots is not None:
            plots(tmp)
    return write_folder(out_dir, write, written_by)


def write_folder(out_dir: Path, write, written_by: str = "catenary-cosim") -> Path:
    """``write(folder)`` into a new folder beside ``out_dir``, which then replaces it
    (numerics.folders.replace_folder): ``out_dir`` must be new, empty or a result folder of
    ours (else OutputError, nothing touched); on any failure or interruption ``out_dir`` keeps
    its previous content and no partial folder is left."""
    try:
        out, kept = folders.replace_folder(out_dir, write, written_by)
    except folders.FolderError as e:
        raise OutputError(f"{str(out_dir)!r} {e} (it changed while the results were computed); "
                          f"it was left as it is") from None
    for k in kept:
        print(f"warning: the previous {str(out_dir)!r} was kept as {str(k)!r}: something not written by "
              f"catenary-cosim appeared in it while it was replaced", file=sys.stderr)
    return out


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
    with np.errstate(all="ignore"):       # a result that is not finite is said in one line (not_finite)
        return r, summarize(sc, r)


def save_run(out: Path, sc: Scenario, r, summary: dict, written_by: str = "catenary-cosim run") -> int:
    """summary.json, timeseries.csv and the plots of a run into ``out``; returns the exit code:
    0, or 1 with one line on stderr when writing failed (``out`` keeps its previous content,
    the statistics were printed before)."""
    from .plots import plot_run
    try:
        write_outputs(out, summary, timeseries_columns(sc, r), plots=lambda d: plot_run(d, sc, r),
                      written_by=written_by)
    except OutputError as e:
        print(f"error: writing the results to --out failed: {e} (the statistics are above)", file=sys.stderr)
        return 1
    except OSError as e:
        print(f"error: writing the results to --out {str(out)!r} failed ({e}); its previous "
              f"content is unchanged (the statistics are above)", file=sys.stderr)
        return 1
    return 0


# ------------------------------------------------------------------ failures after the gate
# (module, class) of the failures a checked run can still end in: the monolithic solver's
# and the co-simulation's (not converged, an FMU refusing a step), a long run's series that
# found no room on disk.  Looked up only in modules
# already imported (a monolithic run never imports fmpy).
_RUN_FAILURES = (("catenary_model.solver", "SolverError"), ("cosim.host", "CosimError"),
                 ("numerics.run_result", "RecordingError"))


def run_failure(exc: BaseException) -> bool:
    """True when ``exc`` is a run that did not finish (not converged, an FMU error)."""
    return any(isinstance(exc, getattr(sys.modules[m], c)) for m, c in _RUN_FAILURES if m in sys.modules)


def failure_line(sc: Scenario, mode: str, exc: BaseException) -> str:
    """The one line of a run that did not finish: the scenario, the mode, what failed (its time
    and reason are in the solver's message)."""
    what = " | ".join(str(exc).split("\n"))
    return f"error: the run of {sc.name!r} ({mode}) did not finish: {what} ({type(exc).__name__}); no result was written"


def not_finite(r, summary: dict) -> str | None:
    """What is not finite in a run's results, or None: the recorded series (positions, head
    displacement, the contact force wherever the wire under the head is recorded, uplift) and
    every statistic of the summary."""
    names = [p.get("name", str(J)) for J, p in enumerate(summary.get("pantographs", []))]
    for J in range(len(r.x)):
        for n0, series in _pieces(r, J):
            x, zh, force, zw = series
            # off the line the force and the wire under the head are NaN by design, both at once
            for label, values, bad in (("position", x, ~np.isfinite(x)), ("head displacement", zh, ~np.isfinite(zh)),
                                       ("contact force", force, np.isinf(force) | (np.isnan(force) & ~np.isnan(zw))),
                                       ("contact-wire displacement", zw, np.isinf(zw) | (np.isnan(zw) & ~np.isnan(force)))):
                if bad.any():
                    i = int(np.flatnonzero(bad)[0])
                    n = names[J] if J < len(names) else str(J)
                    return f"pantograph {n!r}: {label} = {float(values[i])!r} at t = {float(r.t[n0 + i]):.6g} s"
    if r.store is not None and "uplift" in r.store.series:
        rows = r.store.series["uplift"][0]
        for k in range(rows):
            m = r.store.reduce("uplift", k, lambda a: bool(np.isfinite(a).all()))
            if not all(m):
                return "uplift at a support is not finite"
    for label, a in ((("uplift", r.uplift),) if r.store is None else ()) + (("uplift maximum", r.uplift_max),):
        if a is not None and np.size(a) and not np.isfinite(a).all():
            return f"{label} at a support = {float(np.asarray(a)[~np.isfinite(a)][0])!r}"
    for J, p in enumerate(summary.get("pantographs", [])):
        for k, v in p.items():
            if _bad_number(v):
                return f"pantograph {names[J]!r}: {k} = {v!r}"
    v = summary.get("max_uplift_at_support_mm")
    if _bad_number(v) or v is None:
        return f"max_uplift_at_support_mm = {v!r}"
    for sec in (summary.get("line") or {}).get("per_section", []):
        for p in sec.get("pantographs") or []:
            for k, v in (p or {}).items():
                if _bad_number(v):
                    return f"section {sec.get('section')}, pantograph {p.get('name')!r}: {k} = {v!r}"
        if _bad_number(sec.get("max_uplift_at_support_mm")):
            return f"section {sec.get('section')}: max_uplift_at_support_mm = {sec['max_uplift_at_support_mm']!r}"
    return None


def _pieces(r, J: int):
    """(first step, (x, z_head, force, z_wire)) of pantograph J: the whole arrays, or for a long
    run on disk chunk by chunk (read with pread: nothing stays resident)."""
    names = ("x", "z_head", "force", "z_wire")
    st = r.store
    if st is None or not all(n in st.series for n in names):
        yield 0, tuple(np.asarray(getattr(r, n)[J], float) for n in names)
        return
    for a, b in st.chunks():
        yield a, tuple(st.read(n, J, a, b).astype(float, copy=False) for n in names)


def _bad_number(v) -> bool:
    return isinstance(v, float) and not math.isfinite(v)


def not_finite_line(sc: Scenario, mode: str, what: str) -> str:
    return (f"error: the run of {sc.name!r} ({mode}) gave results that are not finite: {what}; "
            f"no result was written")
