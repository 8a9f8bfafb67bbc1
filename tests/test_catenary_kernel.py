"""C catenary kernel (fmu_src/catenary) against the Python reference solver, and its loader.

The driver fmu_src/tests/catenary_kernel_driver.c is compiled with the product's warning
flags into a temporary directory; a 3-span design is discretised and exported with
fmu_builder.resource, a moving-force history is run through the C kernel and through
catenary_model.solver.CatenaryIntegrator, and the contact-wire displacements must agree to
1e-9 m (MK and MI, both dropper laws, kappa in {1, 0.01, 0}).
"""
from __future__ import annotations

import random
import subprocess
from pathlib import Path

import numpy as np
import pytest
from fmu_helpers import CFLAGS, GCC, SRC, build_kernel_driver, design, moving_history, require, write_loads

from catenary_model.design import Wire
from catenary_model.discretise import discretise
from fmu_builder.resource import system_text
from catenary_model.discretise import with_droppers
from catenary_model.solver import CatenaryIntegrator, SolverOptions

ROOT = Path(__file__).resolve().parents[1]


ASAN = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-g"]


def _cmd(out: Path, flags):
    return [GCC, *flags, "-o", str(out), *map(str, SRC), "-lm"]


def _check(p, cmd):
    assert p.returncode == 0, f"compile failed:\n{' '.join(cmd)}\n{p.stderr}"
    assert not p.stderr, p.stderr


@pytest.fixture(scope="module")
def build(tmp_path_factory):
    """The driver with the product flags; the sanitizer build starts in the background."""
    d = tmp_path_factory.mktemp("catenary_kernel")
    # -O0 for the sanitizer build: it only has to catch memory/UB errors, and instrumented
    # -O1/-O2 compiles of the kernel's inlined sweeps take several times longer
    # and the window resource read 3 bytes at a time: every record crosses the loader's pieces
    asan_cmd = _cmd(d / "driver_asan", CFLAGS[:-1] + ["-O0", "-DCAT_STREAM_CHUNK=3"] + ASAN)
    asan = subprocess.Popen(asan_cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    nosimd_cmd = _cmd(d / "driver_nosimd", CFLAGS + ["-DCAT_NO_SIMD"])
    nosimd = subprocess.Popen(nosimd_cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    noavx_cmd = _cmd(d / "driver_noavx", CFLAGS + ["-DCAT_NO_AVX"])
    noavx = subprocess.Popen(noavx_cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    build_kernel_driver(SRC[0], d / "driver")      # its kernel objects: the catenary FMUs' own
    yield d, d / "driver", (asan, asan_cmd), (nosimd, nosimd_cmd), (noavx, noavx_cmd)
    for proc in (asan, nosimd, noavx):
        if proc.poll() is None:
            proc.kill()


@pytest.fixture(scope="module")
def asan_driver(build):
    d, _, (proc, cmd), *_ = build
    _, err = proc.communicate()
    _check(subprocess.CompletedProcess(cmd, proc.returncode, "", err), cmd)
    return d / "driver_asan"


@pytest.fixture(scope="module")
def system():
    return discretise(design(3))


@pytest.fixture(scope="module")
def system_file(build, system):
    d = build[0]
    p = d / "system.txt"
    p.write_text(system_text(system))
    return p


def run_driver(driver, system_file, rows, tmp: Path, *opts, expect=0):
    loads = tmp / "loads.txt"
    out = tmp / "out.txt"
    write_loads(loads, rows)
    p = subprocess.run([str(driver), str(system_file), str(loads), str(out), *opts],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == expect, p.stderr
    return (np.loadtxt(out, ndmin=2) if expect == 0 else None), p.stderr


def run_python(system, rows, kappa=None, law=None, **opts):
    ci = CatenaryIntegrator(with_droppers(system, kappa, law), SolverOptions(**opts))
    P = (len(rows[0]) - 1) // 2

    def record(r):
        zs, vs = zip(*(ci.wire_displacement(r[2 + 2 * J], r[1 + 2 * J]) for J in range(P)))
        return [r[0], *zs, *vs, *ci.support_uplift(), ci.last_iterations, int(np.sum(ci.slack))]

    F = [rows[0][1 + 2 * J] for J in range(P)]
    X = [rows[0][2 + 2 * J] for J in range(P)]
    ci.static(F, X)
    out = [record(rows[0])]
    for k in range(1, len(rows)):
        r = rows[k]
        ci.step(r[0] - rows[k - 1][0], [r[1 + 2 * J] for J in range(P)], [r[2 + 2 * J] for J in range(P)])
        out.append(record(r))
    return np.array(out)


# --------------------------------------------------------------------------------------
# C kernel == Python solver

@pytest.mark.parametrize("algorithm", ["MK", "MI"])
@pytest.mark.parametrize("law", ["continuous", "paper"])
@pytest.mark.parametrize("kappa", [1.0, 0.01, 0.0])
def test_moving_force_matches_python(build, system, system_file, tmp_path, algorithm, law, kappa):
    driver = build[1]
    rows = moving_history()
    c, _ = run_driver(driver, system_file, rows, tmp_path, "--kappa", repr(kappa), "--law", law,
                      "--algorithm", algorithm)
    py = run_python(system, rows, kappa=kappa, law=law, algorithm=algorithm)
    P = 2
    S = len(system.support_x)
    assert c.shape == py.shape
    dz = np.max(np.abs(c[:, 1:1 + P] - py[:, 1:1 + P]))
    assert dz <= 1e-9, f"max |dz| = {dz:.3e} m"
    dv = np.max(np.abs(c[:, 1 + P:1 + 2 * P] - py[:, 1 + P:1 + 2 * P]))
    assert dv <= 1e-6, f"max |dv| = {dv:.3e} m/s"
    du = np.max(np.abs(c[:, 1 + 2 * P:1 + 2 * P + S] - py[:, 1 + 2 * P:1 + 2 * P + S]))
    assert du <= 1e-9, f"support uplift max diff {du:.3e} m"
    # same iteration counts and slack counts, except where a near-tie slack decision differs
    assert np.mean(c[:, -2] == py[:, -2]) >= 0.99
    assert np.mean(c[:, -1] == py[:, -1]) >= 0.99
    if kappa < 1.0:
        assert np.max(py[:, -1]) > 0, "history should slacken droppers"


@pytest.mark.parametrize("algorithm", ["MK", "MI"])
@pytest.mark.parametrize("law", ["continuous", "paper"])
def test_factorising_path_matches_python(build, system, system_file, tmp_path, algorithm, law):
    """The path used for long steps / large slack sets (a corrected factorisation and a
    solve per iteration) agrees as well."""
    driver = build[1]
    rows = moving_history(t_end=0.2)
    c, err = run_driver(driver, system_file, rows, tmp_path, "--kappa", "0.0", "--law", law,
                        "--algorithm", algorithm, "--factorising")
    assert "dropper-space off" in err
    py = run_python(system, rows, kappa=0.0, law=law, algorithm=algorithm)
    assert np.max(np.abs(c[:, 1:3] - py[:, 1:3])) <= 1e-9
    assert np.mean(c[:, -2] == py[:, -2]) >= 0.99


@pytest.mark.parametrize("variant", ["bending", "elastic_supports", "no_ea"])
def test_system_variants_match_python(build, tmp_path, variant):
    """Bandwidth 4 (contact-wire bending), messenger on springs, no EA rank-1 term."""
    import dataclasses
    from catenary_model.design import MessengerSupport
    base = design(3)
    d = {"bending": dataclasses.replace(base, contact_wire=Wire(1.35, 20000.0, 0.0, 195.0)),
         "elastic_supports": dataclasses.replace(base, messenger_support=MessengerSupport(5e5)),
         "no_ea": dataclasses.replace(base, messenger_ea_coupling=False)}[variant]
    s = discretise(d)
    assert s.bandwidth == (4 if variant == "bending" else 2)
    f = tmp_path / "sys.txt"
    f.write_text(system_text(s))
    rows = moving_history(t_end=0.2)
    for alg in ("MK", "MI"):
        c, _ = run_driver(build[1], f, rows, tmp_path, "--kappa", "0.01", "--algorithm", alg)
        py = run_python(s, rows, kappa=0.01, algorithm=alg)
        assert np.max(np.abs(c[:, 1:3] - py[:, 1:3])) <= 1e-9, (variant, alg)


def _counter(err: str, name: str) -> int:
    import re
    m = re.search(name + r" (\d+)", err)
    assert m, err
    return int(m.group(1))


@pytest.mark.parametrize("law", ["continuous", "paper"])
@pytest.mark.parametrize("kappa", [1.0, 0.01, 0.0])
def test_rank_k_ea_terms_match_python(build, tmp_path, kappa, law):
    """A moving window over two and three tensioning sections (issue 12): one EA term per
    section, version 2 of the resource.  The kernel's fast paths at rank k (the fused sweeps
    with k dot products, dropper space with W G^T z per column; no fallback, two
    factorisations: S_lin(h) and the static solve) and its factorising path (Woodbury
    around the corrected factorisations) against catenary_model.banded's rank-k factor,
    MK and MI, to the kernel tolerance 1e-9 m."""
    from catenary_model.line import LineDesign
    from catenary_model.window import window_system
    line = LineDesign(design(2), 3)                          # sections of 2 spans
    for s0, W, k in ((1, 2, 2), (1, 4, 3)):
        s = window_system(line, s0, W, 1, 20.0)
        assert np.shape(s.ea_coefficient) == (k,)
        f = tmp_path / f"sys{k}.txt"
        f.write_text(system_text(s))
        assert f.read_text().startswith("CATENARY_SYSTEM 2\n")
        rows = [(t, F, x - 10.0, F2, x2 - 30.0) for t, F, x, F2, x2 in moving_history(t_end=0.2)]   # on 120 m
        for alg in ("MK", "MI"):
            opts = ("--kappa", repr(kappa), "--law", law, "--algorithm", alg)
            c, err = run_driver(build[1], f, rows, tmp_path, *opts)
            assert _counter(err, "fallbacks") == 0, err
            assert _counter(err, "factorisations") == 2, err          # S_lin(h), static
            assert ("dropper-space on" in err) == (kappa < 1.0), err
            py = run_python(s, rows, kappa=kappa, law=law, algorithm=alg)
            dz = np.max(np.abs(c[:, 1:3] - py[:, 1:3]))
            assert dz <= 1e-9, (k, alg, dz)
            du = np.max(np.abs(c[:, 5:-2] - py[:, 5:-2]))
            assert du <= 1e-9, (k, alg, du)
            assert np.mean(c[:, -2] == py[:, -2]) >= 0.99
            assert np.mean(c[:, -1] == py[:, -1]) >= 0.99
            if kappa < 1.0:
                fz, err = run_driver(build[1], f, rows, tmp_path, *opts, "--factorising")
                assert "dropper-space off" in err
                assert np.max(np.abs(fz[:, 1:3] - py[:, 1:3])) <= 1e-9, (k, alg)
        if kappa < 1.0:
            assert np.max(py[:, -1]) > 0


def test_more_ea_terms_than_the_fast_paths_take(build, tmp_path):
    """k = 5 EA terms (> CAT_MAX_EA_TERMS = 4): the factorising path, as Python."""
    from catenary_model.line import LineDesign
    from catenary_model.window import window_system
    line = LineDesign(design(1), 5)                          # sections of 1 span
    s = window_system(line, 0, 5, 0, 20.0)
    assert np.shape(s.ea_coefficient) == (5,)
    f = tmp_path / "sys5.txt"
    f.write_text(system_text(s))
    rows = [(t, F, x - 40.0, F2, x2 - 60.0) for t, F, x, F2, x2 in moving_history(t_end=0.1)]
    for alg in ("MK", "MI"):
        c, err = run_driver(build[1], f, rows, tmp_path, "--kappa", "0.01", "--algorithm", alg)
        assert "dropper-space off" in err and _counter(err, "fallbacks") == 0, err
        py = run_python(s, rows, kappa=0.01, algorithm=alg)
        assert np.max(np.abs(c[:, 1:3] - py[:, 1:3])) <= 1e-9, alg


def test_rank_k_under_sanitizers(asan_driver, tmp_path):
    """The rank-k fast paths (2 and 3 terms) and the factorising path (5) under ASan/UBSan,
    with the state restore and roll-back checks."""
    from catenary_model.line import LineDesign
    from catenary_model.window import window_system
    cases = ((LineDesign(design(2), 3), (1, 2, 2)), (LineDesign(design(2), 3), (1, 4, 3)),
             (LineDesign(design(1), 5), (0, 5, 5)))
    for line, (s0, W, k) in cases:
        s = window_system(line, s0, W, 0 if k == 5 else 1, 20.0)
        assert np.shape(s.ea_coefficient) == (k,)
        f = tmp_path / f"sys{k}.txt"
        f.write_text(system_text(s))
        rows = [(t, F, x - 40.0, F2, x2 - 60.0) for t, F, x, F2, x2 in moving_history(t_end=0.03)]
        for alg in ("MK", "MI"):
            _, err = run_driver(asan_driver, f, rows, tmp_path, "--kappa", "0.0", "--algorithm", alg,
                                "--check-restore", "--check-rollback")
            assert "runtime error" not in err, err


def test_substeps_and_short_last_step_match_python(build, system, system_file, tmp_path):
    """Communication steps of 3h (multiple) and 2.5h (shorter last sub-step)."""
    driver = build[1]
    times = np.concatenate([np.arange(0, 0.06, 3e-3), 0.06 + np.arange(1, 25) * 2.5e-3])
    rows = moving_history(times=times)
    for alg in ("MK", "MI"):
        c, err = run_driver(driver, system_file, rows, tmp_path, "--kappa", "0.01", "--algorithm", alg)
        py = run_python(system, rows, kappa=0.01, algorithm=alg)
        assert np.max(np.abs(c[:, 1:3] - py[:, 1:3])) <= 1e-9
        h = 1e-3
        expected = 0
        for dt in np.diff(times):
            n_full = int(np.floor(dt / h + 1e-9))
            expected += n_full + (dt - n_full * h > 1e-9 * h)
        assert expected > 2 * (len(times) - 1)
        assert f"sub-steps {expected}," in err, err


@pytest.mark.parametrize("variant", ["nosimd", "noavx"])
def test_portable_arithmetic_gives_the_same_bits(build, system_file, tmp_path, variant):
    """simd.h and regular_sweep.c: the product build (on x86-64 with AVX: the string band's
    sweeps in the VEX encoding), SSE2 alone (-DCAT_NO_AVX) and the portable two-lane
    arithmetic (-DCAT_NO_SIMD) must agree bit for bit."""
    proc, cmd = build[3] if variant == "nosimd" else build[4]
    _, err = proc.communicate()
    _check(subprocess.CompletedProcess(cmd, proc.returncode, "", err), cmd)
    other = build[0] / f"driver_{variant}"
    rows = moving_history(t_end=0.1)
    for opts in (("--kappa", "0.01"), ("--kappa", "0.0", "--algorithm", "MI"), ("--kappa", "0.01", "--factorising")):
        a, _ = run_driver(build[1], system_file, rows, tmp_path, *opts)
        b, _ = run_driver(other, system_file, rows, tmp_path, *opts)
        assert np.array_equal(a, b), opts
    # the rank-k sweeps and dropper space (a window over three sections)
    from catenary_model.line import LineDesign
    from catenary_model.window import window_system
    f = tmp_path / "sys3.txt"
    f.write_text(system_text(window_system(LineDesign(design(2), 3), 1, 4, 1, 20.0)))
    rows = [(t, F, x - 10.0, F2, x2 - 30.0) for t, F, x, F2, x2 in rows]
    for opts in (("--kappa", "0.01"), ("--kappa", "0.0", "--algorithm", "MI")):
        a, _ = run_driver(build[1], f, rows, tmp_path, *opts)
        b, _ = run_driver(other, f, rows, tmp_path, *opts)
        assert np.array_equal(a, b), ("rank 3",) + opts


def test_restore_is_bit_identical_and_failed_steps_roll_back(build, system_file, tmp_path):
    driver = build[1]
    rows = moving_history(t_end=0.2)
    _, err = run_driver(driver, system_file, rows, tmp_path, "--kappa", "0.0", "--check-restore",
                        "--check-rollback")
    assert "bit-identical" in err
    n_failed = int(err.split("rollback check: ")[1].split()[0])
    assert n_failed > 0, err      # max_iter = 1 must fail whenever droppers slacken
    _, err = run_driver(driver, system_file, rows, tmp_path, "--kappa", "0.0", "--check-restore",
                        "--check-rollback", "--factorising")
    assert "bit-identical" in err


def test_rollback_over_substeps(build, system_file, tmp_path):
    driver = build[1]
    times = np.arange(0, 0.1, 5e-3)           # 5 sub-steps per call
    rows = moving_history(times=times)
    _, err = run_driver(driver, system_file, rows, tmp_path, "--kappa", "0.0", "--check-rollback")
    assert int(err.split("rollback check: ")[1].split()[0]) > 0


def test_nonconvergence_reports_error(build, system_file, tmp_path):
    driver = build[1]
    rows = moving_history(t_end=0.1)
    _, err = run_driver(driver, system_file, rows, tmp_path, "--kappa", "0", "--max-iter", "1", expect=3)
    assert "not settled after 1 iterations" in err


def test_position_outside_wire_is_an_error(build, system, system_file, tmp_path):
    driver = build[1]
    L = float(system.wire_x[-1])
    rows = [(0.0, 100.0, 10.0, 0.0, 20.0), (1e-3, 100.0, L + 1.0, 0.0, 20.0)]
    _, err = run_driver(driver, system_file, rows, tmp_path, expect=3)
    assert "outside the contact wire" in err


# --------------------------------------------------------------------------------------
# loader

def tiny_system_text(checksum=None, **override) -> str:
    """A hand-written 4-DOF system (two nodes per wire, interleaved m, c, m, c)."""
    f = dict(
        n_dof="4", bandwidth="2",
        M=["1 2 1 2", "0 0 0", "0.5 0.5"], C=["0.1 0.1 0.1 0.1", "0 0 0", "0 0"],
        K=["300 300 300 300", "-100 0 -100", "-50 -50"],
        ea_coefficient="10", ea_vector="0.5 0 -0.5 0",
        droppers=["0 1 100 50 1", "2 3 100 50 2"],
        wire=["0 -1", "1 1", "2 3", "3 -1"], contact_tension="1000",
        supports=["1.5 -1 -1"],
        defaults="0.01 continuous MK 0.001 0.25 0.5 1e-9 50",
    )
    f.update(override)
    lines = ["CATENARY_SYSTEM 1", "# tiny hand-written system", f"n_dof {f['n_dof']}",
             f"bandwidth {f['bandwidth']}"]
    for name in "MCK":
        lines.append(f"matrix {name}")
        lines += f[name]
    lines += [f"ea_coefficient {f['ea_coefficient']}", f"ea_vector {f['ea_vector']}",
              f"n_droppers {len(f['droppers'])}"] + [f"dropper {d}" for d in f["droppers"]]
    lines += [f"n_wire_nodes {len(f['wire'])}"] + [f"wire_node {w}" for w in f["wire"]]
    lines += [f"contact_tension {f['contact_tension']}"]
    lines += [f"n_supports {len(f['supports'])}"] + [f"support {s}" for s in f["supports"]]
    lines += [f"defaults {f['defaults']}"]
    if checksum is None:
        total = 0.0
        for ln in lines[2:]:
            for tok in ln.split():
                try:
                    total += abs(float(tok))
                except ValueError:
                    pass
        checksum = "%.17g" % total
    lines += [f"checksum {checksum}", "END"]
    return "\n".join(lines) + "\n"


def load(driver, tmp: Path, text: str | bytes):
    sysf = tmp / "s.txt"
    (sysf.write_bytes if isinstance(text, bytes) else sysf.write_text)(text)
    loads = tmp / "l.txt"
    loads.write_text("0 10 1.5\n0.001 10 1.5\n")
    p = subprocess.run([str(driver), str(sysf), str(loads), str(tmp / "o.txt")],
                       capture_output=True, text=True, timeout=30)
    return p.returncode, p.stderr


def test_tiny_system_loads_and_runs(build, tmp_path):
    driver = build[1]
    rc, err = load(driver, tmp_path, tiny_system_text())
    assert rc == 0, err
    out = np.loadtxt(tmp_path / "o.txt", ndmin=2)
    assert out.shape == (2, 1 + 2 + 1 + 2) and np.all(np.isfinite(out))
    assert out[0, 1] > 0.0           # upward load lifts the wire


BAD = [
    (dict(n_dof="0"), 3, "n_dof"),
    (dict(bandwidth="4"), 4, "bandwidth"),
    (dict(M=["1 2 1 2", "0 0", "0.5 0.5"]), 7, "diagonal 1: expected 3 values"),
    (dict(M=["1 2 1 2", "0 0 0 0", "0.5 0.5"]), 7, "extra token"),
    (dict(C=["0.1 nan 0.1 0.1", "0 0 0", "0 0"]), 10, "not a decimal number"),
    (dict(K=["300 1e999 300 300", "-100 0 -100", "-50 -50"]), 14, "not a finite number"),
    (dict(ea_vector="0.5 0 -0.5"), 18, "missing ea_vector value 3"),
    (dict(droppers=["0 7 100 50 1", "2 3 100 50 2"]), 20, "dropper dof_c"),
    (dict(droppers=["0 1 100 -50 1", "2 3 100 50 2"]), 20, "R0 must be > 0"),
    (dict(droppers=["0 1 100 50 1", "0 3 100 50 2"]), 21, "farther apart than the bandwidth"),
    (dict(wire=["0 -1", "1 1", "1 3", "3 -1"]), 25, "not strictly ascending"),
    (dict(wire=["0 -1", "1 1.5", "2 3", "3 -1"]), 24, "not an integer"),
    (dict(contact_tension="-1"), 27, "contact_tension"),
    (dict(supports=["1.5 -2 -1"]), 29, "support dof_contact"),
    (dict(defaults="0.01 linear MK 0.001 0.25 0.5 1e-9 50"), 30, "law must be"),
    (dict(defaults="0.01 paper MK 0.001 0.75 0.5 1e-9 50"), 30, "beta"),
    (dict(defaults="0.01 paper MK 0.001 0.25 0.5 1e-9"), 30, "missing defaults max_iter"),
]


@pytest.mark.parametrize("override,line,what", BAD)
def test_loader_reports_line_and_reason(build, tmp_path, override, line, what):
    driver = build[1]
    rc, err = load(driver, tmp_path, tiny_system_text(**override))
    assert rc == 2, err
    assert f"line {line}:" in err and what in err, err


def test_loader_checksum_version_and_trailer(build, tmp_path):
    driver = build[1]
    rc, err = load(driver, tmp_path, tiny_system_text(checksum="1234.5"))
    assert rc == 2 and "line 31:" in err and "checksum mismatch" in err, err
    rc, err = load(driver, tmp_path, tiny_system_text().replace("CATENARY_SYSTEM 1", "CATENARY_SYSTEM 3"))
    assert rc == 2 and "line 1:" in err and "version 3 not supported" in err, err
    # version 2 (a window over several sections) has `ea_terms k` where version 1 has one term
    rc, err = load(driver, tmp_path, tiny_system_text().replace("CATENARY_SYSTEM 1", "CATENARY_SYSTEM 2"))
    assert rc == 2 and "expected 'ea_terms', found 'ea_coefficient'" in err, err
    rc, err = load(driver, tmp_path, tiny_system_text() + "garbage\n")
    assert rc == 2 and "after END" in err, err
    rc, err = load(driver, tmp_path, tiny_system_text().replace("END\n", ""))
    assert rc == 2 and "expected 'END'" in err, err
    # comments, blank lines and CRLF are fine
    txt = tiny_system_text().replace("\nmatrix C", "\n\n# comment\nmatrix C").replace("\n", "\r\n")
    rc, err = load(driver, tmp_path, txt)
    assert rc == 0, err


def test_exported_system_checksum_is_accepted(build, system_file, tmp_path):
    driver = build[1]
    text = system_file.read_text()
    rc, err = load(driver, tmp_path, text.replace("\n", "\n", 1))
    assert rc == 0, err
    # one changed digit in a matrix value is caught by the checksum
    lines = text.splitlines(keepends=True)
    i = next(k for k, ln in enumerate(lines) if ln.startswith("matrix K")) + 1
    toks = lines[i].split(" ")
    toks[5] = toks[5].replace(toks[5][0], "9" if toks[5][0] != "9" else "8", 1)
    lines[i] = " ".join(toks)
    rc, err = load(driver, tmp_path, "".join(lines))
    assert rc == 2 and "checksum mismatch" in err and f"line {len(lines) - 1}:" in err, err


def test_loader_survives_truncation_and_corruption(asan_driver, tmp_path):
    """Truncate at every few bytes and flip random bytes: the loader must fail cleanly
    (an error naming the line) or succeed, never crash; all under ASan/UBSan."""
    text = tiny_system_text().encode()
    rng = random.Random(1234)
    cuts = sorted(set(list(range(0, len(text) - 2, 3)) + [len(text) - 2]))   # len-1: only the final newline gone
    files = []
    for cut in cuts:
        f = tmp_path / f"cut{cut}.txt"
        f.write_bytes(text[:cut])
        files.append(f)
    for trial in range(300):
        b = bytearray(text)
        for _ in range(rng.randint(1, 3)):
            b[rng.randrange(len(b))] = rng.randrange(256)
        f = tmp_path / f"flip{trial}.txt"
        f.write_bytes(bytes(b))
        files.append(f)
    p = subprocess.run([str(asan_driver), "--check-load", *map(str, files)], capture_output=True,
                       text=True, errors="replace", timeout=120)
    assert p.returncode == 0 and "runtime error" not in p.stderr and "Sanitizer" not in p.stderr, p.stderr[-2000:]
    lines = p.stdout.splitlines()
    assert len(lines) == len(files)
    for f, ln in zip(files, lines):
        if f.name.startswith("cut"):
            assert ln.startswith("error 2: line "), (f.name, ln)
        else:
            assert ln == "ok" or ln.startswith("error 2: line ") or ln.startswith("error 7:"), (f.name, ln)
    assert sum(ln == "ok" for ln in lines) < len(files) / 4      # corruption is mostly caught


def test_line_loader_reads_in_pieces(build, asan_driver, tmp_path):
    """The window resource is read in pieces (the FMU never holds a line's tens of MB whole)
    and each window system parsed again when an integrator needs it: read from the file 64 KiB
    at a time (the product) and 3 bytes at a time (the sanitizer build) it loads the same line
    as parsed from memory, and holds no system once they are released; truncated at every
    ~1000 bytes or with flipped bytes, both ways give the same error naming the line, never a
    crash (ASan/UBSan)."""
    from fmu_helpers import load_script
    text = load_script("fuzz_fmus").fuzz_line_resource()
    good = tmp_path / "line.txt"
    good.write_bytes(text)
    rng = random.Random(2026)
    files = [good]
    for cut in list(range(0, len(text), 997)) + [len(text) - 1]:
        files.append(tmp_path / f"cut{cut}.txt")
        files[-1].write_bytes(text[:cut])
    for trial in range(60):
        b = bytearray(text)
        for _ in range(rng.randint(1, 3)):
            b[rng.randrange(len(b))] = rng.randrange(256)
        files.append(tmp_path / f"flip{trial}.txt")
        files[-1].write_bytes(bytes(b))
    files.append(tmp_path / "after_end.txt")
    files[-1].write_bytes(text + b"extra\n")
    product = subprocess.run([str(build[1]), "--check-line-load", str(good)], capture_output=True, text=True,
                             timeout=60)
    p = subprocess.run([str(asan_driver), "--check-line-load", *map(str, files)], capture_output=True, text=True,
                       errors="replace", timeout=300)
    assert p.returncode == 0 and "runtime error" not in p.stderr and "Sanitizer" not in p.stderr, p.stderr[-2000:]
    lines = p.stdout.splitlines()
    assert len(lines) == len(files) and not any(ln.startswith("differ") for ln in lines), p.stdout[-2000:]
    # the same line both ways; read from the file without a cache no window system stays held
    # once released, with the cache (CAT_LINE_CACHE_BYTES) all 4, with half its bytes 2
    assert lines[0].startswith("ok 6 4 ") and lines[0].endswith(" held 0 4 cached 4 2"), lines[0]
    assert product.stdout.strip() == lines[0], (product.stdout, lines[0])
    for f, ln in zip(files[1:], lines[1:]):
        if f.name.startswith("cut") and f.name != f"cut{len(text) - 1}.txt":
            assert ln.startswith("error 2: line "), (f.name, ln)
        else:
            assert ln.startswith(("ok", "error 2: line ", "error 2: window ", "error 7:")), (f.name, ln)
    n_lines = text.count(b"\n")
    assert lines[-1] == f"error 2: line {n_lines + 1}: content after END", lines[-1]
    assert sum(ln.startswith("ok") for ln in lines) < len(files) / 4      # corruption is mostly caught


def test_line_resource_changed_under_a_loaded_line(asan_driver, tmp_path):
    """A window system parsed again (cat_line_acquire) from a resource truncated or corrupted
    after the load: an error of that acquisition naming the window (CAT_ERR_STATE, 8), never
    a crash (ASan/UBSan, 3-byte pieces); the windows before a cut still parse; a system kept
    in the line's cache is served from it whatever the file became (it is the one loaded)."""
    import re
    from fmu_helpers import load_script
    text = load_script("fuzz_fmus").fuzz_line_resource()
    good = tmp_path / "line.txt"
    good.write_bytes(text)
    starts = [m.end() for m in re.finditer(rb"(?m)^window \d+ \d+\n", text)]
    assert len(starts) == 4
    rng = random.Random(7)
    files, cuts = [], []
    for cut in [0, starts[0] + 10, starts[1] + 5000, starts[2] - 1, starts[3] + 1, len(text) - 100]:
        files.append(tmp_path / f"cut{cut}.txt")
        files[-1].write_bytes(text[:cut])
        cuts.append(cut)
    for trial in range(30):
        b = bytearray(text)
        for _ in range(rng.randint(1, 3)):
            b[rng.randrange(starts[0], len(b))] = rng.randrange(256)
        files.append(tmp_path / f"flip{trial}.txt")
        files[-1].write_bytes(bytes(b))
        cuts.append(None)
    p = subprocess.run([str(asan_driver), "--check-line-changed", str(good), *map(str, files)],
                       capture_output=True, text=True, errors="replace", timeout=300)
    assert p.returncode == 0 and "runtime error" not in p.stderr and "Sanitizer" not in p.stderr, p.stderr[-2000:]
    lines = p.stdout.splitlines()
    assert len(lines) == len(files), p.stdout[-2000:]
    n_failed = 0
    for f, cut, ln in zip(files, cuts, lines):
        m = re.fullmatch(r"nocache ((?:\d )+)cached ((?:\d )+)\| (.*)", ln)
        assert m, (f.name, ln)
        nocache, cached, first = [int(c) for c in m[1].split()], [int(c) for c in m[2].split()], m[3]
        assert cached == [0, 0, 0, 0], (f.name, ln)
        assert set(nocache) <= {0, 8}, (f.name, ln)
        assert (first == "") == (nocache == [0, 0, 0, 0]) and (not first or first.startswith("window ")), ln
        if cut is not None:          # a window whose text the cut leaves whole parses, the others fail
            ends = [s + int(re.search(rb"window \d+ (\d+)\n", text[:s][-40:])[1]) for s in starts]
            assert nocache == [0 if e <= cut else 8 for e in ends], (f.name, ln)
        n_failed += any(nocache)
    assert n_failed > 30 / 2, p.stdout      # corruption is mostly caught


def test_kernel_under_sanitizers(asan_driver, system_file, tmp_path):
    rows = moving_history(t_end=0.05)
    for alg in ("MK", "MI"):
        _, err = run_driver(asan_driver, system_file, rows, tmp_path, "--kappa", "0.0", "--algorithm", alg,
                            "--check-restore", "--check-rollback")
        assert "runtime error" not in err, err


def test_compiles_clean_with_clang_if_present(tmp_path):
    clang = require("clang")
    cmd = [clang, *CFLAGS, "-o", str(tmp_path / "d"), *map(str, SRC), "-lm"]
    p = subprocess.run(cmd, capture_output=True, text=True)
    assert p.returncode == 0 and p.stderr == "", p.stderr


def test_fox_goodwin_without_local_deflection_matches_python(build, tmp_path):
    """The discretisation options of issue 11 item 2 (docs/verification.md §7): Newmark β = 1/12
    (Fox–Goodwin), no local deflection under the load, and a non-default mass mix — all carried
    by the options and the resource's matrices, so the unchanged C kernel must agree to 1e-9 m."""
    import dataclasses
    s = discretise(dataclasses.replace(design(3), local_deflection=False, consistent_mass_fraction=0.7))
    assert s.contact_tension == 0.0
    f = tmp_path / "sys.txt"
    f.write_text(system_text(s))
    rows = moving_history(t_end=0.2)
    beta = 1.0 / 12.0
    for alg in ("MK", "MI"):
        c, _ = run_driver(build[1], f, rows, tmp_path, "--kappa", "0.01", "--algorithm", alg, "--beta", repr(beta))
        py = run_python(s, rows, kappa=0.01, algorithm=alg, beta=beta)
        assert np.max(np.abs(c[:, 1:3] - py[:, 1:3])) <= 1e-9, alg
        assert np.max(py[:, -1]) > 0, "history should slacken droppers"


def _with_kernel_record(text: str, record: list[str]) -> str:
    """The tiny system with lines inserted after contact_tension and the checksum made again."""
    lines = text.splitlines()
    at = next(i for i, ln in enumerate(lines) if ln.startswith("contact_tension")) + 1
    lines = lines[:at] + record + lines[at:]
    total = 0.0
    for ln in lines[2:]:
        if ln.startswith("checksum"):
            lines[lines.index(ln)] = "checksum %.17g" % total
            break
        for tok in ln.split():
            try:
                total += abs(float(tok))
            except ValueError:
                pass
    return "\n".join(lines) + "\n"


KERNEL_RECORDS = [   # (contact_tension, record, None if it loads, else the message)
    ("0", ["contact_kernel 1 3 0.001", "kernel_taps 1e-6 5e-7 1e-7"], None),
    ("1000", ["contact_kernel 1 3 0.001", "kernel_taps 1e-6 5e-7 1e-7"], "exclude each other"),
    ("0", ["contact_kernel 1 3 0.001", "kernel_taps 1e-6 5e-7"], "kernel tap"),
    ("0", ["contact_kernel 1 3 0", "kernel_taps 1e-6 5e-7 1e-7"], "contact_kernel h must be > 0"),
    ("0", ["contact_kernel 1 3 0.001"], "expected 'kernel_taps'"),
    ("0", ["contact_kernel 1 3 0.002", "kernel_taps 1e-6 5e-7 1e-7"], "sampled at h"),
    ("0", ["contact_kernel 2 3 0.001", "kernel_taps 1e-6 5e-7 1e-7", "kernel_taps 1e-6 5e-7 1e-7"],
     "is for 2 loads, n_loads = 1"),
]


@pytest.mark.parametrize("tension,record,what", KERNEL_RECORDS)
def test_loader_contact_kernel_record(build, tmp_path, tension, record, what):
    """The optional moving-load kernel of the resource (fmu_src/catenary/contact_kernel.c): a good
    record loads and runs; a bad one, or one that does not fit the integrator (another h, another
    number of loads), is refused with the reason."""
    driver = build[1]
    rc, err = load(driver, tmp_path, _with_kernel_record(tiny_system_text(contact_tension=tension), record))
    if what is None:
        assert rc == 0, err
        out = np.loadtxt(tmp_path / "o.txt", ndmin=2)
        assert np.all(np.isfinite(out))
    else:
        assert rc != 0 and what in err, err
