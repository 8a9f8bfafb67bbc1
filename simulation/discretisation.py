"""A run's discretisation: chosen for the run when the scenario leaves it out, and how accurate
it is by the verification tables (issue 23, items 1 and 6; docs/verification.md §7.3).

Five fields make the discretisation: ``[catenary] element_length`` and ``local_deflection``,
``[run] time_step`` and ``beta``, ``[cosim] communication_step``.  A scenario that gives none
of them gets them chosen here (``choices``; at a speed where the tables show that choice outside
the bounds, the cheapest they show within them, ``speed_choices``); one that gives any of them
keeps every field it leaves out at its schema default, as before, so that a file means what it
says.

How accurate a run is comes from ``verified_accuracy.json`` (made by
``scripts/verified_accuracy.py`` from the benchmark results of benchmarks/bench_speeds.py,
never typed in): per design (``design_fingerprint``: everything but the name, the speed and the
discretisation), per discretisation and per speed, the error of each statistic against the
converged limit.  ``accuracy_block`` looks a run up there and says whether it is within the
bounds; a run the tables do not cover is not within them, and says why.
"""
from __future__ import annotations

import hashlib
import json
import math
from functools import lru_cache
from pathlib import Path

from numerics import defaults as D

# the bounds each error part must keep to the converged limit (issue 11 item 2, issue 23)
BOUNDS = {"std_force_N": ("rel", 0.003), "max_force_N": ("abs", 0.5), "min_force_N": ("abs", 0.5),
          "max_uplift_at_support_mm": ("abs", 0.1)}
QUANTITIES = tuple(BOUNDS)
# the block's names of the errors (σ's is relative, in %)
BLOCK_KEYS = {"std_force_N": "std_force_percent", "max_force_N": "max_force_N", "min_force_N": "min_force_N",
              "max_uplift_at_support_mm": "max_uplift_at_support_mm"}
# (table, field) of the five discretisation fields
FIELDS = (("catenary", "element_length"), ("catenary", "local_deflection"), ("run", "time_step"),
          ("run", "beta"), ("cosim", "communication_step"))

# The fast default: the moving-load local deflection at 0.35 m with Fox–Goodwin at 2 ms, verified on
# en50318_300 (benchmarks/README.md, "The moving-load local deflection"); the bundled EN 50318 files
# fix it, and the cost of any other choice is counted against it (work_ratio).
FAST_DEFAULT = {"element_length": 0.35, "local_deflection": D.MOVING_LOAD, "time_step": 2e-3,
                "beta": 1.0 / 12.0, "communication_step": 2e-3}
# The choices, in order: the first the scenario allows is taken.  For a design the verification tables
# do not hold, the moving-load local deflection at 0.3 m / 1.5 ms: within the bounds on 7 of 10 design
# variants at 300 km/h where the fast default is on 5 (benchmarks/README.md, "Design variants"), and
# at 40 of 51 speeds of en50318_300 where the fast default is at 37 of 61, at 102× real time against
# its 133× ("Every 5 km/h").  Its kernel needs one constant speed and one contact wire under each
# head, and Fox–Goodwin a step the mesh and the pantographs allow.  Otherwise the static local
# deflection with the trapezoidal rule, unconditionally stable: the schema's defaults.  A design the
# tables hold gets the cheapest they show within the bounds at its speed instead (speed_choices).
MOVING_LOAD_CHOICE = {"element_length": 0.3, "local_deflection": D.MOVING_LOAD, "time_step": 1.5e-3,
                      "beta": 1.0 / 12.0, "communication_step": 1.5e-3}
STATIC_CHOICE = {"element_length": D.ELEMENT_LENGTH, "local_deflection": True, "time_step": D.TIME_STEP,
                 "beta": D.BETA, "communication_step": D.COMMUNICATION_STEP}

# A speed-dependent choice costs at most this many times the default's work per simulated second:
# the default runs ≈ 120× real time through fmpy's raw calls (benchmarks/README.md, "The moving-load
# local deflection") and every speed must stay ≥ 50× (issue 23 item 1)
MAX_WORK_RATIO = 2.4
# A speed between two verified ones takes the worse of the two when they are at most this far
# apart.  The tables hold 5 km/h steps: on a 10 km/h grid the default looked within the bounds at
# 190 and 200 km/h and was not at 195 (max +0.59 N; speeds_moving_odd.json) — the errors change
# within a few km/h where a harmonic of the element-passing frequency sweeps through the band
MAX_SPEED_GAP_KMH = 5.0
# couplings that give the monolithic step (to their tolerance) at communication step = time step
EXACT_COUPLINGS = ("compliance", "iterative")
TABLE = Path(__file__).with_name("verified_accuracy.json")


def given_fields(raw: dict) -> list[str]:
    """The discretisation fields the scenario data gives ("catenary.element_length", …), a
    section's own [[line.sections]] entries included."""
    out = []
    for table, field in FIELDS:
        part = raw.get(table)
        if isinstance(part, dict) and field in part:
            out.append(f"{table}.{field}")
    sections = (raw.get("line") or {}).get("sections") if isinstance(raw.get("line"), dict) else None
    if isinstance(sections, list):
        for i, s in enumerate(sections):
            for table, field in FIELDS:
                if table == "catenary" and isinstance(s, dict) and field in s:
                    out.append(f"line.sections[{i}].{field}")
    return out


def choices(raw: dict) -> list[dict]:
    """The discretisations to try for scenario data that gives none of the five fields, best
    first (the caller takes the first the gate accepts)."""
    run = raw.get("run") if isinstance(raw.get("run"), dict) else {}
    line = raw.get("line") if isinstance(raw.get("line"), dict) else {}
    kernel_allowed = run.get("speed_profile_kmh") is None and line.get("joins") != "overlap"
    return ([MOVING_LOAD_CHOICE] if kernel_allowed else []) + [STATIC_CHOICE]


def work_ratio(choice: dict) -> float:
    """Work per simulated second relative to the fast default: nodes ∝ 1/l, steps ∝ 1/h."""
    return (FAST_DEFAULT["element_length"] * FAST_DEFAULT["time_step"]
            / (choice["element_length"] * choice["time_step"]))


def speed_choices(sc, kernel_allowed: bool, table: dict | None = None) -> list[dict]:
    """For a run at one constant speed of a design the tables hold: the discretisations they show
    within the bounds at that speed (the lookup's rule: that speed, or the worse of its two
    neighbours), cheapest first, none costing more than MAX_WORK_RATIO × the fast default.  Empty
    when the tables do not hold the design or nothing is within the bounds there."""
    if sc.run.speed_profile is not None:
        return []
    table = verified_table() if table is None else table
    fingerprint = design_fingerprint(sc)
    design = table["designs"].get(fingerprint)
    if design is None:
        return []
    found = []
    for key, rows in design["discretisations"].items():
        f = rows["fields"]
        if (f["local_deflection"] == D.MOVING_LOAD and not kernel_allowed) or work_ratio(f) > MAX_WORK_RATIO:
            continue
        errors, _, _ = lookup(fingerprint, key, sc.run.speed * 3.6, table)
        if errors is not None and within_bounds(errors):
            found.append(dict(f))
    # cheapest first; at equal work the moving-load local deflection first (the product's kind)
    return sorted(found, key=lambda f: (round(work_ratio(f), 9), f["local_deflection"] != D.MOVING_LOAD))


def with_choice(raw: dict, choice: dict) -> dict:
    """The scenario data with the chosen discretisation written in (a copy)."""
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in raw.items()}
    for table, field in FIELDS:
        part = out.get(table, {})
        if not isinstance(part, dict):       # the gate says what is wrong with it
            continue
        out[table] = {**part, field: choice[field]}
    return out


def design_fingerprint(sc) -> str:
    """What the verification tables key a design by: the scenario as data without its name, its
    pantographs' names, the speed, the discretisation, the co-simulation options (a run in
    either mode, any exact coupling, has the same discretisation error) and the EN 50318 speed
    class (en50318_250 and en50318_300 are one design at two speeds)."""
    from .schema import scenario_data
    d = scenario_data(sc)
    d.pop("scenario")
    d.pop("cosim")
    for f in ("element_length", "local_deflection"):
        d["catenary"].pop(f)
    for f in ("speed_kmh", "time_step", "beta"):
        d["run"].pop(f)
    for p in d["pantographs"]:
        p.pop("name")
    d["evaluation"].pop("speed_class_kmh", None)    # which EN 50318 ranges to check, not the physics
    text = json.dumps(d, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def discretisation_key(element_length: float, time_step: float, beta: float, local_deflection) -> str:
    """One discretisation as the tables name it."""
    return f"{element_length:.6g} m / {time_step:.6g} s / beta {beta:.6g} / local_deflection {local_deflection}"


@lru_cache(maxsize=1)
def verified_table() -> dict:
    return json.loads(TABLE.read_text())


PARTS = ("time", "mesh")      # f(l, h) − f(l, h/8) and f(l, h/8) − the limit (bench_speeds.py --parts)


def _outside(errors: dict) -> list[str]:
    return [BLOCK_KEYS[q] for q, (kind, b) in BOUNDS.items() if abs(errors[q]) > (100.0 * b if kind == "rel" else b)]


def outside(errors: dict) -> list[str]:
    """What is outside its bound: the total error's quantities, and each part's where the tables
    hold the parts ("the mesh part's std_force_percent")."""
    out = _outside(errors)
    for part, e in (errors.get("parts") or {}).items():
        out += [f"the {part} part's {q}" for q in _outside(e)]
    return out


def within_bounds(errors: dict) -> bool:
    """Each error within its bound (σ in %, the others in N or mm): the total and each error part
    on its own (issue 23: each part within the bounds), so the tables must hold the parts."""
    return "parts" in errors and not outside(errors)


def lookup(fingerprint: str, key: str, speed_kmh: float, table: dict | None = None):
    """(errors, where, why_not): the estimated error of this design at this discretisation and
    speed from the tables, and the rows it came from; errors None and why_not the reason where
    the tables do not cover the run.  Between two verified speeds at most MAX_SPEED_GAP_KMH
    apart the worse of the two rows is taken, quantity by quantity."""
    table = verified_table() if table is None else table
    design = table["designs"].get(fingerprint)
    if design is None:
        return None, None, "the verification tables do not hold this design (they hold " + \
            ", ".join(sorted({d["scenario"] for d in table["designs"].values()})) + ")"
    rows = design["discretisations"].get(key)
    if rows is None:
        return None, None, (f"the verification tables hold this design ({design['scenario']}) but not at "
                            f"{key} (they hold " + "; ".join(sorted(design["discretisations"])) + ")")
    speeds = sorted(float(v) for v in rows["speeds"])
    at = [v for v in speeds if abs(v - speed_kmh) < 1e-6]
    if at:
        picked = at
    else:
        lo = [v for v in speeds if v < speed_kmh]
        hi = [v for v in speeds if v > speed_kmh]
        if not lo or not hi or hi[0] - lo[-1] > MAX_SPEED_GAP_KMH + 1e-9:
            return None, None, (f"the verification tables hold this design and discretisation at "
                                f"{_speed_list(speeds)} km/h, not near {speed_kmh:g} km/h")
        picked = [lo[-1], hi[0]]
    cells = [rows["speeds"][_speed_key(v)] for v in picked]
    errors = {q: max((c[q] for c in cells), key=abs) for q in QUANTITIES}
    if all("parts" in c for c in cells):
        errors["parts"] = {k: {q: max((c["parts"][k][q] for c in cells), key=abs) for q in QUANTITIES}
                           for k in PARTS}
    where = " and ".join(f"{c['source']} at {v:g} km/h" for v, c in zip(picked, cells))
    return errors, where, None


def _speed_key(v: float) -> str:
    return f"{v:g}"


def _speed_list(speeds: list[float]) -> str:
    return ", ".join(f"{v:g}" for v in speeds)


def accuracy_block(sc, mode: str, coupling: str | None = None, communication_step: float | None = None,
                   time_step: float | None = None, beta: float | None = None) -> dict:
    """The ``discretisation`` block of summary.json: the five fields as the scenario takes
    them, who chose them, the estimated error from the tables and whether it is within the
    bounds (false, with ``why_not``, also where the tables do not cover the run)."""
    cat, run = sc.catenary, sc.run
    h = run.time_step if time_step is None else time_step
    b = run.beta if beta is None else beta
    block = {"element_length_m": cat.element_length, "time_step_s": h, "beta": b,
             "local_deflection": cat.local_deflection,
             # the co-simulation's step, or in monolithic mode the scenario's (so the five fields
             # written back into a file fix this choice)
             "communication_step_s": sc.cosim.communication_step if communication_step is None else communication_step,
             "chosen": "automatic" if getattr(sc, "discretisation_chosen", False) else "scenario",
             "bounds": {BLOCK_KEYS[q]: (100.0 * b if kind == "rel" else b) for q, (kind, b) in BOUNDS.items()}}
    why = None
    errors = where = None
    if run.speed_profile is not None:
        why = "the verification tables are for one constant speed; this run has a speed profile"
    elif mode == "cosim" and coupling not in EXACT_COUPLINGS:
        why = (f"the {coupling} coupling adds its own error to the discretisation's (the tables hold "
               f"{' and '.join(EXACT_COUPLINGS)} couplings and monolithic runs)")
    elif mode == "cosim" and not math.isclose(communication_step, h, rel_tol=1e-9):
        why = (f"the tables hold communication_step = time_step; this run communicates every "
               f"{communication_step:g} s at time_step {h:g} s")
    else:
        key = discretisation_key(cat.element_length, h, b, cat.local_deflection)
        errors, where, why = lookup(design_fingerprint(sc), key, run.speed * 3.6)
    block["estimated_error"] = None if errors is None else {BLOCK_KEYS[q]: errors[q] for q in QUANTITIES}
    # each error part on its own, where the tables hold them (None: the total only was measured)
    block["estimated_parts"] = None if errors is None or "parts" not in errors else {
        k: {BLOCK_KEYS[q]: errors["parts"][k][q] for q in QUANTITIES} for k in PARTS}
    block["verified_by"] = where
    ok = errors is not None and within_bounds(errors)
    if errors is not None and not ok:
        bad = outside(errors)
        why = ("the tables' error is outside the bounds in " + ", ".join(bad) if bad else
               "the tables hold this run's total error (within the bounds) but not its time and mesh "
               "parts on their own")
    block["within_verified_bounds"] = ok
    if why is not None:
        block["why_not"] = why
    return block


def warning_line(summary: dict) -> str | None:
    """The one stderr line of a run whose discretisation is not within the verified bounds."""
    d = summary.get("discretisation")
    if not d or d["within_verified_bounds"]:
        return None
    return (f"warning: {summary['scenario']}: the discretisation ({d['element_length_m']:g} m, "
            f"{d['time_step_s']:g} s, beta {d['beta']:g}, local_deflection {d['local_deflection']}) is not "
            f"within the verified bounds: {d['why_not']} (summary.json \"discretisation\"; docs/verification.md §7.3)")
