"""``--out`` writes only what it owns, and a run that fails after the gate says so in one line
(issue 25, items 1, 4, 6, 7, 9):

* a result folder (run, evaluate, study) is new, empty or one catenary-cosim wrote and nobody
  changed since (``.catenary-cosim-result.json`` lists its files): else exit 2, one line
  naming the option, the path and what is in the way, before any work, nothing touched;
  the root, the home folder, the current folder and the repository are never used;
* a folder made for results gets the umask's mode; three writers at once leave no hidden
  folders;
* a sweep folder is resumed, but refused when it holds anything a sweep does not write;
  an unwritable ``--out`` is exit 2 before work, a full disk exit 1, one line each;
* a run that does not converge, or whose results are not finite, ends with exit 1 and one line,
  nothing written.

Every command is a real process (``python -m scenarios``); refusals take < 5 s (they come
before any work; the bound is loose for a loaded 2-core machine).
"""
from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCEN = ROOT / "scenarios"
MARKER = ".catenary-cosim-result.json"
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
REFUSAL_S = 5.0


def cli(*args, timeout=180, env=None, umask=None, code=None):
    """``python -m scenarios ARGS`` (or ``python -c CODE ARGS``) to its end: (exit code, stdout, stderr, seconds)."""
    cmd = [sys.executable, "-c", code, *map(str, args)] if code else [sys.executable, "-m", "scenarios", *map(str, args)]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, cwd=ROOT, env=env or ENV, capture_output=True, text=True, timeout=timeout,
                       preexec_fn=(lambda: os.umask(umask)) if umask is not None else None)
    return p.returncode, p.stdout, p.stderr, time.perf_counter() - t0


def one_error_line(err: str) -> str:
    from fmu_helpers import without_first_use_notice
    lines = [ln for ln in without_first_use_notice(err.replace("\r", "\n")).splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in err, err
    return lines[0]


def snapshot(folder: Path) -> dict:
    """Every entry under ``folder`` (itself included): kind, mode, content, mtime."""
    out = {}
    for p in [folder, *sorted(folder.rglob("*"))]:
        st = p.lstat()
        out[str(p.relative_to(folder))] = (stat.S_IFMT(st.st_mode), stat.S_IMODE(st.st_mode), st.st_mtime_ns,
                                           p.read_bytes() if p.is_file() else None)
    return out


def hidden_beside(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.parent.iterdir() if p.name.startswith(f".{folder.name}."))


def foreign_folder(d: Path) -> Path:
    """A user's folder: a thesis, a sub-folder with data, mode 0750."""
    (d / "sub").mkdir(parents=True)
    (d / "thesis.txt").write_text("three years of work\n")
    (d / "sub" / "data.bin").write_bytes(bytes(range(256)))
    d.chmod(0o750)
    return d


@pytest.fixture(scope="module")
def ours(small, tmp_path_factory):
    """A folder ``run --out`` wrote (the small scenario, monolithic)."""
    out = tmp_path_factory.mktemp("ours") / "run"
    rc, _, err, _ = cli("run", small, "--mode", "monolithic", "--out", out)
    assert rc == 0, err
    return out


def copy_of(folder: Path, to: Path, keep_times=True) -> Path:
    shutil.copytree(folder, to, copy_function=shutil.copy2 if keep_times else shutil.copy)
    return to


# ------------------------------------------------------------------ run --out
def test_foreign_folder_refused_before_work_nothing_touched(small, tmp_path):
    d = foreign_folder(tmp_path / "D")
    before = snapshot(d)
    rc, out, err, secs = cli("run", small, "--mode", "monolithic", "--out", d)
    line = one_error_line(err)
    assert rc == 2 and out == ""
    assert f"--out '{d}'" in line and "'sub/'" in line and "'thesis.txt'" in line and MARKER in line, line
    assert secs < REFUSAL_S
    assert snapshot(d) == before and hidden_beside(d) == []


def test_folder_of_ours_is_replaced_whole(small, ours, tmp_path):
    d = copy_of(ours, tmp_path / "D")
    (d / "contact_force_old.png").write_bytes(b"x")     # as if an older run had drawn another plot ...
    doc = json.loads((d / MARKER).read_text())
    doc["files"]["contact_force_old.png"] = {"size": 1, "mtime_ns": (d / "contact_force_old.png").stat().st_mtime_ns,
                                             "sha256": __import__("hashlib").sha256(b"x").hexdigest()}
    (d / MARKER).write_text(json.dumps(doc))            # ... and listed it: a folder of ours
    d.chmod(0o750)
    rc, _, err, _ = cli("run", small, "--mode", "monolithic", "--out", d)
    assert rc == 0, err
    names = {p.name for p in d.iterdir()}
    assert {"summary.json", "timeseries.csv", MARKER} <= names and "contact_force_old.png" not in names
    assert stat.S_IMODE(d.stat().st_mode) == 0o750            # the folder keeps its mode
    doc = json.loads((d / MARKER).read_text())
    assert doc["written_by"] == "catenary-cosim run" and set(doc["files"]) == names - {MARKER}
    assert hidden_beside(d) == []


def test_empty_folder_is_used(small, tmp_path):
    d = tmp_path / "D"
    d.mkdir(mode=0o700)
    rc, _, err, _ = cli("run", small, "--mode", "monolithic", "--out", d)
    assert rc == 0, err
    assert (d / "summary.json").is_file() and (d / MARKER).is_file()
    assert stat.S_IMODE(d.stat().st_mode) == 0o700 and hidden_beside(d) == []


@pytest.mark.parametrize("change, words", [
    (lambda d: (d / "notes.txt").write_text("mine"), ["'notes.txt'", "did not write there"]),
    (lambda d: (d / "plots").mkdir(), ["'plots/'", "did not write there"]),
    (lambda d: (d / "summary.json").write_text((d / "summary.json").read_text() + " "), ["'summary.json' changed"]),
    (lambda d: (d / "scenario.toml").symlink_to(SCEN / "en50318_300.toml"), ["'scenario.toml'"]),
    (lambda d: ((d / MARKER).unlink(), (d / MARKER).symlink_to("/dev/zero")),     # never read without bound
     ["'summary.json'", f"no {MARKER} of ours"]),
    (lambda d: (d / MARKER).write_text("{"), [f"no {MARKER} of ours"]),
])
def test_folder_of_ours_changed_by_someone_is_refused(small, ours, tmp_path, change, words):
    d = copy_of(ours, tmp_path / "D", keep_times=False)  # copied without its times: the content decides
    change(d)
    before = snapshot(d)
    rc, _, err, secs = cli("run", small, "--mode", "monolithic", "--out", d)
    line = one_error_line(err)
    assert rc == 2 and secs < REFUSAL_S and f"--out '{d}'" in line
    for w in words:
        assert w in line, (w, line)
    assert snapshot(d) == before


def test_home_root_current_folder_and_repository_are_never_used(small, tmp_path):
    home = tmp_path / "home"
    home.mkdir()
    (home / "thesis.txt").write_text("mine")
    env = {**ENV, "HOME": str(home)}
    for out, words in ((home, "is the home folder"), ("/", "is the root of the file system"),
                       (ROOT, "is the current folder or holds it"), (".", "is the current folder or holds it"),
                       (ROOT.parent, "is the current folder or holds it")):
        rc, _, err, secs = cli("run", small, "--out", out, env=env)
        line = one_error_line(err)
        assert rc == 2 and secs < REFUSAL_S and words in line and "--out" in line, line
    assert (home / "thesis.txt").read_text() == "mine" and not (home / "summary.json").exists()
    assert hidden_beside(home) == [] and hidden_beside(ROOT) == []


@pytest.mark.parametrize("umask", [0o022, 0o077])
def test_new_result_folder_honours_the_umask(small, tmp_path, umask):
    d = tmp_path / "new" / "D"
    rc, _, err, _ = cli("run", small, "--mode", "monolithic", "--out", d, umask=umask)
    assert rc == 0, err
    assert stat.S_IMODE(d.stat().st_mode) == 0o777 & ~umask
    assert stat.S_IMODE(d.parent.stat().st_mode) == 0o777 & ~umask
    for f in d.iterdir():
        assert stat.S_IMODE(f.stat().st_mode) == 0o666 & ~umask, f


WRITER = """
import sys
from pathlib import Path
from scenarios.runner import write_folder
out, tag, n = Path(sys.argv[1]), sys.argv[2], int(sys.argv[3])
for i in range(n):
    def write(d):
        for k in range(4):
            (d / f"part{k}.txt").write_text(f"{tag} {i}\\n" * 200)
        (d / "sub").mkdir()
        (d / "sub" / "x.txt").write_text(tag)
    write_folder(out, write, "test writer " + tag)
print("done")
"""

CHECKER = """
import sys
from numerics.folders import result_folder_state
seen = set(result_folder_state(sys.argv[1]) for _ in range(int(sys.argv[2])))
assert seen <= {"ours", "absent"}, seen
print("done")
"""


def test_concurrent_writers_leave_no_hidden_folders(tmp_path):
    """Three processes replace the same folder 40 times each while a fourth reads its state:
    every write succeeds, the last one wins whole, nothing is left beside it (the old code
    left `.D.old-*` folders and failed some writes)."""
    d = tmp_path / "D"
    procs = [subprocess.Popen([sys.executable, "-c", WRITER, str(d), tag, "40"], cwd=ROOT, env=ENV,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for tag in "abc"]
    procs.append(subprocess.Popen([sys.executable, "-c", CHECKER, str(d), "1500"], cwd=ROOT, env=ENV,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
    try:
        results = [p.communicate(timeout=240) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.communicate()
    for p, (out, err) in zip(procs, results):
        assert p.returncode == 0 and out.strip() == "done" and err == "", err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["D"]
    doc = json.loads((d / MARKER).read_text())
    tag = doc["written_by"][-1]
    assert set(doc["files"]) == {f"part{k}.txt" for k in range(4)} | {"sub/x.txt"}
    assert all((d / f"part{k}.txt").read_text().split()[0] == tag for k in range(4))   # one writer's, whole


def test_concurrent_threads_leave_no_hidden_folders(tmp_path):
    from concurrent.futures import ThreadPoolExecutor

    from scenarios.runner import write_folder
    d = tmp_path / "D"

    def writer(tag):
        for i in range(30):
            write_folder(d, lambda f: (f / "a.txt").write_text(f"{tag}{i}" * 100), f"thread {tag}")
        return tag
    with ThreadPoolExecutor(3) as ex:
        assert sorted(ex.map(writer, "xyz")) == ["x", "y", "z"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["D"]
    assert sorted(p.name for p in d.iterdir()) == [MARKER, "a.txt"]


# ------------------------------------------------------------------ evaluate, study, sweep --out
def test_evaluate_out_the_same_rules(small, ours, tmp_path):
    d = foreign_folder(tmp_path / "D")
    before = snapshot(d)
    rc, _, err, secs = cli("evaluate", ours / "timeseries.csv", "--scenario", small, "--out", d)
    line = one_error_line(err)
    assert rc == 2 and secs < REFUSAL_S and f"--out '{d}'" in line and "'thesis.txt'" in line
    assert snapshot(d) == before
    e = tmp_path / "E"                             # a run's folder is ours: evaluate replaces it
    copy_of(ours, e)
    rc, _, err, _ = cli("evaluate", ours / "timeseries.csv", "--scenario", small, "--out", e)
    assert rc == 0, err
    assert json.loads((e / MARKER).read_text())["written_by"] == "catenary-cosim evaluate"
    assert json.loads((e / "summary.json").read_text())["source"] == str(ours / "timeseries.csv")
    assert hidden_beside(e) == []


def test_study_out_the_same_rules(ours, tmp_path):
    d = foreign_folder(tmp_path / "D")
    before = snapshot(d)
    rc, _, err, secs = cli("study", "kappa", "--spans", "3", "--out", d)
    line = one_error_line(err)
    assert rc == 2 and secs < REFUSAL_S and f"--out '{d}'" in line and "'thesis.txt'" in line
    assert snapshot(d) == before
    # a folder of ours passes the --out check: the next check (--workers) is the one that refuses
    rc, _, err, _ = cli("study", "kappa", "--workers", "0", "--out", copy_of(ours, tmp_path / "E"))
    assert rc == 2 and "--workers" in one_error_line(err)


def test_elasticity_out_the_same_rules(small, tmp_path):
    d = foreign_folder(tmp_path / "D")
    before = snapshot(d)
    rc, _, err, secs = cli("elasticity", small, "--out", d)
    line = one_error_line(err)
    assert rc == 2 and secs < REFUSAL_S and f"--out '{d}'" in line and "'thesis.txt'" in line
    assert snapshot(d) == before
    e = tmp_path / "E"
    for _ in range(2):                             # new, then ours: replaced
        rc, _, err, _ = cli("elasticity", small, "--out", e)
        assert rc == 0, err
    assert json.loads((e / MARKER).read_text())["written_by"] == "catenary-cosim elasticity"
    assert (e / "elasticity.json").is_file() and hidden_beside(e) == []


SWEEP = '[sweep]\nscenario = "{base}"\nmode = "monolithic"\non_invalid = "record"\n[grid]\n"catenary.droppers.kappa" = [0.0, {k}]\n'


def test_sweep_out_resumable_but_never_someone_elses(small, ours, tmp_path):
    spec = tmp_path / "sweep.toml"
    spec.write_text(SWEEP.format(base=small, k=0.5))
    # a foreign folder, a run's result folder, and a sweep folder with a user's file: refused, untouched
    for d, words in ((foreign_folder(tmp_path / "D"), "'sub/', 'thesis.txt'"),
                     (copy_of(ours, tmp_path / "R"), "a result of catenary-cosim run")):
        before = snapshot(d)
        rc, _, err, secs = cli("sweep", spec, "--out", d, "--dry-run")
        line = one_error_line(err)
        assert rc == 2 and secs < REFUSAL_S and f"--out '{d}'" in line and words in line, line
        assert snapshot(d) == before
    # unwritable (/proc): exit 2, one line, before any work
    if os.path.isdir("/proc/self"):
        rc, _, err, secs = cli("sweep", spec, "--out", "/proc/catenary-sweep")
        assert rc == 2 and secs < REFUSAL_S and "'/proc' is not writable" in one_error_line(err)
    # a sweep folder (no case to run: every case refused by the checks and recorded) is resumed
    out = tmp_path / "S"
    spec.write_text(SWEEP.format(base=small, k=1.5).replace("[0.0, 1.5]", "[1.5, 2.5]"))
    rc, _, err, _ = cli("sweep", spec, "--out", out, "--no-plots", "--no-progress")
    assert rc == 1 and "0 of 2 cases ok, 2 failed" in err, err
    assert json.loads((out / MARKER).read_text())["written_by"] == "catenary-cosim sweep"
    rc, _, err, _ = cli("sweep", spec, "--out", out, "--no-plots", "--no-progress", "--skip-failed")
    assert rc == 1 and "2 already done" in err, err
    case = next((out / "cases").iterdir())
    (case / "my_notes.txt").write_text("mine")
    before = snapshot(out)
    rc, _, err, _ = cli("sweep", spec, "--out", out)
    line = one_error_line(err)
    assert rc == 2 and f"'cases/{case.name}/my_notes.txt'" in line and "which a sweep does not write" in line
    assert snapshot(out) == before


FULL_DISK = """
import errno, sys
from sweeps import results
def full(path, *a, **k):
    raise OSError(errno.ENOSPC, "No space left on device", str(path))
results.atomic_write = full
from scenarios.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_sweep_disk_full_exit_1_one_line(small, tmp_path):
    spec = tmp_path / "sweep.toml"
    spec.write_text(SWEEP.format(base=small, k=1.5).replace("[0.0, 1.5]", "[1.5, 2.5]"))
    rc, _, err, _ = cli("sweep", spec, "--out", tmp_path / "S", "--no-plots", "--no-progress", code=FULL_DISK)
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("sweep ")]
    assert rc == 1 and len(lines) == 1 and "Traceback" not in err, err
    assert "No space left on device" in lines[0] and "--out" in lines[0] and "rerun" in lines[0], lines


# ------------------------------------------------------------------ failures after the gate
def _not_converging(small: Path, d: Path, mode: str) -> Path:
    text = small.read_text()
    if mode == "monolithic":          # one dropper iteration per step, κ = 0: the slack set cannot settle
        text = text.replace("[run]\n", "[run]\nmax_iterations = 1\n").replace("kappa = 0.01 ", "kappa = 0.0 ")
    else:                             # iterative coupling allowed one iteration per step
        text = text.replace('coupling = "compliance"', 'coupling = "iterative"\nmax_coupling_iterations = 1')
    p = d / f"nc_{mode}.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("mode, words", [("monolithic", ["SolverError", "t = ", "not settled after 1 iterations"]),
                                         ("cosim", ["CosimError", "did not converge at t = ", "after 1 iterations"])])
def test_run_that_does_not_converge_exit_1_one_line(small, tmp_path, mode, words):
    out = tmp_path / "out"
    rc, stdout, err, _ = cli("run", _not_converging(small, tmp_path, mode), "--mode", mode, "--out", out, timeout=300)
    line = one_error_line(err)
    assert rc == 1 and stdout == "" and "did not finish" in line and f"({mode})" in line, line
    for w in words:
        assert w in line, (w, line)
    assert not out.exists() and hidden_beside(out) == []


PATCHED = """
import sys
import numpy as np
import scenarios.runner as runner
how = sys.argv[1]
real_run, real_summarize = runner.run, runner.summarize
def run(*a, **k):
    r = real_run(*a, **k)
    if how == "force":                    # a sample on the line, mid-run
        on = np.flatnonzero(np.isfinite(r.force[0]))
        if r.store is None:
            r.force[0][on[len(on) // 3]] = np.inf
        else:                             # a run streamed to disk: its series are read-only maps
            r.store.write_row("force", 0, int(on[len(on) // 3]), [np.inf])
    return r
def summarize(sc, r):
    s = real_summarize(sc, r)
    if how == "statistic":
        s["pantographs"][0]["std_force_N"] = float("nan")
    return s
runner.run, runner.summarize = run, summarize
if how == "diverged":                     # validate: the solver gives up
    from catenary_model.solver import SolverError
    def fail(*a, **k):
        raise SolverError("t = 0.1234 s: MK: slack set not settled after 500 iterations")
    runner.run = fail
from scenarios.cli import main
sys.exit(main(sys.argv[2:]))
"""


@pytest.mark.parametrize("how, streamed, words", [("force", False, ["contact force = inf at t = "]),
                                                  ("force", True, ["contact force = inf at t = "]),
                                                  ("statistic", False, ["std_force_N = nan"])])
def test_run_whose_results_are_not_finite_exit_1_one_line(small, tmp_path, how, streamed, words):
    """Streamed: the run's series on disk (numerics.run_result), checked chunk by chunk."""
    out = tmp_path / "out"
    env = {**ENV, "CATENARY_COSIM_STREAM_STEPS": "200", "CATENARY_COSIM_STREAM_CHUNK": "150"} if streamed else None
    rc, stdout, err, _ = cli(how, "run", small, "--mode", "monolithic", "--out", out, code=PATCHED, env=env)
    line = one_error_line(err)
    assert rc == 1 and stdout == "" and "not finite" in line and "'pantograph'" in line, line
    for w in words:
        assert w in line, (w, line)
    assert not out.exists() and hidden_beside(out) == []


def test_a_streamed_run_is_finite(small, tmp_path):
    """No false alarm: a run streamed to disk in chunks of 200 steps passes the check."""
    env = {**ENV, "CATENARY_COSIM_STREAM_STEPS": "200", "CATENARY_COSIM_STREAM_CHUNK": "150"}
    rc, stdout, err, _ = cli("run", small, "--mode", "monolithic", "--out", tmp_path / "out", env=env)
    assert rc == 0 and "Standard deviation" in stdout, err


def test_validate_that_does_not_converge_exit_1_one_line():
    rc, _, err, secs = cli("diverged", "validate", "en50318", code=PATCHED)
    line = one_error_line(err)
    assert rc == 1 and "did not finish" in line and "t = 0.1234 s" in line and "SolverError" in line, line
