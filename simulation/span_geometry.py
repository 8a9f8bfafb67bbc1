"""The gate's checks of a section given span by span and of its stitch wires (issue 22).

Called from ``simulation.schema.scenario_from_data`` (the one gate); kept here so that the
schema's own rules stay as they are.  The per-support fields have a list form beside the
scalar one:

* ``catenary.encumbrance``: one number, or one per support (section ends included,
  n_spans + 1 values);
* ``catenary.steady_arm.mass`` / ``stiffness``: one number, or one per interior support
  (n_spans − 1 values); ``holds_design_height`` stays one flag;
* ``[catenary.stitch_wire]`` (length, tension, linear_mass, clamp_mass): a stitch wire at
  every interior support (catenary_model.stitch_wire).

Span lengths, dropper positions and pre-sag per span are the schema's own (lists per span).
Every refusal is one ``ScenarioError`` before any work.
"""
from __future__ import annotations

from dataclasses import replace

from catenary_model.design import SteadyArm, StitchWire

from .schema import SCHEMA, ScenarioError, _check, _sub, vars_of

# the per-support fields with a list form: (table, field, values wanted: "supports" or "interior")
PER_SUPPORT = (("catenary", "encumbrance", "supports"),
               ("catenary.steady_arm", "mass", "interior"),
               ("catenary.steady_arm", "stiffness", "interior"))


def _rule(table: str, name: str):
    for fname, _kind, allowed, _default in SCHEMA[table]:
        if fname == name:
            return allowed
    raise KeyError(f"{table}.{name}")


def per_support_forms(path, cat_raw: dict) -> tuple[dict, dict]:
    """The list forms of the per-support fields, checked by the field's own range: returns the
    [catenary] table with each list replaced by its first value (already checked, so the
    scalar rules of the schema take it as they are) and {field path: tuple of values}."""
    found = {}
    table = cat_raw
    for tname, name, _n in PER_SUPPORT:
        sub = tname.split(".", 1)[1] if "." in tname else None
        holder = table.get(sub) if sub else table
        if not isinstance(holder, dict) or not isinstance(holder.get(name), list):
            continue
        fp = f"{tname}.{name}"
        values = _check(path, fp, "floats", _rule(tname, name), holder[name])
        found[fp] = tuple(values)
        holder = dict(holder, **{name: values[0]})
        table = dict(table, **{sub: holder}) if sub else holder
    return table, found


def check_dropper_layout(path, dropper_positions, spans) -> None:
    """Before the schema's rule "ascending positions strictly inside each span": two droppers
    cannot share a clamp, and with one list for every span a span too short for it is named
    (a shorter span of a span-by-span section needs its own list)."""
    if not isinstance(dropper_positions, list) or not dropper_positions:
        return
    per_span = isinstance(dropper_positions[0], list)
    lists = dropper_positions if per_span else [dropper_positions] * len(spans)
    if len(lists) != len(spans):
        return                                   # the schema's _per_span says so
    for i, (L, ps) in enumerate(zip(spans, lists)):
        if not isinstance(ps, list):
            return
        if any(b <= a for a, b in zip(ps, ps[1:])):
            fp = "catenary.dropper_positions" + (f"[{i}]" if per_span else "")
            raise ScenarioError(path, fp, ps, "strictly ascending positions (two droppers cannot share a clamp)")
        # (a list that fits no span is the schema's "dropper outside its span")
        if ps and not per_span and L <= ps[-1] < max(spans):
            raise ScenarioError(path, f"catenary.span_lengths[{i}]", L,
                                f"a span longer than its droppers need (the last of dropper_positions is "
                                f"{ps[-1]:g} m from its left support), or dropper_positions given per span")


def with_span_by_span(path, design, cat_raw: dict, found: dict, raw: dict):
    """The design with its per-support lists and stitch wire, checked: a list of the wrong
    length, a stitch wire that does not fit the spans; on a line of sections, steady arms per
    support and an encumbrance whose ends differ."""
    n = design.n_spans
    kw = {}
    enc = found.get("catenary.encumbrance")
    if enc is not None:
        if len(enc) != n + 1:
            raise ScenarioError(path, "catenary.encumbrance", list(enc),
                                f"one number, or one per support ({n + 1}: the {n} spans' supports, section "
                                "ends included)")
        kw["support_encumbrance"] = enc
    arm_lists = {}
    for name in ("mass", "stiffness"):
        v = found.get(f"catenary.steady_arm.{name}")
        if v is not None:
            if len(v) != n - 1:
                raise ScenarioError(path, f"catenary.steady_arm.{name}", list(v),
                                    f"one number, or one per interior support ({n - 1} for {n} spans)")
            arm_lists[name] = v
    if arm_lists:
        sa = design.steady_arm
        masses = arm_lists.get("mass", (sa.mass,) * (n - 1))
        stiff = arm_lists.get("stiffness", (sa.stiffness,) * (n - 1))
        kw["steady_arms"] = tuple(SteadyArm(m, k, sa.holds_design_height) for m, k in zip(masses, stiff))
    if "stitch_wire" in cat_raw:
        kw["stitch_wire"] = StitchWire(**_sub(path, cat_raw, "catenary.stitch_wire"))
    if not kw:
        return design
    design = replace(design, **kw)
    from catenary_model.stitch_wire import geometry_problem
    problem = geometry_problem(design)
    if problem is not None:
        raise ScenarioError(path, *problem)
    line = raw.get("line")
    sections = line.get("sections", 1) if isinstance(line, dict) else 1
    window = raw.get("moving_window")
    if sections != 1 or (isinstance(window, dict) and window.get("enabled", True) is not False):
        # a line repeats the section: a stitch wire runs at every mast, the joins included, and
        # the per-support encumbrance is the same at a join for both sections; steady arms per
        # support would leave the join masts without one
        if arm_lists:
            name = "mass" if "mass" in arm_lists else "stiffness"
            raise ScenarioError(path, f"catenary.steady_arm.{name}", list(arm_lists[name]),
                                "one number on a line of sections or in a moving window (a list names the "
                                "section's interior supports, and the joins between sections would have none)")
        enc = kw.get("support_encumbrance")
        if enc is not None and enc[0] != enc[-1]:
            raise ScenarioError(path, "catenary.encumbrance", list(enc),
                                f"the same first and last value on a line of sections (the join of two sections "
                                f"is one mast: {enc[0]:g} m and {enc[-1]:g} m given)")
    return design


def span_by_span_data(c) -> dict:
    """The scenario-file form of a design's per-support lists and stitch wire (the inverse of
    ``with_span_by_span``; ``holds_design_height`` is the one flag of [catenary.steady_arm])."""
    out = {}
    if c.support_encumbrance is not None:
        out["encumbrance"] = list(c.support_encumbrance)
    if c.steady_arms is not None:
        out["steady_arm"] = {"mass": [a.mass for a in c.steady_arms],
                             "stiffness": [a.stiffness for a in c.steady_arms],
                             "holds_design_height": c.steady_arm.holds_design_height}
    if c.stitch_wire is not None:
        out["stitch_wire"] = vars_of(c.stitch_wire)
    return out
