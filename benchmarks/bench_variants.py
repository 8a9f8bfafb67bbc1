"""Does the default discretisation hold the bounds on designs it was not chosen on?  (issue 23,
item 3: benchmarks/README.md and docs/verification.md, "Design variants").

    python benchmarks/bench_variants.py --workers 2                        # every variant at 300 km/h
    python benchmarks/bench_variants.py --variants kappa-0 spans-50 --speeds 250 300

Each variant is en50318_300 with one thing changed (VARIANTS: the contact wire's damping, both
tensions, the span length with the droppers scaled along, a 3-mass pantograph, κ).  Each gets its
*own* converged limit, as bench_speeds.py makes it at every speed (two independent families —
Fox–Goodwin with and without the static local deflection, meshes to 0.03125 m, steps to
0.125 ms — each extrapolated to l → 0 at order 1, their mean ± half their spread), and each
candidate (default: the moving-load default 0.35 m / 2 ms and 0.3 m / 1.5 ms) its error against
it, against the bounds σ 0.3 %, max and min 0.5 N, uplift 0.1 mm.  Nothing here is tuned: the
variants are the issue's list, the candidates are the product's.

Results: benchmarks/results/discretisation/variants.json (``--json`` to change).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_speeds import QUANTITIES, REFERENCES, cell, errors, one, parse_candidate, reference  # noqa: E402
from results_file import command, map_jobs, write_result  # noqa: E402

BASE = "en50318_300"
# EN 50318's 60 m span and its dropper layout (scenarios/en50318_300.toml), scaled to another span
SPAN = 60.0
DROPPERS = (4.5, 10.875, 17.25, 23.625, 30.0, 36.375, 42.75, 49.125, 55.5)
N_SPANS = 10


def spans(length: float) -> dict:
    s = length / SPAN
    return {"span_lengths": (length,) * N_SPANS,
            "dropper_positions": (tuple(round(s * x, 6) for x in DROPPERS),) * N_SPANS,
            "contact_presag": ((0.0,) * len(DROPPERS),) * N_SPANS}


def tensions(f: float) -> dict:
    return {"messenger.tension": 16000.0 * f, "contact_wire.tension": 20000.0 * f}


# name: (design fields, pantograph fields, what it is)
VARIANTS = {
    "base": ({}, {}, "en50318_300 as bundled (2-mass pantograph)"),
    "contact-damping-0.5": ({"damping.contact_ratio": 0.005}, {}, "contact wire damping 0.5 % (bundled 2 %)"),
    "contact-damping-3": ({"damping.contact_ratio": 0.03}, {}, "contact wire damping 3 %"),
    "tensions-0.8": (tensions(0.8), {}, "messenger and contact wire tensions −20 % (12.8 / 16 kN)"),
    "tensions-1.2": (tensions(1.2), {}, "tensions +20 % (19.2 / 24 kN)"),
    "spans-50": (spans(50.0), {}, "50 m spans, the droppers scaled along"),
    "spans-65": (spans(65.0), {}, "65 m spans, the droppers scaled along"),
    "pantograph-3-mass": ({}, {"masses": (7.5, 9.0, 6.0), "stiffnesses": (7000.0, 15500.0, 160.0),
                               "dampings": (45.0, 0.0, 100.0)},
                          "the 3-mass pantograph of bench55_320 (its static force 120 N kept)"),
    "kappa-0": ({"droppers.kappa": 0.0}, {}, "slack droppers carry nothing (κ = 0)"),
    "kappa-10": ({"droppers.kappa": 0.10}, {}, "κ = 10 %"),
}
CANDIDATES = ("0.35,2e-3,fg-moving", "0.3,1.5e-3,fg-moving")


def jobs_of(variant: str, kmh: float, candidates: dict) -> list:
    design, pantograph, _ = VARIANTS[variant]
    out = []
    runs = [run for fam in REFERENCES.values() for run in fam]
    for lab, el, h, fields, run_fields in runs + [(lab, *c) for lab, c in candidates.items()]:
        run_sets = {**run_fields, **({"_pantograph": pantograph} if pantograph else {})}
        out.append((BASE, f"{variant}|{lab}", el, h, {**design, **fields}, run_sets, kmh))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS), metavar="VARIANT",
                    help="which (default all): " + ", ".join(VARIANTS))
    ap.add_argument("--speeds", type=float, nargs="+", default=[300.0], help="km/h (default 300)")
    ap.add_argument("--candidate", action="append", default=[], metavar="ELEMENT,STEP,FAMILY",
                    help="a discretisation as bench_speeds.py takes it (repeatable; default "
                         + " and ".join(CANDIDATES) + ")")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", default=str(ROOT / "benchmarks/results/discretisation/variants.json"))
    a = ap.parse_args(argv)
    candidates = dict(parse_candidate(c) for c in (a.candidate or CANDIDATES))
    jobs = [j for v in a.variants for kmh in a.speeds for j in jobs_of(v, kmh, candidates)]
    t0 = time.perf_counter()
    rows = map_jobs(one, jobs, a.workers)
    out = {}
    for v in a.variants:
        for kmh in a.speeds:
            mine = [{**r, "label": r["label"].split("|", 1)[1]} for r in rows
                    if r["label"].split("|", 1)[0] == v and r["speed_kmh"] == kmh]
            refused = [r for r in mine if r["label"].startswith("ref") and "refused" in r]
            entry = {"variant": v, "what": VARIANTS[v][2], "speed_kmh": kmh}
            if refused:
                entry["refused"] = refused[0]["refused"]
            else:
                ref, unc, _ = reference(mine)
                entry.update(reference=ref, uncertainty=unc,
                             reference_runs=[r for r in mine if r["label"].startswith("ref")], candidates=[])
                for lab in candidates:
                    r = next(x for x in mine if x["label"] == lab)
                    entry["candidates"].append({**r, **({} if "refused" in r else {"errors": errors(r, ref)})})
            out[f"{v}@{kmh:g}"] = entry
    info = {"command": command("bench_variants.py", argv), "date": time.strftime("%Y-%m-%d %H:%M"),
            "base": BASE, "wall_s": time.perf_counter() - t0, "variants": out}
    write_result(Path(a.json), info)
    print_table(info, list(candidates))
    print(f"\nwritten {a.json}")
    return 0


def print_table(info: dict, labels: list[str]) -> None:
    print(f"\nerror against each variant's own converged limit — σ / max [N] / min [N] / uplift [mm] (✗: a bound exceeded)\n")
    print("| variant | speed [km/h] | reference σ / max / min [N] / uplift [mm] (± half the families' spread) | "
          + " | ".join(labels) + " |")
    print("|---|---|---|" + "---|" * len(labels))
    held = {lab: [] for lab in labels}
    for e in info["variants"].values():
        if "refused" in e:
            print(f"| {e['variant']} | {e['speed_kmh']:g} | refused: {e['refused']} |" + " |" * len(labels))
            continue
        r, u = e["reference"][0], e["uncertainty"][0]
        ref = " / ".join(f"{r[q]:.3f} ± {u[q]:.3f}" for q in QUANTITIES)
        print(f"| {e['variant']}: {e['what']} | {e['speed_kmh']:g} | {ref} | "
              + " | ".join(cell(c) for c in e["candidates"]) + " |")
        for lab, c in zip(labels, e["candidates"]):
            held[lab].append("refused" not in c and all(c["errors"][q + "_ok"] for q in QUANTITIES))
    print("\nwithin every bound:")
    for lab, ok in held.items():
        print(f"  {lab}: {sum(ok)} of {len(ok)}")


if __name__ == "__main__":
    sys.exit(main())
