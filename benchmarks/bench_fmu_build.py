"""How long a user waits for the FMUs of a design: a cold build, then another design, then
the same design for the other FMI version, each into its own FMU folder, with the compiled
objects cached (fmu_builder/objects.py) — and the same sequence with the object cache off
(what every build cost before it), in one run, alternately.

    python benchmarks/bench_fmu_build.py                         # the host, ≈ 1 min
    python benchmarks/bench_fmu_build.py --platforms all         # + Windows, aarch64 Linux, macOS

Each step builds catenary.fmu and pantograph.fmu (build_fmu, as fmu_builder.cache.cached_fmus
does) of en50318_300 at the element length given; "cold" starts from an empty object cache.
Results: benchmarks/results/fmu_build.json (``--json``).
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from results_file import command, write_result  # noqa: E402

STEPS = (("cold: design A, FMI 2", 0.25, 2), ("design B (1 m elements), FMI 2", 1.0, 2),
         ("design B, FMI 3", 1.0, 3), ("design A again, FMI 3", 0.25, 3))


def build_sequence(platforms, cached: bool, scratch: Path) -> list[float]:
    """Wall seconds of each step of STEPS, from an empty cache; with ``cached`` False every
    object is compiled (the object cache is bypassed)."""
    import fmu_builder.objects as objects
    from catenary_model.discretise import discretise
    from fmu_builder.cache import build_fmus
    from scenarios.scenario import load_scenario
    from simulation.case import solver_options

    sc = load_scenario(ROOT / "scenarios" / "en50318_300.toml")
    scratch.mkdir(parents=True, exist_ok=True)
    cache = Path(tempfile.mkdtemp(prefix="cache-", dir=scratch))
    os.environ["CATENARY_COSIM_CACHE"] = str(cache)
    if not cached:      # compile every object, as the builder did before the object cache
        def compile_object(tool, flags, source, obj, cwd, what, run, cache_root=None):
            run(objects.compile_command(tool, flags, source, obj), cwd, what)
            return False
        saved, objects.compile_object = objects.compile_object, compile_object
    times = []
    try:
        for k, (_, element, version) in enumerate(STEPS):
            system = discretise(dataclasses.replace(sc.catenary, element_length=element))
            t0 = time.perf_counter()
            build_fmus(system, solver_options(sc), scratch / f"{'on' if cached else 'off'}{k}", version,
                       platforms=platforms)
            times.append(time.perf_counter() - t0)
    finally:
        if not cached:
            objects.compile_object = saved
    return times


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--platforms", default=None, help="'all' or a list (default: the host)")
    ap.add_argument("--repeat", type=int, default=2, help="sequences per mode, alternately (min is kept)")
    ap.add_argument("--json", type=Path, default=ROOT / "benchmarks" / "results" / "fmu_build.json")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error(f"--repeat {args.repeat}: at least 1")
    best = {True: None, False: None}
    with tempfile.TemporaryDirectory(prefix="bench_fmu_build_") as tmp:
        for r in range(args.repeat):
            for cached in (False, True):
                t = build_sequence(args.platforms, cached, Path(tmp) / f"r{r}")
                best[cached] = t if best[cached] is None else [min(a, b) for a, b in zip(best[cached], t)]
    print(f"FMU pair (catenary + pantograph) build, platforms {args.platforms or 'host'}, "
          f"{os.cpu_count()} cores, min of {args.repeat}\n")
    print("| step | every object compiled [s] | with the object cache [s] |")
    print("|---|---|---|")
    for (name, _, _), off, on in zip(STEPS, best[False], best[True]):
        print(f"| {name} | {off:.1f} | {on:.1f} |")
    write_result(args.json, {"command": command("bench_fmu_build.py", argv), "platforms": args.platforms or "host",
                             "cores": os.cpu_count(), "steps": [s[0] for s in STEPS],
                             "seconds_without_object_cache": best[False], "seconds_with_object_cache": best[True]})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
