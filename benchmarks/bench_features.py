"""What each real-catenary feature of issue 22 costs per step (benchmarks/README.md, "Real
catenaries: the cost of each feature"), measured in one run.

    python benchmarks/bench_features.py [--repeat R] [--out benchmarks/results/features.json]

The design is en50318_300's section (10 spans × 60 m, its 0.35 m elements) on the discretisation
the lines use (static local deflection, trapezoidal rule, h = 1 ms: ``former_default``), once
plain and once with each feature of ``[catenary]`` alone, then all together:

* ``encumbrance`` per support — 1.2 m at the section ends, 1.1–1.4 m between [open: a varied
  profile, only its cost is measured];
* ``steady_arm`` per support — masses 0.8–1.6 kg, springs 0–200 N/m [open];
* ``stitch_wire`` — 18 m, 3 kN, 0.31 kg/m, clamps 0.2 kg [likely: Re 330, docs/physics.md §13];
* ``irregularity`` — the PSD form, RMS 2 mm over 5–120 m wavelengths (wavelength_min, wavelength_max), slope 2, seed 1 [open].

Load: the prescribed contact force of benchmarks/bench_catenary_fmu.py (120 + 30 sin(2π 5 t) N
at 300 km/h from the section start) over the first 3 s.  For each: the C kernel alone
(fmu_src/tests/catenary_kernel_driver.c with the FMU's flags; compute time, best of R), the
Python CatenaryIntegrator (one run), the DOFs, half-bandwidth and iterations per step; the
ratio of each to the plain design.  The load average and a reference loop are recorded with
each measurement (the machine is shared: the walls are the best of R, not timings).
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.bench_catenary_fmu import Probe, compile_driver, history, run_driver, run_python_alone  # noqa: E402
from benchmarks.results_file import command, write_result  # noqa: E402

T_END = 3.0
FEATURES = ("plain", "encumbrance", "steady_arms", "stitch_wire", "irregularity", "all")
ENCUMBRANCE = "encumbrance = [1.2, 1.3, 1.4, 1.3, 1.1, 1.2, 1.3, 1.4, 1.3, 1.1, 1.2]"
ARMS = ("mass = [0.8, 1.0, 1.2, 1.6, 1.0, 0.8, 1.2, 1.6, 1.0]\n"
        "stiffness = [0.0, 50.0, 100.0, 200.0, 0.0, 50.0, 100.0, 200.0, 0.0]")
STITCH = "[catenary.stitch_wire]\nlength = 18.0\ntension = 3000.0\nlinear_mass = 0.31\nclamp_mass = 0.2\n"
IRREGULARITY = ("[catenary.irregularity]\nrms = 0.002\nwavelength_min = 5.0\nwavelength_max = 120.0\n"
                "slope = 2.0\nseed = 1\n")


def scenario_text(feature: str) -> str:
    """en50318_300.toml with the feature (or all of them) in its [catenary] tables."""
    import re
    text = (ROOT / "scenarios" / "en50318_300.toml").read_text()
    # the lines' discretisation (former_default: static local deflection, trapezoidal at 1 ms),
    # written into the file so the gate checks the step the run takes
    for pat, new in ((r"(?m)^time_step = [^#\n]*", "time_step = 1.0e-3 "), (r"(?m)^beta = [^#\n]*", "beta = 0.25 "),
                     (r"(?m)^communication_step = [^#\n]*", "communication_step = 1.0e-3 "),
                     (r'(?m)^local_deflection = [^#\n]*', "local_deflection = true ")):
        text, n = re.subn(pat, new, text, count=1)
        assert n == 1, pat
    every = feature == "all"
    if feature == "encumbrance" or every:
        text, n = re.subn(r"(?m)^encumbrance = .*$", ENCUMBRANCE, text, count=1)
        assert n == 1
    if feature == "steady_arms" or every:
        text, n = re.subn(r"(?ms)^(\[catenary\.steady_arm\]\n)mass = [^\n]*\nstiffness = [^\n]*", r"\g<1>" + ARMS,
                          text, count=1)
        assert n == 1, "en50318_300.toml's [catenary.steady_arm] starts with mass, stiffness"
    extra = (STITCH if feature == "stitch_wire" or every else "") + (IRREGULARITY if feature == "irregularity" or every
                                                                    else "")
    if extra:
        i = text.index("\n[catenary.messenger]")
        text = text[:i] + "\n" + extra + text[i:]
    return text


def design_of(feature: str, folder: Path):
    from scenarios.scenario import load_scenario
    from simulation.case import former_default, solver_options
    f = folder / f"{feature}.toml"
    f.write_text(scenario_text(feature))
    sc = former_default(load_scenario(f))
    return sc, solver_options(sc)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3, help="best of R driver runs (default 3)")
    ap.add_argument("--out", type=Path, default=None, help="result JSON (default: none)")
    a = ap.parse_args(argv)
    from catenary_model.discretise import discretise
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-features-") as tmp:
        tmp = Path(tmp)
        exe = compile_driver(tmp)
        for feature in FEATURES:
            sc, opts = design_of(feature, tmp)
            system = discretise(sc.catenary)
            load = history(sc.catenary.length, T_END)
            probe = Probe()
            c = run_driver(exe, system, opts, load, tmp, a.repeat)
            py = run_python_alone(system, opts, load)
            rows.append({"feature": feature, "n_dof": system.n_dof, "half_bandwidth": system.M.shape[0] - 1,
                         "kernel_us_per_step": round(c["us_per_step"], 2), "kernel_rtf": round(c["rtf"], 1),
                         "kernel_iterations_per_step": round(c["mean_iterations"], 3),
                         "python_us_per_step": round(py["us_per_step"], 1), "z_max_mm": round(1e3 * c["z_max_m"], 3),
                         "machine": probe.done()})
            base = rows[0]
            r = rows[-1]
            r["kernel_over_plain"] = round(r["kernel_us_per_step"] / base["kernel_us_per_step"], 3)
            r["python_over_plain"] = round(r["python_us_per_step"] / base["python_us_per_step"], 3)
            print(f"{feature:<13} {r['n_dof']:>5} DOFs  band {r['half_bandwidth']}  kernel {r['kernel_us_per_step']:8.1f} "
                  f"us/step ({r['kernel_over_plain']:.2f} x plain, {r['kernel_iterations_per_step']:.2f} it/step)  "
                  f"Python {r['python_us_per_step']:8.1f} us/step ({r['python_over_plain']:.2f} x)", flush=True)
    if a.out:
        write_result(a.out, {"command": command("bench_features.py"), "t_end_s": T_END, "cases": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
