"""What bounds the catenary kernel's step: memory traffic, the dependency chain of the banded
solve, or the number of instructions (issue 11, item 2: benchmarks/README.md, "What bounds
the step").

    python benchmarks/bench_kernel_bound.py                 # ≈ 2 min
    python benchmarks/bench_kernel_bound.py --spans 3 10 20 --no-callgrind

Three measurements in one run, on the C driver (fmu_src/tests/catenary_kernel_driver.c, the
FMU's flags), en50318_300's span design, MK, h = 1 ms, the prescribed moving load of
bench_catenary_fmu.py over its first 3 s (or the whole section if shorter):

1. the core's clock as the kernel sees it: a chain of dependent integer adds (one cycle each)
   timed on this core (a VM does not always report its real clock);
2. cost per DOF and step against the number of spans (3 … 100): the kernel's working set is
   ≈ 25–30 doubles per DOF, so 3 spans (≈ 1 500 DOFs) stay in a 512 KiB L2 and 100 spans
   (≈ 49 000) do not fit in it at all.  A flat cost says memory is not the bound;
3. instructions per step inside cat_step (valgrind --tool=callgrind, 1 000 steps of the
   10-span case), hence instructions per DOF and, with 1–2, the instructions per cycle.
   The recurrences of the twisted solve cost ≈ 6 cycles per pair of rows and sweep (a
   dependent multiply then add, 3 + 3 cycles on current x86 cores; two rows per pair), i.e.
   ≈ 6 cycles per DOF for the two sweeps: compare with the measured cycles per DOF;
4. (x86-64) the string band's sweeps in the VEX encoding, as the product runs them on a CPU
   with AVX (regular_sweep.c: the same two-lane operations, whose three-operand form needs
   none of the register copies of SSE2's two-operand one), against the same kernel built with
   -DCAT_NO_AVX (SSE2 only, the kernel before that clone): bit-identical outputs (checked),
   instructions (callgrind) and the 10-span passage timed alternately (min of
   --alternations runs each) — how much the instruction count itself costs.

Results: benchmarks/results/kernel_bound.json.
"""
from __future__ import annotations

import argparse
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import bench_catenary_fmu as bcf  # noqa: E402
from results_file import command, write_result  # noqa: E402

CLOCK_C = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <time.h>
static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec + 1e-9 * t.tv_nsec; }
int main(void)
{
    const long n = 400000000L;
    long x = 0, best_n = 0;
    double best = 1e30;
    int r;
    for (r = 0; r < 5; r++) {
        double t0 = now(), t;
        __asm__ volatile("mov %1, %%rcx\n1:\n"
                         "add $1, %0\nadd $1, %0\nadd $1, %0\nadd $1, %0\n"
                         "add $1, %0\nadd $1, %0\nadd $1, %0\nadd $1, %0\n"
                         "sub $8, %%rcx\njnz 1b\n" : "+r"(x) : "r"(n) : "rcx", "cc");
        t = now() - t0;
        if (t < best) { best = t; best_n = n; }
    }
    printf("%.6f\n", best_n / best / 1e9);
    return (int)(x & 1) * 0;
}
"""

CALLGRIND_CAT_STEP = re.compile(r"^\s*([\d,]+)\s.*cat_step\b", re.M)


def clock_ghz(tmp: Path) -> float | None:
    """Effective clock of this core in GHz (x86-64 only; None elsewhere or without gcc)."""
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None or platform.machine().lower() not in ("x86_64", "amd64"):
        return None
    src, exe = tmp / "clock.c", tmp / "clock"
    src.write_text(CLOCK_C)
    subprocess.run([cc, "-O1", "-o", str(exe), str(src)], check=True)
    return float(subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout)


def instructions_per_step(exe: Path, system, options, tmp: Path, steps: int = 1000) -> float | None:
    """Instructions executed inside cat_step per step (callgrind, inclusive), or None."""
    if shutil.which("valgrind") is None or shutil.which("callgrind_annotate") is None:
        return None
    sys_file, loads = bcf.driver_inputs(system, options, bcf.history(1e9, t_end=steps * bcf.H), tmp)
    out = tmp / "callgrind.out"
    subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", str(exe),
                    str(sys_file), str(loads), str(tmp / "out.txt")],
                   capture_output=True, check=True, timeout=1800)
    ann = subprocess.run(["callgrind_annotate", "--inclusive=yes", str(out)], capture_output=True, text=True,
                         check=True).stdout
    m = CALLGRIND_CAT_STEP.search(ann)
    return None if m is None else int(m[1].replace(",", "")) / steps


def avx_encoding(exe: Path, system, options, tmp: Path, alternations: int, callgrind: bool) -> dict | None:
    """Measurement 4: the product build (VEX sweeps where the CPU has AVX) against -DCAT_NO_AVX
    on the whole en50318_300 passage."""
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return None
    avx, exe = exe, bcf.compile_driver(tmp, ("-DCAT_NO_AVX",), "catenary_kernel_driver_sse2")
    rows = bcf.history(float(system.wire_x[-1]))
    out = {"n_dof": system.n_dof, "steps": len(rows) - 1}
    best = {}
    outputs = {}
    for _ in range(alternations):
        for name, e in (("default", exe), ("avx", avx)):
            d = tmp / f"avx_{name}"
            d.mkdir(exist_ok=True)
            r = bcf.run_driver(e, system, options, rows, d, 1)
            best[name] = min(best.get(name, float("inf")), r["us_per_step"])
            outputs[name] = (d / "out.txt").read_bytes()
    out.update(us_per_step_default=best["default"], us_per_step_avx=best["avx"],
               time_ratio=best["avx"] / best["default"], outputs_identical=outputs["default"] == outputs["avx"],
               alternations=alternations)
    if callgrind:
        d = tmp / "avx_callgrind"
        d.mkdir()
        n_default = instructions_per_step(exe, system, options, d)
        n_avx = instructions_per_step(avx, system, options, d)
        if n_default and n_avx:
            out.update(instructions_per_step_default=n_default, instructions_per_step_avx=n_avx,
                       instruction_ratio=n_avx / n_default)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--spans", type=int, nargs="+", default=[3, 5, 10, 20, 50, 100])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--no-callgrind", action="store_true")
    ap.add_argument("--alternations", type=int, default=8, help="default/-mavx runs each, alternating")
    ap.add_argument("--json", default=str(ROOT / "benchmarks/results/kernel_bound.json"))
    a = ap.parse_args(argv)
    from catenary_model.discretise import discretise
    from scenarios.scenario import load_scenario
    sc = load_scenario(ROOT / "scenarios" / "en50318_300.toml")
    options = bcf.runner_case.solver_options(sc)
    span = sc.catenary.span_lengths[0]
    tmp = Path(tempfile.mkdtemp(prefix="bench_kernel_bound_"))
    try:
        exe = bcf.compile_driver(tmp)
        ghz = clock_ghz(tmp)
        sizes = []
        for n in a.spans:
            system = discretise(bcf.spans(sc.catenary, n))
            d = tmp / f"size_{n}"
            d.mkdir()
            t_end = min(3.0, 0.999 * span * n / bcf.SPEED)
            r = bcf.run_driver(exe, system, options, bcf.history(1e9, t_end=t_end), d, a.repeat)
            r.update(n_spans=n, simulated_window_s=t_end, load_average=bcf.load_average())
            if ghz:
                r["cycles_per_dof_step"] = r["ns_per_dof_step"] * ghz
            sizes.append(r)
            print(f"  {n} spans, {r['n_dof']} DOFs: {r['us_per_step']:.2f} us/step, {r['ns_per_dof_step']:.2f} ns "
                  f"per DOF and step", file=sys.stderr)
        ipc = None
        if not a.no_callgrind:
            ten = next((r for r in sizes if r["n_spans"] == 10), None)
            system = discretise(bcf.spans(sc.catenary, 10))
            d = tmp / "callgrind"
            d.mkdir()
            per_step = instructions_per_step(exe, system, options, d)
            if per_step is not None:
                ipc = {"instructions_per_step": per_step, "n_dof": system.n_dof,
                       "instructions_per_dof_step": per_step / system.n_dof}
                if ghz and ten:
                    ipc["instructions_per_cycle"] = ipc["instructions_per_dof_step"] / ten["cycles_per_dof_step"]
        avx = avx_encoding(exe, discretise(bcf.spans(sc.catenary, 10)), options, tmp, a.alternations,
                           not a.no_callgrind)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    info = {"command": command("bench_kernel_bound.py", argv),
            "date": time.strftime("%Y-%m-%d %H:%M"), "machine": platform.platform(), "cpus": os.cpu_count(),
            "cpu": _cpu_name(), "clock_ghz": ghz, "sizes": sizes, "callgrind": ipc, "avx_encoding": avx}
    write_result(Path(a.json), info)
    print_table(info)
    print(f"\nwritten {a.json}")
    return 0


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def print_table(info: dict) -> None:
    ghz = info["clock_ghz"]
    print(f"\n{info['cpu']}, effective clock {ghz:.2f} GHz" if ghz else f"\n{info['cpu']}")
    print("\n| spans | DOFs | µs per step | ns per DOF and step | cycles per DOF and step | × the 10-span cost |")
    print("|---|---|---|---|---|---|")
    ten = next((r for r in info["sizes"] if r["n_spans"] == 10), None)
    for r in info["sizes"]:
        cyc = f"{r['cycles_per_dof_step']:.1f}" if "cycles_per_dof_step" in r else "–"
        rel = f"{r['ns_per_dof_step'] / ten['ns_per_dof_step']:.2f}" if ten else "–"
        print(f"| {r['n_spans']} | {r['n_dof']} | {r['us_per_step']:.2f} | {r['ns_per_dof_step']:.2f} | {cyc} | {rel} |")
    c = info["callgrind"]
    if c:
        line = (f"\ncallgrind, 10 spans: {c['instructions_per_step']:.0f} instructions per step inside cat_step, "
                f"{c['instructions_per_dof_step']:.1f} per DOF")
        if "instructions_per_cycle" in c:
            line += f", {c['instructions_per_cycle']:.2f} per cycle"
        print(line)
    v = info["avx_encoding"]
    if v:
        line = (f"\nsweeps in the VEX encoding against SSE2 only (-DCAT_NO_AVX), 10 spans, whole passage, min of "
                f"{v['alternations']}: {v['us_per_step_default']:.2f} → {v['us_per_step_avx']:.2f} µs per step "
                f"(× {v['time_ratio']:.3f}), "
                f"outputs {'bit-identical' if v['outputs_identical'] else 'DIFFERENT'}")
        if "instruction_ratio" in v:
            line += (f"; instructions per step {v['instructions_per_step_default']:.0f} → "
                     f"{v['instructions_per_step_avx']:.0f} (× {v['instruction_ratio']:.3f})")
        print(line)


if __name__ == "__main__":
    sys.exit(main())
