"""Every command and code snippet of the README and docs/*.md runs as written (issue 24, item 6).

Every fenced block labelled ``sh``/``bash``/``python`` of README.md, docs/*.md and
examples/**/README.md is found; an unlabelled block that starts with a command fails (label it,
or ``text`` for a synopsis), and every block must be decided here, by its first line:

* RUN: run by this test, each command of the block in order, in a scratch folder that looks like
  the repository (its ``scenarios``, ``examples``, ``scripts``, ``benchmarks`` and ``tests``
  linked in), so relative inputs resolve and relative outputs land in the scratch folder; then
  its CHECK looks at what the snippet claims (a file written, a printed value).
* LONG: minutes or more (a study, a validation, a benchmark, the whole suite, cross-compiling):
  run them with ``python tests/test_docs_snippets.py --long`` (each command's exit code and time).
* PARSED: needs what a test cannot have (a cluster, root for apt, a user's result files).

Whatever its class, every command is checked here with the real files: ``catenary-cosim`` (also
``scripts/catenary-cosim``, ``python -m scenarios``) is parsed by ``scenarios.cli.build_parser()``
and its scenario must exist; a script must exist and know every option the snippet gives it (its
own ``--help``); ``python -m pytest`` files must exist; Python code (a block, a heredoc, ``-c``)
must compile.  How they are run: ``catenary-cosim X``, ``scripts/catenary-cosim X`` and
``python -m scenarios X`` as ``sys.executable -m scenarios X``; ``python``, ``python3`` and
``scripts/python`` as ``sys.executable`` (the scripts' one extra step, making and installing
``.venv``, is what ``scripts/test`` itself does)."""
from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")), *sorted((ROOT / "examples").glob("**/README.md"))]
CODE_LANGS = {"sh", "bash", "python"}
COMMAND_START = re.compile(r"^(python3?|catenary-cosim|scripts/|git |dask |pip )")
CLI = {"catenary-cosim", "scripts/catenary-cosim"}
PYTHON = {"python", "python3", "scripts/python"}
# tools of others the docs show (a cluster, version control): their lines are not ours to check
EXTERNAL = {"git": "version control", "dask": "a dask cluster's own command", "srun": "SLURM",
            "sleep": "a shell wait", "kubectl": "Kubernetes", "cd": "the shell"}
LINKED = ("scenarios", "examples", "scripts", "benchmarks", "tests")


# ------------------------------------------------------------------------------- finding snippets

def blocks() -> list[tuple[str, int, str, str]]:
    """(document, line of the fence, language, body) of every fenced block."""
    out = []
    for doc in DOCS:
        text = doc.read_text()
        for m in re.finditer(r"^```(\w*)\n(.*?)^```", text, re.S | re.M):
            out.append((str(doc.relative_to(ROOT)), text[:m.start()].count("\n") + 1, m.group(1), m.group(2)))
    return out


def code_blocks():
    return [b for b in blocks() if b[2] in CODE_LANGS]


def first_line(body: str) -> str:
    return next(ln.strip() for ln in body.splitlines() if ln.strip())


def key(block) -> str:
    return f"{block[0]}: {first_line(block[3])}"


def commands(body: str) -> list[tuple[list[str], str | None, str | None]]:
    """(argv, heredoc text or None, file stdout goes to or None) of each command of a shell
    block: continuations joined, comments dropped, ``NAME=value`` lines expanded where used,
    ``&&`` chains split, a trailing ``&`` dropped."""
    lines, out, env = body.splitlines(), [], {}
    i = 0
    while i < len(lines):
        line = lines[i]
        while line.endswith("\\") and i + 1 < len(lines):
            i += 1
            line = line[:-1] + " " + lines[i].strip()
        i += 1
        heredoc = None
        m = re.search(r"<<\s*'?(\w+)'?", line)
        if m:
            tag, line, text = m.group(1), line[:m.start()], []
            while i < len(lines) and lines[i].strip() != tag:
                text.append(lines[i])
                i += 1
            i += 1
            heredoc = "\n".join(text) + "\n"
        for name, value in env.items():
            line = line.replace(f"${name}", value)
        words = shlex.split(line, comments=True)
        if len(words) == 1 and re.fullmatch(r"[A-Z_]+=.*", words[0]):
            name, value = words[0].split("=", 1)
            env[name] = value
            continue
        while words:
            cut = words.index("&&") if "&&" in words else len(words)
            argv, words = words[:cut], words[cut + 1:]
            if argv and argv[-1] == "&":
                argv = argv[:-1]
            redirect = None
            if ">" in argv:
                redirect = argv[argv.index(">") + 1]
                argv = argv[:argv.index(">")]
            if argv:
                out.append((argv, heredoc, redirect))
    return out


# ------------------------------------------------------------------------------- the decisions

def _zip_has(path: Path, member: str) -> bool:
    with zipfile.ZipFile(path) as z:
        return member in z.namelist()


def _check_main_job(tmp, outs):
    (_, out, _), = outs
    assert "Standard deviation σ [N]" in out and "(real-time factor" in out, out


def _check_fmus_and_ssp(tmp, outs):
    for f in ("build/fmi2/catenary.fmu", "build/fmi2/pantograph.fmu"):
        assert _zip_has(tmp / f, "modelDescription.xml"), f
    assert _zip_has(tmp / "system.ssp", "SystemStructure.ssd")


def _check_dual(tmp, outs):
    s = json.loads((tmp / "out/dual/summary.json").read_text())
    assert s["scenario"] == "en50318_300_dual" and len(s["pantographs"]) == 2


def _check_ecos(tmp, outs):
    x = float(outs[-1][1].split()[-1])
    assert abs(x - 300 / 3.6 * 0.2) < 0.01, x           # "16.67 m after 0.2 s at 300 km/h"


def _check_container(tmp, outs):
    assert _zip_has(tmp / "system_container.fmu", "modelDescription.xml")


def _check_vehicle(tmp, outs):
    for _, out, _ in outs:            # "our master and libcosim, compared": equal (exact coupling; the odd
        m = re.search(r"largest difference over \d+ steps: F_contact (\S+) N", out)   # slack step 0.01 N)
        assert m and float(m.group(1)) <= 0.05, out[-600:]
    assert _zip_has(tmp / "vehicle.ssp", "SystemStructure.ssd")
    assert json.loads((tmp / "results/vehicle/summary.json").read_text())["scenario"] == "en50318_300"


# groups run in one scratch folder, in order (the python snippets use what the commands wrote)
RUN = {
    "README.md: scripts/catenary-cosim run scenarios/en50318_300.toml": (None, _check_main_job),
    "docs/using-the-fmus.md: catenary-cosim build-fmus --scenario en50318_300 --fmi 2 --out build/fmi2   "
    "# catenary.fmu, pantograph.fmu": ("fmus", _check_fmus_and_ssp),
    "docs/using-the-fmus.md: from libcosimpy.CosimExecution import CosimExecution": ("fmus", None),
    "docs/using-the-fmus.md: import ctypes, os, sys": ("fmus", _check_ecos),
    "docs/using-the-fmus.md: from cosim.container import build_container_fmu": ("fmus", _check_container),
    "docs/coupling.md: catenary-cosim run en50318_300_dual --out out/dual": (None, _check_dual),
    "docs/using-the-fmus.md: python3 examples/vehicle/run.py                       # en50318_300, track 10 mm / "
    "333 m + 2 mm / 20 m": (None, _check_vehicle),
    # run (and its claim checked) by tests/test_examples.py, as a real process
    "README.md: scripts/python examples/vehicle/run.py          # our master and libcosim, compared": ("examples", None),
    "examples/vehicle/README.md: python3 examples/vehicle/run.py            # from the repository root; --help for "
    "the options": ("examples", None),
}
LONG = {
    "README.md: scripts/test": "the whole suite",
    "docs/validation.md: catenary-cosim sweep benchmarks/irregularity/sigma_vs_rms.toml --out OUT --workers 2":
        "a Monte Carlo of 80 cases (18 min)",
    "docs/coupling.md: python scripts/coupling_accuracy.py                       # en50318_300": "a coupling study",
    "docs/coupling.md: python benchmarks/bench_coupling_cost.py --repeat 7            # FMI 2; --fmi 3 for FMI 3":
        "a benchmark",
    "docs/paper-reproduction.md: git clone <repository> catenary-cosim && cd catenary-cosim && python3 -m pip "
    "install -q -e .": "the paper's studies and validations (a fresh clone: its first line is not run)",
    "docs/platforms.md: scripts/install_platform_tools.sh                 # once: wine64, qemu-user, aarch64 glibc, "
    "ziglang, lief": "cross-compiling for five platforms (the install needs root)",
    "docs/platforms.md: from fmu_builder.build import build_fmu": "cross-compiling for five platforms",
    "docs/validation.md: python -m scenarios validate en50318 --mode monolithic": "a validation (4 runs)",
    "docs/validation.md: python scripts/overlap_study.py      # 7 runs, 10-60 min on 2 cores; "
    "benchmarks/results/overlap_study.json": "a study of 7 runs of a 1.4 km line",
    "docs/validation.md: python -m scenarios validate en50318 --mode monolithic --law paper": "a validation (4 runs)",
    "docs/validation.md: python -m scenarios validate en50318 --mode monolithic --json > cont.json":
        "two validations",
    "docs/validation.md: python scripts/sensitivity.py --workers 2": "a sensitivity study",
    "docs/verification.md: python -m pytest tests/test_statics.py tests/test_dynamics_verification.py "
    "tests/test_solver.py \\": "tests and the verification numbers",
    "docs/verification.md: python scripts/convergence_table.py --workers 2": "a convergence study",
    "docs/verification.md: python benchmarks/bench_discretisation.py --workers 2 --repeat 2      # → "
    "benchmarks/results/discretisation/before.json": "a discretisation study (hours)",
}
PARSED = {
    "docs/sweeps.md: # on the scheduler host": "needs a dask cluster on several hosts",
    "docs/sweeps.md: #!/bin/bash": "a SLURM batch script",
    "docs/sweeps.md: python - <<'EOF'": "needs SLURM or Kubernetes (dask-jobqueue, dask-kubernetes)",
    "docs/using-the-fmus.md: catenary-cosim evaluate results.csv --scenario en50318_300                       "
    "# our column names": "evaluates the user's result files of other tools",
}


def _decided(k: str) -> str | None:
    return "run" if k in RUN else "long" if k in LONG else "parsed" if k in PARSED else None


# ------------------------------------------------------------------------------- checks of every command

def _check_cli(args: list[str], where: str) -> None:
    from scenarios import cli
    from scenarios.scenario import scenario_path
    try:
        ns = cli.build_parser().parse_args(args)
    except SystemExit as e:
        pytest.fail(f"{where}: catenary-cosim {shlex.join(args)} is refused by the parser (exit {e.code})")
    for name in ("scenario",):
        value = getattr(ns, name, None)
        if value is not None and not (ROOT / scenario_path(value)).exists() and not scenario_path(value).exists():
            pytest.fail(f"{where}: scenario {value!r} is neither a bundled name nor a file of the repository")


_HELP: dict[str, str] = {}


def _check_script(argv: list[str], where: str) -> None:
    script, args = argv[0], argv[1:]
    assert (ROOT / script).is_file(), f"{where}: {script} does not exist"
    options = [a.split("=")[0] for a in args if a.startswith("--")]
    if options:
        if script not in _HELP:
            p = subprocess.run([sys.executable, script, "--help"], cwd=ROOT, capture_output=True, text=True, timeout=120)
            assert p.returncode == 0, f"{where}: {script} --help failed: {p.stderr[-300:]}"
            _HELP[script] = p.stdout
        unknown = [o for o in options if not re.search(rf"(?<![\w-]){re.escape(o)}(?![\w-])", _HELP[script])]
        assert not unknown, f"{where}: {script} does not know {unknown}"


def check_command(argv: list[str], heredoc: str | None, where: str) -> str:
    """Checks one command with the real parser and files; returns its kind."""
    head = argv[0]
    if head in CLI:
        _check_cli(argv[1:], where)
        return "cli"
    if head in PYTHON:
        rest = argv[1:]
        if rest[:2] == ["-m", "scenarios"]:
            _check_cli(rest[2:], where)
            return "cli"
        if rest[:2] == ["-m", "pytest"]:
            files = [a for a in rest[2:] if not a.startswith("-")]
            assert files and all((ROOT / f).is_file() for f in files), f"{where}: {files}"
            return "pytest"
        if rest[:2] == ["-m", "pip"]:
            return "install"
        if rest[:1] == ["-"]:
            assert heredoc is not None, where
            compile(heredoc, where, "exec")
            return "code"
        if rest[:1] == ["-c"]:
            compile(rest[1], where, "exec")
            return "code"
        _check_script(rest, where)
        return "script"
    if head.startswith("scripts/"):
        assert (ROOT / head).is_file() and os.access(ROOT / head, os.X_OK), f"{where}: {head} is not an executable script"
        return "tool"
    assert head in EXTERNAL, f"{where}: unknown command {head!r} (ours: catenary-cosim, python, scripts/...)"
    return "external"


# ------------------------------------------------------------------------------- tests

def test_every_command_block_is_labelled():
    bad = [f"{d}:{ln}: {first_line(body)[:60]}" for d, ln, lang, body in blocks()
           if not lang and body.strip() and COMMAND_START.match(first_line(body))]
    assert not bad, f"unlabelled blocks that start with a command (label them sh, or text): {bad}"


def test_every_snippet_is_decided():
    found = {key(b) for b in code_blocks()}
    undecided = sorted(k for k in found if _decided(k) is None)
    assert not undecided, f"snippets neither run, long nor parsed-only (decide in RUN, LONG or PARSED): {undecided}"
    stale = sorted(k for k in [*RUN, *LONG, *PARSED] if k not in found)
    assert not stale, f"decisions for snippets that are no longer in the docs: {stale}"


@pytest.mark.parametrize("block", code_blocks(), ids=lambda b: f"{b[0]}:{b[1]}")
def test_every_command_parses_with_the_real_parser_and_files(block):
    doc, line, lang, body = block
    where = f"{doc}:{line}"
    if lang == "python":
        compile(body, where, "exec")
        return
    kinds = [check_command(argv, here, where) for argv, here, _ in commands(body)]
    assert kinds, f"{where}: no command found"


def _repo_view(tmp: Path) -> Path:
    for name in LINKED:
        (tmp / name).symlink_to(ROOT / name, target_is_directory=True)
    return tmp


def _argv_to_run(argv: list[str]) -> list[str]:
    if argv[0] in CLI:
        return [sys.executable, "-m", "scenarios", *argv[1:]]
    if argv[0] in PYTHON:
        return [sys.executable, *argv[1:]]
    return argv


def run_block(block, cwd: Path, timeout: float) -> list[tuple[int, str, str]]:
    """Runs each command of a block (a python block as one program) in ``cwd``; (code, out, err)
    each.  Others' tools and installs (EXTERNAL, ``pip``) are not run; our ``scripts/`` tools run
    in the repository itself (they make and use its ``.venv``)."""
    doc, line, lang, body = block
    todo = [([sys.executable, "-c", body], None, cwd)] if lang == "python" else [
        (_argv_to_run(a), redirect, ROOT if a[0].startswith("scripts/") and a[0] not in CLI | PYTHON else cwd)
        for a, _, redirect in commands(body) if a[0] not in EXTERNAL and a[1:3] != ["-m", "pip"]]
    outs = []
    for argv, redirect, where in todo:
        p = subprocess.run(argv, cwd=where, capture_output=True, text=True, timeout=timeout)
        assert p.returncode == 0, f"{doc}:{line}: {shlex.join(argv[1:])[:200]} exited {p.returncode}: {p.stderr[-800:]}"
        if redirect:
            (where / redirect).write_text(p.stdout)
        outs.append((p.returncode, p.stdout, p.stderr))
    return outs


def _groups():
    """The RUN snippets as groups that share a scratch folder, in document order."""
    found = {key(b): b for b in code_blocks()}
    groups: dict[str, list] = {}
    for k, (group, check) in RUN.items():
        if group == "examples" or k not in found:
            continue
        groups.setdefault(group or k, []).append((found[k], check))
    return groups


@pytest.mark.parametrize("group", sorted(_groups()))
def test_the_snippets_that_run_here_run_and_do_what_they_say(group, tmp_path):
    cwd = _repo_view(tmp_path)
    for block, check in _groups()[group]:
        outs = run_block(block, cwd, timeout=600)
        if check is not None:
            check(cwd, outs)


if __name__ == "__main__":      # the LONG snippets (minutes to hours): python tests/test_docs_snippets.py --long
    import tempfile
    if sys.argv[1:] != ["--long"]:
        sys.exit("usage: python tests/test_docs_snippets.py --long   (runs the docs' long snippets, reports each)")
    failed = 0
    for b in code_blocks():
        if key(b) not in LONG:
            continue
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            try:
                run_block(b, _repo_view(Path(tmp)), timeout=6 * 3600)
                status = "ok"
            except (AssertionError, subprocess.TimeoutExpired) as e:
                status, failed = f"FAILED: {e}", failed + 1
            print(f"{b[0]}:{b[1]} ({LONG[key(b)]}): {status} in {time.perf_counter() - t0:.0f} s", flush=True)
    sys.exit(1 if failed else 0)
