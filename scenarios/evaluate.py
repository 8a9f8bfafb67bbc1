"""``catenary-cosim evaluate RESULTS --scenario S``: the EN 50318 evaluation of a contact-force
time series from any tool — the same statistics, table, summary.json and plots as ``run``,
with the same filter and window rules (``simulation.summary`` and ``evaluation.statistics``
do the work; this module only reads the file and builds the run's ``RunResult``).

Formats (by the file's suffix); only a regular file is read (a FIFO, a device such as
/dev/zero, a socket or a folder is refused before a byte is read):

* ``.csv`` (or any other text): a header row of column names, then one row per sample;
  the delimiter is ``,``, ``;`` or a tab (what the header uses); names may be quoted.
  Our own ``timeseries.csv``, fmpy's ``write_csv``, OpenModelica's and Dymola's CSV export,
  a spreadsheet's export all have this shape.  Only the columns the evaluation uses are
  read, in chunks of 4 MiB of text, into float64 arrays (peak memory a small multiple of
  those columns; the other columns may hold anything).
* ``.mat`` (``scipy.io.loadmat``, MATLAB 4/5/7 files): the Modelica result format written by
  Dymola and OpenModelica (``Aclass``, ``name``, ``dataInfo``, ``data_2``; a column is a
  variable name such as ``pantograph.F_contact``), or plain MATLAB variables (one column per
  vector variable, all of the same length).  MATLAB v7.3 (HDF5) files are refused with a
  message (save with ``-v7``).  The variables' declared sizes are checked against the memory
  limit before they are loaded, and only the variables needed are loaded.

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

Refused (not skipped): a non-finite time, position or uplift sample, and a non-finite force
sample where the pantograph is on the contact wire — a missing sample has no value the 20 Hz
filter could use, and dropping it would join the samples either side into a series that was
never measured; fill or resample the series first.  Also refused: times that do not increase
or are not equally spaced, a sampling rate not above twice the filter's cut-off, fewer samples
on the wire than the filter needs, an evaluation window the positions do not cover.

Any problem with the file, a column or a unit ends with exit code 2 and one line naming the
file, the column (and the first bad line or sample, with how many) and what is allowed.
"""
from __future__ import annotations

import csv
import json
import math
import os
import re
import stat
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

__all__ = ["EvaluateError", "add_parser", "open_table", "read_table", "evaluate"]

UNITS = {"time": {"s": 1.0, "ms": 1e-3},
         "force": {"N": 1.0, "kN": 1e3},
         "position": {"m": 1.0, "mm": 1e-3, "km": 1e3}}
_ALL_UNITS = {u for table in UNITS.values() for u in table}
TIME_NAMES = ("time_s", "time", "Time", "t")
MIN_SAMPLES = 10                 # as contact_statistics: fewer window samples give no statistics
BLOCK_BYTES = 4 << 20            # CSV text parsed per chunk
MAX_LINE_BYTES = 16 << 20        # one CSV line; a header of ~500 000 variable names fits
# memory per sample and pantograph beyond the columns read (8 B each), for the check before
# reading: the zero-phase filter's Python floats (evaluation.filters, ≈ 56 B), the filtered
# force, its input, the masks.  Measured: 10⁷ rows of 3 columns peak at 1.10 GB = 64 MB of
# imports + 24 B of columns + ≈ 80 B per sample (docs/using-the-fmus.md); 112 B leaves 40 % more
WORK_BYTES_PER_SAMPLE = 112


class EvaluateError(ValueError):
    """A file, column or unit `evaluate` cannot use: one line, file, column, what is allowed."""

    def __init__(self, path, column, problem, allowed):
        col = f": column {column!r}" if column is not None else ""
        super().__init__(f"{path}{col}: {problem}; allowed: {allowed}")


# ============================================================================ reading

def _not_regular(path: Path, mode: int) -> EvaluateError:
    kind = ("a folder" if stat.S_ISDIR(mode) else "a FIFO (named pipe)" if stat.S_ISFIFO(mode)
            else "a character device" if stat.S_ISCHR(mode) else "a block device" if stat.S_ISBLK(mode)
            else "a socket" if stat.S_ISSOCK(mode) else "not a regular file")
    return EvaluateError(path, None, kind, "a regular CSV or .mat file (not a pipe, a device or a folder)")


def _open_regular(path: Path):
    """(binary file, size) of a regular file; anything else is refused before a byte is read:
    a FIFO would wait for a writer, /dev/zero never ends, a folder has no samples.  Checked
    by name, then on the file opened (O_NONBLOCK: a FIFO put there meanwhile does not block)."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise EvaluateError(path, None, "no such file", "an existing CSV or .mat file") from None
    except OSError as e:
        raise EvaluateError(path, None, f"cannot be read ({e.strerror})", "a readable CSV or .mat file") from None
    if not stat.S_ISREG(mode):
        raise _not_regular(path, mode)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
    except OSError as e:
        raise EvaluateError(path, None, f"cannot be opened ({e.strerror})", "a readable CSV or .mat file") from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise _not_regular(path, st.st_mode)
    try:
        os.set_blocking(fd, True)
    except (AttributeError, OSError):
        pass
    return os.fdopen(fd, "rb"), st.st_size


def _first_bad(bad: np.ndarray) -> tuple[int, str]:
    """(index of the first True, 'N samples') of a mask of bad samples."""
    n = int(np.count_nonzero(bad))
    return int(np.argmax(bad)), f"{n} sample{'s' if n != 1 else ''}"


def _non_finite(bad: np.ndarray, values: np.ndarray, where) -> str:
    """'3 samples not finite, the first at line 25 (nan)'."""
    i, count = _first_bad(bad)
    return f"{count} not finite, the first at {where(i)} ({float(values[i])!r})"


class _CsvTable:
    """A CSV file's header, and its columns read on demand: only the ones asked for, in chunks
    of ``BLOCK_BYTES`` (numpy's C parser; a chunk it refuses is read again line by line with
    the csv module, for the exact line and column of the problem — and for what the fast path
    does not take: empty cells (NaN), blank lines, quoted delimiters)."""

    def __init__(self, path: Path, fh, size: int):
        self.path, self.fh, self.size = path, fh, size
        head, eof = b"", False
        while True:
            breaks = [i for i in (head.find(b"\n"), head.find(b"\r")) if i >= 0]
            cut = min(breaks) if breaks else -1
            if cut >= 0 and (cut + 1 < len(head) or eof):
                break
            more = fh.read(BLOCK_BYTES)
            if not more:
                eof = True
                if cut < 0:
                    cut = len(head)
                    break
                continue
            head += more
            if len(head) > MAX_LINE_BYTES:
                raise EvaluateError(path, None, f"the header line is longer than {MAX_LINE_BYTES >> 20} MiB",
                                    "a header row of column names, then one row per sample")
        end = cut + 1 if cut < len(head) else cut
        if head[cut:cut + 2] == b"\r\n":
            end = cut + 2
        self.data_offset = end
        try:
            header = head[:cut].decode("utf-8-sig")
        except UnicodeDecodeError as e:
            raise EvaluateError(path, None, f"not UTF-8 text (byte {e.start})",
                                "a CSV text file or a .mat file") from None
        if not header.strip() and end >= size:
            raise EvaluateError(path, None, "the file is empty", "a header row of column names, then the samples")
        self.delimiter = max((",", ";", "\t"), key=header.count)
        try:
            self.names = [n.strip() for n in next(csv.reader([header], delimiter=self.delimiter), [])]
        except csv.Error as e:
            raise EvaluateError(path, None, f"the header is not a CSV row ({e})",
                                "a header row of column names, then the samples") from None
        names = self.names
        if len(names) < 2:
            raise EvaluateError(path, None, f"the header has {len(names)} column",
                                "a header row with at least a time and a force column, separated by , ; or tab")
        if len(set(names)) != len(names):
            dup = next(n for n in names if names.count(n) > 1)
            raise EvaluateError(path, dup, "the name appears twice in the header", "unique column names")
        self._line_of = [(0, 2)]      # (first row, its line): rows after skipped blank lines

    def where(self, i: int) -> str:
        k = max(j for j, (row, _) in enumerate(self._line_of) if row <= i)
        row, line = self._line_of[k]
        return f"line {line + i - row}"

    def _blocks(self):
        """(text, number of its first line) of whole lines, BLOCK_BYTES at a time."""
        fh, path = self.fh, self.path
        fh.seek(self.data_offset)
        pending, offset, line = b"", self.data_offset, 2
        while True:
            chunk = fh.read(BLOCK_BYTES)
            buf = pending + chunk
            if not chunk:
                cut = len(buf) - 1
            else:
                cut = buf.rfind(b"\n")
                cut = cut if cut >= 0 else buf.rfind(b"\r")
                if cut < 0:
                    if len(buf) > MAX_LINE_BYTES:
                        raise EvaluateError(path, None, f"line {line} is longer than {MAX_LINE_BYTES >> 20} MiB",
                                            "one row of numbers per sample")
                    pending = buf
                    continue
            if cut < 0:
                return
            try:
                text = buf[:cut + 1].decode("utf-8")
            except UnicodeDecodeError as e:
                raise EvaluateError(path, None, f"not UTF-8 text (byte {offset + e.start})",
                                    "a CSV text file or a .mat file") from None
            lines = text.splitlines()
            yield text, lines, line
            line += len(lines)
            offset += cut + 1
            pending = buf[cut + 1:]
            if not chunk:
                return

    def _count_lines(self) -> int:
        """Line breaks after the header (an upper bound of the rows: the arrays' size)."""
        self.fh.seek(self.data_offset)
        lf = cr = 0
        while chunk := self.fh.read(BLOCK_BYTES):
            lf += chunk.count(b"\n")
            cr += chunk.count(b"\r") if not lf else 0
        return (lf or cr) + 1

    def rows_estimate(self) -> int:
        """Rows from the file's size and the first block's line length (no pass over the file:
        a file far too large is refused at once)."""
        self.fh.seek(self.data_offset)
        block = self.fh.read(BLOCK_BYTES)
        breaks = block.count(b"\n") or block.count(b"\r")
        last = max(block.rfind(b"\n"), block.rfind(b"\r")) + 1       # the complete lines' bytes
        per_line = last / breaks if breaks else len(block)
        return int((self.size - self.data_offset) / max(per_line, 1.0)) + 1

    def rows_bound(self) -> int:
        if not hasattr(self, "_rows_bound"):
            self._rows_bound = self._count_lines()
        return self._rows_bound

    def read(self, wanted) -> dict[str, np.ndarray]:
        """{name: float64 values} of the columns ``wanted`` (names of the header)."""
        wanted = list(dict.fromkeys(wanted))
        cols = [self.names.index(w) for w in wanted]
        order = np.argsort(cols)              # loadtxt gives usecols in the file's order
        usecols = [cols[k] for k in order]
        cap = self.rows_bound()
        out = [np.empty(cap) for _ in usecols]
        n = 0
        k_fields = len(self.names)
        for text, lines, first in self._blocks():
            if not lines:
                continue
            a = self._fast(text, lines, usecols, k_fields)
            if a is None:
                a = self._slow(lines, usecols, first, n)
            m = len(a)
            if n + m > cap:                   # the file grew since it was counted
                cap = max(2 * cap, n + m)
                out = [np.concatenate((o[:n], np.empty(cap - n))) for o in out]
            for j, o in enumerate(out):
                o[n:n + m] = a[:, j]
            n += m
        if n == 0:
            raise EvaluateError(self.path, None, "no samples after the header", "one row per sample")
        by_file_order = [o[:n] for o in out]
        return {wanted[order[j]]: by_file_order[j] for j in range(len(order))}

    def _fast(self, text, lines, usecols, k_fields):
        """The chunk through numpy's parser, or None when the slow path must look at it."""
        if text.count(self.delimiter) != len(lines) * (k_fields - 1):
            return None                       # a row of another length, a blank line, a quoted delimiter
        try:
            a = np.loadtxt(lines, delimiter=self.delimiter, quotechar='"', comments=None, usecols=usecols,
                           ndmin=2, dtype=np.float64)
        except ValueError:
            return None
        return a if len(a) == len(lines) else None

    def _slow(self, lines, usecols, first, n0):
        """The chunk line by line (the reader before the chunks: empty cells are NaN, blank
        lines skipped, the first bad line named)."""
        names, path = self.names, self.path
        rows = []
        for k, text in enumerate(lines):
            line = first + k
            try:
                row = next(csv.reader([text], delimiter=self.delimiter), [])    # a row per line
            except csv.Error as e:
                raise EvaluateError(path, None, f"line {line} is not a CSV row ({e})",
                                    "one row of numbers per sample") from None
            if not row or all(not c.strip() for c in row):
                self._line_of.append((n0 + len(rows), line + 1))
                continue
            if len(row) != len(names):
                raise EvaluateError(path, None, f"line {line} has {len(row)} values, the header {len(names)} names",
                                    "one value per column on every line")
            vals = []
            for j in usecols:
                c = row[j]
                try:
                    vals.append(float(c) if c.strip() else math.nan)
                except ValueError:
                    raise EvaluateError(path, names[j], f"line {line} has {c[:80]!r}",
                                        "numbers (nan for no value)") from None
            rows.append(vals)
        return np.array(rows, float).reshape(len(rows), len(usecols))


_NUMERIC_CLASSES = {"double", "single", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64"}
_MODELICA = ("Aclass", "name", "dataInfo", "data_2")


class _MatTable:
    """A .mat file: the variables listed (``scipy.io.whosmat``, headers only), their declared
    sizes checked against the memory limit, then only the variables needed loaded."""

    def __init__(self, path: Path, fh, size: int):
        from scipy.io import whosmat
        self.path, self.fh, self.size = path, fh, size
        magic = fh.read(8)
        fh.seek(512)
        magic512 = fh.read(8)
        fh.seek(0)
        try:
            listed = whosmat(fh, chars_as_strings=False)      # a char matrix's full shape (its size)
        except NotImplementedError:             # scipy: "Please use HDF reader for matlab v7.3 files"
            listed = None
        except Exception as e:                  # scipy raises ValueError, IndexError, OSError... on a damaged file
            if b"\x89HDF\r\n\x1a\n" in (magic, magic512):
                listed = None
            else:
                raise EvaluateError(path, None, f"not a MATLAB file scipy.io.loadmat can read "
                                                f"({type(e).__name__}: {str(e)[:120]})",
                                    "MATLAB 4/5/7 .mat files or CSV") from None
        if listed is None:
            raise EvaluateError(path, None, "a MATLAB v7.3 (HDF5) file, which scipy.io.loadmat cannot read",
                                "MATLAB 4/5/7 files (save with -v7) or CSV")
        self.listed = {name: (tuple(int(d) for d in shape), cls) for name, shape, cls in listed}
        self.modelica = {"name", "dataInfo", "data_2"} <= set(self.listed)
        if self.modelica:
            self._load_modelica()
        else:
            self.names = [k for k, (shape, cls) in self.listed.items()
                          if cls in _NUMERIC_CLASSES and len(shape) == 2 and 1 in shape and math.prod(shape) > 1]
            if not self.names:
                shown = ", ".join(f"{k} {'×'.join(map(str, s))} {c}" for k, (s, c) in list(self.listed.items())[:8])
                raise EvaluateError(path, None, f"no vector variables in the file ({shown or 'no variables'})",
                                    "numeric vectors (one per column, same length) or a Modelica result file "
                                    "(Aclass, name, dataInfo, data_2)")
            lengths = {k: math.prod(self.listed[k][0]) for k in self.names}
            if len(set(lengths.values())) != 1:
                shown = ", ".join(f"{k}: {v}" for k, v in list(lengths.items())[:8])
                raise EvaluateError(path, None, f"the vectors differ in length ({shown})", "vectors of one length")

    def where(self, i: int) -> str:
        return f"sample {i + 1}"

    def rows_bound(self) -> int:
        return self.n_samples if self.modelica else math.prod(self.listed[self.names[0]][0])

    rows_estimate = rows_bound

    def _check_size(self, names) -> None:
        from simulation.budget import _human, default_budget
        declared = sum(8 * math.prod(self.listed[k][0]) for k in names)
        if declared > default_budget():
            raise EvaluateError(self.path, None, f"the variables to load ({', '.join(names)}) declare "
                                f"{_human(declared)}, more than the memory limit {_human(default_budget())} "
                                "(half of the machine's memory)",
                                "a smaller .mat file, or a CSV (read in chunks)")

    def _load(self, names) -> dict:
        from scipy.io import loadmat
        self._check_size(names)
        self.fh.seek(0)
        try:
            m = loadmat(self.fh, variable_names=list(names), chars_as_strings=False)
        except Exception as e:                  # a damaged file: scipy raises OSError, ValueError, MemoryError...
            raise EvaluateError(self.path, None, f"damaged or truncated ({type(e).__name__}: {str(e)[:120]})",
                                "a complete MATLAB 4/5/7 .mat file") from None
        lost = [k for k in names if k not in m]
        if lost:                                # scipy's v4 reader stops silently at a truncation
            raise EvaluateError(self.path, None, f"variable {lost[0]!r} is listed but cannot be read "
                                "(the file is truncated or damaged)", "a complete MATLAB 4/5/7 .mat file")
        return m

    def _load_modelica(self) -> None:
        """Dymola/OpenModelica result format (Aclass 'Atrajectory', 'binNormal' or 'binTrans'):
        the names and where each lives in data_2 (the data themselves when asked for)."""
        path = self.path
        bad = lambda what: EvaluateError(path, None, what, "a Modelica result file: Aclass, name (a character "
                                                           "matrix), dataInfo (an integer matrix, a row of 4 per "
                                                           "variable) and data_2 (a numeric matrix)")
        for k, cls_ok in (("name", {"char"}), ("dataInfo", _NUMERIC_CLASSES), ("data_2", _NUMERIC_CLASSES)):
            shape, cls = self.listed[k]
            if cls not in cls_ok or len(shape) != 2:
                raise bad(f"{k!r} is a {'×'.join(map(str, shape))} {cls}")
        if "Aclass" in self.listed and self.listed["Aclass"][1] != "char":
            raise bad(f"'Aclass' is a {self.listed['Aclass'][1]}")
        m = self._load([k for k in ("Aclass", "name", "dataInfo") if k in self.listed])
        aclass = ["".join(r).strip() for r in np.asarray(m.get("Aclass", np.array([[""]])))] \
            if np.asarray(m.get("Aclass", np.array([[""]]))).ndim == 2 else []
        trans = len(aclass) > 3 and aclass[3] == "binTrans"
        name = np.asarray(m["name"])
        name = name.T if trans else name
        names = ["".join(r).strip() for r in name]
        info = np.asarray(m["dataInfo"])
        info = info.T if trans else info           # one row per variable
        if info.shape[0] != len(names) or info.shape[1] < 2:
            raise bad(f"dataInfo is {info.shape[0]}×{info.shape[1]} for {len(names)} names "
                      f"({'binTrans' if trans else 'binNormal'})")
        if not np.all(np.isfinite(info)) or not np.all(info == np.round(info)):
            raise bad("dataInfo holds values that are not integers")
        dshape = self.listed["data_2"][0]
        n_cols, n_samples = (dshape[0], dshape[1]) if trans else (dshape[1], dshape[0])
        where = {}
        for n, row in zip(names, info):
            table, col = int(row[0]), int(row[1])
            if table == 2 or (table == 0 and col != 0):
                if not 1 <= abs(col) <= n_cols:
                    raise bad(f"dataInfo puts {n!r} in column {col} of data_2, which has {n_cols} columns")
                where[n] = col
        if not where:
            raise bad("no time-varying variables (data_2) found")
        self.trans, self.where_col, self.n_samples = trans, where, n_samples
        self.names = list(where)

    def read(self, wanted) -> dict[str, np.ndarray]:
        wanted = list(dict.fromkeys(wanted))
        if not self.modelica:
            m = self._load(wanted)
            return {k: np.asarray(m[k], float).ravel() for k in wanted}
        data = np.asarray(self._load(["data_2"])["data_2"])
        if data.dtype.kind not in "fiu":
            raise EvaluateError(self.path, None, f"data_2 is of type {data.dtype}", "a numeric data_2 matrix")
        data = data if self.trans else data.T       # one row per column of data_2
        out = {}
        for k in wanted:
            col = self.where_col[k]
            out[k] = math.copysign(1.0, col) * np.asarray(data[abs(col) - 1], float)
        return out


def open_table(path: str | Path):
    """A result file's column names (``.names``) and a reader of the columns needed (``.read``)."""
    path = Path(path)
    fh, size = _open_regular(path)
    try:
        return (_MatTable if path.suffix.lower() == ".mat" else _CsvTable)(path, fh, size)
    except BaseException:
        fh.close()
        raise


def read_table(path: str | Path) -> dict[str, np.ndarray]:
    """Every column of a result file: {name: values}."""
    t = open_table(path)
    with t.fh:
        return t.read(t.names)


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


def _check_name(path, names, name: str, kind: str) -> float:
    """The scale to SI of column ``name`` for a ``kind``; refused if absent or in a unit not allowed."""
    if name not in names:
        shown = ", ".join(names[:25]) + (f", … ({len(names)} in all)" if len(names) > 25 else "")
        raise EvaluateError(path, name, f"not in the file (wanted for the {kind})", f"one of: {shown}")
    unit = _unit_of(name)
    if unit is None:
        return 1.0
    if unit not in UNITS[kind]:
        raise EvaluateError(path, name, f"unit {unit!r} is not one for a {kind}", ", ".join(UNITS[kind]))
    return UNITS[kind][unit]


def _find(names, candidates) -> str | None:
    return next((c for c in candidates if c in names), None)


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


def _filter_min_samples(kind: str) -> int:
    """Samples the filter needs: the zero-phase Butterworth pads 3·(2·sections + 1) samples at
    each end, as scipy's sosfiltfilt (evaluation.filters.zero_phase), and needs more than that."""
    sections = {"butter4-zero-phase": 2, "butter2-zero-phase": 1}.get(kind)
    return 3 * (2 * sections + 1) + 1 if sections else 2


def _check_time(path, name, t, where) -> float:
    """The sampling step of a time column: finite, increasing, equally spaced (to 1e-6 of a step)."""
    bad = ~np.isfinite(t)
    if bad.any():
        raise EvaluateError(path, name, _non_finite(bad, t, where), "finite times")
    if len(t) < 2:
        raise EvaluateError(path, name, f"{len(t)} sample", f"at least {MIN_SAMPLES} samples")
    dt = np.diff(t)
    bad = dt <= 0.0
    if bad.any():
        i, count = _first_bad(bad)
        raise EvaluateError(path, name, f"the time does not increase at {count}, the first at {where(i + 1)} "
                            f"({float(t[i + 1])!r} s after {float(t[i])!r} s)",
                            "increasing times, one sample per fixed step")
    bad = np.abs(dt - dt[0]) > 1e-6 * dt[0]
    if bad.any():
        i, count = _first_bad(bad)
        raise EvaluateError(path, name, f"the times are not equally spaced (steps {dt.min():.6g} … "
                            f"{dt.max():.6g} s): {count} after a step other than the first one ({dt[0]:.9g} s, "
                            f"by more than 1e-6 of it), the first at {where(i + 1)} (a step of {dt[i]:.9g} s)",
                            "one sample per fixed step (the 20 Hz filter needs a uniform sampling; "
                            "resample the series first)")
    return float(t[1] - t[0])          # the step the filter uses (evaluation.statistics.filtered_force)


def _check_finite(path, name, v, where, what) -> None:
    bad = ~np.isfinite(v)
    if bad.any():
        raise EvaluateError(path, name, _non_finite(bad, v, where), what)


def evaluate(path: str | Path, sc, time_col: str | None = None, force_cols=None, position_cols=None,
             speed: str | None = None):
    """(scenario as evaluated, RunResult, summary, notes) of a result file."""
    path = Path(path)
    table = open_table(path)
    with table.fh:
        return _evaluate(table, path, sc, time_col, force_cols, position_cols, speed)


def _evaluate(table, path, sc, time_col, force_cols, position_cols, speed):
    from numerics.kinematics import on_line
    from numerics.run_result import RunResult
    from simulation.budget import _human, default_budget
    from simulation.summary import summarize

    names_in_file = table.names
    names = [p.design.name for p in sc.pantographs]
    P = len(names)
    notes = []

    # ------------------------------------------------------------ the columns, from the names alone
    tname = time_col or _find(names_in_file, TIME_NAMES) or next(
        (c for c in names_in_file if _UNIT_RE.match(c) and _UNIT_RE.match(c).group(1) in TIME_NAMES), None)
    if tname is None:
        raise EvaluateError(path, None, "no time column found (give --time)",
                            f"a column named one of {list(TIME_NAMES)} or --time COL")
    scale = {tname: _check_name(path, names_in_file, tname, "time")}

    if force_cols is None:
        force_cols = [f"{n}_contact_force_N" for n in names]
        if not all(c in names_in_file for c in force_cols):
            ends = [c for c in names_in_file
                    if c.endswith("F_contact") or re.sub(r"\s*[\[(].*$", "", c).endswith("F_contact")]
            if P == 1 and len(ends) == 1:
                force_cols = ends
            else:
                missing = next(c for c in force_cols if c not in names_in_file)
                raise EvaluateError(path, missing, "not in the file (the contact force of a pantograph)",
                                    "--force COL once per pantograph of the scenario, in its order")
    if len(force_cols) != P:
        raise EvaluateError(path, None, f"{len(force_cols)} --force columns for {P} pantographs",
                            f"one --force per pantograph of the scenario ({', '.join(names)})")
    for c in force_cols:
        scale[c] = _check_name(path, names_in_file, c, "force")

    if speed is not None and position_cols is not None:
        raise EvaluateError("--speed", None, "given with --position", "either --position COL or --speed V")
    v = _parse_speed(speed) if speed is not None else None
    if v is None:
        if position_cols is None:
            cand = [f"{n}_x_m" for n in names]
            position_cols = cand if all(c in names_in_file for c in cand) else None
        if position_cols is not None:
            if len(position_cols) != P:
                raise EvaluateError(path, None, f"{len(position_cols)} --position columns for {P} pantographs",
                                    "one --position per pantograph of the scenario, in its order")
            for c in position_cols:
                scale[c] = _check_name(path, names_in_file, c, "position")

    support_x, (lo, hi) = _line_extent(sc)
    S = len(support_x)
    up_cols = []
    for k in range(1, S + 1):
        exact = f"uplift_support_{k}_m"
        up_cols.append(exact if exact in names_in_file else
                       next((c for c in names_in_file if c.endswith(f"uplift_support_{k}")), None))
    have_uplift = S > 0 and all(c is not None for c in up_cols)
    if have_uplift:
        for c in up_cols:
            scale[c] = _check_name(path, names_in_file, c, "position")
    optional = {}
    for suffix in ("z_head_m", "z_wire_m"):
        cols = [f"{n}_{suffix}" for n in names]
        if all(c in names_in_file for c in cols):
            optional[suffix] = cols
            for c in cols:
                scale[c] = _check_name(path, names_in_file, c, "position")

    # ------------------------------------------------------------ memory, before reading
    for rows_of in (table.rows_estimate, table.rows_bound):      # at once, then after counting the lines
        n_rows = rows_of()
        need = n_rows * (8 * len(scale) + P * WORK_BYTES_PER_SAMPLE)
        if need > default_budget():
            cols = f"{len(scale)} column{'s' if len(scale) != 1 else ''}"
            raise EvaluateError(path, None, f"about {n_rows} samples of {cols} need about {_human(need)} to "
                                f"evaluate, more than the memory limit {_human(default_budget())} "
                                "(half of the machine's memory)", "a shorter series (split the file)")
    data = table.read(list(scale))
    uses = {}
    for c in [tname, *force_cols, *(position_cols or ()), *(up_cols if have_uplift else ()),
              *(c for cols in optional.values() for c in cols)]:
        uses[c] = uses.get(c, 0) + 1
    for c, a in data.items():
        if scale[c] != 1.0:
            a *= scale[c]                    # in place: the same product as values * scale

    def rows(cols):
        """(len(cols), n) of the columns; each column is let go once its last user has it
        (one pantograph: a view of the column, nothing copied)."""
        if len(cols) == 1 and uses[cols[0]] == 1:
            uses[cols[0]] = 0
            return data.pop(cols[0])[None, :]
        m = np.empty((len(cols), len(t)))
        for j, c in enumerate(cols):
            m[j] = data[c]
            uses[c] -= 1
            if uses[c] == 0:
                del data[c]
        return m

    # ------------------------------------------------------------ the samples
    uses[tname] -= 1
    t = data[tname].copy() if uses[tname] else data.pop(tname)    # a copy when another role uses it too
    dt = _check_time(path, tname, t, table.where)
    cutoff, kind = sc.evaluation.cutoff_hz, sc.evaluation.filter
    if kind != "none" and not cutoff < 0.5 / dt:
        raise EvaluateError(path, tname, f"a step of {dt:.6g} s samples at {1 / dt:.6g} Hz, which cannot carry "
                            f"the {cutoff:g} Hz filter of the scenario",
                            f"a step below 1/(2·{cutoff:g} Hz) = {0.5 / cutoff:.6g} s")
    n = len(t)
    if v is not None:
        sc = replace(sc, run=replace(sc.run, speed=v, speed_profile=None))
        x = np.empty((P, n))
        for J, p in enumerate(sc.pantographs):
            np.multiply(v, t, out=x[J])
            x[J] += p.start_position                  # Motion.position: x0 + v t
        notes.append(f"positions: x0 + {v:g} m/s · t")
    elif position_cols is not None:
        x = rows(position_cols)
        for J, c in enumerate(position_cols):
            _check_finite(path, c, x[J], table.where, "finite positions")
    else:
        from simulation.case import motions
        x = np.empty((P, n))
        for J, m in enumerate(motions(sc)):
            if m.profile is None:
                np.multiply(m.speed, t, out=x[J])
                x[J] += m.x0                          # Motion.position: x0 + v t
            else:
                x[J] = np.fromiter((m.position(float(ti)) for ti in t), float, n)
        notes.append("positions: the scenario's kinematics (no position column)")

    force = rows(force_cols)
    for J, c in enumerate(force_cols):
        on = on_line(x[J], lo, hi)
        bad = ~np.isfinite(force[J])
        bad &= on
        if bad.any():
            raise EvaluateError(path, c, f"{_non_finite(bad, force[J], table.where)}, where pantograph "
                                f"{names[J]!r} is on the contact wire [{lo:g}, {hi:g}) m",
                                "a finite force at every sample on the wire (NaN only off the wire: "
                                "fill or resample the series first)")
        np.invert(on, out=on)
        force[J, on] = np.nan                         # off the wire there is no contact (the master's rule)
        del on, bad

    if have_uplift:
        uplift = rows(up_cols)
        for k, c in enumerate(up_cols):
            _check_finite(path, c, uplift[k], table.where, "finite uplift values")
        uplift_max = np.max(uplift, axis=1)           # the same maxima as over the series
    else:
        uplift = np.broadcast_to(np.nan, (S, n))      # no memory: written as empty columns by --out
        uplift_max = np.full(S, np.nan)
        notes.append("no uplift columns: max_uplift_at_support_mm is not evaluated")
    z = {suffix: rows(optional[suffix]) if suffix in optional else np.broadcast_to(np.nan, (P, n))
         for suffix in ("z_head_m", "z_wire_m")}
    data.clear()

    # ------------------------------------------------------------ filter and window
    win = _window(sc)
    need_n = _filter_min_samples(kind)
    for J, nm in enumerate(names):
        on = np.isfinite(force[J])
        n_on = int(np.count_nonzero(on))
        if n_on == 0:
            raise EvaluateError(path, force_cols[J], f"pantograph {nm!r} is never on the contact wire "
                                f"[{lo:g}, {hi:g}) m by the positions used",
                                "positions on the section (check --position/--speed and the units)")
        first, last = int(np.argmax(on)), n - 1 - int(np.argmax(on[::-1]))
        if last - first + 1 < need_n:                 # the filtered stretch (filtered_force)
            raise EvaluateError(path, force_cols[J], f"pantograph {nm!r} is on the wire for {last - first + 1} "
                                f"samples", f"at least {need_n} for the scenario's {kind} filter")
        x_lo = float(np.min(x[J], where=on, initial=np.inf))
        x_hi = float(np.max(x[J], where=on, initial=-np.inf))
        step = (x_hi - x_lo) / max(n_on - 1, 1)       # the mean travel per sample
        if x_lo > win[0] + 2 * step or x_hi < win[1] - 2 * step:
            raise EvaluateError(path, position_cols[J] if position_cols else None,
                                f"the positions of pantograph {nm!r} on the wire run {x_lo:.6g} … {x_hi:.6g} m "
                                f"and do not cover the evaluation window {win[0]:g} … {win[1]:g} m",
                                "a series over the whole evaluation window (check the positions, --speed "
                                "and the units)")
        del on

    r = RunResult(mode="evaluate", t=t, x=x, force=force, z_head=z["z_head_m"], z_wire=z["z_wire_m"],
                  uplift=uplift, support_x=support_x, iterations=np.broadcast_to(np.int64(0), (n,)),
                  wall_time=0.0, details={"source": str(path)}, uplift_max=uplift_max)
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


def _line_extent(sc):
    """(interior supports, [start, end) of the contact wire) as the run has them: a section's
    discretised wire, or for a line of sections (issue 12) the whole line in line coordinates
    (catenary_model.window.simulate_line: on the line while 0 ≤ x < length)."""
    from simulation.case import is_line, line_design
    if is_line(sc):
        line = line_design(sc)
        return line.support_positions_array[1:-1].copy(), (0.0, float(line.length))
    from catenary_model.discretise import discretise
    system = discretise(sc.catenary)
    return system.support_x, (float(system.wire_x[0]), float(system.wire_x[-1]))


def _window(sc):
    from simulation.case import evaluation_window
    return evaluation_window(sc)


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


# what `catenary-cosim evaluate --help` says (the module docstring is for readers of the code)
DESCRIPTION = """\
Evaluate a contact-force time series from any tool (fmusim, OpenModelica, Dymola, a
spreadsheet, our own timeseries.csv) as `catenary-cosim run` does: the same 20 Hz filter,
evaluation window and EN 50318 statistics, the table (or --json), and with --out the
summary.json, timeseries.csv and plots.

Files: .csv (a header row of column names, then one row per sample; delimiter , ; or tab)
or .mat (the Modelica result format of Dymola and OpenModelica, or plain MATLAB vectors;
not MATLAB v7.3 - save with -v7).

Columns are found by name unless given: time time_s, time, Time or t; force
<pantograph>_contact_force_N (one pantograph: any name ending in F_contact); position
<pantograph>_x_m, else --speed, else the scenario's own motion; the uplift at the supports
from uplift_support_K_m when all are there.  A unit may follow a name as "name [unit]",
"name (unit)" or "_unit": s, ms, N, kN, m, mm, km; without one, SI.

Refused, with exit code 2 and one line naming the file, the column and the first bad
sample: non-finite samples (a force only where the pantograph is on the wire), times that do
not increase or are not equally spaced, a sampling too coarse for the filter, too few
samples, a window the positions do not cover.

Example:
  catenary-cosim evaluate out/timeseries.csv --scenario en50318_300
"""


def add_parser(subparsers) -> None:
    e = subparsers.add_parser("evaluate", help="EN 50318 statistics of a contact-force time series from any "
                                               "tool (CSV, .mat)",
                              description=DESCRIPTION, formatter_class=__import__("argparse").RawDescriptionHelpFormatter)
    e.add_argument("results", metavar="RESULTS", help="the result file (.csv, or .mat)")
    e.add_argument("--scenario", required=True, metavar="SCENARIO",
                   help="the scenario the series was simulated for: its pantographs, line, evaluation window "
                        "and filter (a file or a bundled name; required)")
    e.add_argument("--time", default=None, metavar="COL", help="time column (default: the first of time_s, time, Time, t)")
    e.add_argument("--force", action="append", default=None, metavar="COL",
                   help="contact-force column, once per pantograph in the scenario's order (default: "
                        "<name>_contact_force_N, or for one pantograph a name ending in F_contact)")
    e.add_argument("--position", action="append", default=None, metavar="COL",
                   help="position column, once per pantograph (default: <name>_x_m, else --speed, else the "
                        "scenario's own motion)")
    e.add_argument("--speed", default=None, metavar="V",
                   help="constant speed instead of positions, x = start + V t: a number in km/h, or with its "
                        "unit, 300km/h or 83.3m/s (default: none)")
    e.add_argument("--out", metavar="DIR",
                   help="folder for summary.json, timeseries.csv and plots, written whole or not at all "
                        "(default: none, only the table is printed)")
    e.add_argument("--json", action="store_true", help="print summary.json instead of the table")
    e.set_defaults(func=_command)
