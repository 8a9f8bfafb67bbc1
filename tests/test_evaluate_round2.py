"""Issue 25 (round 2): `catenary-cosim evaluate` refuses what it cannot evaluate honestly —
non-finite samples, time that does not advance, too few samples for the filter, a window the
data do not cover, malformed .mat files, inputs that are not regular files — with exit code 2
and one line, before any work; it reads a CSV in chunks (peak memory a small multiple of the
columns it needs); and every argparse error of every subcommand is one line with exit code 2.
All cases are real processes."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def cli(*args, timeout=60, **kw):
    return subprocess.run([sys.executable, "-m", "scenarios", *map(str, args)], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout, **kw)


def one_error_line(p, code=2) -> str:
    assert p.returncode == code, (p.returncode, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), p.stderr
    return lines[0]


# ============================================================================ argparse: one line

@pytest.mark.parametrize("args, expected", [
    # a bad choice
    (["run", "en50318_300", "--mode", "fast"], "error: option --mode = 'fast' is not allowed: one of 'cosim', 'monolithic'"),
    (["validate", "en50319"], "error: argument model = 'en50319' is not allowed: one of 'en50318'"),
    (["build-fmus", "--fmi", "4"], "error: option --fmi = 4 is not allowed: one of 2, 3"),
    (["study", "kappa", "--algorithm", "RK4"], "error: option --algorithm = 'RK4' is not allowed: one of"),
    (["frobnicate"], "error: argument command = 'frobnicate' is not allowed: one of 'run', 'validate'"),
    # a missing argument
    (["run"], "error: catenary-cosim run: the following arguments are required: scenario"),
    (["evaluate", "x.csv"], "error: catenary-cosim evaluate: the following arguments are required: --scenario"),
    (["sweep"], "error: catenary-cosim sweep: the following arguments are required: spec, --out"),
    (["study"], "error: catenary-cosim study: the following arguments are required: STUDY"),
    ([], "error: catenary-cosim: the following arguments are required: command"),
    (["run", "en50318_300", "--mode"], "error: argument --mode: expected one argument"),
    # an unknown option
    (["run", "en50318_300", "--colour", "red"], "error: catenary-cosim: unrecognized arguments: --colour red"),
    (["evaluate", "x.csv", "--scenario", "en50318_300", "--frobnicate"],
     "error: catenary-cosim: unrecognized arguments: --frobnicate"),
    (["schedule", "en50318_300", "--verbose"], "error: catenary-cosim: unrecognized arguments: --verbose"),
    # a bad type
    (["run", "en50318_300", "--kappa", "lots"], "error: option --kappa = 'lots' is not allowed: a number"),
    (["run", "en50318_300", "--fmi", "two"], "error: option --fmi = 'two' is not allowed: an integer"),
    (["export-ssp", "en50318_300", "--t-end", "soon"], "error: option --t-end = 'soon' is not allowed: a number"),
    (["sweep", "s.toml", "--out", "o", "--workers", "many"], "error: argument --workers: 'many' is not an integer"),
    (["sweep", "s.toml", "--out", "o", "--frobnicate"], "error: catenary-cosim: unrecognized arguments: --frobnicate"),
    (["study", "kappa", "--workers"], "error: argument --workers: expected one argument"),
])
def test_argparse_errors_are_one_line(args, expected):
    line = one_error_line(cli(*args, timeout=30))
    assert line.startswith(expected), line


def test_argparse_echoes_a_huge_value_cut_short():
    line = one_error_line(cli("run", "en50318_300", "--kappa", "x" * 100_000, timeout=30))
    assert line.startswith("error: option --kappa = 'xxx") and "(100002 characters)" in line and len(line) < 400


def test_help_is_unchanged():
    p = cli("run", "--help", timeout=30)
    assert p.returncode == 0 and p.stdout.startswith("usage: catenary-cosim run ") and "--mode" in p.stdout
    p = cli("evaluate", "--help", timeout=30)
    assert p.returncode == 0 and "--scenario" in p.stdout and p.stderr == ""


# ============================================================================ evaluate: the samples

@pytest.fixture(scope="module")
def ours(small, tmp_path_factory):
    """A monolithic run of the small scenario written by `run --out` (the file evaluate gives back exactly)."""
    out = tmp_path_factory.mktemp("run") / "out"
    p = cli("run", small, "--mode", "monolithic", "--out", out, timeout=300)
    assert p.returncode == 0, p.stderr
    return out


def _rows(path: Path):
    lines = path.read_text().splitlines()
    return lines[0].split(","), [ln.split(",") for ln in lines[1:]]


def _write(path: Path, header, rows, newline="\n"):
    path.write_text(newline.join([",".join(header), *(",".join(r) for r in rows)]) + newline)
    return path


def _changed(ours, tmp_path, name, change):
    """Our timeseries.csv with `change(header, rows)` applied."""
    header, rows = _rows(ours / "timeseries.csv")
    change(header, rows)
    return _write(tmp_path / name, header, rows)


def _evaluate_line(small, f, *extra, timeout=60):
    line = one_error_line(cli("evaluate", f, "--scenario", small, *extra, timeout=timeout))
    assert str(f) in line
    return line


def _set(col, rows_, value):
    def change(header, rows):
        j = header.index(col)
        for i in rows_:
            rows[i][j] = value
    return change


@pytest.mark.parametrize("name, change, expected", [
    # issue 25: NaN force samples were counted as 0 N (min 49.2 → 11.4 N)
    ("nan_force", _set("pantograph_contact_force_N", range(300, 340), "nan"),
     "column 'pantograph_contact_force_N': 40 samples not finite, the first at line 302 (nan), where pantograph "
     "'pantograph' is on the contact wire [0, 180) m; allowed: a finite force at every sample on the wire"),
    ("inf_force", _set("pantograph_contact_force_N", [700], "-inf"),
     "column 'pantograph_contact_force_N': 1 sample not finite, the first at line 702 (-inf)"),
    ("empty_force", _set("pantograph_contact_force_N", [5, 6], ""),
     "column 'pantograph_contact_force_N': 2 samples not finite, the first at line 7 (nan)"),
    ("inf_time", _set("time_s", [500], "inf"),
     "column 'time_s': 1 sample not finite, the first at line 502 (inf); allowed: finite times"),
    ("nan_time", _set("time_s", [3, 9], "NaN"), "column 'time_s': 2 samples not finite, the first at line 5 (nan)"),
    ("nan_position", _set("pantograph_x_m", [10], "nan"),
     "column 'pantograph_x_m': 1 sample not finite, the first at line 12 (nan); allowed: finite positions"),
    ("inf_uplift", _set("uplift_support_2_m", [100], "inf"),
     "column 'uplift_support_2_m': 1 sample not finite, the first at line 102 (inf); allowed: finite uplift values"),
    ("time_back", lambda h, r: r.__setitem__(slice(500, 502), [r[501], r[500]]),
     "column 'time_s': the time does not increase at 1 sample, the first at line 503 (1.0 s after 1.002 s); "
     "allowed: increasing times"),
    ("time_stands", _set("time_s", [400], "0.798"),
     "column 'time_s': the time does not increase at 1 sample, the first at line 402 (0.798 s after 0.798 s)"),
    ("time_jumps", _set("time_s", [600], "1.2005"),
     "column 'time_s': the times are not equally spaced (steps 0.0015 … 0.0025 s): 2 samples after a step other "
     "than the first one (0.002 s, by more than 1e-6 of it), the first at line 602 (a step of 0.0025 s)"),
])
def test_bad_samples_are_refused_in_one_line(ours, small, tmp_path, name, change, expected):
    f = _changed(ours, tmp_path, f"{name}.csv", change)
    line = _evaluate_line(small, f)
    assert expected in line, line


def test_nan_force_off_the_wire_is_ours_and_accepted(ours, small, tmp_path):
    """Our own file has NaN at the last sample (x = 180 m, off the wire [0, 180)): not refused;
    a NaN before the pantograph enters the wire neither."""
    def before_the_wire(header, rows):
        rows[0][header.index("pantograph_x_m")] = "-0.1"
        rows[0][header.index("pantograph_contact_force_N")] = "nan"
    f = _changed(ours, tmp_path, "enters.csv", before_the_wire)
    p = cli("evaluate", f, "--scenario", small, "--json")
    assert p.returncode == 0, p.stderr
    assert cli("evaluate", ours / "timeseries.csv", "--scenario", small).returncode == 0


def _series(path: Path, t, force, x, header=("time_s", "pantograph_contact_force_N", "pantograph_x_m")):
    with open(path, "w") as fh:
        fh.write(",".join(header) + "\n")
        for row in zip(t, force, x):
            fh.write(",".join(repr(float(v)) for v in row) + "\n")
    return path


V = 300 / 3.6


def test_sampling_too_coarse_for_the_filter(small, tmp_path):
    t = [0.1 * i for i in range(40)]             # 10 Hz: the 20 Hz low-pass cannot be applied
    f = _series(tmp_path / "coarse.csv", t, [120.0] * 40, [V * ti for ti in t])
    assert ("column 'time_s': a step of 0.1 s samples at 10 Hz, which cannot carry the 20 Hz filter of the "
            "scenario; allowed: a step below 1/(2·20 Hz) = 0.025 s") in _evaluate_line(small, f)


def test_too_few_samples_on_the_wire_for_the_filter(small, tmp_path):
    t = [0.002 * i for i in range(40)]
    f = _series(tmp_path / "few.csv", t, [120.0] * 40, [178.0 + V * ti for ti in t])   # 12 samples before 180 m
    assert ("column 'pantograph_contact_force_N': pantograph 'pantograph' is on the wire for 12 samples; "
            "allowed: at least 16 for the scenario's butter4-zero-phase filter") in _evaluate_line(small, f)


def test_window_outside_the_data(small, tmp_path):
    t = [0.002 * i for i in range(300)]          # 0 … 49.8 m; the window of the 3-span section is 0 … 120 m
    f = _series(tmp_path / "short.csv", t, [120.0] * 300, [V * ti for ti in t])
    assert ("column 'pantograph_x_m': the positions of pantograph 'pantograph' on the wire run 0 … 49.8333 m and "
            "do not cover the evaluation window 0 … 120 m") in _evaluate_line(small, f)
    t = [0.002 * i for i in range(1100)]         # 0 … 183 m, but labelled in mm: 0 … 0.183 m
    f = _series(tmp_path / "mm.csv", t, [120.0] * 1100, [V * ti for ti in t],
                header=("time_s", "pantograph_contact_force_N", "x [mm]"))
    assert ("column 'x [mm]': the positions of pantograph 'pantograph' on the wire run 0 … 0.183167 m and do not "
            "cover the evaluation window 0 … 120 m") in _evaluate_line(small, f, "--position", "x [mm]")


# ============================================================================ evaluate: not a regular file

def test_dev_zero_fifo_folder_socket_refused_before_reading(small, tmp_path):
    import os
    import socket
    import time
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)                              # nobody writes: reading it would wait for ever
    sock_path = tmp_path / "s.csv"
    sock = socket.socket(socket.AF_UNIX)
    sock.bind(str(sock_path))
    try:
        for f, kind in (("/dev/zero", "a character device"), (fifo, "a FIFO (named pipe)"), (tmp_path, "a folder"),
                        (sock_path, "a socket"), (tmp_path / "none.csv", "no such file")):
            t0 = time.perf_counter()
            line = one_error_line(cli("evaluate", f, "--scenario", small, timeout=20))
            assert line.startswith(f"error: {f}: {kind}"), line
            assert time.perf_counter() - t0 < 10.0
    finally:
        sock.close()


def test_a_huge_csv_is_refused_before_it_is_read(small, tmp_path):
    """A 200 GB file (sparse: no disk used) is refused at once, from its size and its first lines."""
    import time
    f = _series(tmp_path / "huge.csv", [0.0, 0.002], [120.0, 120.0], [0.0, 0.2])
    with open(f, "r+b") as fh:
        fh.truncate(200 << 30)
    t0 = time.perf_counter()
    line = _evaluate_line(small, f)
    assert "need about" in line and "more than the memory limit" in line, line
    assert time.perf_counter() - t0 < 10.0


# ============================================================================ evaluate: malformed .mat files

def _modelica(names, data_2, info=None, name=None, aclass=True, fmt="4"):
    import numpy as np
    width = max(map(len, names))
    padded = [n.ljust(width) for n in names]
    d = {"Aclass": np.array([s.ljust(11) for s in ("Atrajectory", "1.1", "", "binTrans")])} if aclass else {}
    d |= {"name": name if name is not None else np.array(["".join(n[i] for n in padded) for i in range(width)]),
         "dataInfo": info if info is not None else np.array([[0, 1, 0, -1]] + [[2, j + 1, 0, -1]
                                                                             for j in range(1, len(names))]).T,
         "data_1": np.zeros((1, 2)), "data_2": data_2}
    return d


MODELICA_NAMES = ["Time", "pantograph.F_contact", "pantograph.x"]


def _good_data():
    import numpy as np
    t = np.arange(1100) * 0.002
    return np.vstack([t, 120.0 + 0 * t, V * t])


@pytest.mark.parametrize("name, make, expected", [
    ("truncated_v5", lambda f: _cut(f, {"time": _good_data()[0], "F": _good_data()[1], "x": _good_data()[2]}, "5"),
     "damaged or truncated (OSError: could not read bytes); allowed: a complete MATLAB 4/5/7 .mat file"),
    ("truncated_modelica", lambda f: _cut(f, _modelica(MODELICA_NAMES, _good_data()), "4", keep=-3000),
     "damaged or truncated (ValueError: Not enough bytes to read matrix 'data_2'"),
    ("text", lambda f: f.write_bytes(b"time,F\n0,1\n" * 50),
     "not a MATLAB file scipy.io.loadmat can read (ValueError: Unknown mat file type"),
    ("random", lambda f: f.write_bytes(bytes(range(256)) * 20), "not a MATLAB file scipy.io.loadmat can read"),
    ("empty", lambda f: f.write_bytes(b""), "not a MATLAB file scipy.io.loadmat can read"),
    ("v73", lambda f: f.write_bytes(b"MATLAB 7.3 MAT-file, Platform: GLNXA64".ljust(116) + bytes(8)
                                    + b"\x00\x02IM" + bytes(400)),
     "a MATLAB v7.3 (HDF5) file, which scipy.io.loadmat cannot read; allowed: MATLAB 4/5/7 files (save with -v7)"),
    ("hdf5", lambda f: f.write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(600)), "a MATLAB v7.3 (HDF5) file"),
    ("no_vectors", lambda f: _save(f, {"a": __import__("numpy").ones((3, 3)), "b": "text"}),
     "no vector variables in the file (a 3×3 double, b 1×4 char)"),
    ("lengths", lambda f: _save(f, {"time": _good_data()[0], "F": _good_data()[1][:-5]}),
     "the vectors differ in length (time: 1100, F: 1095)"),
    ("name_numeric", lambda f: _save(f, _modelica(MODELICA_NAMES, _good_data(), name=__import__("numpy").ones((3, 3))),
                                     "4"), "'name' is a 3×3 double; allowed: a Modelica result file"),
    ("data_2_text", lambda f: _save(f, dict(_modelica(MODELICA_NAMES, _good_data()),
                                            data_2=__import__("numpy").array(["abc", "def"])), "4"),
     "'data_2' is a 2×3 char"),
    ("info_rows", lambda f: _save(f, _modelica(MODELICA_NAMES, _good_data(),
                                               info=__import__("numpy").array([[0, 1, 0, -1], [2, 2, 0, -1]]).T), "4"),
     "dataInfo is 2×4 for 3 names (binTrans)"),
    ("info_column", lambda f: _save(f, _modelica(MODELICA_NAMES, _good_data(), info=__import__("numpy").array(
        [[0, 1, 0, -1], [2, 2, 0, -1], [2, 7, 0, -1]]).T), "4"),
     "dataInfo puts 'pantograph.x' in column 7 of data_2, which has 3 columns"),
    ("info_fraction", lambda f: _save(f, _modelica(MODELICA_NAMES, _good_data(), info=__import__("numpy").array(
        [[0, 1, 0, -1], [2, 2.5, 0, -1], [2, 3, 0, -1]]).T), "4"), "dataInfo holds values that are not integers"),
    ("huge_vector", lambda f: f.write_bytes(__import__("struct").pack("<5i", 0, 1, 2_000_000_000, 0, 2) + b"t\0"
                                            + bytes(100)),
     "about 2000000000 samples of 1 column need about"),
])
def test_malformed_mat_files_in_one_line(small, tmp_path, name, make, expected):
    f = tmp_path / f"{name}.mat"
    make(f)
    extra = ["--force", "t"] if name == "huge_vector" else ["--force", "F", "--time", "time"] \
        if name.startswith(("truncated_v5", "lengths")) else ["--time", "Time", "--position", "pantograph.x"]
    line = _evaluate_line(small, f, *extra)
    assert expected in line, line


def _save(f, d, fmt="5"):
    from scipy.io import savemat
    savemat(f, d, format=fmt)


def _cut(f, d, fmt, keep=None):
    _save(f, d, fmt)
    b = f.read_bytes()
    f.write_bytes(b[:keep if keep is not None else len(b) // 2])


def test_modelica_mat_v5_and_v4_agree(small, tmp_path):
    """The same Modelica result as MATLAB 4 and 5 files: the same statistics (the checks above pass a good file)."""
    import json
    got = []
    for fmt in ("4", "5"):
        f = tmp_path / f"ok{fmt}.mat"
        _save(f, _modelica(MODELICA_NAMES, _good_data()), fmt)
        p = cli("evaluate", f, "--scenario", small, "--time", "Time", "--position", "pantograph.x", "--json")
        assert p.returncode == 0, p.stderr
        got.append(json.loads(p.stdout)["pantographs"])
    assert got[0] == got[1] and got[0][0]["mean_force_N"] == pytest.approx(120.0, rel=1e-9)


# ============================================================================ evaluate: memory

_PEAK = ("import resource, subprocess, sys; p = subprocess.run(sys.argv[1:], capture_output=True, text=True); "
         "print(p.returncode, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss); sys.stderr.write(p.stderr)")


def _peak_rss_mb(args, timeout):
    """Peak RSS [MB] of one child process (measured by a wrapper whose only child it is)."""
    p = subprocess.run([sys.executable, "-c", _PEAK, *map(str, args)], cwd=ROOT, capture_output=True, text=True,
                       timeout=timeout)
    rc, kb = p.stdout.split()
    assert rc == "0", p.stderr
    return int(kb) / 1024


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="ru_maxrss in kB is Linux's")
def test_a_million_row_csv_is_evaluated_in_bounded_memory(tmp_path):
    """10⁶ rows × 3 columns (55 MB of text; 24 MB as float64) of the en50318_300 passage
    sampled at 7.2 µs, every sample on the wire and filtered.  The former reader (every line,
    every cell a Python object) peaked at 744 MB; now ≈ 170 MB, of which ≈ 63 MB are the
    imports (the same child without the file): ≈ 105 MB of work.  Bound on the work: the
    columns and the pre-check's 112 B per sample (136 MB) + 48 MB for the 4 MiB chunks being
    parsed = 184 MB, a margin of ≈ 1.75 over the measured work (and 3.7× below the former)."""
    import numpy as np
    n = 10 ** 6
    t = np.arange(n) * (7.2 / (n - 1))
    force = np.round(120.0 + 30.0 * np.sin(2 * np.pi * 5.0 * t) + np.random.default_rng(1).normal(0.0, 5.0, n), 4)
    x = V * t
    f = tmp_path / "million.csv"
    with open(f, "w") as fh:
        fh.write("time_s,pantograph_contact_force_N,pantograph_x_m\n")
        fh.write("\n".join(map(",".join, zip(map(repr, t.tolist()), map(repr, force.tolist()), map(repr, x.tolist())))))
        fh.write("\n")
    base = _peak_rss_mb([sys.executable, "-c", "import scenarios.cli, scenarios.evaluate, simulation.summary, "
                         "catenary_model.discretise, evaluation.filters, scipy.io"], timeout=60)
    peak = _peak_rss_mb([sys.executable, "-m", "scenarios", "evaluate", f, "--scenario", "en50318_300", "--json"],
                        timeout=300)
    work = peak - base
    assert work < 184.0, (peak, base)
