"""Speed of the catenary FMU alone, of its C kernel, and of the Python solver (benchmarks/README.md,
"Catenary FMU"), measured in one run.

    python benchmarks/bench_catenary_fmu.py [--repeat R] [--quick]

Load: a prescribed contact force F(t) = 120 + 30 sin(2π·5 t) N moving at 83.3 m/s (300 km/h)
from the section start (x = 0) to its end — what a pantograph puts on the catenary, without
the pantograph.  h = 1 ms, one communication step per internal step.

(a) en50318_300 (10 spans × 60 m, κ = 1 %, continuous law, MK) at the scenario's 0.25 m
    elements and at 0.5 m:
    * the catenary FMU through fmpy's low-level API (cosim.master.FmuInstance: raw
      fmi2/fmi3 calls on preallocated ctypes buffers, as the co-simulation master does):
      wall time of the whole loop (set F_contact_1, x_1; doStep; get z_wire_1) and the time
      inside doStep alone; FMI 2 and FMI 3;
    * the same load history through the C driver fmu_src/tests/catenary_kernel_driver.c (the
      kernel without any FMI or Python overhead; compute time only, I/O excluded).
(b) the Python monolithic solver on the same scenario (simulation.run.run_monolithic:
    catenary + pantograph, MK, h = 1 ms) and, as the like-for-like reference, the Python
    CatenaryIntegrator alone under the same prescribed load; ratios to the FMU.
(c) cost against the number of spans (10, 20, 50, 100 spans of the same per-span design,
    MK, h = 1 ms) with the driver, 0.25 m and 0.5 m elements: µs per step and ns per DOF and
    step, over the same 3 s of the passage for every size (the load crosses the same 4
    spans, so only the system size changes).
(d) MI at h = 1 ms on en50318_300 (FMU and driver).

Every timing is the best of R repetitions (the machine is shared: the best run is the one
least disturbed by other jobs); the load average (os.getloadavg) is recorded before and
after each part, and a fixed reference loop is timed at the start and at the end to show how
loaded the machine was.  Results: benchmarks/results/catenary_fmu.json
(catenary_fmu_quick.json with --quick: 4 spans instead of 10 and a shorter size sweep).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from catenary_model.discretise import discretise  # noqa: E402
from fmu_builder.cache import build_fmus  # noqa: E402
from fmu_builder.resource import system_text  # noqa: E402
from fmu_builder.catenary_fmu import ALGORITHMS  # noqa: E402
from catenary_model.solver import CatenaryIntegrator  # noqa: E402
from simulation import case as runner_case  # noqa: E402
from simulation.run import run_monolithic  # noqa: E402
from cosim.host import FmuInstance  # noqa: E402
from scenarios.scenario import load_scenario  # noqa: E402

H = 1e-3
SPEED = 83.3
KERNEL_SOURCES = [ROOT / "fmu_src/tests/catenary_kernel_driver.c"] + sorted(
    p for p in (ROOT / "fmu_src/catenary").glob("*.c") if p.name != "model.c")
CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-fvisibility=hidden", "-fPIC", "-O2"]   # the FMU's


def force(t: float) -> float:
    return 120.0 + 30.0 * math.sin(2 * math.pi * 5.0 * t)


def history(length: float, t_end: float | None = None) -> list[tuple[float, float, float]]:
    """(t, F, x) at every communication point, x from 0 to the section end (or to t_end)."""
    t_end = length / SPEED if t_end is None else t_end
    n = int(math.floor(t_end / H + 1e-9))
    return [(k * H, force(k * H), min(SPEED * k * H, length)) for k in range(n + 1)]


def spans(design, n: int, element_length: float | None = None):
    """n spans of the scenario's first span (same per-span design)."""
    d = replace(design, span_lengths=(design.span_lengths[0],) * n,
                dropper_positions=(design.dropper_positions[0],) * n,
                contact_presag=(design.contact_presag[0],) * n)
    return d if element_length is None else replace(d, element_length=element_length)


def load_average():
    return list(os.getloadavg()) if hasattr(os, "getloadavg") else None


def reference_loop(n: int = 1_000_000) -> float:
    """Seconds for a fixed pure-Python loop (a load indicator; ≈ 0.05 s on an idle core)."""
    t0 = time.perf_counter()
    s = 0
    for i in range(n):
        s += i & 7
    return time.perf_counter() - t0


def cpu_jiffies() -> tuple[int, int] | None:
    """(steal, total) CPU jiffies of the machine from /proc/stat (Linux), else None."""
    try:
        fields = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    except (OSError, ValueError):
        return None
    return (fields[7] if len(fields) > 7 else 0), sum(fields[:8])


class Probe:
    """How loaded the (shared) machine was during one measurement: load average before and
    after, the fraction of CPU time stolen by the hypervisor, and a reference loop timed just
    before."""

    def __init__(self):
        self.load0 = load_average()
        self.cpu0 = cpu_jiffies()
        self.reference_s = reference_loop()

    def done(self) -> dict:
        out = {"load_average": [self.load0, load_average()], "reference_loop_s": self.reference_s}
        cpu1 = cpu_jiffies()
        if self.cpu0 and cpu1 and cpu1[1] > self.cpu0[1]:
            out["steal_fraction"] = (cpu1[0] - self.cpu0[0]) / (cpu1[1] - self.cpu0[1])
        return out


# --------------------------------------------------------------------------- FMU through fmpy

def run_fmu(fmu: Path, rows, params: dict, work: Path) -> dict:
    """One passage through the FMU on the master's raw-call path; wall time of the loop and
    the time spent inside doStep."""
    inst = FmuInstance(fmu, "catenary", work)
    try:
        inst.set({"n_pantographs": 1, **params})
        inst.enter_initialization(rows[0][0])
        inst.set({"F_contact_1": rows[0][1], "x_1": rows[0][2]})
        inst.exit_initialization()
        port_in = inst.real_port(["F_contact_1", "x_1"])
        port_out = inst.real_port(["z_wire_1"])
        iterations = inst.real_port(["iterations"], integer=True)
        inst.step_time = 0.0
        z_max, it_total = -math.inf, 0
        t0 = time.perf_counter()
        for k in range(1, len(rows)):
            t, F, x = rows[k]
            port_in.set((F, x))
            inst.fast_step(rows[k - 1][0], t - rows[k - 1][0], False)
            z = port_out.get()[0]
            if z > z_max:
                z_max = z
        wall = time.perf_counter() - t0
        it_total = iterations.get()[0]
        return {"wall_s": wall, "dostep_s": inst.step_time, "z_max_m": z_max, "last_iterations": it_total}
    finally:
        inst.close()
        shutil.rmtree(work, ignore_errors=True)


def best_fmu(fmu: Path, rows, params: dict, repeat: int, tmp: Path, label: str) -> dict:
    runs = [run_fmu(fmu, rows, params, tmp / f"u_{label}_{r}") for r in range(repeat)]
    best = min(runs, key=lambda r: r["wall_s"])
    best_step = min(r["dostep_s"] for r in runs)
    sim = rows[-1][0] - rows[0][0]
    steps = len(rows) - 1
    return {"steps": steps, "simulated_s": sim, "wall_s": best["wall_s"], "dostep_s": best_step,
            "rtf_total": sim / best["wall_s"], "rtf_dostep": sim / best_step,
            "us_per_step_total": 1e6 * best["wall_s"] / steps, "us_per_step_dostep": 1e6 * best_step / steps,
            "us_per_step_outside_dostep": 1e6 * (best["wall_s"] - best["dostep_s"]) / steps,
            "z_max_m": best["z_max_m"], "all_wall_s": [r["wall_s"] for r in runs],
            "all_dostep_s": [r["dostep_s"] for r in runs]}


# --------------------------------------------------------------------------- C driver

def compile_driver(out: Path, extra_flags: tuple[str, ...] = (), name: str = "catenary_kernel_driver") -> Path:
    """The driver with the FMU's flags (plus ``extra_flags``) as out/name."""
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        raise SystemExit("no C compiler")
    exe = out / name
    subprocess.run([cc, *CFLAGS, *extra_flags, "-o", str(exe), *map(str, KERNEL_SOURCES), "-lm"], check=True)
    return exe


DRIVER_LINE = re.compile(r"n_dof (\d+), (\d+) steps x (\d+) runs, simulated ([\d.e+-]+) s, compute ([\d.e+-]+) s, "
                         r"([\d.]+)x real time, ([\d.]+) us/step, total iterations (\d+), sub-steps (\d+), "
                         r"factorisations (\d+), dropper-space (\w+), fallbacks (\d+)")


def driver_inputs(system, options, rows, tmp: Path) -> tuple[Path, Path]:
    """The driver's system file and load history (t, F, x rows) in tmp."""
    sys_file, loads = tmp / "system.txt", tmp / "loads.txt"
    sys_file.write_text(system_text(system, options))
    loads.write_text("".join(f"{t:.17g} {F:.17g} {x:.17g}\n" for t, F, x in rows))
    return sys_file, loads


def run_driver(exe: Path, system, options, rows, tmp: Path, repeat: int, algorithm="MK") -> dict:
    sys_file, loads = driver_inputs(system, options, rows, tmp)
    best = None
    for _ in range(repeat):
        p = subprocess.run([str(exe), str(sys_file), str(loads), str(tmp / "out.txt"), "--algorithm", algorithm],
                           capture_output=True, text=True, timeout=3600)
        if p.returncode != 0:
            raise RuntimeError(f"driver failed: {p.stderr}")
        m = DRIVER_LINE.search(p.stderr)
        if m is None:
            raise RuntimeError(f"unexpected driver output: {p.stderr}")
        r = {"n_dof": int(m[1]), "steps": int(m[2]), "simulated_s": float(m[4]), "compute_s": float(m[5]),
             "total_iterations": int(m[8]), "factorisations": int(m[10]), "dropper_space": m[11] == "on",
             "fallbacks": int(m[12])}
        if best is None or r["compute_s"] < best["compute_s"]:
            best = r
    best["rtf"] = best["simulated_s"] / best["compute_s"]
    best["us_per_step"] = 1e6 * best["compute_s"] / best["steps"]
    best["ns_per_dof_step"] = 1e3 * best["us_per_step"] / best["n_dof"]
    best["mean_iterations"] = best["total_iterations"] / best["steps"]
    out = np.loadtxt(tmp / "out.txt", ndmin=2)
    best["z_max_m"] = float(out[:, 1].max())
    return best


# --------------------------------------------------------------------------- Python

def run_python_alone(system, options, rows) -> dict:
    ci = CatenaryIntegrator(system, options)
    t0 = time.perf_counter()
    ci.static([rows[0][1]], [rows[0][2]])
    z_max = -math.inf
    for k in range(1, len(rows)):
        t, F, x = rows[k]
        ci.step(t - rows[k - 1][0], [F], [x])
        z_max = max(z_max, ci.wire_displacement(x, F)[0])
    wall = time.perf_counter() - t0
    sim = rows[-1][0] - rows[0][0]
    return {"steps": len(rows) - 1, "simulated_s": sim, "wall_s": wall, "rtf": sim / wall,
            "us_per_step": 1e6 * wall / (len(rows) - 1), "z_max_m": z_max}


# --------------------------------------------------------------------------- main

def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3, help="repetitions per timing (best is kept)")
    ap.add_argument("--quick", action="store_true", help="4 spans, sizes 10 and 20 only, 1 repetition")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    repeat = 1 if a.quick else max(1, a.repeat)
    sc = load_scenario(ROOT / "scenarios" / "en50318_300.toml")
    n_spans = 4 if a.quick else sc.catenary.n_spans
    sizes = (10, 20) if a.quick else (10, 20, 50, 100)
    meshes = (sc.catenary.element_length, 0.5)
    options = runner_case.solver_options(sc)
    info = {"command": "python benchmarks/bench_catenary_fmu.py" + (" --quick" if a.quick else "")
            + (f" --repeat {a.repeat}" if a.repeat != 3 and not a.quick else ""),
            "date": time.strftime("%Y-%m-%d %H:%M"), "machine": platform.platform(), "cpu": platform.processor(),
            "cpus": os.cpu_count(), "python": platform.python_version(), "repeat": repeat,
            "scenario": sc.name, "n_spans": n_spans, "speed_m_s": SPEED, "h_s": H,
            "load": "F = 120 + 30 sin(2 pi 5 t) N at x = 83.3 t, from the section start to its end",
            "kappa": sc.catenary.droppers.kappa, "law": sc.catenary.droppers.law, "shared_machine": True,
            "load_average": {"start": load_average()}, "reference_loop_s": {"start": reference_loop()},
            "steal_jiffies_start": cpu_jiffies()}
    print(f"load average {info['load_average']['start']}, reference loop {info['reference_loop_s']['start']:.3f} s",
          file=sys.stderr)
    tmp = Path(tempfile.mkdtemp(prefix="bench_catenary_fmu_"))
    try:
        exe = compile_driver(tmp)
        design10 = spans(sc.catenary, n_spans)
        part_a, part_d = [], []
        python = {}
        for el in meshes:
            system = discretise(replace(design10, element_length=el))
            rows = history(design10.length)
            print(f"{n_spans} spans, {el} m: {system.n_dof} DOFs, {len(rows) - 1} steps", file=sys.stderr)
            fmu = {}
            for v in (2, 3):
                t0 = time.perf_counter()
                fmu[v] = build_fmus(system, options, tmp / f"fmu_{el}_{v}", v)[0]
                print(f"  built FMI {v} FMU in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
            for alg in ("MK", "MI"):
                params = {"algorithm": ALGORITHMS.index(alg)}
                probe = Probe()
                entry = {"element_length_m": el, "n_dof": system.n_dof, "algorithm": alg}
                for v in (2, 3) if alg == "MK" else (2,):
                    entry[f"fmu_fmi{v}"] = best_fmu(fmu[v], rows, params, repeat, tmp, f"{el}_{alg}_{v}")
                    r = entry[f"fmu_fmi{v}"]
                    print(f"  {alg} FMU FMI {v}: {r['rtf_total']:.1f}x real time (loop), {r['rtf_dostep']:.1f}x "
                          f"(inside doStep), {r['us_per_step_dostep']:.1f} us/step in doStep, "
                          f"{r['us_per_step_outside_dostep']:.1f} us/step outside", file=sys.stderr)
                d = tmp / f"drv_{el}_{alg}"
                d.mkdir()
                entry["driver"] = run_driver(exe, system, replace(options, algorithm=alg), rows, d, repeat, alg)
                r = entry["driver"]
                print(f"  {alg} driver: {r['rtf']:.1f}x real time, {r['us_per_step']:.2f} us/step, "
                      f"{r['mean_iterations']:.2f} iterations/step", file=sys.stderr)
                entry["machine"] = probe.done()
                (part_a if alg == "MK" else part_d).append(entry)
            if el == sc.catenary.element_length:
                # (b) the Python solver on the same scenario
                probe = Probe()
                sc_b = replace(sc, catenary=design10)
                mono = run_monolithic(sc_b, system=system, algorithm="MK", h=H)
                sim = float(mono.t[-1])
                python["monolithic"] = {"steps": int(len(mono.t) - 1), "simulated_s": sim, "wall_s": mono.wall_time,
                                        "rtf": sim / mono.wall_time,
                                        "us_per_step": 1e6 * mono.wall_time / (len(mono.t) - 1),
                                        "mean_iterations": float(mono.iterations[1:].mean())}
                print(f"  Python monolithic: {python['monolithic']['rtf']:.3f}x real time", file=sys.stderr)
                python["catenary_alone"] = run_python_alone(system, options, rows)
                print(f"  Python CatenaryIntegrator alone: {python['catenary_alone']['rtf']:.3f}x real time",
                      file=sys.stderr)
                python["machine"] = probe.done()
                python["element_length_m"] = el
                python["n_dof"] = system.n_dof
        # FMU / driver agree with Python on the passage (a sanity check of what was timed)
        mk025 = part_a[0]
        python["z_max_check_m"] = {"python": python["catenary_alone"]["z_max_m"],
                                   "fmu": mk025["fmu_fmi2"]["z_max_m"], "driver": mk025["driver"]["z_max_m"]}
        ratios = {"fmu_loop_over_python_alone": mk025["fmu_fmi2"]["rtf_total"] / python["catenary_alone"]["rtf"],
                  "fmu_dostep_over_python_alone": mk025["fmu_fmi2"]["rtf_dostep"] / python["catenary_alone"]["rtf"],
                  "driver_over_python_alone": mk025["driver"]["rtf"] / python["catenary_alone"]["rtf"],
                  "fmu_loop_over_monolithic": mk025["fmu_fmi2"]["rtf_total"] / python["monolithic"]["rtf"],
                  "driver_over_monolithic": mk025["driver"]["rtf"] / python["monolithic"]["rtf"]}

        # (c) cost against the number of spans
        part_c = []
        window = history(1e9, t_end=3.0)
        for el in meshes:
            for n in sizes:
                system = discretise(spans(sc.catenary, n, el))
                d = tmp / f"size_{el}_{n}"
                d.mkdir()
                probe = Probe()
                r = run_driver(exe, system, options, window, d, repeat)
                r.update(n_spans=n, element_length_m=el, machine=probe.done())
                part_c.append(r)
                print(f"  {n} spans, {el} m, {r['n_dof']} DOFs: {r['us_per_step']:.2f} us/step, "
                      f"{r['ns_per_dof_step']:.2f} ns/DOF/step, {r['rtf']:.1f}x real time", file=sys.stderr)
        fits = {}
        for el in meshes:
            pts = [(r["n_dof"], r["us_per_step"]) for r in part_c if r["element_length_m"] == el]
            slope, intercept = np.polyfit([p[0] for p in pts], [p[1] for p in pts], 1)
            fits[str(el)] = {"us_per_step_per_dof": float(slope), "us_per_step_at_zero": float(intercept)}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    info["load_average"]["end"] = load_average()
    info["reference_loop_s"]["end"] = reference_loop()
    j0, j1 = info.pop("steal_jiffies_start"), cpu_jiffies()
    if j0 and j1 and j1[1] > j0[1]:
        info["steal_fraction_whole_run"] = (j1[0] - j0[0]) / (j1[1] - j0[1])
    refs = [e["machine"]["reference_loop_s"] for e in part_a + part_d + part_c] + [python["machine"]["reference_loop_s"]]
    info["reference_loop_best_s"] = min(refs)
    info.update(fmu_and_driver_mk=part_a, python=python, ratios=ratios, spans_sweep=part_c,
                spans_sweep_linear_fit=fits, mi=part_d)
    aim = {}
    for e in part_a:
        aim[f"{e['element_length_m']} m"] = {
            "driver_rtf": e["driver"]["rtf"], "fmu_dostep_rtf": e["fmu_fmi2"]["rtf_dostep"],
            "fmu_loop_rtf": e["fmu_fmi2"]["rtf_total"],
            "met_by_driver": e["driver"]["rtf"] >= 100, "met_inside_doStep": e["fmu_fmi2"]["rtf_dostep"] >= 100,
            "met_through_fmpy_loop": e["fmu_fmi2"]["rtf_total"] >= 100,
            # what an idle machine would give if everything slowed down like the reference loop
            "driver_rtf_scaled_by_reference_loop": e["driver"]["rtf"] * e["machine"]["reference_loop_s"]
            / info["reference_loop_best_s"]}
    info["aim_100x_real_time_10_spans"] = aim
    out = Path(a.out) if a.out else ROOT / "benchmarks" / "results" / (
        "catenary_fmu_quick.json" if a.quick else "catenary_fmu.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(info, indent=2))
    print_tables(info)
    print(f"\nwritten {out}")
    return 0


def _machine(m: dict) -> str:
    steal = m.get("steal_fraction")
    return f"{m['reference_loop_s']:.3f} s, {m['load_average'][0][0]:.1f}" + (f", {100 * steal:.0f} %" if steal is not None else "")


def print_tables(info: dict) -> None:
    la = info["load_average"]
    steal = info.get("steal_fraction_whole_run")
    print(f"\n{info['scenario']} ({info['n_spans']} spans), moving 120 ± 30 N at 300 km/h, h = 1 ms, best of "
          f"{info['repeat']}; load average start {la['start'][0]:.2f}, end {la['end'][0]:.2f} "
          f"({info['cpus']} CPUs, shared machine)"
          + (f", CPU steal {100 * steal:.0f} % over the run" if steal is not None else "")
          + f"; reference loop best {info['reference_loop_best_s']:.3f} s\n")
    print("machine column: reference loop just before (≈ 0.05 s idle), load average, CPU steal during the part\n")
    print("| algorithm | elements | DOFs | path | µs/step | real-time factor | machine |")
    print("|---|---|---|---|---|---|---|")
    for e in info["fmu_and_driver_mk"] + info["mi"]:
        base = f"| {e['algorithm']} | {e['element_length_m']:g} m | {e['n_dof']} "
        m = _machine(e["machine"])
        for v in (2, 3):
            f = e.get(f"fmu_fmi{v}")
            if f is None:
                continue
            print(base + f"| FMU FMI {v} via fmpy raw calls, whole loop | {f['us_per_step_total']:.1f} "
                  f"| {f['rtf_total']:.1f} | {m} |")
            print(base + f"| FMU FMI {v}, inside doStep only | {f['us_per_step_dostep']:.1f} | {f['rtf_dostep']:.1f} "
                  f"| {m} |")
        dr = e["driver"]
        print(base + f"| C driver (kernel alone) | {dr['us_per_step']:.2f} | {dr['rtf']:.1f} | {m} |")
    p = info["python"]
    m = _machine(p["machine"])
    print(f"| MK | {p['element_length_m']:g} m | {p['n_dof']} | Python CatenaryIntegrator alone | "
          f"{p['catenary_alone']['us_per_step']:.0f} | {p['catenary_alone']['rtf']:.3f} | {m} |")
    print(f"| MK | {p['element_length_m']:g} m | {p['n_dof']} | Python monolithic (with pantograph) | "
          f"{p['monolithic']['us_per_step']:.0f} | {p['monolithic']['rtf']:.3f} | {m} |")
    r = info["ratios"]
    print(f"\nratios (MK, {p['element_length_m']:g} m): FMU loop / Python alone {r['fmu_loop_over_python_alone']:.0f}x, "
          f"FMU doStep / Python alone {r['fmu_dostep_over_python_alone']:.0f}x, driver / Python alone "
          f"{r['driver_over_python_alone']:.0f}x, FMU loop / monolithic {r['fmu_loop_over_monolithic']:.0f}x, "
          f"driver / monolithic {r['driver_over_monolithic']:.0f}x")
    print("\n| spans | elements | DOFs | µs/step | ns per DOF and step | real-time factor | machine |")
    print("|---|---|---|---|---|---|---|")
    for s in info["spans_sweep"]:
        print(f"| {s['n_spans']} | {s['element_length_m']:g} m | {s['n_dof']} | {s['us_per_step']:.1f} | "
              f"{s['ns_per_dof_step']:.2f} | {s['rtf']:.1f} | {_machine(s['machine'])} |")
    for el, fit in info["spans_sweep_linear_fit"].items():
        print(f"linear fit, {el} m: {1e3 * fit['us_per_step_per_dof']:.2f} ns/DOF + {fit['us_per_step_at_zero']:.1f} µs")
    print("\naim >= 100x real time, 10 spans:")
    for mesh, a in info["aim_100x_real_time_10_spans"].items():
        print(f"  {mesh}: driver {a['driver_rtf']:.1f}x, inside doStep {a['fmu_dostep_rtf']:.1f}x, fmpy loop "
              f"{a['fmu_loop_rtf']:.1f}x (driver scaled by the reference loop: {a['driver_rtf_scaled_by_reference_loop']:.0f}x)")


if __name__ == "__main__":
    sys.exit(main())
