"""``catenary-cosim evaluate RESULTS --scenario S``: the EN 50318 evaluation of a contact-force
time series from any tool — the same statistics, table, summary.json and plots as ``run``,
with the same filter and window rules (``simulation.summary`` and ``evaluation.statistics``
do the work; this module only reads the file and builds the run's ``RunResult``).

Formats (by the file's suffix):

* ``.csv`` (or any other text): a header row of column names, then one row per sample;
  the delimiter is ``,``, ``;`` or a tab (what the header uses); names may be quoted.
  Our own ``timeseries.csv``, fmpy's ``write_csv``, OpenModelica's and Dymola's CSV export,
  a spreadsheet's export all have this shape.
* ``.mat`` (``scipy.io.loadmat``, MATLAB 4/5/7 files): the Modelica result format written by
  Dymola and OpenModelica (``Aclass``, ``name``, ``dataInfo``, ``data_2``; a column is a
  variable name such as ``pantograph.F_contact``), or plain MATLAB variables (one column per
  vector variable, all of the same length).  MATLAB v7.3 (HDF5) files are refused with a
  message (save with ``-v7``).

Columns: ``--time`` (default ``time_s``, ``time``, ``Time`` or ``t``, with or without a
bracketed unit), ``--force`` per
pantograph in the scenario's order (default ``<name>_contact_force_N``, or for one pantograph
a column whose name ends in ``F_contact``), the position ``--position`` per pantograph
(default ``<name>_x_m``) or ``--speed V`` (x = x0 + V t from each pantograph's start
position; km/h, or ``83.3m/s``, ``300km/h``) or, if neither is given nor found, the
scenario's own kinematics.  The uplift at the supports is read from ``uplift_support_K_m``
(or a name ending in ``uplift_support_K``) when the file has all of them; otherwise the
summary's ``max_uplift_at_support_mm`` is null.  Units come from the column name:
``name [unit]``, ``name (unit)`` or our suffix ``_unit``; allowed are s, ms (time), N, kN
(force), m, mm, km (position); a name without a unit is taken as SI.  A force is NaN where
the position is off the contact wire (the master's rule).

Any problem with the file, a column or a unit ends with exit code 2 and one line naming the
file, the column and what is allowed.
"""
from __future__ import annotations

import csv
import json
import math
import re
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

__all__ = ["EvaluateError", "add_parser", "read_table", "evaluate"]

UNITS = {"time": {"s": 1.0, "ms": 1e-3},
         "force": {"N": 1.0, "kN": 1e3},
         "position": {"m": 1.0, "mm": 1e-3, "km": 1e3}}
_ALL_UNITS = {u for table in UNITS.values() for u in table}
TIME_NAMES = ("time_s", "time", "Time", "t")


class EvaluateError(ValueError):
    """A file, column or unit `evaluate` cannot use: one line, file, column, what is allowed."""

    def __init__(self, path, column, problem, allowed):
        col = f": column {column!r}" if column is not None else ""
        super().__init__(f"{path}{col}: {problem}; allowed: {allowed}")


# ============================================================================ reading

def _read_csv(path: Path) -> dict[str, np.ndarray]:
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise EvaluateError(path, None, "no such file", "an existing CSV or .mat file") from None
    except UnicodeDecodeError as e:
        raise EvaluateError(path, None, f"not UTF-8 text (byte {e.start})",
                            "a CSV text file or a .mat file") from None
    lines = text.splitlines()
    if not lines:
        raise EvaluateError(path, None, "the file is empty", "a header row of column names, then the samples")
    head = lines[0]
    delimiter = max((",", ";", "\t"), key=head.count)
    rows = list(csv.reader(lines, delimiter=delimiter))
    names = [n.strip() for n in rows[0]]
    if len(names) < 2:
        raise EvaluateError(path, None, f"the header has {len(names)} column",
                            "a header row with at least a time and a force column, separated by , ; or tab")
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise EvaluateError(path, dup, "the name appears twice in the header", "unique column names")
    data = []
    for i, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != len(names):
            raise EvaluateError(path, None, f"line {i} has {len(row)} values, the header {len(names)} names",
                                "one value per column on every line")
        try:
            data.append([float(c) if c.strip() else math.nan for c in row])
        except ValueError:
            j = next(j for j, c in enumerate(row) if not _is_number(c))
            raise EvaluateError(path, names[j], f"line {i} has {row[j]!r}", "numbers (nan for no value)") from None
    if not data:
        raise EvaluateError(path, None, "no samples after the header", "one row per sample")
    arr = np.array(data, float)
    return {n: arr[:, j] for j, n in enumerate(names)}


def _is_number(c: str) -> bool:
    try:
        float(c)
        return True
    except ValueError:
        return not c.strip()


def _strings(a) -> list[str]:
    a = np.asarray(a)
    if a.ndim == 0:
        return [str(a)]
    return [str(s) for s in a.ravel()]


def _read_mat(path: Path) -> dict[str, np.ndarray]:
    from scipy.io import loadmat
    try:
        m = loadmat(str(path), chars_as_strings=False)
    except FileNotFoundError:
        raise EvaluateError(path, None, "no such file", "an existing CSV or .mat file") from None
    except NotImplementedError:
        raise EvaluateError(path, None, "a MATLAB v7.3 (HDF5) file, which scipy.io.loadmat cannot read",
                            "MATLAB 4/5/7 files (save with -v7) or CSV") from None
    except Exception as e:      # scipy raises ValueError/TypeError/... on a damaged or foreign file
        raise EvaluateError(path, None, f"not a MATLAB file scipy.io.loadmat can read ({e})",
                            "MATLAB 4/5/7 .mat files or CSV") from None
    if {"name", "dataInfo", "data_2"} <= set(m):
        return _modelica_result(path, m)
    out = {}
    for k, v in m.items():
        if k.startswith("__") or not isinstance(v, np.ndarray) or v.dtype.kind not in "fiu":
            continue
        if v.ndim == 2 and 1 in v.shape and v.size > 1:
            out[k] = v.astype(float).ravel()
    if not out:
        raise EvaluateError(path, None, "no vector variables in the file",
                            "numeric vectors (one per column, same length) or a Modelica result file")
    n = {len(v) for v in out.values()}
    if len(n) != 1:
        lengths = ", ".join(f"{k}: {len(v)}" for k, v in out.items())
        raise EvaluateError(path, None, f"the vectors differ in length ({lengths})", "vectors of one length")
    return out


def _modelica_result(path: Path, m: dict) -> dict[str, np.ndarray]:
    """Dymola/OpenModelica result format (Aclass 'Atrajectory', 'binNormal' or 'binTrans')."""
    aclass = ["".join(r).strip() for r in np.asarray(m.get("Aclass", np.array([[""]])))]
    trans = len(aclass) > 3 and aclass[3] == "binTrans"
    name = np.asarray(m["name"])
    if name.ndim != 2:
        raise EvaluateError(path, None, "'name' is not a character matrix", "a Modelica result file")
    name = name.T if trans else name
    names = ["".join(r).strip() for r in name]
    info = np.asarray(m["dataInfo"])
    info = info.T if trans else info           # one row per variable
    data = np.asarray(m["data_2"], float)
    data = data if trans else data.T           # one row per column of data_2
    out = {}
    for n, row in zip(names, info):
        table, col = int(row[0]), int(row[1])
        if table == 2 or (table == 0 and col != 0):
            out[n] = math.copysign(1.0, col) * data[abs(col) - 1]
    if not out:
        raise EvaluateError(path, None, "no time-varying variables (data_2) found", "a Modelica result file")
    return out


def read_table(path: str | Path) -> dict[str, np.ndarray]:
    """Columns of a result file: {name: values}."""
    path = Path(path)
    if path.is_dir():
        raise EvaluateError(path, None, "a folder", "a CSV or .mat file")
    return _read_mat(path) if path.suffix.lower() == ".mat" else _read_csv(path)


# ============================================================================ columns and units

_UNIT_RE = re.compile(r"^(.*?)\s*[\[(]\s*([^\])]*?)\s*[\])]\s*$")


def _unit_of(name: str) -> str | None:
    m = _UNIT_RE.match(name)
    if m:
        return m.group(2)
    tail = name.rsplit("_", 1)
    if len(tail) == 2 and tail[1] in _ALL_UNITS:
        return tail[1]
    return None


def _column(path, table: dict, name: str, kind: str) -> np.ndarray:
    if name not in table:
        names = list(table)
        shown = ", ".join(names[:25]) + (f", … ({len(names)} in all)" if len(names) > 25 else "")
        raise EvaluateError(path, name, f"not in the file (wanted for the {kind})", f"one of: {shown}")
    unit = _unit_of(name)
    scale = 1.0
    if unit is not None:
        if unit not in UNITS[kind]:
            raise EvaluateError(path, name, f"unit {unit!r} is not one for a {kind}", ", ".join(UNITS[kind]))
        scale = UNITS[kind][unit]
    v = np.asarray(table[name], float)
    return v * scale if scale != 1.0 else v


def _find(table: dict, candidates) -> str | None:
    return next((c for c in candidates if c in table), None)


def _parse_speed(text: str) -> float:
    """--speed: km/h by default, or with a unit km/h, m/s. Returns m/s."""
    m = re.fullmatch(r"\s*([0-9.eE+-]+)\s*(km/h|kmh|m/s)?\s*", text)
    try:
        v = float(m.group(1)) if m else math.nan
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and v > 0.0):
        raise EvaluateError("--speed", None, f"{text!r} is not a speed",
                            "a number > 0 in km/h, or with a unit: 300km/h, 83.3m/s")
    return v / 3.6 if (m.group(2) or "km/h") in ("km/h", "kmh") else v


def evaluate(path: str | Path, sc, time_col: str | None = None, force_cols=None, position_cols=None,
             speed: str | None = None):
    """(scenario as evaluated, RunResult, summary, notes) of a result file."""
    from catenary_model.discretise import discretise
    from numerics.kinematics import on_line
    from numerics.run_result import RunResult
    from simulation.summary import summarize

    path = Path(path)
    table = read_table(path)
    names = [p.design.name for p in sc.pantographs]
    P = len(names)
    notes = []

    tname = time_col or _find(table, TIME_NAMES) or next(
        (c for c in table if _UNIT_RE.match(c) and _UNIT_RE.match(c).group(1) in TIME_NAMES), None)
    if tname is None:
        raise EvaluateError(path, None, "no time column found (give --time)",
                            f"a column named one of {list(TIME_NAMES)} or --time COL")
    t = _column(path, table, tname, "time")
    if len(t) < 10 or not np.all(np.isfinite(t)):
        raise EvaluateError(path, tname, f"{len(t)} samples, or a missing value", "at least 10 finite times")
    dt = np.diff(t)
    if not np.all(dt > 0) or np.max(np.abs(dt - dt[0])) > 1e-6 * dt[0]:
        raise EvaluateError(path, tname, "the times are not equally spaced and increasing "
                            f"(steps {dt.min():.6g} … {dt.max():.6g} s)",
                            "one sample per fixed step (the 20 Hz filter needs a uniform sampling; "
                            "resample the series first)")

    if force_cols is None:
        force_cols = [f"{n}_contact_force_N" for n in names]
        if not all(c in table for c in force_cols):
            ends = [c for c in table if c.endswith("F_contact") or re.sub(r"\s*[\[(].*$", "", c).endswith("F_contact")]
            if P == 1 and len(ends) == 1:
                force_cols = ends
            else:
                missing = next(c for c in force_cols if c not in table)
                raise EvaluateError(path, missing, "not in the file (the contact force of a pantograph)",
                                    "--force COL once per pantograph of the scenario, in its order")
    if len(force_cols) != P:
        raise EvaluateError(path, None, f"{len(force_cols)} --force columns for {P} pantographs",
                            f"one --force per pantograph of the scenario ({', '.join(names)})")
    force = np.array([_column(path, table, c, "force") for c in force_cols])

    if speed is not None and position_cols is not None:
        raise EvaluateError("--speed", None, "given with --position", "either --position COL or --speed V")
    if speed is not None:
        v = _parse_speed(speed)
        sc = replace(sc, run=replace(sc.run, speed=v, speed_profile=None))
        x = np.array([p.start_position + v * t for p in sc.pantographs])     # Motion.position: x0 + v t
        notes.append(f"positions: x0 + {v:g} m/s · t")
    else:
        if position_cols is None:
            cand = [f"{n}_x_m" for n in names]
            position_cols = cand if all(c in table for c in cand) else None
        if position_cols is not None:
            if len(position_cols) != P:
                raise EvaluateError(path, None, f"{len(position_cols)} --position columns for {P} pantographs",
                                    "one --position per pantograph of the scenario, in its order")
            x = np.array([_column(path, table, c, "position") for c in position_cols])
        else:
            from simulation.case import motions
            x = np.array([[m.position(float(ti)) for ti in t] for m in motions(sc)])
            notes.append("positions: the scenario's kinematics (no position column)")

    system = discretise(sc.catenary)
    lo, hi = float(system.wire_x[0]), float(system.wire_x[-1])
    force = np.where(on_line(x, lo, hi), force, np.nan)

    def optional(suffix):
        cols = [f"{n}_{suffix}" for n in names]
        return (np.array([_column(path, table, c, "position") for c in cols]) if all(c in table for c in cols)
                else np.full((P, len(t)), np.nan))

    S = len(system.support_x)
    up_cols = []
    for k in range(1, S + 1):
        exact = f"uplift_support_{k}_m"
        up_cols.append(exact if exact in table else next((c for c in table if c.endswith(f"uplift_support_{k}")),
                                                         None))
    have_uplift = S > 0 and all(c is not None for c in up_cols)
    uplift = (np.array([_column(path, table, c, "position") for c in up_cols]) if have_uplift
              else np.full((S, len(t)), np.nan))
    if not have_uplift:
        notes.append("no uplift columns: max_uplift_at_support_mm is not evaluated")
    r = RunResult(mode="evaluate", t=t, x=x, force=force, z_head=optional("z_head_m"), z_wire=optional("z_wire_m"),
                  uplift=uplift, support_x=system.support_x, iterations=np.zeros(len(t), int), wall_time=0.0,
                  details={"source": str(path)})
    for J, n in enumerate(names):
        if not np.isfinite(force[J]).any():
            raise EvaluateError(path, force_cols[J], f"pantograph {n!r} is never on the contact wire "
                                f"[{lo:g}, {hi:g}) m by the positions used",
                                "positions on the section (check --position/--speed and the units)")
    try:
        summary = summarize(sc, r)
    except ValueError as e:        # e.g. the window holds fewer than 10 samples
        raise EvaluateError(path, None, str(e), "a series that covers the evaluation window") from None
    for k in ("wall_time_s", "mean_iterations_per_step"):
        summary.pop(k, None)
    if not have_uplift:
        summary["max_uplift_at_support_mm"] = None
    summary["source"] = str(path)
    summary["columns"] = {"time": tname, "force": list(force_cols),
                          "position": list(position_cols) if position_cols else None}
    return sc, r, summary, notes


def table_text(summary: dict, n_samples: int) -> str:
    from simulation.summary import statistics_table
    s = dict(summary, wall_time_s=1.0, mean_iterations_per_step=0.0)
    if s["max_uplift_at_support_mm"] is None:
        s["max_uplift_at_support_mm"] = math.nan
    lines = statistics_table(s).splitlines()[:-1]      # the last line is about the run's wall time
    lines.append(f"evaluated {n_samples} samples of {summary['source']}, "
                 f"{summary['simulated_time_s']:.3f} s")
    return "\n".join(lines)


# ============================================================================ command

def _command(args) -> int:
    from . import runner
    from .scenario import load_scenario, scenario_path
    sc = load_scenario(scenario_path(args.scenario))
    out = runner.check_result_dir(Path(args.out)) if args.out else None
    try:
        sc, r, summary, notes = evaluate(args.results, sc, args.time, args.force, args.position, args.speed)
    except EvaluateError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    for n in notes:
        print(f"note: {n}", file=sys.stderr)
    print(json.dumps(summary, indent=2) if args.json else table_text(summary, len(r.t)), flush=True)
    return runner.save_run(out, sc, r, summary, "catenary-cosim evaluate") if out is not None else 0


def add_parser(subparsers) -> None:
    e = subparsers.add_parser("evaluate", help="EN 50318 statistics of a contact-force time series from any "
                                               "tool (CSV, .mat)",
                              description=__doc__, formatter_class=__import__("argparse").RawDescriptionHelpFormatter)
    e.add_argument("results", help="the result file (.csv, .mat)")
    e.add_argument("--scenario", required=True, help="the scenario the series was simulated for (file or bundled name)")
    e.add_argument("--time", default=None, metavar="COL", help="time column (default: time_s, time, Time or t)")
    e.add_argument("--force", action="append", default=None, metavar="COL",
                   help="contact-force column, once per pantograph in the scenario's order")
    e.add_argument("--position", action="append", default=None, metavar="COL",
                   help="position column, once per pantograph (or --speed)")
    e.add_argument("--speed", default=None, metavar="V",
                   help="constant speed instead of positions: km/h, or 300km/h, 83.3m/s")
    e.add_argument("--out", help="folder for summary.json, timeseries.csv and plots")
    e.add_argument("--json", action="store_true", help="print summary.json instead of the table")
    e.set_defaults(func=_command)
