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
from dataclasses import replace
from pathlib import Path

from catenary_model.design import (CatenaryDesign, Damping, Droppers, MessengerSupport,
                                   SteadyArm, Wire)
from numerics import defaults as D
from pantograph_model.design import PantographDesign

from .case import (CosimOptions, EvaluationOptions, PantographEntry, RunOptions, Scenario, evaluation_window,
                   line_length, line_support_positions)


VALUE_SHOWN = 200            # characters of a refused value's repr in the one error line


def shown(value, limit: int = VALUE_SHOWN) -> str:
    """The repr of a refused value for the one error line: at most ``limit`` characters
    (a 60 MB value is not echoed), and a value too deeply nested to repr said as such."""
    try:
        text = repr(value)
    except RecursionError:
        return "(a value nested too deeply to show)"
    except ValueError:                     # an integer of more digits than Python converts
        return f"(an integer of about {value.bit_length() * 0.30103:.0f} digits)" if isinstance(value, int) \
            else "(a value that cannot be shown)"
    return text if len(text) <= limit else f"{text[:limit]}… ({len(text)} characters)"


class ScenarioError(ValueError):
    def __init__(self, path, field_name, value, allowed):
        self.path, self.field, self.value, self.allowed = str(path), field_name, value, allowed
        if str(field_name).startswith("--"):        # a command-line option on its own
            super().__init__(f"option {field_name} = {shown(value)} is not allowed: {allowed}")
        else:
            super().__init__(f"{path}: field '{field_name}' = {shown(value)} is not allowed: {allowed}")


# (name, kind, allowed, default); kind: "float", "int", "bool", "str" (one of the words), "text"
# (free text), "name" (a name that is also part of file names), "bool|str" (true, false or one of
# the words), "floats", "floatss"
# allowed: (lo, hi, lo_open, hi_open) for numbers, a tuple of words for str, the most characters for
# text and name; MISSING = required
MISSING = object()
POS = (0.0, math.inf, True, True)
NONNEG = (0.0, math.inf, False, True)
UNIT = (0.0, 1.0, False, False)
# a catenary span is 20-80 m (EN 50119 systems); 1000 m leaves a margin of 10x and keeps the line's
# length, times and step counts finite
SPAN = (0.0, 1000.0, True, False, "m; catenary spans are tens of metres")
# Newmark: gamma < 1/2 amplifies every mode (unstable at any step); gamma >= 1/2 with beta >= gamma/2
# is unconditionally stable, beta < gamma/2 (Fox-Goodwin) stable up to a step the gate checks
# (check_stable_step, check_pantograph_step); beta > 1/2 is outside numerics.newmark's range
GAMMA_RANGE = (0.5, 1.0, False, False, "below 1/2 the Newmark scheme amplifies every mode at any step")
BETA_RANGE = (0.0, 0.5, True, False, "beta >= gamma/2: unconditionally stable; below: stable up to a "
              "step the gate checks")


def _physical(hi: float, why: str, zero: bool = False) -> tuple:
    """(0, hi] (or [0, hi] with ``zero``): a physical quantity bounded with a margin of 10x or more
    over any built overhead line or pantograph (the reason is said in the error).  Beyond such
    bounds the values are no design but overflow the statics and the eigen-solver of the stable-step
    check (1e300 N/m droppers: an ARPACK error; an encumbrance of 1e300 m: overflow)."""
    bound = (0.0, hi, not zero, False, why)
    PHYSICAL.append(bound)
    return bound


PHYSICAL: list[tuple] = []       # the bounds made by _physical (tests: a margin over the bundled values)


ENCUMBRANCE = _physical(20.0, "m; system heights are 0.3-2 m")
GRAVITY = _physical(100.0, "m/s^2; 9.81 on Earth")
WIRE_MASS = _physical(100.0, "kg/m; contact and messenger wires weigh 0.5-2 kg/m")
TENSION = _physical(1e6, "N; wire tensions are 10-40 kN")
AXIAL = _physical(1e10, "N; EA of a wire is 10-20 MN", zero=True)
BENDING = _physical(1e6, "N m^2; EI of a contact wire is 100-200 N m^2", zero=True)
SPRING = _physical(1e9, "N/m; droppers are 1e5 N/m (EN 50318), registrations stiffer but finite")
SPRING0 = _physical(1e9, "N/m; droppers are 1e5 N/m (EN 50318), registrations stiffer but finite", zero=True)
SUPPORT = _physical(1e12, "N/m; leave it out for a rigid support")
PART_MASS = _physical(1000.0, "kg; dropper clamps, arms and pantograph parts weigh 0.1-20 kg", zero=True)
PAN_MASS = _physical(1000.0, "kg; pantograph heads and frames weigh 5-20 kg")
PAN_SPRING = _physical(1e8, "N/m; pantograph springs are 50-10^4 N/m", zero=True)
DAMPER = _physical(1e6, "N s/m; pantograph dampers are 10-100 N s/m", zero=True)
CONTACT = _physical(1e9, "N/m; a contact stiffness of 5e4 (EN 50318) to 1e6 N/m", zero=False)
UPLIFT = _physical(1e4, "N; static uplift forces are 70-250 N (EN 50367)")
AERO = _physical(1.0, "N s^2/m^2; aerodynamic coefficients are about 0.002", zero=True)
BAND = _physical(1e4, "Hz; the Rayleigh fit band, the evaluation's is 0-20 Hz")
# a Butterworth low-pass designed at cutoff/fs >= 1e-5 holds a constant signal to 6e-8 of it; at
# 2e-9 (1e-6 Hz at 500 Hz) the mean comes out 300 % off and at 1e-300 Hz the design is singular
MIN_CUTOFF_RATIO = 1e-5
# the pantograph FMU's chain: fmu_builder.pantograph_fmu.MAX_MASSES, stated here because importing that
# module builds its variables (10 ms of every co-simulation's start); tests/test_gate_round2.py holds them equal
FMU_MAX_MASSES = 3
MAX_PANTOGRAPH_MASSES = 10   # plain-float elimination per step (pantograph_model.model): O(n^3);
                             # EN 50318/50367 models have 1-3 masses (the FMU takes at most 3)

SCHEMA: dict[str, list[tuple]] = {
    "scenario": [("name", "text", 200, MISSING), ("description", "text", 10000, "")],
    "catenary": [
        ("n_spans", "int", (1, 10000, False, False), None),
        ("span_length", "float", SPAN, None),
        ("span_lengths", "floats", SPAN, None),
        ("encumbrance", "float", ENCUMBRANCE, MISSING),
        ("dropper_positions", "floatss", POS, MISSING),
        ("contact_presag", "floatss", (-1.0, 1.0, False, False), None),
        ("element_length", "float", (0.01, 10.0, False, False), D.ELEMENT_LENGTH),
        ("gravity", "float", GRAVITY, 9.81),
        ("messenger_ea_coupling", "bool", None, True),
        ("local_deflection", "bool|str", (D.MOVING_LOAD,), True),
        ("consistent_mass_fraction", "float", UNIT, 0.5),
    ],
    "catenary.messenger": [("linear_mass", "float", WIRE_MASS, MISSING), ("tension", "float", TENSION, MISSING),
                           ("axial_stiffness", "float", AXIAL, 0.0)],
    "catenary.contact_wire": [("linear_mass", "float", WIRE_MASS, MISSING), ("tension", "float", TENSION, MISSING),
                              ("axial_stiffness", "float", AXIAL, 0.0),
                              ("bending_stiffness", "float", BENDING, 0.0)],
    "catenary.droppers": [("stiffness", "float", SPRING, MISSING), ("kappa", "float", UNIT, D.KAPPA),
                          ("law", "str", D.DROPPER_LAWS, D.DROPPER_LAW),
                          ("mass", "float", PART_MASS, 0.0),
                          ("clamp_mass_messenger", "float", PART_MASS, 0.0),
                          ("clamp_mass_contact", "float", PART_MASS, 0.0)],
    "catenary.steady_arm": [("mass", "float", PART_MASS, MISSING), ("stiffness", "float", SPRING0, MISSING),
                            ("holds_design_height", "bool", None, False)],
    "catenary.messenger_support": [("stiffness", "float", SUPPORT, None)],
    # a stitch wire at every interior support (issue 22; simulation.span_geometry)
    "catenary.stitch_wire": [("length", "float", POS, MISSING), ("tension", "float", TENSION, MISSING),
                             ("linear_mass", "float", WIRE_MASS, MISSING), ("clamp_mass", "float", PART_MASS, 0.0)],
    # the contact wire's built deviation from its design height (issue 22 item 5;
    # simulation.irregularity_check): a measured profile, or a PSD and a seed
    "catenary.irregularity": [("profile", "text", 4096, None),
                              ("wavelength_min", "float", (0.01, 1e4, False, False), None),
                              ("wavelength_max", "float", (0.01, 1e5, False, False), None),
                              ("rms", "float", (0.0, 0.5, False, False), None),
                              ("level", "float", (0.0, 1.0, False, False), None),
                              ("slope", "float", (0.0, 10.0, False, False), 2.0),
                              ("seed", "int", (0, 2 ** 63 - 1, False, False), 0),
                              ("n_waves", "int", (1, 100000, False, False), 2048)],
    "catenary.damping": [("messenger_ratio", "float", (0.0, 0.5, False, False), 0.005),
                         ("contact_ratio", "float", (0.0, 0.5, False, False), 0.005),
                         ("band_hz", "floats", BAND, [1.0, 20.0])],
    "pantographs": [("name", "name", 64, MISSING), ("masses", "floats", PAN_MASS, MISSING),
                    ("stiffnesses", "floats", PAN_SPRING, MISSING), ("dampings", "floats", DAMPER, MISSING),
                    ("static_force", "float", UPLIFT, MISSING), ("aero_coefficient", "float", AERO, 0.0),
                    ("contact_stiffness", "float", CONTACT, 50e3), ("contact_damping", "float", DAMPER, 0.0),
                    ("start_position", "float", (-1e6, 1e6, False, False), 0.0)],
    "run": [("speed_kmh", "float", (0.0, 1000.0, True, False), MISSING),
            ("speed_profile_kmh", "floatss", (0.0, 1e6, False, False), None),
            ("algorithm", "str", D.ALGORITHMS, D.ALGORITHM),
            ("time_step", "float", (1e-6, 0.1, False, False), D.TIME_STEP),
            ("beta", "float", BETA_RANGE, D.BETA),
            ("gamma", "float", GAMMA_RANGE, D.GAMMA),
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
    "line": [("sections", "int", (1, 100000, False, False), 1),
             ("joins", "str", ("mast", "overlap"), "mast")],
    # the overlaps between sections (issue 22 item 4; simulation.overlap_check, catenary_model.overlap)
    "line.overlap": [("spans", "int", (2, 3, False, False), 3),
                     ("crossing", "float", (0.0, 1.0, True, True), 0.5),
                     ("rise", "float", (0.0, 2.0, True, False, "m above the working height at the anchor"), 0.5)],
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
        given = v                          # shown as given: n_spans = 0, not 0.0
        try:
            v = float(v)
        except OverflowError:              # an integer beyond any float
            v = math.inf
        lo, hi, lo_open, hi_open = allowed[:4]
        bad = (not math.isfinite(v)) or v < lo or v > hi or (lo_open and v == lo) or (hi_open and v == hi)
        if bad:
            lb = "(" if lo_open else "["; rb = ")" if hi_open else "]"
            why = f" ({allowed[4]})" if len(allowed) > 4 else ""
            raise ScenarioError(path, fname, given, f"a number in {lb}{lo:g}, {hi:g}{rb}{why}")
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
        if not isinstance(value, str) or value not in allowed:
            raise ScenarioError(path, name, value, f"one of {list(allowed)}")
        return value
    if kind == "text":
        # shown in tables, titles and JSON: bounded, and no control characters but line breaks and tabs
        if not isinstance(value, str) or len(value) > allowed or any(
                ord(ch) < 32 and ch not in "\n\t" or ord(ch) == 127 for ch in value):
            raise ScenarioError(path, name, value, f"a string of at most {allowed} characters without "
                                "control characters")
        return value
    if kind == "name":
        # part of file names (contact_force_<name>.png), CSV columns and FMU instance names
        if not isinstance(value, str) or len(value) > allowed or not _FILE_NAME.fullmatch(value):
            raise ScenarioError(path, name, value, f"1 to {allowed} letters, digits, spaces and _ . + - "
                                "(beginning with a letter or digit, not ending with a space or dot): "
                                "it is part of file names")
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


_FILE_NAME = re.compile(r"[^\W_](?:[\w .+-]*[\w+-])?")   # \w: letters and digits of any script, _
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


def catenary_design(path, cat_raw: dict, raw: dict):
    """[catenary] (or one section of a ``[[line.sections]]`` list, merged over it) as a
    ``CatenaryDesign``, checked: (design, the field that gave the spans, its value).  ``raw``:
    the whole scenario data (the per-support and deviation checks look at its [line])."""
    from . import span_geometry     # the list forms of the per-support fields (issue 22)
    cat_raw, per_support = span_geometry.per_support_forms(path, cat_raw)
    cat = _table(path, cat_raw, "catenary")
    if cat["span_lengths"] is not None:
        spans = tuple(cat["span_lengths"])
    elif cat["n_spans"] is not None and cat["span_length"] is not None:
        spans = (cat["span_length"],) * cat["n_spans"]
    else:
        raise ScenarioError(path, "catenary.span_lengths", None, "span_lengths, or n_spans and span_length")
    spans_field = "catenary.span_lengths" if cat["span_lengths"] is not None else "catenary.n_spans"
    n = len(spans)
    span_geometry.check_dropper_layout(path, cat["dropper_positions"], spans)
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
    design = span_geometry.with_span_by_span(path, design, cat_raw, per_support, raw)
    from .irregularity_check import with_irregularity     # [catenary.irregularity] (issue 22)
    design = with_irregularity(path, design, cat_raw, raw)

    return design, spans_field, (cat["n_spans"] if spans_field.endswith("n_spans") else list(spans))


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
    from . import discretisation         # issue 23 item 6: a scenario that gives none of it gets it chosen
    if not discretisation.given_fields(raw):
        tries = discretisation.choices(raw)
        for k, choice in enumerate(tries):
            try:
                chosen = _scenario_from_data(discretisation.with_choice(raw, choice), path, mode, max_memory,
                                             memory_origin)
            except ScenarioError:
                if k == len(tries) - 1:     # the last choice is the schema's defaults: its error is today's
                    raise
                continue                    # e.g. Fox–Goodwin's 2 ms beyond this mesh's stable step
            return replace(_speed_chosen(raw, chosen, path, mode, max_memory, memory_origin),
                           discretisation_chosen=True)
    return _scenario_from_data(raw, path, mode, max_memory, memory_origin)


def _speed_chosen(raw: dict, chosen: Scenario, path, mode, max_memory, memory_origin) -> Scenario:
    """For a design the verification tables hold, the cheapest discretisation they show within the
    bounds at the run's speed that the gate accepts (issue 23 item 1: the measured accuracy/cost
    front decides); else, or where none is, the chosen scenario as it is."""
    from . import discretisation
    kernel = discretisation.MOVING_LOAD_CHOICE in discretisation.choices(raw)   # one speed, no overlaps
    for better in discretisation.speed_choices(chosen, kernel):
        try:
            return _scenario_from_data(discretisation.with_choice(raw, better), path, mode, max_memory,
                                       memory_origin)
        except ScenarioError:               # e.g. a step beyond this pantograph's stable one
            continue
    return chosen


def _scenario_from_data(raw: dict, path, mode, max_memory, memory_origin) -> Scenario:
    path = Path(path)
    for k in raw:
        if k not in TABLES:
            raise ScenarioError(path, k, raw[k], f"one of the tables {sorted(TABLES)}")
    sc = _table(path, raw.get("scenario", {}), "scenario")
    cat_raw = raw.get("catenary")
    if not isinstance(cat_raw, dict):
        raise ScenarioError(path, "catenary", cat_raw, "a [catenary] table")
    ln = _line_tables(path, raw)
    from . import overlap_check         # [line] joins = "overlap", [[line.sections]] (issue 22 item 4)
    cat_scope = overlap_check.section_scope(raw, ln)
    design, spans_field, spans_given = catenary_design(path, cat_raw, cat_scope)
    line_designs = overlap_check.section_designs(path, cat_raw, cat_scope, ln, design)

    pans_raw = raw.get("pantographs")
    if not isinstance(pans_raw, list) or not pans_raw:
        raise ScenarioError(path, "pantographs", pans_raw, "one or more [[pantographs]] tables")
    pans = []
    for i, p in enumerate(pans_raw):
        if not isinstance(p, dict):
            raise ScenarioError(path, f"pantographs[{i}]", p, "a table")
        d = _table(path, p, "pantographs", f"pantographs[{i}]")
        n = len(d["masses"])
        if n > MAX_PANTOGRAPH_MASSES:
            raise ScenarioError(path, f"pantographs[{i}].masses", f"{n} masses",
                                f"at most {MAX_PANTOGRAPH_MASSES} masses (EN 50318/50367 models have 1 to 3; "
                                "the work per step grows as the cube)")
        twin = next((j for j, q in enumerate(pans) if q.design.name.casefold() == d["name"].casefold()), None)
        if twin is not None:
            raise ScenarioError(path, f"pantographs[{i}].name", d["name"],
                                f"a name no other pantograph has (pantographs[{twin}] is {pans[twin].design.name!r}; "
                                "upper and lower case count as one: the names are file names and columns)")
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
        from .budget import MAX_SPEED_PROFILE_POINTS as most      # bounded work (simulation.budget)
        if len(prof) > most:
            raise ScenarioError(path, "run.speed_profile_kmh", f"{len(prof)} points", f"at most {most} [t, v] points")
        ok = (all(isinstance(p, list) and len(p) == 2 for p in prof) and len(prof) >= 2
              and prof[0][0] == 0.0 and all(b[0] > a[0] for a, b in zip(prof, prof[1:]))
              and all(0.0 < p[1] <= 1000.0 for p in prof))              # as run.speed_kmh
        if not ok:
            raise ScenarioError(path, "run.speed_profile_kmh", prof,
                                "[[t, v], ...] pairs: t in s ascending from 0, 0 < v <= 1000 km/h, two or more")
        run["speed_profile"] = tuple((float(t), float(v) / 3.6) for t, v in prof)
    ev = _table(path, raw.get("evaluation", {}), "evaluation")
    if ev["window"] is not None and (len(ev["window"]) != 2 or ev["window"][0] >= ev["window"][1]):
        raise ScenarioError(path, "evaluation.window", ev["window"], "[x_start, x_end] in m, ascending")
    cs = _table(path, raw.get("cosim", {}), "cosim")
    scenario = Scenario(path=path, name=sc["name"], description=sc["description"], catenary=design,
                        pantographs=tuple(pans), run=RunOptions(speed=speed, **run),
                        evaluation=EvaluationOptions(tuple(ev["window"]) if ev["window"] else None,
                                                     ev["cutoff_hz"], ev["filter"], ev["speed_class_kmh"]),
                        cosim=CosimOptions(**cs), line_sections=ln.sections, moving_window=ln.window,
                        line_joins=ln.joins, line_overlap=ln.overlap, line_designs=line_designs)
    overlap_check.check_line(scenario, path)
    check_combinations(scenario, path)
    if len(line_support_positions(scenario)) < 3:
        raise ScenarioError(path, spans_field, spans_given,
                            "at least 2 spans on the line: the evaluation takes the uplift at an interior "
                            "support (the default window is the two central spans)")
    check_mode(scenario, path, mode)
    check_pantograph_step(scenario, path)
    from . import budget
    budget.check(scenario, path, mode, max_memory, **({"memory_origin": memory_origin} if memory_origin else {}))
    try:
        check_statics_exist(design, path)
        check_stable_step(scenario, path)
    except ScenarioError:
        raise
    except (ArithmeticError, ValueError, RuntimeError) as e:   # overflow, a singular matrix, ARPACK
        raise ScenarioError(path, "catenary", "(design)", "a design whose statics and highest frequency can be "
                            f"computed ({type(e).__name__}: {str(e)[:120]}): masses and stiffnesses of "
                            "physical sizes and ratios") from None
    return scenario


def check_statics_exist(design, path) -> None:
    """The check that needs the whole design: its static equilibrium exists (form-finding
    succeeds).  A design found good once is remembered in the FMU cache folder (keyed by the
    design and the statics code; the marker names its key and carries a checksum), so a
    repeated run does not form-find again just to check; a damaged marker is reported and the
    design checked again."""
    marker = _design_marker("statics-ok", design)
    if _read_marker(marker) == f"statics-ok {marker.name}":
        return
    from catenary_model.statics import form_find
    try:
        form_find(design)
    except ValueError as e:
        raise ScenarioError(path, "catenary", "(design)", str(e)) from None
    _write_marker(marker, f"statics-ok {marker.name}")


def _design_marker(kind: str, design, code=("statics.py", "mesh.py", "wires.py", "design.py")) -> Path:
    """A file in the cache folder named by the design and the code that decides about it (and
    the markers' format: 2, with a checksum — a marker of the format before is not looked at)."""
    import hashlib
    from numerics.defaults import cache_folder
    here = Path(__file__).resolve().parents[1] / "catenary_model"
    h = hashlib.sha256(b"marker format 2\0" + repr(design).encode())
    for name in code:
        h.update((here / name).read_bytes())
    return cache_folder() / kind / h.hexdigest()[:32]


def _read_marker(marker: Path) -> str | None:
    """A marker's text, verified against the SHA-256 on its second line (one file a marker);
    None when absent or unreadable, and when damaged (reported: it is made again)."""
    import hashlib
    from numerics.defaults import report_damaged
    try:
        data = marker.read_bytes()
    except OSError:
        return None
    text, _, check = data.decode("ascii", errors="replace").partition("\n")
    if check.strip() != "sha256 " + hashlib.sha256(text.encode("ascii", errors="replace")).hexdigest():
        report_damaged(f"{marker.parent.name} marker", marker, "its SHA-256 differs from the one written with it")
        return None
    return text


def _write_marker(marker: Path, text: str) -> None:
    """The marker ``text`` and its SHA-256, written whole or not at all."""
    import hashlib
    from numerics.files import atomic_write
    try:
        atomic_write(marker, f"{text}\nsha256 {hashlib.sha256(text.encode('ascii')).hexdigest()}\n")
    except OSError:
        pass                 # a read-only cache only costs the check next time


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
    text = _read_marker(marker)                   # "omega-max <key> <repr(w)>"
    try:
        kind, name, value = (text or "").split(" ")
        w = float(value)
        if (kind, name) != ("omega-max", marker.name) or not (w > 0.0 and math.isfinite(w)):
            raise ValueError(text)
    except ValueError:
        from catenary_model.discretise import discretise
        from catenary_model.solver import largest_frequency
        w = largest_frequency(discretise(sc.catenary))
        _write_marker(marker, f"omega-max {marker.name} {w!r}")
    h_max = stable_step(opts, w)
    if not opts.h <= h_max:
        raise ScenarioError(path, "run.time_step", opts.h,
                            f"at most {h_max:.4g} s with beta = {opts.beta:g}, gamma = {opts.gamma:g}: "
                            f"stable only for omega_max h <= {w * h_max:.3f}, and this mesh has omega_max = "
                            f"{w:.1f} rad/s (or beta >= gamma/2, e.g. 0.25: unconditionally stable)")


# the statistics take at least 10 samples in the window (evaluation.statistics.contact_statistics); a
# zero-phase Butterworth of n sections pads 3 (2 n + 1) samples on each side (evaluation.filters)
MIN_WINDOW_SAMPLES = 10
FILTER_PAD_SAMPLES = {"butter4-zero-phase": 15, "butter2-zero-phase": 9}


def check_mode(sc: Scenario, path, mode: str | None) -> None:
    """What a run in ``mode`` asks of the scenario: the samples it records (one per
    communication step in co-simulation, one per time step in monolithic mode) resolve the
    low-pass (cut-off below half the sampling rate) and fill the evaluation window for the
    statistics and the filter; the co-simulation's FMUs take at most 4 pantographs of at most 3
    masses.  ``mode=None`` (no run: the scenario as such): nothing to check here."""
    if mode is None:
        return
    from .overlap_check import check_mode as check_overlap_mode
    check_overlap_mode(sc, path, mode)
    if mode == "cosim":
        from fmu_builder.catenary_fmu import MAX_PANTOGRAPHS      # (imported by the run anyway)
        MAX_MASSES = FMU_MAX_MASSES
        if len(sc.pantographs) > MAX_PANTOGRAPHS:
            raise ScenarioError(path, "pantographs", f"{len(sc.pantographs)} pantographs",
                                f"at most {MAX_PANTOGRAPHS} in co-simulation (the catenary FMU couples up to "
                                f"{MAX_PANTOGRAPHS}); --mode monolithic takes more")
        for i, p in enumerate(sc.pantographs):
            if p.design.n_masses > MAX_MASSES:
                raise ScenarioError(path, f"pantographs[{i}].masses", list(p.design.masses),
                                    f"at most {MAX_MASSES} masses in co-simulation (the pantograph FMU's chain); "
                                    "--mode monolithic takes more")
        step_field, dt = "cosim.communication_step", sc.cosim.communication_step
    else:
        step_field, dt = "run.time_step", sc.run.time_step
    fs, ev = 1.0 / dt, sc.evaluation
    if ev.filter != "none" and not ev.cutoff_hz < 0.5 * fs:
        raise ScenarioError(path, "evaluation.cutoff_hz", ev.cutoff_hz,
                            f"below half the sampling rate, < {0.5 * fs:g} Hz: {mode} mode samples at "
                            f"1/{step_field} = {fs:g} Hz (or a shorter {step_field})")
    if ev.filter.startswith("butter") and not ev.cutoff_hz >= MIN_CUTOFF_RATIO * fs:
        raise ScenarioError(path, "evaluation.cutoff_hz", ev.cutoff_hz,
                            f"at least {MIN_CUTOFF_RATIO:g} of the sampling rate, >= {MIN_CUTOFF_RATIO * fs:.4g} Hz "
                            f"({mode} mode samples at {fs:g} Hz): a Butterworth design below it is not accurate")
    vmax = max([sc.run.speed] + [v for _, v in sc.run.speed_profile or ()])
    need = max(MIN_WINDOW_SAMPLES, FILTER_PAD_SAMPLES.get(ev.filter, 0) + 1)
    win = evaluation_window(sc)
    if win[1] - win[0] < need * vmax * dt:
        which = "" if ev.window is not None else " (the default window: the two central spans)"
        raise ScenarioError(path, "evaluation.window", list(win),
                            f"an interval of at least {need * vmax * dt:.4g} m{which}: {need} samples for the "
                            f"statistics and the {ev.filter} filter at {vmax * 3.6:g} km/h, one every "
                            f"{dt:g} s ({step_field})")


def pantograph_frequency(design: PantographDesign, wire_node_mass: float) -> float:
    """The highest natural frequency [rad/s] of the pantograph's chain with its contact spring
    joining the head to a contact-wire node of ``wire_node_mass`` (otherwise free: the local mode
    of the contact, above the head's on a held wire, which is what the co-simulation's pantograph
    integrator sees).  inf when the masses and springs give no finite frequency."""
    import numpy as np
    n = design.n_masses
    m = np.array((wire_node_mass,) + design.masses)
    K = np.zeros((n + 1, n + 1))
    springs = [(0, 1, design.contact_stiffness)] + [(i + 1, i + 2, k) for i, k in enumerate(design.stiffnesses)]
    for a, b, k in springs:            # the last spring joins the lowest mass to the base (b = n + 1)
        K[a, a] += k
        if b <= n:
            K[b, b] += k
            K[a, b] -= k
            K[b, a] -= k
    with np.errstate(all="ignore"):
        s = 1.0 / np.sqrt(m)
        A = K * s[:, None] * s[None, :]
        if not np.isfinite(A).all():
            return math.inf
        w2 = float(np.linalg.eigvalsh(A)[-1])
    return math.sqrt(w2) if math.isfinite(w2) and w2 > 0.0 else (0.0 if w2 <= 0.0 else math.inf)


def check_pantograph_step(sc: Scenario, path) -> None:
    """A conditionally stable Newmark scheme (β < γ/2, e.g. Fox–Goodwin) at a step a pantograph's
    own frequencies do not allow is refused (as check_stable_step does for the catenary's mesh):
    ω h ≤ 1/√(γ/2 − β) with ω the pantograph's highest frequency with its contact spring
    (``pantograph_frequency``, on a contact-wire node of linear mass × element length).  This is
    what a head mass of 1e-30 kg breaks (forces ~1e290 with Fox–Goodwin); with β ≥ γ/2 the
    scheme is stable at any step and a massless head is the well-posed limit: nothing to check."""
    from numerics.newmark import stable_step

    from .case import solver_options
    opts = solver_options(sc)
    if opts.beta >= 0.5 * opts.gamma:
        return
    node = sc.catenary.contact_wire.linear_mass * sc.catenary.element_length
    for i, p in enumerate(sc.pantographs):
        w = pantograph_frequency(p.design, node)
        h_max = stable_step(opts, w) if w > 0.0 else math.inf
        if not opts.h <= h_max:
            d = p.design
            # the masses' own chain unresolved, or only with the contact spring
            own = pantograph_frequency(replace(d, contact_stiffness=0.0), node)
            if own > 0.0 and not opts.h <= stable_step(opts, own):
                field, value = "masses", list(d.masses)
            else:
                field, value = "contact_stiffness", d.contact_stiffness
            raise ScenarioError(path, f"pantographs[{i}].{field}", value,
                                f"masses, springs and contact_stiffness whose highest frequency the step resolves: "
                                f"omega h <= {1.0 / math.sqrt(0.5 * opts.gamma - opts.beta):.3f} with beta = "
                                f"{opts.beta:g}, gamma = {opts.gamma:g}, and these give omega = {w:.4g} rad/s "
                                f"(with the contact spring {d.contact_stiffness:g} N/m), which needs run.time_step "
                                f"<= {h_max:.3g} s (or beta >= gamma/2, e.g. 0.25: unconditionally stable)")


def check_combinations(sc: Scenario, path) -> None:
    """The values that are each allowed but must also fit together: pantograph positions on
    the line, the evaluation window inside the part of the line every pantograph runs over
    and holding a support."""
    from .case import line_length, line_support_positions
    if sc.catenary.local_deflection == D.MOVING_LOAD:
        # the kernel is made for one speed and sampled at the Newmark step (catenary_model.moving_contact)
        where = "catenary.local_deflection"
        if sc.run.speed_profile is not None:
            raise ScenarioError(path, where, D.MOVING_LOAD, "true or false with [run] speed_profile_kmh: the "
                                "moving-load kernel is made for one constant speed")
        if sc.line_joins == "overlap":
            raise ScenarioError(path, where, D.MOVING_LOAD, "true or false on a line with overlaps: the moving-load "
                                "kernel is for one contact wire under each head")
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
    # the window evaluated (the default: the two central spans) must be run over by every
    # pantograph, or the statistics after the run would have no samples
    eff = win if win is not None else evaluation_window(sc)
    lo = max(0.0, max(p.start_position for p in sc.pantographs))
    if not (lo <= eff[0] and eff[1] <= L):
        which = "" if win is not None else (" (the default window, the two central spans: a pantograph starts "
                                            "beyond it; give [evaluation] window)")
        raise ScenarioError(path, "evaluation.window", [float(v) for v in eff],
                            f"an interval inside [{lo:g}, {L:g}] m, the part of the line every pantograph runs "
                            f"over{which}")
    if win is not None:
        xs = line_support_positions(sc)[1:-1]
        if not any(win[0] - 1e-9 <= x <= win[1] + 1e-9 for x in xs):
            raise ScenarioError(path, "evaluation.window", list(win),
                                "an interval holding at least one interior support (the uplift is taken there)")


def catenary_data(c) -> dict:
    """A design as its [catenary] table (the inverse of ``catenary_design``)."""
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
    from .span_geometry import span_by_span_data
    cat.update(span_by_span_data(c))
    from .irregularity_check import irregularity_data
    cat.update(irregularity_data(c))
    return cat


def scenario_data(sc: Scenario) -> dict:
    """The scenario as scenario-file data (the inverse of ``scenario_from_data``), so that a
    ``Scenario`` made or changed in Python goes through the same checks as a file."""
    cat = catenary_data(sc.catenary)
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
    from .overlap_check import line_data
    out.update(line_data(sc))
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
    """[line] and [moving_window] (``overlap_check.LineTables``).  Absent tables give one section
    and no window: the single section of [catenary], run as today."""
    from .overlap_check import line_tables
    for key in ("line", "moving_window"):
        if key in raw and not isinstance(raw[key], dict):
            raise ScenarioError(path, key, raw[key], "a table")
    window = None
    if "moving_window" in raw:
        mw = _table(path, raw["moving_window"], "moving_window")
        if mw.pop("enabled"):
            from catenary_model.window import WindowSettings     # (the window brings the solver's imports)
            window = WindowSettings(**mw)
    return line_tables(path, raw.get("line", {}), window)
