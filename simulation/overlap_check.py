"""The gate's checks of a line whose sections are joined by overlaps (issue 22 item 4;
catenary_model.overlap, docs/physics.md §15).

Called from ``simulation.schema.scenario_from_data`` (the one gate).  The forms:

    [line]
    sections = 4                # identical sections, each the [catenary] section ...
    joins = "overlap"           # ... joined by overlaps ("mast", the default: at an ordinary mast)

    [line.overlap]              # [open] defaults: 3 spans, crossing in the middle, rise 0.5 m
    spans = 3
    crossing = 0.5
    rise = 0.5

or sections of their own designs, each a table of [catenary] fields merged over [catenary]
(its sub-tables field by field; span_lengths in a section replace the base's n_spans and
span_length, n_spans or span_length the base's span_lengths):

    [[line.sections]]
    n_spans = 22
    [[line.sections]]
    span_lengths = [...]
    [line.sections.stitch_wire]
    ...

The deviation profile ([catenary.irregularity]) runs along the whole line; a section table
does not give its own.  Every refusal is one ``ScenarioError`` before any work.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

from .schema import ScenarioError, _sub, _table

@dataclass(frozen=True)
class LineTables:
    sections: int                  # how many tensioning sections
    joins: str                     # "mast" or "overlap"
    overlap: object | None         # catenary_model.overlap.OverlapGeometry with joins = "overlap"
    entries: tuple | None          # the [[line.sections]] tables (None: the sections are [catenary])
    window: object | None          # [moving_window]: catenary_model.window.WindowSettings


def line_tables(path, ln: dict, window) -> LineTables:
    entries = None
    if isinstance(ln.get("sections"), list):
        entries = ln["sections"]
        if len(entries) < 2 or not all(isinstance(e, dict) for e in entries):
            raise ScenarioError(path, "line.sections", f"{len(entries)} entries" if entries else entries,
                                "a number of identical sections, or two or more [[line.sections]] tables "
                                "(each a section: [catenary] fields merged over [catenary])")
        ln = {k: v for k, v in ln.items() if k != "sections"}
    t = _table(path, ln, "line")
    joins = t["joins"]
    sections = len(entries) if entries is not None else t["sections"]
    overlap = None
    geometry = _sub(path, ln, "line.overlap") if "overlap" in ln else None     # its fields first
    if joins == "overlap":
        if sections < 2:
            raise ScenarioError(path, "line.sections", sections, "two or more with joins = 'overlap'")
        from catenary_model.overlap import OverlapGeometry
        overlap = OverlapGeometry(**(geometry or _sub(path, ln, "line.overlap")))
        if window is not None:
            raise ScenarioError(path, "moving_window", "(table)",
                                "absent, or enabled = false, with [line] joins = 'overlap': a line with overlaps "
                                "runs as one whole system (the moving window cuts its windows at ordinary masts)")
    else:
        if geometry is not None:
            raise ScenarioError(path, "line.overlap", "(table)", "only with [line] joins = 'overlap'")
        if entries is not None:
            raise ScenarioError(path, "line.sections", f"{len(entries)} section tables",
                                "a number with joins = 'mast' (identical sections on continuous wires); "
                                "sections of their own designs are joined by overlaps: joins = 'overlap'")
    return LineTables(sections, joins, overlap, tuple(entries) if entries is not None else None, window)


def section_scope(raw: dict, ln: LineTables) -> dict:
    """The scenario data the [catenary] checks see: with overlaps each section is anchored on its
    own, so the rules of a line of identical sections on continuous wires (one steady arm for
    all supports, equal system heights at the two ends) are not theirs — they see no [line]."""
    return raw if ln.joins == "mast" else {k: v for k, v in raw.items() if k != "line"}


def _merged(base: dict, entry: dict) -> dict:
    """``entry`` over ``base``, sub-tables field by field; spans given as span_lengths replace the
    base's n_spans and span_length, spans given by n_spans or span_length the base's list."""
    drop = ()
    if "span_lengths" in entry:
        drop = ("n_spans", "span_length")
    elif "n_spans" in entry or "span_length" in entry:
        drop = ("span_lengths",)
    out = {k: v for k, v in base.items() if k not in drop}
    for k, v in entry.items():
        out[k] = dict(out[k], **v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def section_designs(path, cat_raw: dict, scope: dict, ln: LineTables, base):
    """The design of every [[line.sections]] table (None without them), each checked as
    [catenary] is, under ``path, line.sections[k]``; the line's deviation profile is ``base``'s."""
    if ln.entries is None:
        return None
    from .schema import catenary_design
    out = []
    for k, entry in enumerate(ln.entries):
        where = f"{path}, line.sections[{k}]"
        if "irregularity" in entry:
            raise ScenarioError(where, "catenary.irregularity", "(table)",
                                "given once, in [catenary.irregularity]: the deviation profile runs along the line")
        merged = {k2: v for k2, v in _merged(cat_raw, entry).items() if k2 != "irregularity"}
        d, _, _ = catenary_design(where, merged, scope)
        out.append(replace(d, contact_irregularity=base.contact_irregularity))
    return tuple(out)


def check_line(sc, path) -> None:
    """A line with overlaps: the sections fit (the overlap's spans are the same spans in both,
    each section long enough), the line is bounded, the deviation profile does not repeat
    along it, and every section hangs as built (its wire's rise in the overlaps)."""
    if sc.line_joins != "overlap":
        return
    from catenary_model.statics import form_find
    from .case import line_design
    from .irregularity_check import MAX_IRREGULAR_LINE_SPANS
    for i, p in enumerate(sc.pantographs):
        if p.design.contact_damping != 0.0:
            raise ScenarioError(path, f"pantographs[{i}].contact_damping", p.design.contact_damping,
                                "0 on a line with overlaps: the wire's rise out of running enters the contact "
                                "spring; its rate under the moving head (speed times slope) is not in the damper")
    try:
        line = line_design(sc)
    except ValueError as e:
        raise ScenarioError(path, "line.sections", sc.line_sections, f"sections that fit together: {e}") from None
    if line.n_spans > MAX_IRREGULAR_LINE_SPANS:
        raise ScenarioError(path, "line.sections", sc.line_sections,
                            f"at most {MAX_IRREGULAR_LINE_SPANS} spans on a line with overlaps ({line.n_spans} "
                            "here): each section is form-found as built before the run")
    irr = sc.catenary.contact_irregularity
    if irr is not None and irr.kind == "psd" and irr.period < line.length:
        raise ScenarioError(path, "catenary.irregularity.n_waves", irr.n_waves,
                            f"more waves: the profile repeats after {irr.period:.4g} m, shorter than the line "
                            f"({line.length:g} m)")
    seen = set()
    for k in range(len(line.sections)):
        d = line.section_design(k)
        key = repr(d)
        if key in seen:
            continue
        seen.add(key)
        try:
            form_find(d)
        except (ValueError, ArithmeticError) as e:
            raise ScenarioError(path, "line.overlap.rise", line.geometry.rise,
                                f"a rise that section {k + 1}'s droppers can hold as built ({e}); a smaller rise, "
                                "or the crossing point further from the anchor") from None
    if sc.line_designs is not None:
        from .schema import check_stable_step
        for k, d in enumerate(sc.line_designs):
            try:
                check_stable_step(replace(sc, catenary=d), path)
            except ScenarioError as e:
                raise ScenarioError(f"{path}, line.sections[{k}]", e.field, e.value, e.allowed) from None


def check_mode(sc, path, mode) -> None:
    """Through the FMUs the catenary FMU couples each pantograph with one contact wire."""
    if mode == "cosim" and sc.line_joins == "overlap":
        raise ScenarioError(path, "line.joins", "overlap",
                            "'mast' through the FMUs (--mode cosim): the catenary FMU couples each pantograph "
                            "with one contact wire; a line with overlaps runs with --mode monolithic")


def line_data(sc) -> dict:
    """[line] (and its overlap and section tables) as scenario-file data (the inverse of
    ``line_tables``); {} for a single section."""
    if sc.line_sections == 1 and sc.line_joins == "mast":
        return {}
    out = {"sections": sc.line_sections}
    if sc.line_joins != "mast":
        out["joins"] = sc.line_joins
        g = sc.line_overlap
        out["overlap"] = {"spans": g.spans, "crossing": g.crossing, "rise": g.rise}
    if sc.line_designs is not None:
        from .schema import catenary_data
        out["sections"] = [{k: v for k, v in catenary_data(replace(d, contact_irregularity=None)).items()}
                           for d in sc.line_designs]
    return {"line": out}
