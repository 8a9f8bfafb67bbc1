"""catenary-cosim sweep, issue 25: bounded work and refusals before work, as real processes.

* limits of simulation.budget (cases counted before any is generated, [sample] n, --workers
  against the cores, speed-profile points and speeds): exit 2, one line, fast, nothing written;
* a sweep file that is a folder, /dev/zero, or nested too deeply; a base scenario that is
  binary or nested too deeply; ``--scheduler garbage://::``: the same;
* SIGTERM / SIGINT end a local sweep (2 workers on 127.0.0.1) within seconds with exit 143 /
  130 and one line, and leave no process behind — after cases started and during the
  cluster's start;
* a damaged result.json / summary.json in a results folder: the resume names the file and
  runs that case again; the other cases are left untouched.

Every process a test starts is stopped by it (own process group, killed in ``finally``)."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fmu_helpers import short_sweep_base

ROOT = Path(__file__).resolve().parents[1]
SCEN = ROOT / "scenarios"

from simulation import budget  # noqa: E402

ENV = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT)] + [p for p in [os.environ.get("PYTHONPATH")] if p]))
SWEEP = [sys.executable, "-m", "scenarios", "sweep"]
# a refusal before work: the process start, imports and the base scenario's checks, on a shared
# 2-core machine (≈ 0.3-1 s measured idle); the bound only catches work that was started
REFUSAL_S = 10.0


def run_cli(args, timeout=60):
    p = subprocess.Popen([str(a) for a in args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         env=ENV, cwd=ROOT, start_new_session=True)
    t0 = time.monotonic()
    try:
        out, err = p.communicate(timeout=timeout)
    finally:
        kill_group(p)
    return p.returncode, out, err, time.monotonic() - t0


def kill_group(p):
    try:
        os.killpg(p.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    try:
        p.wait(10)
    except subprocess.TimeoutExpired:
        pass


def group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
        return True
    except ProcessLookupError:
        return False
    except PermissionError:
        return True


def assert_refused(rc, err, elapsed, *expect):
    assert rc == 2, err
    assert err.count("\n") == 1 and err.startswith("error: "), err
    for e in expect:
        assert e in err, err
    assert elapsed < REFUSAL_S, f"{elapsed:.1f} s: work was started before the refusal"


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """paper_5span_300 shortened to 2 spans (as tests/test_sweep.py): ≈ 0.5 s per monolithic case."""
    return short_sweep_base(tmp_path_factory.mktemp("base"))


def values(n, start, step):
    return "[" + ", ".join(repr(start + i * step) for i in range(n)) + "]"


# ---------------------------------------------------------------- limits (simulation.budget)
def test_grid_product_refused_before_expansion(tmp_path):
    """3 fields × 100 values = 10⁶ cases: refused at once (it used to expand for > 10 min, 2.8 GB)."""
    f = tmp_path / "big.toml"
    f.write_text('[sweep]\nscenario = "en50318_300"\n[grid]\n'
                 f'"run.speed_kmh" = {values(100, 200.0, 1.0)}\n'
                 f'"pantographs[0].static_force" = {values(100, 100.0, 0.1)}\n'
                 f'"catenary.droppers.kappa" = {values(100, 0.0, 0.001)}\n')
    out = tmp_path / "out"
    rc, _, err, dt = run_cli(SWEEP + [f, "--out", out])
    assert_refused(rc, err, dt, "the number of cases = 1000000", "100 × 100 × 100", f"at most {budget.MAX_SWEEP_CASES}")
    assert not out.exists()


def test_blocks_product_refused(tmp_path):
    """grid × sample: the product of the blocks' sizes counts (400 × 300 = 120 000 > 100 000)."""
    f = tmp_path / "mixed.toml"
    f.write_text('[sweep]\nscenario = "en50318_300"\n[grid]\n'
                 f'"run.speed_kmh" = {values(20, 200.0, 1.0)}\n"pantographs[0].static_force" = {values(20, 100.0, 0.1)}\n'
                 '[sample]\nn = 300\n"catenary.droppers.kappa" = [0.0, 0.05]\n')
    rc, _, err, dt = run_cli(SWEEP + [f, "--out", tmp_path / "out"])
    assert_refused(rc, err, dt, "the number of cases = 120000", "400 ([grid]) × 300 ([sample])")


def test_sample_n_refused(tmp_path):
    f = tmp_path / "sample.toml"
    f.write_text('[sweep]\nscenario = "en50318_300"\n[sample]\nn = 1000000\n"catenary.droppers.kappa" = [0.0, 0.05]\n')
    rc, _, err, dt = run_cli(SWEEP + [f, "--out", tmp_path / "out"])
    assert_refused(rc, err, dt, "'n' = 1000000 is not allowed", f"[1, {budget.MAX_SWEEP_CASES}]")


def test_limit_itself_is_accepted(tmp_path, base):
    """The limit is a bound, not a typo trap: exactly MAX_SWEEP_CASES cases are counted as allowed
    (checked without generating them: the count is refused or passed before any case exists)."""
    from sweeps import spec
    assert budget.check_sweep_cases(budget.MAX_SWEEP_CASES) is None
    assert budget.check_sweep_cases(budget.MAX_SWEEP_CASES + 1) is not None
    with pytest.raises(spec.SweepError, match="the number of cases = 100001"):
        spec._count_cases("x.toml", [("grid", ["a"], 100001, [[0] * 100001])])


def test_workers_above_cores_refused(tmp_path, base):
    f = tmp_path / "s.toml"
    f.write_text(f'[sweep]\nscenario = "{base}"\nmode = "monolithic"\n[grid]\n"run.speed_kmh" = [250.0]\n')
    cores = budget.machine_cores()
    out = tmp_path / "out"
    rc, _, err, dt = run_cli(SWEEP + [f, "--out", out, "--workers", cores + 1])
    assert_refused(rc, err, dt, f"option '--workers' = {cores + 1} is not allowed", f"at most {cores}", "--oversubscribe")
    most = min(budget.OVERSUBSCRIBE_FACTOR * cores, budget.default_budget() // budget.WORKER_MEMORY_BYTES)
    rc, _, err, dt = run_cli(SWEEP + [f, "--out", out, "--workers", most + 1, "--oversubscribe"])
    assert_refused(rc, err, dt, f"option '--workers' = {most + 1} is not allowed", f"at most {most} with --oversubscribe")
    assert not out.exists()


def profile_scenario(tmp_path, profile: str) -> Path:
    text = (SCEN / "paper_5span_300.toml").read_text().replace(
        "speed_kmh = 300.0", f"speed_kmh = 300.0\nspeed_profile_kmh = {profile}", 1)
    f = tmp_path / "profile.toml"
    f.write_text(text)
    return f


def test_speed_profile_points_and_speeds_bounded(tmp_path):
    """run.speed_profile_kmh: at most MAX_SPEED_PROFILE_POINTS points, speeds ≤ 1000 km/h as speed_kmh."""
    n = budget.MAX_SPEED_PROFILE_POINTS + 1
    f = profile_scenario(tmp_path, "[" + ", ".join(f"[{i * 0.01:.2f}, 300.0]" for i in range(n)) + "]")
    rc, _, err, dt = run_cli([sys.executable, "-m", "scenarios", "run", f, "--mode", "monolithic"])
    assert_refused(rc, err, dt, "run.speed_profile_kmh", f"{n} points", f"at most {n - 1}")
    f = profile_scenario(tmp_path, "[[0.0, 300.0], [1.0, 1e6]]")
    rc, _, err, dt = run_cli([sys.executable, "-m", "scenarios", "run", f, "--mode", "monolithic"])
    assert_refused(rc, err, dt, "run.speed_profile_kmh", "1000 km/h")


# ---------------------------------------------------------------- bad files and options
def deep(n: int) -> str:
    return "[" * n + "]" * n


BAD_FILES = {
    "folder": lambda d, base: (d / "spec.toml", None),
    "dev_zero": lambda d, base: (Path("/dev/zero"), None),
    "nested_spec": lambda d, base: (d / "s.toml", '[sweep]\nscenario = "en50318_300"\n[grid]\n'
                                    f'"run.speed_kmh" = {deep(3000)}\n'),
    "binary_scenario": lambda d, base: (d / "s.toml", f'[sweep]\nscenario = "{sys.executable}"\n'
                                        '[grid]\n"run.speed_kmh" = [250.0]\n'),
    "nested_scenario": lambda d, base: (d / "s.toml", f'[sweep]\nscenario = "deep.toml"\n'
                                        '[grid]\n"run.speed_kmh" = [250.0]\n'),
}
EXPECT = {"folder": "field '(file)' = ", "dev_zero": "a regular sweep file (not a device",
          "nested_spec": "field '(syntax)' = 'arrays or tables nested too deeply'",
          "binary_scenario": "base scenario: ", "nested_scenario": "deep.toml: field '(syntax)' = 'arrays or tables nested too deeply'"}
EXPECT2 = {"folder": "a sweep file, not a folder", "dev_zero": "/dev/zero", "nested_spec": "s.toml",
           "binary_scenario": "field '(encoding)'", "nested_scenario": "base scenario"}


@pytest.mark.parametrize("kind", sorted(BAD_FILES))
def test_bad_files_one_line(tmp_path, base, kind):
    (tmp_path / "deep.toml").write_text(f"a = {deep(3000)}\n")
    f, text = BAD_FILES[kind](tmp_path, base)
    if kind == "folder":
        f.mkdir()
    elif text is not None:
        f.write_text(text)
    out = tmp_path / "out"
    rc, _, err, dt = run_cli(SWEEP + [f, "--out", out])
    assert_refused(rc, err, dt, EXPECT[kind], EXPECT2[kind])
    assert "Traceback" not in err and not out.exists()


@pytest.mark.parametrize("address", ["garbage://::", "tcp://", "tcp://host:notaport", "127.0.0.1:8786x"])
def test_bad_scheduler_address(tmp_path, base, address):
    f = tmp_path / "s.toml"
    f.write_text(f'[sweep]\nscenario = "{base}"\n[grid]\n"run.speed_kmh" = [250.0]\n')
    out = tmp_path / "out"
    rc, _, err, dt = run_cli(SWEEP + [f, "--out", out, "--scheduler", address])
    assert_refused(rc, err, dt, f"option '--scheduler' = {address!r} is not allowed", "tcp://host:8786")
    assert not out.exists()


def test_good_scheduler_addresses_pass_the_check():
    """The check is of the form only (host:port alone is tcp, as dask reads it)."""
    from sweeps.engine import check_scheduler_address
    for a in ("tcp://127.0.0.1:8786", "127.0.0.1:8786", "tcp://[::1]:8786", "tls://scheduler.example:8786"):
        assert check_scheduler_address(a) is None, a
    for a in ("", "tcp://h", "tcp://h:0", "tcp://h:99999", "garbage://::"):
        assert check_scheduler_address(a) is not None, a


def test_coupling_compliance_accepted(tmp_path, base):
    """[sweep] coupling = "compliance" (the default coupling) is a coupling like the others."""
    f = tmp_path / "s.toml"
    f.write_text(f'[sweep]\nscenario = "{base}"\ncoupling = "compliance"\n[grid]\n"run.speed_kmh" = [250.0, 260.0]\n')
    rc, out, err, _ = run_cli(SWEEP + [f, "--out", tmp_path / "out", "--dry-run"])
    assert rc == 0, err
    assert "2 cases: 0 done, 2 to run" in out
    f.write_text(f'[sweep]\nscenario = "{base}"\ncoupling = "best"\n[grid]\n"run.speed_kmh" = [250.0]\n')
    rc, _, err, dt = run_cli(SWEEP + [f, "--out", tmp_path / "out"])
    assert_refused(rc, err, dt, "'coupling' = 'best' is not allowed", "'compliance'")


# ---------------------------------------------------------------- interrupts: bounded, nothing left
def slow_sweep(tmp_path, base, n=24) -> Path:
    f = tmp_path / "slow.toml"
    f.write_text(f'[sweep]\nscenario = "{base}"\nmode = "monolithic"\n[grid]\n"run.speed_kmh" = {values(n, 240.0, 2.0)}\n')
    return f


def descendants(pid):
    import psutil
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def interrupt(tmp_path, base, signum, when: str, to_group=False):
    """Start a local 2-worker sweep, send ``signum`` once ``when`` ("cases": a case finished;
    "start": the first worker process exists), and return (rc, stderr, seconds to exit, the
    processes it had, the results folder)."""
    import psutil
    f = slow_sweep(tmp_path, base)
    out = tmp_path / "out"
    p = subprocess.Popen(SWEEP + [str(f), "--out", str(out), "--workers", "2", "--no-plots", "--no-progress"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV, cwd=ROOT,
                         start_new_session=True)
    try:
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline and p.poll() is None:
            kids = descendants(p.pid)
            if when == "start" and len(kids) >= 2:
                break
            if when == "cases" and list(out.glob("cases/*/result.json")):
                break
            time.sleep(0.02)
        kids = descendants(p.pid)
        assert p.poll() is None and kids, "the sweep ended before it could be interrupted"
        t0 = time.monotonic()
        if to_group:
            os.killpg(p.pid, signum)                     # as a terminal's Ctrl-C
        else:
            p.send_signal(signum)                        # the CLI only: its workers must go with it
        _, err = p.communicate(timeout=60)
        elapsed = time.monotonic() - t0

        def alive():
            return [k for k in kids if k.is_running() and k.status() != psutil.STATUS_ZOMBIE]
        deadline = time.monotonic() + 10          # the workers' own exit, polled (bounded)
        while alive() and time.monotonic() < deadline:
            time.sleep(0.05)
        left = alive()
        return p.returncode, err, elapsed, left, out
    finally:
        kill_group(p)


def assert_interrupted(rc, err, elapsed, left, signum):
    name = signal.Signals(signum).name
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("sweep ")]
    assert rc == 128 + signum, err
    assert len(lines) == 1 and lines[0].startswith(f"interrupted by {name}: "), err
    assert "Traceback" not in err and "Exception" not in err and "Warning" not in err, err
    # the bound of the shutdown (engine.ABORT_GRACE_S + the process stops: ≈ 1-2 s measured,
    # ≤ 12.6 s with 16 workers on 2 loaded cores); 15 s leaves the machine's load a margin
    assert elapsed < 15.0, f"{elapsed:.1f} s to exit after {name}"
    assert not left, f"processes left behind: {[k.pid for k in left]}"


def test_sigterm_after_cases_started(tmp_path, base):
    rc, err, elapsed, left, out = interrupt(tmp_path, base, signal.SIGTERM, "cases")
    assert_interrupted(rc, err, elapsed, left, signal.SIGTERM)
    done = list(out.glob("cases/*/result.json"))
    assert done and f"{len(done)} of 24 cases finished and kept" in err, err
    assert (out / "results.csv").exists()


def test_sigterm_during_the_cluster_start(tmp_path, base):
    rc, err, elapsed, left, _ = interrupt(tmp_path, base, signal.SIGTERM, "start")
    assert_interrupted(rc, err, elapsed, left, signal.SIGTERM)


def test_ctrl_c_to_the_process_group(tmp_path, base):
    """SIGINT to the whole group (a terminal's Ctrl-C): the workers ignore it, the CLI stops them."""
    rc, err, elapsed, left, _ = interrupt(tmp_path, base, signal.SIGINT, "cases", to_group=True)
    assert_interrupted(rc, err, elapsed, left, signal.SIGINT)


def test_sigterm_while_the_cases_are_checked(tmp_path, base):
    """20 000 cases take ≈ 50 s to generate and check: a SIGTERM meanwhile is one line, at once."""
    f = tmp_path / "many.toml"
    f.write_text(f'[sweep]\nscenario = "{base}"\n[grid]\n"run.speed_kmh" = {values(200, 200.0, 0.5)}\n'
                 f'"pantographs[0].static_force" = {values(100, 100.0, 0.1)}\n')
    out = tmp_path / "out"
    p = subprocess.Popen(SWEEP + [str(f), "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, env=ENV, cwd=ROOT, start_new_session=True)
    try:
        import psutil
        child = psutil.Process(p.pid)               # well into the checks: 2 s of its CPU (bounded wait)
        deadline = time.monotonic() + 120
        while p.poll() is None and time.monotonic() < deadline and sum(child.cpu_times()[:2]) < 2.0:
            time.sleep(0.05)
        assert p.poll() is None, p.communicate()
        t0 = time.monotonic()
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=30)
        elapsed = time.monotonic() - t0
    finally:
        kill_group(p)
    assert p.returncode == 143, err
    assert err == "interrupted by SIGTERM before any case ran: nothing was written\n", err
    assert elapsed < 5.0 and not out.exists()


# ---------------------------------------------------------------- resume with damaged files
def test_resume_reruns_damaged_cases(tmp_path, base):
    f = tmp_path / "s.toml"
    f.write_text(f'[sweep]\nscenario = "{base}"\nmode = "monolithic"\n[grid]\n"run.speed_kmh" = [250.0, 270.0, 290.0, 300.0]\n')
    out = tmp_path / "out"
    args = SWEEP + [f, "--out", out, "--workers", "1", "--no-plots", "--no-progress"]
    rc, _, err, _ = run_cli(args, timeout=300)
    assert rc == 0, err
    ids = sorted(d.name for d in (out / "cases").iterdir())
    assert len(ids) == 4
    damaged = {ids[0]: ("result.json", "{not json"),                  # garbled
               ids[1]: ("summary.json", "[]"),                        # valid JSON, not a summary
               ids[2]: ("result.json", json.dumps({"case": ids[2], "status": "ok", "message": 7}))}
    for cid, (name, text) in damaged.items():
        (out / "cases" / cid / name).write_text(text)
    intact = out / "cases" / ids[3]
    before = {p.name: p.stat().st_mtime_ns for p in intact.iterdir()}
    rc, _, err, _ = run_cli(args, timeout=300)
    assert rc == 0, err
    warnings = [ln for ln in err.splitlines() if ln.startswith("warning: ")]
    assert len(warnings) == 3, err
    for cid, (name, _) in damaged.items():
        assert any(str(out / "cases" / cid / name) in w and "that case runs again" in w for w in warnings), err
    assert "1 already done, 3 to run" in err and "4 of 4 cases ok" in err, err
    assert "Traceback" not in err
    for cid in damaged:                                               # whole again
        rec = json.loads((out / "cases" / cid / "result.json").read_text())
        assert rec["status"] == "ok" and rec["case"] == cid
        assert json.loads((out / "cases" / cid / "summary.json").read_text())["pantographs"]
    assert {p.name: p.stat().st_mtime_ns for p in intact.iterdir()} == before
    rc, _, err, _ = run_cli(args, timeout=300)                        # and now nothing to do
    assert rc == 0 and "4 already done, 0 to run" in err and "warning" not in err, err
