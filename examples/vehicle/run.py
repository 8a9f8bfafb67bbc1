"""A vehicle under the pantograph, two-way: catenary.fmu + pantograph.fmu + carbody.fmu.

Runs the scenario (default en50318_300) with a car body on its secondary suspension under the
pantograph, excited by a track irregularity (sines), twice:

1. in our master (cosim.master with the vehicle extension, its exact coupling of the contact,
   the scenario's default: the monolithic step);
2. as an SSP 1.0 package of the three FMUs in libcosim (libcosimpy, FMI 2.0), with the
   package's default connections ("implicit": each FMU solves the contact of every step with
   the other's law of it, docs/coupling.md), so that libcosim's plain fixed-step algorithm
   gets the same solution;

and prints the EN 50318 statistics of both and their largest difference.  ``--connections
explicit``: the package's force/displacement connections only, and our master with Jacobi,
libcosim's initialisation and clock — the two then agree bit for bit, both a step-lagged
coupling.

    cd <repository> && python3 examples/vehicle/run.py [--scenario en50318_300]
        [--sine AMPLITUDE_M WAVELENGTH_M PHASE_RAD ...] [--mass KG --stiffness N/m --damping Ns/m]
        [--rigid] [--ssp vehicle.ssp] [--out DIR] [--connections implicit|explicit]

See docs/using-the-fmus.md, "A vehicle under the pantograph (two-way)".
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402


def libcosim_history(ssp: Path, t_end: float, H: float) -> dict[str, np.ndarray]:
    """The pantograph's F_contact, F_base, x and the roof displacement after every libcosim step."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(str(ssp), step_size=int(round(H * 1e9)))
    observe = {"pantograph": ["F_contact", "F_base", "x"], "carbody": ["z_base"]}
    index = {c: ex.slave_index_from_instance_name(c) for c in observe}
    refs = {c: {v.name.decode(): v.reference for v in ex.slave_variables(i)} for c, i in index.items()}
    observer = CosimObserver.create_last_value()
    ex.add_observer(observer)
    n = int(round(t_end / H))
    out = {v: np.empty(n) for vs in observe.values() for v in vs}
    for k in range(n):
        if not ex.step(1):
            raise RuntimeError(f"libcosim step {k + 1} failed")
        for c, vs in observe.items():
            for v, x in zip(vs, observer.last_real_values(index[c], [refs[c][v] for v in vs])):
                out[v][k] = x
    return out


def main(argv=None) -> int:
    from scenarios.scenario import load_scenario, scenario_path
    from simulation.case import end_time
    from simulation.summary import statistics_table, summarize
    from simulation.vehicle import CarBody, export_vehicle_ssp, run_with_vehicle

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="en50318_300",
                    help="scenario file or bundled name (default: %(default)s)")
    ap.add_argument("--sine", nargs=3, type=float, action="append", metavar=("AMPLITUDE", "WAVELENGTH", "PHASE"),
                    help="a sine of track irregularity [m, m, rad] (repeatable, up to 4; "
                         "default: 10 mm over 333 m and 2 mm over 20 m)")
    ap.add_argument("--mass", type=float, default=CarBody.mass,
                    help="mass of the car body on its secondary suspension [kg] (default: %(default)g)")
    ap.add_argument("--stiffness", type=float, default=CarBody.stiffness,
                    help="secondary suspension stiffness [N/m] (default: %(default)g)")
    ap.add_argument("--damping", type=float, default=CarBody.damping,
                    help="secondary suspension damping [N s/m] (default: %(default)g)")
    ap.add_argument("--rigid", action="store_true", help="the body follows the track (no suspension)")
    ap.add_argument("--ssp", default=None, help="where to write the SSP package (default: a temporary file)")
    ap.add_argument("--out", default=None,
                    help="folder for summary.json, timeseries.csv and plots of the master run (default: none)")
    ap.add_argument("--connections", choices=("implicit", "explicit"), default="implicit",
                    help="the package's connection set (default: %(default)s, exact in libcosim); explicit: "
                         "force and displacement only, compared with our master's Jacobi run")
    args = ap.parse_args(argv)
    if args.out:        # checked before any work: a folder of someone else's is refused, not emptied
        from scenarios.runner import OutputError, check_result_dir
        try:
            check_result_dir(Path(args.out))
        except OutputError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2

    sc = load_scenario(scenario_path(args.scenario))
    sines = tuple(tuple(s) for s in args.sine) if args.sine else ((0.01, 333.0, 0.0), (0.002, 20.0, 1.0))
    body = CarBody(args.mass, args.stiffness, args.damping, args.rigid, sines)
    t_end, H = end_time(sc), sc.cosim.communication_step

    t0 = time.perf_counter()
    if args.connections == "implicit":
        r = run_with_vehicle(sc, body, coupling="compliance", fmi_version=2)
        # the same solution; at the odd step where a dropper's slack set changes with the force
        # the pantograph's published force differs by up to a few 0.01 N before it takes that
        # step again with the catenary's (docs/coupling.md, "Implicit contact in a plain importer")
        scheme, tolerance = "exact coupling", 0.05
    else:
        # libcosim's initialisation propagates initial values one round per simulator (three
        # here): the master does the same, so the two runs start from the same values
        r = run_with_vehicle(sc, body, coupling="jacobi", fmi_version=2, initial_equilibrium=False,
                             positions="pantograph", time_grid="ns", init_rounds=3)
        scheme, tolerance = "Jacobi", 1e-9
    wall_master = time.perf_counter() - t0
    summary = summarize(sc, r)
    print(f"our master (catenary + pantograph + car body, {scheme}):")
    print(statistics_table(summary))

    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        ssp = Path(args.ssp) if args.ssp else Path(tmp) / f"{sc.name}_vehicle.ssp"
        export_vehicle_ssp(sc, body, ssp, connections=args.connections)
        t0 = time.perf_counter()
        lc = libcosim_history(ssp, t_end, H)
        wall_lc = time.perf_counter() - t0
        if args.ssp:
            print(f"SSP package: {ssp}")
    on = np.isfinite(r.force[0, 1:])
    F_lc = np.full(len(r.t), np.nan)
    F_lc[1:] = np.where(on, lc["F_contact"], np.nan)
    r_lc = type(r)(**{**r.__dict__, "force": F_lc[None, :], "wall_time": wall_lc})
    summary_lc = summarize(sc, r_lc)
    dF = float(np.max(np.abs(lc["F_contact"][on] - r.force[0, 1:][on])))
    dFb = float(np.max(np.abs(lc["F_base"][on] - r.details["F_base"][0, 1:][on])))
    dz = float(np.max(np.abs(lc["z_base"] - r.details["z_base"][0, 1:])))
    print()
    print(f"libcosim (the three-FMU SSP, {args.connections} connections):")
    stats = [(k, summary["pantographs"][0][k], summary_lc["pantographs"][0][k])
             for k in ("mean_force_N", "std_force_N", "max_force_N", "min_force_N")]
    for k, a, b in stats:
        print(f"  {k:<16} master {a:10.4f}   libcosim {b:10.4f}   difference {b - a:+.3g}")
    print(f"largest difference over {int(on.sum())} steps: F_contact {dF:.3g} N, F_base {dFb:.3g} N, "
          f"roof {dz:.3g} m; roof motion {1e3 * np.ptp(r.details['z_base'][0]):.2f} mm peak to peak, "
          f"F_base {np.nanmin(r.details['F_base'][0]):.1f} … {np.nanmax(r.details['F_base'][0]):.1f} N; "
          f"wall: master {wall_master:.1f} s, libcosim {wall_lc:.1f} s")
    if args.out:
        from scenarios.runner import save_run
        save_run(Path(args.out), sc, r, summary)
        print(f"written: {args.out}")
    return 0 if dF <= tolerance else 1


if __name__ == "__main__":
    sys.exit(main())
