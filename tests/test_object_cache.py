"""The compiled-object cache (fmu_builder/objects.py): a hit only for the same compile.

What a wrong hit would cost is an FMU built from stale code, so the tests check every way the
inputs can change (the source, a header it includes, a macro it uses, the code-generation
flags, the compiler) and the ways they may change without effect (the folders of -I, a macro
the source never reads).  Plus: a compiler error is still the compiler's message and leaves
nothing in the cache, concurrent builders compile once, an unwritable cache still builds, and
a second FMU build of another design compiles only the files that see its variable table.
"""
from __future__ import annotations

import os
import shlex
import shutil
import threading
from pathlib import Path

import pytest

from fmu_builder.build import BuildError
from fmu_builder.objects import compile_object, object_key
from fmu_builder.platforms import _run
from fmu_helpers import require

CC = shlex.split(os.environ.get("CC", "cc"))
FLAGS = ["-std=c99", "-O2", "-Wall", "-Werror", "-fPIC"]


def project(root: Path, header: str = "#define SCALE 2.0\n", body: str = "") -> Path:
    """A two-file C 'project' in its own folder: a source including a header."""
    root.mkdir(parents=True, exist_ok=True)
    (root / "scale.h").write_text(header)
    (root / "f.c").write_text('#include "scale.h"\n' + body +
                              "double f(double x) { return SCALE * x; }\n")
    return root


class Counting:
    """_run, counting the compiles."""

    def __init__(self):
        self.n, self.lock = 0, threading.Lock()

    def __call__(self, command, cwd, what):
        with self.lock:
            self.n += 1
        _run(command, cwd, what)


def build(src: Path, cache: Path, flags=FLAGS, tool=CC, run=None) -> tuple[bool, bytes]:
    obj = src.parent / "f.o"
    hit = compile_object(tool, [*flags, f"-I{src.parent}"], str(src), obj, src.parent, "test", run or _run,
                         cache_root=cache)
    return hit, obj.read_bytes()


def test_same_compile_hits_and_gives_the_same_object(tmp_path):
    cache = tmp_path / "cache"
    a = project(tmp_path / "a") / "f.c"
    b = project(tmp_path / "b") / "f.c"          # same text, another folder (-I differs)
    hit1, o1 = build(a, cache)
    hit2, o2 = build(b, cache)
    assert (hit1, hit2) == (False, True)
    assert o1 == o2
    shutil.rmtree(cache)
    assert build(b, cache) == (False, o2)        # compiled again: the same bytes


@pytest.mark.parametrize("change", ["header", "source", "macro used", "optimisation", "compiler"])
def test_any_change_that_matters_misses(tmp_path, change):
    cache = tmp_path / "cache"
    base = project(tmp_path / "a") / "f.c"
    build(base, cache)
    flags, tool = FLAGS, CC
    if change == "header":
        src = project(tmp_path / "b", header="#define SCALE 3.0\n") / "f.c"
    elif change == "source":
        src = project(tmp_path / "b", body="double g(double x) { return x + 1.0; }\n") / "f.c"
    elif change == "macro used":
        src = project(tmp_path / "b", header="#ifndef SCALE\n#define SCALE 2.0\n#endif\n") / "f.c"
        build(src, cache)
        flags = [*FLAGS, "-DSCALE=5.0"]
    elif change == "optimisation":
        src = project(tmp_path / "b") / "f.c"
        flags = [f if f != "-O2" else "-O1" for f in FLAGS]
    else:
        src = project(tmp_path / "b") / "f.c"
        tool = [require("clang")]           # the second compiler; scripts/install_tools.sh installs it
    hit, _ = build(src, cache, flags, tool)
    assert not hit


def test_a_macro_the_source_never_reads_shares_the_object(tmp_path):
    """As the FMI 2 and FMI 3 builds of a kernel file (-DFMI_VERSION differs, unused there)."""
    cache = tmp_path / "cache"
    src = project(tmp_path / "a") / "f.c"
    assert not build(src, cache, [*FLAGS, "-DFMI_VERSION=2"])[0]
    assert build(src, cache, [*FLAGS, "-DFMI_VERSION=3"])[0]


def test_compiler_error_is_reported_and_not_cached(tmp_path):
    cache = tmp_path / "cache"
    src = project(tmp_path / "a", body="int broken(void) { return undeclared_name; }\n") / "f.c"
    with pytest.raises(BuildError, match="undeclared_name"):
        build(src, cache)
    assert not list(cache.rglob("*.o"))
    missing = tmp_path / "nothing.c"             # does not even preprocess
    with pytest.raises(BuildError, match="nothing.c"):
        compile_object(CC, FLAGS, str(missing), tmp_path / "n.o", tmp_path, "test", _run, cache_root=cache)


def test_concurrent_builders_compile_once(tmp_path):
    cache = tmp_path / "cache"
    srcs = [project(tmp_path / f"p{k}") / "f.c" for k in range(4)]
    run = Counting()
    threads = [threading.Thread(target=build, args=(s, cache), kwargs={"run": run}) for s in srcs]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert run.n == 1
    assert len({(s.parent / "f.o").read_bytes() for s in srcs}) == 1


def test_unwritable_cache_still_builds(tmp_path):
    blocker = tmp_path / "cache"
    blocker.write_text("a file where the cache folder would be")
    src = project(tmp_path / "a") / "f.c"
    run = Counting()
    assert build(src, blocker, run=run)[0] is False
    assert run.n == 1 and (src.parent / "f.o").stat().st_size > 0


def test_second_design_compiles_only_the_table_files(tmp_path, monkeypatch):
    """Two catenary FMUs of different designs: the kernel's files come from the cache."""
    import fmu_builder.platforms as platforms
    from catenary_model.discretise import discretise
    from fmu_builder.build import build_fmu
    from fmu_builder.catenary_fmu import RESOURCE
    from fmu_builder.resource import system_text
    from scenarios.scenario import load_scenario
    from simulation.case import solver_options
    import dataclasses

    monkeypatch.setenv("CATENARY_COSIM_CACHE", str(tmp_path / "cache"))
    compiled = []

    def counting_run(command, cwd, what):
        if "-c" in command:
            compiled.append(Path(command[-1]).name)
        _run(command, cwd, what)
    monkeypatch.setattr(platforms, "_run", counting_run)
    c = load_scenario(Path(__file__).resolve().parents[1] / "scenarios" / "en50318_300.toml")
    designs = [dataclasses.replace(c.catenary, element_length=el) for el in (1.0, 2.0)]
    fmus = []
    for k, d in enumerate(designs):
        res = {RESOURCE: system_text(discretise(d), solver_options(c)).encode("ascii")}
        fmus.append(build_fmu("catenary", tmp_path, 2 + k, resources=res, file_name=f"c{k}.fmu"))
        if k == 0:
            first, compiled[:] = list(compiled), []
    assert "regular_sweep.c" in first and "regular_sweep.c" not in compiled
    # what the second build compiled: the files that include the generated variable table
    assert set(compiled) <= {"fmu_variables.c", "model.c", "cosimulation.c", "fmi2Functions.c", "fmi3Functions.c"}
    assert "fmu_variables.c" in compiled


def test_pruning_keeps_the_objects_used_last(tmp_path):
    from fmu_builder.objects import prune
    store = tmp_path / "objects"
    store.mkdir()
    for k in range(8):
        (store / f"{k:02d}.o").write_bytes(b"o")
        (store / f"{k:02d}.lock").write_bytes(b"")
        os.utime(store / f"{k:02d}.o", (1000.0 + k, 1000.0 + k))
    os.utime(store / "00.o", (5000.0, 5000.0))          # the oldest, but just used
    assert prune(store, most=10) == 0                   # within the limit: nothing goes
    assert prune(store, most=4) == 5                    # down to 3 of 8: the five least recent
    assert sorted(p.name for p in store.iterdir()) == ["00.lock", "00.o", "06.lock", "06.o", "07.lock", "07.o"]


def test_a_hit_renews_the_object(tmp_path):
    cache = tmp_path / "cache"
    src = project(tmp_path / "a") / "f.c"
    build(src, cache)
    (obj,) = (cache / "objects").glob("*.o")
    os.utime(obj, (1000.0, 1000.0))
    assert build(src, cache)[0]
    assert obj.stat().st_mtime > 1e9


def test_a_compiler_command_with_a_wrapper(tmp_path, monkeypatch):
    """CC may be a command line (as "ccache gcc"); its identity is what --version says."""
    from fmu_builder.build import build_fmu
    monkeypatch.setenv("CATENARY_COSIM_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("CC", f"env {CC[0]}")
    fmu = build_fmu("pantograph", tmp_path, 2)
    assert fmu.is_file() and list((tmp_path / "cache" / "objects").glob("*.o"))
