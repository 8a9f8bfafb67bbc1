"""catenary-cosim sweep (issue 14): the sweep file and its checks; real dask processes on
127.0.0.1 — a scheduler and two workers, the embedded LocalCluster; a sweep killed part-way and
resumed; a worker killed mid-case; failing cases recorded.  Every process a test starts is
stopped by it (own process groups, killed in `finally`).

Cases are the droppers paper's model shortened to 2 spans (0.2 s co-simulation, 0.5 s
monolithic per case); the whole file runs in about a minute on 2 cores."""
from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest

from fmu_helpers import short_sweep_base

try:            # the test command installs it (scripts/test: the sweep extra): missing is a failure
    import distributed  # noqa: F401
except ImportError:
    pytest.fail('dask.distributed is not installed: pip install -e ".[sweep]" (scripts/test installs it)',
                pytrace=False)

ROOT = Path(__file__).resolve().parents[1]
SCEN = ROOT / "scenarios"

from scenarios import cli  # noqa: E402
from sweeps import results, spec  # noqa: E402

ENV = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT)] + [p for p in [os.environ.get("PYTHONPATH")] if p]))
CLI = [sys.executable, "-m", "scenarios", "sweep"]


# ---------------------------------------------------------------- helpers
@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """paper_5span_300 shortened to 2 spans, window the middle 60 m, 0.2 s extra time."""
    return short_sweep_base(tmp_path_factory.mktemp("base"))


def write_sweep(d: Path, text: str, name="study.toml") -> Path:
    p = d / name
    p.write_text(text)
    return p


def spawn(cmd, log: Path, env=None):
    fh = open(log, "wb")
    try:
        return subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, env=env or ENV, cwd=ROOT,
                                start_new_session=True)
    finally:
        fh.close()


def stop(p: subprocess.Popen):
    """Stop the process and everything in its process group."""
    for sig, wait in ((signal.SIGTERM, 5), (signal.SIGKILL, 5)):
        try:
            os.killpg(p.pid, sig)
        except ProcessLookupError:
            break
        try:
            p.wait(wait)
        except subprocess.TimeoutExpired:
            continue
        deadline = time.monotonic() + wait
        while time.monotonic() < deadline and group_alive(p.pid):
            time.sleep(0.1)
        if not group_alive(p.pid):
            break


def group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
        return True
    except ProcessLookupError:
        return False
    except PermissionError:
        return True


def run_cli(args, timeout=120):
    """The sweep CLI to its end; on a timeout (or any error) its whole process group is killed."""
    p = subprocess.Popen(CLI + [str(a) for a in args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         env=ENV, cwd=ROOT, start_new_session=True)
    try:
        out, err = p.communicate(timeout=timeout)
    finally:
        stop(p)
    return p.returncode, out, err


def last_line(err: str) -> str:
    lines = [ln for ln in err.replace("\r", "\n").splitlines() if ln.strip() and not ln.startswith("sweep:")]
    return lines[-1] if lines else ""


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def single_run(scenario: Path, mode: str, kappa=None, out=None) -> dict:
    """`catenary-cosim run SCENARIO --json` (the single-run path), its summary."""
    args = ["run", str(scenario), "--mode", mode, "--json"] + (["--kappa", str(kappa)] if kappa is not None else [])
    args += ["--out", str(out)] if out is not None else []
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert cli.main(args) == 0
    return json.loads(buf.getvalue())


def mtimes(out: Path, ids) -> dict:
    return {(i, f.name): f.stat().st_mtime_ns for i in ids for f in (out / "cases" / i).iterdir()}


# ---------------------------------------------------------------- the sweep file
BAD = [
    ('[sweep]\nscenario = "{base}"\n[grid]\n"run.speed_kmh" = []\n', "'run.speed_kmh' = [] is not allowed: a non-empty list"),
    ('[sweep]\nscenario = "{base}"\nmodes = "cosim"\n[grid]\n"run.speed_kmh" = [250.0]\n', "'modes'"),
    ('[sweep]\nscenario = "{base}"\nmode = "fast"\n[grid]\n"run.speed_kmh" = [250.0]\n', "'mode' = 'fast'"),
    ('[sweep]\nscenario = "nowhere_300"\n[grid]\n"run.speed_kmh" = [250.0]\n', "a bundled name"),
    ('[sweep]\nscenario = "{base}"\n[grids]\n"run.speed_kmh" = [250.0]\n', "'grids'"),
    ('[sweep]\nscenario = "{base}"\n', "nothing to vary"),
    ('[sweep]\nscenario = "{base}"\n[grid]\n"catenary.droppers.kapa" = [0.0]\n', "field path 'catenary.droppers.kapa': unknown field 'kapa'"),
    ('[sweep]\nscenario = "{base}"\n[grid]\n"catenery.n_spans" = [2]\n', "unknown table 'catenery'"),
    ('[sweep]\nscenario = "{base}"\n[grid]\n"pantographs[1].static_force" = [100.0]\n', "index 1 out of range"),
    ('[sweep]\nscenario = "{base}"\n[grid]\n"catenary.droppers.kappa" = [0.0, 2.0]\n',
     "study.toml, case 2 (catenary.droppers.kappa = 2.0): field 'catenary.droppers.kappa' = 2.0 is not allowed: a number in [0, 1]"),
    ('[sweep]\nscenario = "{base}"\n[sample]\nn = 4\n"run.speed_kmh" = [300.0, 250.0]\n', "a range [low, high]"),
    ('[sweep]\nscenario = "{base}"\n[sample]\nn = 0\n"run.speed_kmh" = [250.0, 300.0]\n', "'n' = 0"),
    ('[sweep]\nscenario = "{base}"\n[cases]\n"run.speed_kmh" = [250.0, 300.0]\n"run.time_step" = [1e-3]\n', "different lengths"),
    ('[sweep]\nscenario = "{base}"\n[grid]\n"run.speed_kmh" = [250.0]\n[[cases]]\n"run.speed_kmh" = 300.0\n', "once only"),
    ('[sweep\nscenario = "x"\n', "not valid TOML"),
]


@pytest.mark.parametrize("text,expect", BAD, ids=[f"bad{i}" for i in range(len(BAD))])
def test_bad_sweep_file_exit_2_one_line(tmp_path, base, capsys, text, expect):
    f = write_sweep(tmp_path, text.replace("{base}", str(base)))
    out = tmp_path / "out"
    assert cli.main(["sweep", str(f), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: "), err
    assert expect in err, err
    assert not out.exists()                        # nothing done


def test_case_generation(tmp_path, base):
    f = write_sweep(tmp_path, f'''[sweep]
scenario = "{base}"
mode = "monolithic"
[set]
"run.extra_time" = 0.1
[grid]
"catenary.droppers.kappa" = [0.0, 0.01, 0.02]
[[cases]]
"run.speed_kmh" = 250.0
[[cases]]
"run.speed_kmh" = 300.0
"pantographs[0].static_force" = 110.0
''')
    sw = spec.load_sweep(f)
    assert len(sw.cases) == 6 and sw.varied == ["catenary.droppers.kappa", "run.speed_kmh", "pantographs[0].static_force"]
    c = sw.cases[5]
    assert c.data["catenary"]["droppers"]["kappa"] == 0.02 and c.data["pantographs"][0]["static_force"] == 110.0
    assert c.data["run"]["extra_time"] == 0.1 and "pantographs[0].static_force" not in sw.cases[0].inputs
    assert "study.toml, case 6 (" in c.source
    assert len({c.id for c in sw.cases}) == 6
    assert spec.load_sweep(f).cases[3].id == sw.cases[3].id          # content hash: stable
    # the scenario written for each case reads back as the same data
    assert tomllib.loads(results.toml_dumps(c.data)) == c.data
    # Latin hypercube: seeded, one sample per stratum and dimension, within the ranges
    g = write_sweep(tmp_path, f'''[sweep]
scenario = "{base}"
[sample]
method = "lhs"
n = 8
seed = 3
"catenary.contact_wire.tension" = [18000.0, 22000.0]
"run.speed_kmh" = [250.0, 300.0]
"catenary.n_spans" = [2, 3]
''', "lhs.toml")
    s1, s2 = spec.load_sweep(g), spec.load_sweep(g)
    assert [c.inputs for c in s1.cases] == [c.inputs for c in s2.cases] and len(s1.cases) == 8
    t = sorted(c.inputs["catenary.contact_wire.tension"] for c in s1.cases)
    assert [int((x - 18000.0) / 500.0) for x in t] == list(range(8))
    assert {c.inputs["catenary.n_spans"] for c in s1.cases} == {2, 3}


# ---------------------------------------------------------------- a real scheduler and two workers
@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """`dask scheduler` + two `dask worker --nthreads 1` (with nannies) on 127.0.0.1; a worker
    that dies mid-case gets one retry (allowed-failures = 1), then the case is KilledWorker."""
    from distributed import Client
    d = tmp_path_factory.mktemp("cluster")
    sfile = d / "scheduler.json"
    env = dict(ENV, DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES="1")
    procs = []
    try:
        procs.append(spawn([sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", "0",
                            "--no-dashboard", "--dashboard-address", "127.0.0.1:0", "--scheduler-file", str(sfile)], d / "scheduler.log", env))
        deadline = time.monotonic() + 60
        while not sfile.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        addr = json.loads(sfile.read_text())["address"]
        for k in range(2):
            procs.append(spawn([sys.executable, "-m", "dask", "worker", addr, "--nthreads", "1", "--host", "127.0.0.1",
                                "--no-dashboard", "--dashboard-address", "127.0.0.1:0", "--name", f"w{k}"], d / f"worker{k}.log", env))
        with Client(addr, timeout="30s") as c:
            c.wait_for_workers(2, timeout=60)
        yield addr
    finally:
        for p in reversed(procs):
            stop(p)
        assert not any(group_alive(p.pid) for p in procs)


def test_scheduler_six_cases_equal_single_runs(tmp_path, base, cluster):
    f = write_sweep(tmp_path, f'''[sweep]
scenario = "{base}"
mode = "cosim"
[grid]
"catenary.droppers.kappa" = [0.0, 0.01]
"run.speed_kmh" = [250.0, 280.0, 300.0]
''')
    out = tmp_path / "out"
    rc, _, err = run_cli([f, "--out", out, "--scheduler", cluster, "--keep-timeseries"])
    assert rc == 0, err
    assert "6 of 6 cases ok" in last_line(err)
    rows = read_csv(out / "results.csv")
    assert len(rows) == 6 and all(r["status"] == "ok" for r in rows)
    assert len({r["worker"] for r in rows}) == 2                     # both workers took cases
    doc = json.loads((out / "results.json").read_text())
    assert doc["n_ok"] == 6 and doc["n_failed"] == 0
    # one FMU build / load per catenary design and worker, not per case (κ is a parameter)
    assert all(w["fmu_designs"] == 1 for w in doc["run"]["workers"].values())
    for j, r in enumerate(rows):
        kappa, speed = float(r["catenary.droppers.kappa"]), float(r["run.speed_kmh"])
        scen = tmp_path / f"single_{speed:g}.toml"
        scen.write_text(base.read_text().replace("speed_kmh = 300.0 ", f"speed_kmh = {speed!r} "))
        ref = single_run(scen, "cosim", kappa, out=tmp_path / "single" if j == 0 else None)
        if j == 0:                                                    # the same time series, byte for byte
            assert ((tmp_path / "single" / "timeseries.csv").read_bytes()
                    == (out / "cases" / r["case"] / "timeseries.csv").read_bytes())
        mine = json.loads((out / "cases" / r["case"] / "summary.json").read_text())
        assert mine["pantographs"] == ref["pantographs"]             # identical statistics
        assert mine["max_uplift_at_support_mm"] == ref["max_uplift_at_support_mm"]
        for k, v in ref["pantographs"][0].items():
            if k != "name":
                assert float(r[f"p0.{k}"]) == v
        assert (out / "cases" / r["case"] / "timeseries.csv").stat().st_size > 1000
    assert (out / "plots" / "std_force_N_heatmap.png").exists() and (out / "plots" / "mean_force_N.png").exists()
    # rerun: nothing to compute, nothing rewritten
    before = mtimes(out, [r["case"] for r in rows])
    rc, _, err = run_cli([f, "--out", out, "--scheduler", cluster, "--keep-timeseries", "--no-plots"])
    assert rc == 0 and "6 already done, 0 to run" in err
    assert mtimes(out, [r["case"] for r in rows]) == before


def test_failing_cases_recorded(tmp_path, base, cluster):
    f = write_sweep(tmp_path, f'''[sweep]
scenario = "{base}"
mode = "cosim"
on_invalid = "record"
[[cases]]
"run.speed_kmh" = 250.0
[[cases]]
"cosim.max_coupling_iterations" = 1
[[cases]]
"catenary.droppers.kappa" = 1.5
''')
    out = tmp_path / "out"
    rc, _, err = run_cli([f, "--out", out, "--scheduler", cluster, "--no-plots"])
    assert rc == 1
    assert "1 of 3 cases ok, 2 failed" in last_line(err)
    rows = {int(r["index"]): r for r in read_csv(out / "results.csv")}
    assert rows[1]["status"] == "ok"
    assert rows[2]["status"] == "failed" and "did not converge" in rows[2]["message"]
    assert rows[3]["status"] == "failed" and "refused by the scenario checks" in rows[3]["message"]
    assert "'catenary.droppers.kappa' = 1.5" in rows[3]["message"]
    rec = json.loads((out / "cases" / rows[2]["case"] / "result.json").read_text())
    assert rec["status"] == "failed" and "CosimError" in rec["message"]


def test_worker_killed_mid_case(tmp_path, base, cluster):
    """Kill the worker running case K: dask retries K on the other worker; kill that one too:
    K is recorded failed (KilledWorker), never dropped; the sweep goes on; a rerun computes
    only what failed."""
    from distributed import Client
    f = write_sweep(tmp_path, f'''[sweep]
scenario = "{base}"
mode = "monolithic"
[grid]
"run.speed_kmh" = [240.0, 250.0, 260.0, 270.0, 280.0, 290.0, 300.0, 310.0]
''')
    out = tmp_path / "out"
    cases = spec.load_sweep(f).cases
    p = spawn(CLI + [str(f), "--out", str(out), "--scheduler", cluster, "--no-plots", "--no-progress"],
              tmp_path / "sweep.log")
    killed = []
    try:
        with Client(cluster, timeout="30s") as c:
            target = None
            deadline = time.monotonic() + 90
            while len(killed) < 2 and time.monotonic() < deadline:
                proc = c.processing()
                for w, keys in proc.items():
                    ids = [k.split("-")[2] for k in map(str, keys) if k.startswith("sweep-case-")]
                    if target is None and ids:
                        target = ids[0]
                    if target in ids and w not in killed:
                        pid = c.run(os.getpid, workers=[w])[w]
                        os.kill(pid, signal.SIGKILL)                     # the worker process itself
                        killed.append(w)
                        break
                time.sleep(0.02)
            assert len(killed) == 2, "could not catch the case running twice"
        rc = p.wait(120)
    finally:
        stop(p)
    log = (tmp_path / "sweep.log").read_text()
    assert rc == 1, log
    rows = {r["case"]: r for r in read_csv(out / "results.csv")}
    assert len(rows) == 8 and all(r["status"] in ("ok", "failed") for r in rows.values())   # none dropped
    assert rows[target]["status"] == "failed" and "worker" in rows[target]["message"], rows[target]
    failed = [i for i, r in rows.items() if r["status"] == "failed"]
    assert f"{8 - len(failed)} of 8 cases ok, {len(failed)} failed" in log
    ok_ids = [i for i in rows if i not in failed]
    before = mtimes(out, ok_ids)
    with Client(cluster, timeout="30s") as c:                        # the nannies restarted them
        c.wait_for_workers(2, timeout=60)
    rc, _, err = run_cli([f, "--out", out, "--scheduler", cluster, "--no-plots"])
    assert rc == 0, err
    assert f"{8 - len(failed)} already done, {len(failed)} to run" in err
    assert all(r["status"] == "ok" for r in read_csv(out / "results.csv"))
    assert mtimes(out, ok_ids) == before
    assert {c.id for c in cases} == set(rows)


# ---------------------------------------------------------------- the embedded LocalCluster
def test_local_cluster_sigterm_and_resume(tmp_path, base):
    f = write_sweep(tmp_path, f'''[sweep]
scenario = "{base}"
mode = "monolithic"
[grid]
"run.speed_kmh" = [250.0, 270.0, 290.0, 300.0]
"pantographs[0].static_force" = [110.0, 120.0]
''')
    out = tmp_path / "out"
    n = 8
    p = spawn(CLI + [str(f), "--out", str(out), "--workers", "2", "--no-plots"], tmp_path / "sweep.log")
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and len(list(out.glob("cases/*/result.json"))) < 2:
            time.sleep(0.05)
        p.send_signal(signal.SIGTERM)                                # the CLI only
        rc = p.wait(60)
        deadline = time.monotonic() + 20                             # its workers go with it
        while group_alive(p.pid) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not group_alive(p.pid), "LocalCluster workers left running"
    finally:
        stop(p)
    log = (tmp_path / "sweep.log").read_text()
    assert rc == 143, log
    msg = last_line(log)
    assert msg.startswith("interrupted by SIGTERM: ") and "rerun the same command" in msg, log
    done = sorted(d.name for d in out.glob("cases/*") if (d / "result.json").exists())
    assert 2 <= len(done) < n, "the sweep was not interrupted part-way: make the cases slower"
    assert f"{len(done)} of {n} cases finished" in msg
    before = mtimes(out, done)
    rc, _, err = run_cli([f, "--out", out, "--workers", "2", "--no-plots"])
    assert rc == 0, err
    assert f"{len(done)} already done, {n - len(done)} to run" in err
    rows = read_csv(out / "results.csv")
    assert len(rows) == n and all(r["status"] == "ok" for r in rows)
    assert mtimes(out, done) == before                               # finished ones untouched
    ref = single_run(out / "cases" / rows[0]["case"] / "scenario.toml", "monolithic")
    assert json.loads((out / "cases" / rows[0]["case"] / "summary.json").read_text())["pantographs"] == ref["pantographs"]


def test_study_executor_concurrent_futures():
    """The engine as a concurrent.futures executor (for ProcessPoolExecutor callers)."""
    import math
    from concurrent.futures import as_completed
    from sweeps.engine import study_executor
    with study_executor(1) as ex:
        futs = {ex.submit(math.factorial, n): n for n in (5, 10, 20)}
        got = {futs[f]: f.result() for f in as_completed(futs)}
    assert got == {n: math.factorial(n) for n in (5, 10, 20)}
