"""catenary-cosim evaluate: our own timeseries.csv gives our own summary.json back exactly;
the same series as a plain MATLAB .mat, as a Modelica result .mat (Dymola/OpenModelica
layout) and as a CSV of another tool (quoted names, other units, positions from --speed)
gives the same statistics; bad files, columns and units end with exit code 2 and one line."""
from __future__ import annotations

import contextlib
import csv
import io
import json
from pathlib import Path

import numpy as np
import pytest

from scenarios import cli

SCEN = Path(__file__).resolve().parents[1] / "scenarios"
STAT_KEYS = ("scenario", "pantographs", "max_uplift_at_support_mm", "simulated_time_s", "evaluation_window_m",
             "speed_kmh", "kappa", "dropper_law")


@pytest.fixture(scope="module")
def ours(small, tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    with contextlib.redirect_stdout(io.StringIO()):
        assert cli.main(["run", str(small), "--mode", "monolithic", "--out", str(out)]) == 0
    return out


def _evaluate(args, capsys):
    rc = cli.main(["evaluate", *args])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def _columns(path: Path) -> dict[str, np.ndarray]:
    with open(path) as fh:
        rows = list(csv.reader(fh))
    data = np.array([[float(v) for v in r] for r in rows[1:]])
    return {n: data[:, j] for j, n in enumerate(rows[0])}


def test_our_timeseries_gives_our_summary_back_exactly(ours, small, tmp_path, capsys):
    out = tmp_path / "evaluated"
    rc, stdout, err = _evaluate([str(ours / "timeseries.csv"), "--scenario", str(small), "--out", str(out)], capsys)
    assert rc == 0, err
    assert "Mean contact force Fm [N]" in stdout and "evaluated" in stdout
    original = json.loads((ours / "summary.json").read_text())
    got = json.loads((out / "summary.json").read_text())
    for k in STAT_KEYS:
        assert got[k] == original[k], k                       # exactly: every statistic, every digit
    assert got["mode"] == "evaluate" and got["columns"]["force"] == ["pantograph_contact_force_N"]
    assert {p.name for p in out.iterdir()} == {p.name for p in ours.iterdir()}   # summary, series, plots
    # the time series written again is the one read
    a, b = _columns(ours / "timeseries.csv"), _columns(out / "timeseries.csv")
    assert list(a) == list(b)
    for k in a:
        assert np.array_equal(a[k], b[k], equal_nan=True), k


def test_mat_files_and_other_tools_csv(ours, small, tmp_path, capsys):
    from scipy.io import savemat
    original = json.loads((ours / "summary.json").read_text())
    cols = _columns(ours / "timeseries.csv")
    t, F, x = cols["time_s"], cols["pantograph_contact_force_N"], cols["pantograph_x_m"]
    ups = {k: v for k, v in cols.items() if k.startswith("uplift_support_")}

    # plain MATLAB variables
    mat = tmp_path / "plain.mat"
    savemat(mat, {"time": t, "F": F, "x": x, **{k[:-2]: v for k, v in ups.items()}})
    rc, stdout, err = _evaluate([str(mat), "--scenario", str(small), "--force", "F", "--position", "x", "--json"],
                                capsys)
    assert rc == 0, err
    got = json.loads(stdout)
    for k in STAT_KEYS:
        assert got[k] == original[k], k

    # Modelica result format (binTrans), as Dymola and OpenModelica write it
    names = ["Time", "pantograph.F_contact", "pantograph.x"] + [f"catenary.{k[:-2]}" for k in ups]
    width = max(map(len, names))
    padded = [n.ljust(width) for n in names]
    name = np.array(["".join(n[i] for n in padded) for i in range(width)])   # binTrans: a column per name
    data_2 = np.vstack([t, F, x, *ups.values()])
    info = np.array([[0, 1, 0, -1]] + [[2, j + 1, 0, -1] for j in range(1, len(names))]).T
    aclass = np.array([s.ljust(11) for s in ("Atrajectory", "1.1", "", "binTrans")])
    mo = tmp_path / "dsres.mat"
    savemat(mo, {"Aclass": aclass, "name": name, "description": name, "dataInfo": info,
                 "data_1": np.zeros((1, 2)), "data_2": data_2}, format="4")
    rc, stdout, err = _evaluate([str(mo), "--scenario", str(small), "--time", "Time",
                                 "--position", "pantograph.x", "--json"], capsys)
    assert rc == 0, err
    got = json.loads(stdout)
    for k in STAT_KEYS:
        assert got[k] == original[k], k                        # force column found by its name F_contact

    # another tool's CSV: quoted names, ms and kN, no positions (--speed), no uplift
    other = tmp_path / "other.csv"
    with open(other, "w", newline="") as fh:
        w = csv.writer(fh, delimiter=";", quoting=csv.QUOTE_NONNUMERIC)
        w.writerow(["Time [ms]", "F_contact (kN)"])
        for ti, Fi in zip(t, F):
            w.writerow([ti * 1e3, Fi / 1e3])
    rc, stdout, err = _evaluate([str(other), "--scenario", str(small), "--force", "F_contact (kN)",
                                 "--time", "Time [ms]", "--speed", "300km/h", "--json"], capsys)
    assert rc == 0, err
    got = json.loads(stdout)
    assert got["max_uplift_at_support_mm"] is None and "no uplift columns" in err
    for k in ("mean_force_N", "std_force_N", "max_force_N", "min_force_N", "loss_of_contact_percent"):
        assert got["pantographs"][0][k] == pytest.approx(original["pantographs"][0][k], rel=1e-9), k


GOOD = "".join(f"{0.001 * i},120\n" for i in range(20))


@pytest.mark.parametrize("content, args, expected", [
    ("time_s,F\n" + GOOD, ["--force", "G"], "column 'G': not in the file (wanted for the force); allowed: one of: time_s, F"),
    ("time [h],F\n" + GOOD, ["--force", "F"], "column 'time [h]': unit 'h' is not one for a time; allowed: s, ms"),
    ("t,F [lbf]\n" + GOOD, ["--force", "F [lbf]"], "column 'F [lbf]': unit 'lbf' is not one for a force; allowed: N, kN"),
    ("t,F\n" + GOOD + "0.1,abc\n", ["--force", "F"], "column 'F': line 22 has 'abc'; allowed: numbers (nan for no value)"),
    ("t,F\n" + "".join(f"{0.001 * i * i},1\n" for i in range(20)), ["--force", "F"],
     "column 't': the times are not equally spaced"),
    ("t,F\n" + "".join(f"{0.001 * i},120\n" for i in range(20)), ["--force", "F", "--speed", "fast"],
     "--speed: 'fast' is not a speed; allowed: a number > 0 in km/h"),
])
def test_bad_columns_and_units_say_so_in_one_line(small, tmp_path, capsys, content, args, expected):
    f = tmp_path / "bad.csv"
    f.write_text(content)
    rc, stdout, err = _evaluate([str(f), "--scenario", str(small), *args], capsys)
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and expected in lines[0], err
    if not expected.startswith("--speed"):
        assert str(f) in lines[0]


def test_unreadable_mat_and_missing_file(small, tmp_path, capsys):
    bad = tmp_path / "x.mat"
    bad.write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 600)
    rc, _, err = _evaluate([str(bad), "--scenario", str(small)], capsys)
    assert rc == 2 and len(err.strip().splitlines()) == 1 and str(bad) in err
    rc, _, err = _evaluate([str(tmp_path / "none.csv"), "--scenario", str(small)], capsys)
    assert rc == 2 and "no such file" in err


@pytest.mark.parametrize("block", [997, 1 << 22])
def test_chunked_reading_gives_our_summary_back_exactly(ours, small, tmp_path, capsys, monkeypatch, block):
    """The CSV is read in chunks (scenarios.evaluate.BLOCK_BYTES; 997 bytes: lines cut across
    reads, ~200 chunks), through numpy's parser or, for a chunk it does not take, the csv module:
    every variant of our file gives our summary back exactly — CRLF line ends, quoted numbers,
    blank lines, a text column the evaluation does not use."""
    from scenarios import evaluate as E
    monkeypatch.setattr(E, "BLOCK_BYTES", block)
    original = json.loads((ours / "summary.json").read_text())
    lines = (ours / "timeseries.csv").read_text().splitlines()
    variants = {
        "crlf": "\r\n".join(lines) + "\r\n",
        "quoted": "\n".join(",".join(f'"{c}"' for c in ln.split(",")) for ln in lines) + "\n",
        "blank_lines": "\n".join(ln + ("\n" if i % 97 == 5 else "") for i, ln in enumerate(lines)) + "\n\n",
        "text_column": "\n".join(ln + (",note" if i == 0 else f",row {i}; ok") for i, ln in enumerate(lines)),
        "semicolons_no_final_newline": "\n".join(ln.replace(",", ";") for ln in lines),
    }
    for name, text in variants.items():
        f = tmp_path / f"{name}.csv"
        f.write_bytes(text.encode())
        rc, stdout, err = _evaluate([str(f), "--scenario", str(small), "--json"], capsys)
        assert rc == 0, (name, err)
        got = json.loads(stdout)
        for k in STAT_KEYS:
            assert got[k] == original[k], (name, k)


def test_line_numbers_count_blank_lines(small, ours, tmp_path, capsys, monkeypatch):
    from scenarios import evaluate as E
    monkeypatch.setattr(E, "BLOCK_BYTES", 1500)
    lines = (ours / "timeseries.csv").read_text().splitlines()
    j = lines[0].split(",").index("pantograph_contact_force_N")
    row = lines[400].split(",")
    row[j] = "nan"
    lines[400] = ",".join(row)                      # file line 401 before the blank lines
    text = "\n".join(ln + ("\n\n" if i in (3, 200) else "") for i, ln in enumerate(lines)) + "\n"
    f = tmp_path / "blank.csv"
    f.write_text(text)
    rc, _, err = _evaluate([str(f), "--scenario", str(small)], capsys)
    assert rc == 2 and "1 sample not finite, the first at line 405 (nan)" in err, err   # 4 blank lines before it


def test_a_line_of_sections_gives_its_summary_back_exactly(small, tmp_path, capsys):
    """A line of two sections (issue 12): the wire is the whole line [0, length) and the masts are
    the line's, as the run has them — the per-section statistics and σ along the line come back
    exactly (before, the force beyond the first section was dropped as off the wire)."""
    text = small.read_text().replace('local_deflection = "moving-load"', "local_deflection = true")
    line = tmp_path / "line2.toml"
    line.write_text(text + "\n[line]\nsections = 2\n")
    out = tmp_path / "run"
    with contextlib.redirect_stdout(io.StringIO()):
        assert cli.main(["run", str(line), "--mode", "monolithic", "--out", str(out)]) == 0
    original = json.loads((out / "summary.json").read_text())
    rc, stdout, err = _evaluate([str(out / "timeseries.csv"), "--scenario", str(line), "--json"], capsys)
    assert rc == 0, err
    got = json.loads(stdout)
    for k in (*STAT_KEYS, "line"):
        assert got[k] == original[k], k
    assert len(got["line"]["per_section"]) == 2 and got["line"]["per_section"][1]["pantographs"][0] is not None


def test_two_pantographs_give_their_summary_back_exactly(small, tmp_path, capsys):
    """Two pantographs 60 m apart (the trailing one starts off the wire: NaN forces there, ours
    and accepted): both columns of each kind read into (2, n) arrays — the same statistics."""
    text = small.read_text()
    i = text.index("[[pantographs]]")
    pan = text[i:text.index("\n[", i + 1)]            # the pantograph's table, up to the next one
    second = pan.replace('name = "pantograph"', 'name = "trailing"').replace("start_position = 0.0",
                                                                             "start_position = -60.0")
    assert second.count("trailing") == 1 and "-60.0" in second
    text = text.replace(pan, pan + "\n\n" + second)
    dual = tmp_path / "dual3.toml"
    dual.write_text(text)
    out = tmp_path / "run"
    with contextlib.redirect_stdout(io.StringIO()):
        assert cli.main(["run", str(dual), "--mode", "monolithic", "--out", str(out)]) == 0
    original = json.loads((out / "summary.json").read_text())
    rc, stdout, err = _evaluate([str(out / "timeseries.csv"), "--scenario", str(dual), "--json"], capsys)
    assert rc == 0, err
    got = json.loads(stdout)
    for k in STAT_KEYS:
        assert got[k] == original[k], k
    assert [p["name"] for p in got["pantographs"]] == ["pantograph", "trailing"]
