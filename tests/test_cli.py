"""catenary-cosim CLI: run (monolithic) → summary.json + timeseries.csv; schedule."""
import csv
import json
import math
from pathlib import Path

import pytest

from scenarios import cli

SCEN = Path(__file__).resolve().parents[1] / "scenarios"

SUMMARY_KEYS = {"scenario", "mode", "pantographs", "max_uplift_at_support_mm", "simulated_time_s",
                "wall_time_s", "mean_iterations_per_step"}
PANTOGRAPH_KEYS = {"name", "mean_force_N", "std_force_N", "stat_max_N", "stat_min_N", "max_force_N",
                   "min_force_N", "loss_of_contact_percent"}


@pytest.fixture(scope="module")
def run_json(small, tmp_path_factory):
    out = tmp_path_factory.mktemp("out")
    import contextlib, io
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = cli.main(["run", str(small), "--mode", "monolithic", "--out", str(out), "--json"])
    return rc, buf.getvalue(), out


def test_run_writes_summary_with_documented_keys(run_json):
    rc, stdout, out = run_json
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    assert json.loads(stdout) == summary                 # --json prints the same document
    assert SUMMARY_KEYS <= set(summary)
    assert summary["scenario"] == "small3" and summary["mode"] == "monolithic"
    assert len(summary["pantographs"]) == 1
    p = summary["pantographs"][0]
    assert PANTOGRAPH_KEYS <= set(p)
    assert p["name"] == "pantograph"
    for k in PANTOGRAPH_KEYS - {"name"}:
        assert isinstance(p[k], float) and math.isfinite(p[k]), k
    assert p["min_force_N"] <= p["mean_force_N"] <= p["max_force_N"]
    assert 100 < p["mean_force_N"] < 130                     # ≈ static force 120 N
    assert summary["simulated_time_s"] == pytest.approx(180 / (300 / 3.6), abs=1.5e-3)
    assert summary["wall_time_s"] > 0
    assert 1.0 <= summary["mean_iterations_per_step"] <= 3.0  # MK: 1-2 solves per step
    # Measured: 68.368 mm here (1 m elements), 68.737 mm on 0.5 m elements (the mesh-converged
    # value; MI and MK agree to 1e-5 mm): 1 mm is 2.7× the discretisation error of this mesh.
    assert summary["max_uplift_at_support_mm"] == pytest.approx(68.74, abs=1.0)


def test_run_writes_timeseries(run_json):
    _, _, out = run_json
    with open(out / "timeseries.csv") as fh:
        rows = list(csv.reader(fh))
    head = rows[0]
    assert head[0] == "time_s"
    for col in ("pantograph_x_m", "pantograph_contact_force_N", "pantograph_z_head_m",
                "pantograph_z_wire_m", "uplift_support_1_m", "uplift_support_2_m"):
        assert col in head
    assert len(rows) - 1 == round(180 / (300 / 3.6) / 2e-3) + 1       # every step (2 ms) incl. t = 0
    first = dict(zip(head, map(float, rows[1])))
    # at the anchor the wire cannot move (the moving-load kernel falls to 0 there): F(0) = F_s
    assert first["time_s"] == 0.0 and first["pantograph_contact_force_N"] == pytest.approx(120.0)
    last = dict(zip(head, map(float, rows[-1])))
    assert last["time_s"] == pytest.approx(2.16, abs=1e-9)


def test_run_table_output(small, capsys):
    assert cli.main(["run", str(small), "--mode", "monolithic", "--algorithm", "MI"]) == 0
    out = capsys.readouterr().out
    assert "Mean contact force Fm [N]" in out and "Max uplift at support [mm]" in out
    assert "iterations/step" in out


def test_schedule_prints_table(capsys):
    assert cli.main(["schedule", "en50318_300"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "Dropper schedule of en50318_300"
    assert "length [m]" in out[1] and "R0 [N]" in out[1]
    rows = [l.split() for l in out[2:92]]
    assert len(rows) == 90 and rows[0][:3] == ["1", "1", "4.500"] and rows[-1][:2] == ["90", "10"]
    assert float(rows[0][4]) == pytest.approx(72.01, abs=0.01)     # 1.35·9.81·(4.5+6.375)/2
    assert float(rows[1][4]) == pytest.approx(84.43, abs=0.01)     # 1.35·9.81·6.375
    assert any(l.startswith("messenger sag per span [m]: 0.6677") for l in out)
    assert any(l.startswith("total weight carried [N]: 14332.41") for l in out)
