"""The one gate of every input: the allowed value of every scenario field, stated once, and
the checks that turn data (a parsed scenario file, a sweep case, a Python ``Scenario``)
into a checked ``Scenario`` — or one ``ScenarioError`` naming where the value came from, the
field, the value and what is allowed.  Nothing is built or run before the whole case has
passed.
"""
from __future__ import annotations

import copy
import math
import re
from pathlib import Path

from catenary_model.design import (CatenaryDesign, Damping, Droppers, MessengerSupport,
                                   SteadyArm, Wire)
from numerics import defaults as D
from pantograph_model.design import PantographDesign

from .case import CosimOptions, EvaluationOptions, PantographEntry, RunOptions, Scenario


class ScenarioError(ValueError):
    def __init__(self, path, field_name, value, allowed):
        self.path, self.field, self.value, self.allowed = str(path), field_name, value, allowed
        if str(field_name).startswith("--"):        # a command-line option on its own
            super().__init__(f"option {field_name} = {value!r} is not allowed: {allowed}")
        else:
            super().__init__(f"{path}: field '{field_name}' = {value!r} is not allowed: {allowed}")


# (name, kind, allowed, default); kind: "float", "int", "bool", "str", "bool|str" (true, false or
# one of the words), "floats", "floatss"
# allowed: (lo, hi, lo_open, hi_open) for numbers, a tuple of words for str; MISSING = required
MISSING = object()
POS = (0.0, math.inf, True, True)
NONNEG = (0.0, math.inf, False, True)
UNIT = (0.0, 1.0, False, False)

SCHEMA: dict[str, list[tuple]] = {
    "scenario": [("name", "str", None, MISSING), ("description", "str", None, "")],
    "catenary": [
        ("n_spans", "int", (1, 10000, False, False), None),
        ("span_length", "float", POS, None),
        ("span_lengths", "floats", POS, None),
        ("encumbrance", "float", POS, MISSING),
        ("dropper_positions", "floatss", POS, MISSING),
        ("contact_presag", "floatss", (-1.0, 1.0, False, False), None),
        ("element_length", "float", (0.01, 10.0, False, False), 0.25),
        ("gravity", "float", POS, 9.81),
        ("messenger_ea_coupling", "bool", None, True),
        ("local_deflection", "bool|str", (D.MOVING_LOAD,), True),
        ("consistent_mass_fraction", "float", UNIT, 0.5),
    ],
    "catenary.messenger": [("linear_mass", "float", POS, MISSING), ("tension", "float", POS, MISSING),
                           ("axial_stiffness", "float", NONNEG, 0.0)],
    "catenary.contact_wire": [("linear_mass", "float", POS, MISSING), ("tension", "float", POS, MISSING),
                              ("axial_stiffness", "float", NONNEG, 0.0),
                              ("bending_stiffness", "float", NONNEG, 0.0)],
    "catenary.droppers": [("stiffness", "float", POS, MISSING), ("kappa", "float", UNIT, D.KAPPA),
                          ("law", "str", D.DROPPER_LAWS, D.DROPPER_LAW),
                          ("mass", "float", NONNEG, 0.0),
                          ("clamp_mass_messenger", "float", NONNEG, 0.0),
                          ("clamp_mass_contact", "float", NONNEG, 0.0)],
    "catenary.steady_arm": [("mass", "float", NONNEG, MISSING), ("stiffness", "float", NONNEG, MISSING),
                            ("holds_design_height", "bool", None, False)],
    "catenary.messenger_support": [("stiffness", "float", POS, None)],
    "catenary.damping": [("messenger_ratio", "float", (0.0, 0.5, False, False), 0.005),
                         ("contact_ratio", "float", (0.0, 0.5, False, False), 0.005),
                         ("band_hz", "floats", POS, [1.0, 20.0])],
    "pantographs": [("name", "str", None, MISSING), ("masses", "floats", POS, MISSING),
                    ("stiffnesses", "floats", NONNEG, MISSING), ("dampings", "floats", NONNEG, MISSING),
                    ("static_force", "float", POS, MISSING), ("aero_coefficient", "float", NONNEG, 0.0),
                    ("contact_stiffness", "float", POS, 50e3), ("contact_damping", "float", NONNEG, 0.0),
                    ("start_position", "float", (-1e6, 1e6, False, False), 0.0)],
    "run": [("speed_kmh", "float", (0.0, 1000.0, True, False), MISSING),
            ("speed_profile_kmh", "floatss", (0.0, 1e6, False, False), None),
            ("algorithm", "str", D.ALGORITHMS, D.ALGORITHM),
            ("time_step", "float", (1e-6, 0.1, False, False), D.TIME_STEP),
            ("beta", "float", (0.0, 0.5, True, False), D.BETA),
            ("gamma", "float", (0.0, 1.0, False, False), D.GAMMA),
            ("tolerance", "float", (0.0, 1.0, True, False), D.TOLERANCE),
            ("max_iterations", "int", (1, 10000, False, False), D.MAX_ITERATIONS),
            ("extra_time", "float", NONNEG, 0.0)],
    "evaluation": [("window", "floats", (-1e6, 1e6, False, False), None),
                   ("cutoff_hz", "float", POS, D.CUTOFF_HZ),
                   ("filter", "str", D.FILTERS, D.FILTER),
                   ("speed_class_kmh", "int", (250, 300, False, False), None)],
    "cosim": [("coupling", "str", D.COUPLINGS, D.COUPLING),
              ("communication_step", "float", (1e-6, 1.0, False, False), D.COMMUNICATION_STEP),
              ("fmi_version", "int", (min(D.FMI_VERSIONS), max(D.FMI_VERSIONS), False, False), D.FMI_VERSION),
              ("coupling_tolerance", "float", (0.0, 1.0, True, False), D.COUPLING_TOLERANCE),
              ("max_coupling_iterations", "int", (1, 1000, False, False), D.MAX_COUPLING_ITERATIONS)],
    # a line of identical tensioning sections and its moving window (issue 12, docs/physics.md
    # section 12); both optional: without them the scenario is the one section of [catenary]
    "line": [("sections", "int", (1, 100000, False, False), 1)],
    "moving_window": [("spans_ahead", "int", (1, 1000, False, False), None),
                      ("spans_behind", "int", (1, 1000, False, False), None),
                      ("layer_spans", "int", (0, 100, False, False), None),
                      ("layer_damping", "float", NONNEG, None),
                      ("enabled", "bool", None, True)],
}
TABLES = {"scenario", "catenary", "pantographs", "run", "evaluation", "cosim", "line", "moving_window"}


def _check(path, name, kind, allowed, value):
    def num(v, fname):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ScenarioError(path, fname, v, "a number")
        v = float(v)
        lo, hi, lo_open, hi_open = allowed
        bad = (not math.isfinite(v)) or v < lo or v > hi or (lo_open and v == lo) or (hi_open and v == hi)
        if bad:
            lb = "(" if lo_open else "["; rb = ")" if hi_open else "]"
            raise ScenarioError(path, fname, v, f"a number in {lb}{lo:g}, {hi:g}{rb}")
        return v
    if kind == "float":
        return num(value, name)
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(path, name, value, "an integer")
        num(value, name)
        return int(value)
    if kind == "bool":
        if not isinstance(value, bool):
            raise ScenarioError(path, name, value, "true or false")
        return value
    if kind == "bool|str":
        if not (isinstance(value, bool) or value in allowed):
            raise ScenarioError(path, name, value, "true, false or " + " or ".join(repr(w) for w in allowed))
        return value
    if kind == "str":
        if not isinstance(value, str) or (allowed and value not in allowed):
            raise ScenarioError(path, name, value, f"one of {list(allowed)}" if allowed else "a string")
        return value
    if kind == "floats":
        if not isinstance(value, list) or not value:
            raise ScenarioError(path, name, value, "a non-empty list of numbers")
        return [num(v, f"{name}[{i}]") for i, v in enumerate(value)]
    if kind == "floatss":
        if not isinstance(value, list) or not value:
            raise ScenarioError(path, name, value, "a list of numbers, or a list of such lists (one per span)")
        if all(isinstance(v, list) for v in value):
            return [[num(x, f"{name}[{i}][{j}]") for j, x in enumerate(v)] for i, v in enumerate(value)]
        return [num(x, f"{name}[{j}]") for j, x in enumerate(value)]
    raise AssertionError(kind)


def _table(path, data: dict, key: str, prefix: str | None = None) -> dict:
    prefix = prefix or key
    fields = SCHEMA[key]
    names = {f[0] for f in fields}
    subtables = {k.split(".", 1)[1] for k in SCHEMA if k.startswith(key + ".")}
    for k in data:
        if k not in names and k not in subtables:
            raise ScenarioError(path, f"{prefix}.{k}", data[k], f"a known field of [{key}]: {sorted(names | subtables)}")
    out = {}
    for name, kind, allowed, default in fields:
        if name in data:
            out[name] = _check(path, f"{prefix}.{name}", kind, allowed, data[name])
        elif default is MISSING:
            raise ScenarioError(path, f"{prefix}.{name}", None, "a value is required")
        else:
            out[name] = default
    return out


def _per_span(path, fname, value, n_spans):
    if value and isinstance(value[0], list):
        if len(value) != n_spans:
            raise ScenarioError(path, fname, value, f"one list per span ({n_spans} spans)")
        return tuple(tuple(v) for v in value)
    return tuple(tuple(value) for _ in range(n_spans))


def _sub(path, data, key):
    v = data.get(key.rsplit(".", 1)[1], {})
    if not isinstance(v, dict):
        raise ScenarioError(path, key, v, "a table")
    return _table(path, v, key)


_FIELD_PART = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?$")


def set_field(data: dict, field_path: str, value) -> dict:
    """A deep copy of scenario data with ``field_path`` (``run.speed_kmh``,
    ``catenary.droppers.kappa``, ``pantographs[1].start_position``) set to ``value``.  The path
    must name a field the schema knows; ScenarioError otherwise (its file is filled in by
    the caller)."""
    parts = field_path.split(".")
    table = []
    out = copy.deepcopy(data)
    node = out
    for i, part in enumerate(parts):
        m = _FIELD_PART.match(part)
        if not m:
            raise ScenarioError("", field_path, value, "a field path such as run.speed_kmh or pantographs[0].static_force")
        name, index = m.group(1), m.group(2)
        last = i == len(parts) - 1
        table.append(name)
        key = ".".join(table)
        if last:
            known = {f[0] for f in SCHEMA.get(".".join(table[:-1]), [])}
            if name not in known or index is not None:
                raise ScenarioError("", field_path, value,
                                    f"a field of [{'.'.join(table[:-1]) or '?'}]: {sorted(known)}")
            node[name] = value
        elif index is not None:
            lst = node.get(name)
            if key not in SCHEMA or not isinstance(lst, list) or int(index) >= len(lst):
                n = len(lst) if isinstance(lst, list) else 0
                raise ScenarioError("", field_path, value, f"an existing entry: {name}[0..{n - 1}]")
            node = lst[int(index)]
        else:
            if key not in SCHEMA or key == "pantographs":
                raise ScenarioError("", field_path, value, f"a table of {sorted(TABLES)} or its sub-tables")
            node = node.setdefault(name, {})
    return out


def check_field(field_path: str, value, source: str):
    """One value checked by the rule of the scenario field it stands for (e.g. an option that
    sets ``catenary.droppers.kappa``); returns it converted, or raises ScenarioError(source)."""
    table, _, name = field_path.rpartition(".")
    table = table.split("[", 1)[0]
    for fname, kind, allowed, _default in SCHEMA.get(table, []):
        if fname == name:
            return _check(source, field_path, kind, allowed, value)
    raise KeyError(field_path)


def scenario_from_data(raw: dict, path: str | Path, overrides: dict | None = None, mode: str | None = None,
                       max_memory: int | None = None, memory_origin: str | None = None) -> Scenario:
    """The scenario of already-parsed TOML data; `path` names where the data came from in
    every error (a file, or e.g. "sweep.toml, case 3").  ``overrides`` maps field paths to
    (value, origin) — e.g. {"run.time_step": (1e-4, "option --time-step")}: they are set
    before the checks, and an error in one of them names its origin.  ``mode`` and
    ``max_memory`` (bytes; default half of the machine's) set the resource budget the run must
    fit in (``simulation.budget``); ``mode=None`` (the scenario as such, no run yet) checks
    what holds for either mode."""
    if overrides:
        origin = {}
        for fp, (value, where) in overrides.items():
            try:
                raw = set_field(raw, fp, value)
            except ScenarioError as e:
                raise ScenarioError(where, e.field, e.value, e.allowed) from None
            origin[fp] = where
        try:
            return scenario_from_data(raw, path, mode=mode, max_memory=max_memory, memory_origin=memory_origin)
        except ScenarioError as e:
            if e.field in origin:
                raise ScenarioError(f"{path}, {origin[e.field]}", e.field, e.value, e.allowed) from None
            raise
    path = Path(path)
    for k in raw:
        if k not in TABLES:
            raise ScenarioError(path, k, raw[k], f"one of the tables {sorted(TABLES)}")
    sc = _table(path, raw.get("scenario", {}), "scenario")
    cat_raw = raw.get("catenary")
    if not isinstance(cat_raw, dict):
        raise ScenarioError(path, "catenary", cat_raw, "a [catenary] table")
    cat = _table(path, cat_raw, "catenary")
    if cat["span_lengths"] is not None:
        spans = tuple(cat["span_lengths"])
    elif cat["n_spans"] is not None and cat["span_length"] is not None:
        spans = (cat["span_length"],) * cat["n_spans"]
    else:
        raise ScenarioError(path, "catenary.span_lengths", None, "span_lengths, or n_spans and span_length")
    n = len(spans)
    dpos = _per_span(path, "catenary.dropper_positions", cat["dropper_positions"], n)
    for i, (L, ps) in enumerate(zip(spans, dpos)):
        if any(not (0 < p < L) for p in ps) or list(ps) != sorted(ps):
            raise ScenarioError(path, "catenary.dropper_positions", list(ps),
                                f"ascending positions strictly inside span {i + 1} (0, {L:g}) m")
    presag = cat["contact_presag"] if cat["contact_presag"] is not None else [0.0] * len(dpos[0])
    presag = _per_span(path, "catenary.contact_presag", presag, n)
    for i, (ps, sg) in enumerate(zip(dpos, presag)):
        if len(ps) != len(sg):
            raise ScenarioError(path, "catenary.contact_presag", list(sg),
                                f"one value per dropper of span {i + 1} ({len(ps)} droppers)")
    mw = _sub(path, cat_raw, "catenary.messenger")
    cw = _sub(path, cat_raw, "catenary.contact_wire")
    dr = _sub(path, cat_raw, "catenary.droppers")
    sa = _sub(path, cat_raw, "catenary.steady_arm") if "steady_arm" in cat_raw else None
    if sa is None:
        raise ScenarioError(path, "catenary.steady_arm", None, "a [catenary.steady_arm] table (mass, stiffness)")
    ms = _sub(path, cat_raw, "catenary.messenger_support")
    dm = _sub(path, cat_raw, "catenary.damping")
    if len(dm["band_hz"]) != 2 or dm["band_hz"][0] >= dm["band_hz"][1]:
        raise ScenarioError(path, "catenary.damping.band_hz", dm["band_hz"], "two ascending frequencies [f1, f2] Hz")
    design = CatenaryDesign(
        span_lengths=spans, encumbrance=cat["encumbrance"], dropper_positions=dpos,
        contact_presag=presag, messenger=Wire(**mw), contact_wire=Wire(**cw), droppers=Droppers(**dr),
        steady_arm=SteadyArm(**sa), messenger_support=MessengerSupport(ms["stiffness"]),
        damping=Damping(dm["messenger_ratio"], dm["contact_ratio"], tuple(dm["band_hz"])),
        element_length=cat["element_length"], gravity=cat["gravity"],
        messenger_ea_coupling=cat["messenger_ea_coupling"], local_deflection=cat["local_deflection"],
        consistent_mass_fraction=cat["consistent_mass_fraction"])

    pans_raw = raw.get("pantographs")
    if not isinstance(pans_raw, list) or not pans_raw:
        raise ScenarioError(path, "pantographs", pans_raw, "one or more [[pantographs]] tables")
    pans = []
    for i, p in enumerate(pans_raw):
        if not isinstance(p, dict):
            raise ScenarioError(path, f"pantographs[{i}]", p, "a table")
        d = _table(path, p, "pantographs", f"pantographs[{i}]")
        n = len(d["masses"])
        for f in ("stiffnesses", "dampings"):
            if len(d[f]) != n:
                raise ScenarioError(path, f"pantographs[{i}].{f}", d[f],
                                    f"one value per mass ({n} masses)")
        # the base spring is the only link to ground: without it K is singular
        if d["stiffnesses"][-1] <= 0.0:
            raise ScenarioError(path, f"pantographs[{i}].stiffnesses[{n - 1}]", d["stiffnesses"][-1],
                                "the lowest (base) spring must be > 0 N/m")
        start = d.pop("start_position")
        pans.append(PantographEntry(PantographDesign(**d), start))
    run = _table(path, raw.get("run", {}), "run")
    speed = run.pop("speed_kmh") / 3.6
    prof = run.pop("speed_profile_kmh")
    if prof is not None:
        ok = (all(isinstance(p, list) and len(p) == 2 for p in prof) and len(prof) >= 2
              and prof[0][0] == 0.0 and all(b[0] > a[0] for a, b in zip(prof, prof[1:]))
              and all(p[1] > 0.0 for p in prof))
        if not ok:
            raise ScenarioError(path, "run.speed_profile_kmh", prof,
                                "[[t, v], ...] pairs: t in s ascending from 0, v > 0 km/h, two or more")
        run["speed_profile"] = tuple((float(t), float(v) / 3.6) for t, v in prof)
    ev = _table(path, raw.get("evaluation", {}), "evaluation")
    if ev["window"] is not None and (len(ev["window"]) != 2 or ev["window"][0] >= ev["window"][1]):
        raise ScenarioError(path, "evaluation.window", ev["window"], "[x_start, x_end] in m, ascending")
    cs = _table(path, raw.get("cosim", {}), "cosim")
    line, window = _line_tables(path, raw)
    scenario = Scenario(path=path, name=sc["name"], description=sc["description"], catenary=design,
                        pantographs=tuple(pans), run=RunOptions(speed=speed, **run),
                        evaluation=EvaluationOptions(tuple(ev["window"]) if ev["window"] else None,
                                                     ev["cutoff_hz"], ev["filter"], ev["speed_class_kmh"]),
                        cosim=CosimOptions(**cs), line_sections=line, moving_window=window)
    check_combinations(scenario, path)
    from . import budget
    budget.check(scenario, path, mode, max_memory, **({"memory_origin": memory_origin} if memory_origin else {}))
    check_statics_exist(design, path)
    check_stable_step(scenario, path)
    return scenario


def check_statics_exist(design, path) -> None:
    """The check that needs the whole design: its static equilibrium exists (form-finding
    succeeds).  A design found good once is remembered in the FMU cache folder (keyed by the
    design and the statics code), so a repeated run does not form-find again just to check."""
    marker = _design_marker("statics-ok", design)
    if marker.exists():
        return
    from catenary_model.statics import form_find
    try:
        form_find(design)
    except ValueError as e:
        raise ScenarioError(path, "catenary", "(design)", str(e)) from None
    try:
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.touch()
    except OSError:
        pass                 # a read-only cache only costs the check next time


def _design_marker(kind: str, design, code=("statics.py", "mesh.py", "wires.py", "design.py")) -> Path:
    """A file in the cache folder named by the design and the code that decides about it."""
    import hashlib
    from numerics.defaults import cache_folder
    here = Path(__file__).resolve().parents[1] / "catenary_model"
    h = hashlib.sha256(repr(design).encode())
    for name in code:
        h.update((here / name).read_bytes())
    return cache_folder() / kind / h.hexdigest()[:32]


def check_stable_step(sc: Scenario, path) -> None:
    """A conditionally stable Newmark scheme (β < γ/2, e.g. Fox–Goodwin) at a step the mesh's
    highest frequency does not allow is refused here, before any work
    (``numerics.newmark.stable_step``).  ω_max of a design is remembered in the cache
    folder, so a repeated run does not discretise again just to check.  On a line the section's
    mesh stands for the window's (its fine spans have the section's element length, the coarse
    ones lower frequencies)."""
    from .case import solver_options
    opts = solver_options(sc)
    if opts.beta >= 0.5 * opts.gamma:
        return
    from numerics.newmark import stable_step
    marker = _design_marker("omega-max", sc.catenary, ("statics.py", "mesh.py", "wires.py", "design.py",
                                                       "discretise.py", "solver.py"))
    try:
        w = float(marker.read_text())
    except (OSError, ValueError):
        from catenary_model.discretise import discretise
        from catenary_model.solver import largest_frequency
        w = largest_frequency(discretise(sc.catenary))
        try:
            marker.parent.mkdir(parents=True, exist_ok=True)
            tmp = marker.with_suffix(".tmp")
            tmp.write_text(repr(w))
            tmp.replace(marker)
        except OSError:
            pass
    h_max = stable_step(opts, w)
    if not opts.h <= h_max:
        raise ScenarioError(path, "run.time_step", opts.h,
                            f"at most {h_max:.4g} s with beta = {opts.beta:g}, gamma = {opts.gamma:g}: "
                            f"stable only for omega_max h <= {w * h_max:.3f}, and this mesh has omega_max = "
                            f"{w:.1f} rad/s (or beta >= gamma/2, e.g. 0.25: unconditionally stable)")


def check_combinations(sc: Scenario, path) -> None:
    """The values that are each allowed but must also fit together: pantograph positions on
    the line, the evaluation window inside the part of the line every pantograph runs over
    and holding a support."""
    from .case import is_line, line_length, line_support_positions
    if sc.catenary.local_deflection == D.MOVING_LOAD:
        # the kernel is made for one speed and sampled at the Newmark step (catenary_model.moving_contact)
        where = "catenary.local_deflection"
        if sc.run.speed_profile is not None:
            raise ScenarioError(path, where, D.MOVING_LOAD, "true or false with [run] speed_profile_kmh: the "
                                "moving-load kernel is made for one constant speed")
        if is_line(sc):
            raise ScenarioError(path, where, D.MOVING_LOAD, "true or false on a [line] or with a [moving_window]: "
                                "the moving-load kernel is available on a single section")
        ratio = sc.cosim.communication_step / sc.run.time_step
        if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
            raise ScenarioError(path, "cosim.communication_step", sc.cosim.communication_step,
                                f"a whole multiple of run.time_step = {sc.run.time_step:g} s with local_deflection = "
                                f"'moving-load' (its kernel is sampled at the time step)")
    L = line_length(sc)
    for i, p in enumerate(sc.pantographs):
        if not p.start_position < L:
            raise ScenarioError(path, f"pantographs[{i}].start_position", p.start_position,
                                f"a position before the end of the line (< {L:g} m; < 0: the pantograph enters later)")
    win = sc.evaluation.window
    if win is not None:
        lo = max(0.0, max(p.start_position for p in sc.pantographs))
        if not (lo <= win[0] and win[1] <= L):
            raise ScenarioError(path, "evaluation.window", list(win),
                                f"an interval inside [{lo:g}, {L:g}] m, the part of the line every pantograph runs over")
        xs = line_support_positions(sc)[1:-1]
        if not any(win[0] - 1e-9 <= x <= win[1] + 1e-9 for x in xs):
            raise ScenarioError(path, "evaluation.window", list(win),
                                "an interval holding at least one interior support (the uplift is taken there)")


def scenario_data(sc: Scenario) -> dict:
    """The scenario as scenario-file data (the inverse of ``scenario_from_data``), so that a
    ``Scenario`` made or changed in Python goes through the same checks as a file."""
    c = sc.catenary
    cat = {"span_lengths": list(c.span_lengths), "encumbrance": c.encumbrance,
           "dropper_positions": [list(p) for p in c.dropper_positions],
           "contact_presag": [list(p) for p in c.contact_presag], "element_length": c.element_length,
           "gravity": c.gravity, "messenger_ea_coupling": c.messenger_ea_coupling,
           "local_deflection": c.local_deflection, "consistent_mass_fraction": c.consistent_mass_fraction,
           "messenger": vars_of(c.messenger, ("linear_mass", "tension", "axial_stiffness")),
           "contact_wire": vars_of(c.contact_wire), "droppers": vars_of(c.droppers),
           "steady_arm": vars_of(c.steady_arm),
           "messenger_support": {} if c.messenger_support.stiffness is None
           else {"stiffness": c.messenger_support.stiffness},
           "damping": {"messenger_ratio": c.damping.messenger_ratio, "contact_ratio": c.damping.contact_ratio,
                       "band_hz": list(c.damping.band_hz)}}
    pans = []
    for p in sc.pantographs:
        d = p.design
        pans.append({"name": d.name, "masses": list(d.masses), "stiffnesses": list(d.stiffnesses),
                     "dampings": list(d.dampings), "static_force": d.static_force,
                     "aero_coefficient": d.aero_coefficient, "contact_stiffness": d.contact_stiffness,
                     "contact_damping": d.contact_damping, "start_position": p.start_position})
    r = sc.run
    run = {"speed_kmh": r.speed * 3.6, "algorithm": r.algorithm, "time_step": r.time_step, "beta": r.beta,
           "gamma": r.gamma, "tolerance": r.tolerance, "max_iterations": r.max_iterations,
           "extra_time": r.extra_time}
    if r.speed_profile is not None:
        run["speed_profile_kmh"] = [[t, v * 3.6] for t, v in r.speed_profile]
    ev = {"cutoff_hz": sc.evaluation.cutoff_hz, "filter": sc.evaluation.filter}
    if sc.evaluation.window is not None:
        ev["window"] = list(sc.evaluation.window)
    if sc.evaluation.speed_class_kmh is not None:
        ev["speed_class_kmh"] = sc.evaluation.speed_class_kmh
    out = {"scenario": {"name": sc.name, "description": sc.description}, "catenary": cat, "pantographs": pans,
           "run": run, "evaluation": ev, "cosim": vars_of(sc.cosim)}
    if sc.line_sections != 1:
        out["line"] = {"sections": sc.line_sections}
    if sc.moving_window is not None:
        out["moving_window"] = {k: v for k, v in vars(sc.moving_window).items() if v is not None}
    return out


def vars_of(obj, names=None) -> dict:
    return {k: v for k, v in vars(obj).items() if names is None or k in names}


def check_scenario(sc: Scenario, source: str = "Python API", mode: str | None = None,
                   max_memory: int | None = None) -> Scenario:
    """``sc`` (made or changed in Python) through the one gate; returns it unchanged."""
    scenario_from_data(scenario_data(sc), f"{source} (scenario {sc.name!r})", mode=mode, max_memory=max_memory)
    return sc


def _line_tables(path, raw: dict):
    """[line] and [moving_window]: (number of sections, WindowSettings or None).  Absent
    tables give (1, None): the single section of [catenary], run as today."""
    for key in ("line", "moving_window"):
        if key in raw and not isinstance(raw[key], dict):
            raise ScenarioError(path, key, raw[key], "a table")
    ln = _table(path, raw.get("line", {}), "line")
    if "moving_window" not in raw:
        return ln["sections"], None
    mw = _table(path, raw["moving_window"], "moving_window")
    if not mw.pop("enabled"):
        return ln["sections"], None
    from catenary_model.window import WindowSettings     # (the window brings the solver's imports)
    return ln["sections"], WindowSettings(**mw)
