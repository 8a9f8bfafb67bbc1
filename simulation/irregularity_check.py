"""The gate's checks of ``[catenary.irregularity]`` (issue 22, item 5; catenary_model.irregularity).

Called from ``simulation.schema.scenario_from_data`` (the one gate).  Either a measured profile

    [catenary.irregularity]
    profile = "dz.csv"          # x [m], dz [m]; relative to the scenario file

or a random profile of a one-sided PSD S(k) = level·(k/1 rad/m)^(−slope) over a band

    [catenary.irregularity]
    wavelength_min = 3.0        # m
    wavelength_max = 120.0      # m
    rms = 0.005                 # m over the band (or level = ... m²/(rad/m))
    slope = 2.0
    seed = 7

Every refusal is one ``ScenarioError`` before any work.  An amplitude of zero (rms or level 0,
or a profile of zeros) gives the design without a deviation: today's results, bit for bit.
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from catenary_model.irregularity import ContactWireIrregularity, ProfileError, read_profile

from .schema import ScenarioError, _sub

TABLE = "catenary.irregularity"
PSD_FIELDS = ("wavelength_min", "wavelength_max", "rms", "level")


def _profile_path(path, name: str) -> Path:
    """A measured profile's file: absolute as given, else relative to the scenario file's folder
    (a source that is no file — a sweep case, the Python API — gives paths made absolute by
    the sweep or by ``irregularity_data``; else the current folder)."""
    p = Path(name)
    if p.is_absolute():
        return p
    src = Path(str(path))
    base = src.parent if src.is_file() else Path.cwd()
    return (base / p).resolve()


# a deviation profile along a line: its statics as built are form-found over the whole line in
# the gate (≈ 1 s per 1 000 spans), so the line is bounded (600 km of 60 m spans)
MAX_IRREGULAR_LINE_SPANS = 10_000


def with_irregularity(path, design, cat_raw: dict, raw: dict):
    """The design with its contact-wire irregularity, checked (None when absent or zero)."""
    from catenary_model.line import LineDesign
    line = raw.get("line")
    sections = line.get("sections", 1) if isinstance(line, dict) else 1
    sections = sections if isinstance(sections, int) and not isinstance(sections, bool) and sections >= 1 else 1
    if "irregularity" not in cat_raw:
        return design
    if sections * design.n_spans > MAX_IRREGULAR_LINE_SPANS:
        raise ScenarioError(path, "line.sections", sections,
                            f"at most {MAX_IRREGULAR_LINE_SPANS} spans on a line with [catenary.irregularity] "
                            f"({sections} x {design.n_spans} given): the statics as built are found over the "
                            f"whole line before the run")
    # on a line of sections the profile runs along the whole line (x from its first mast)
    length, where = (design.length, "section") if sections == 1 else (sections * design.length, "line")
    t = _sub(path, cat_raw, TABLE)
    psd = [f for f in PSD_FIELDS if t[f] is not None]
    if t["profile"] is not None:
        if psd:
            raise ScenarioError(path, f"{TABLE}.{psd[0]}", t[psd[0]],
                                "absent with profile = ...: a measured profile or a PSD (wavelength_min, "
                                "wavelength_max, rms or level, slope, seed), not both")
        f = _profile_path(path, t["profile"])
        try:
            xs, zs = read_profile(f)
        except ProfileError as e:
            raise ScenarioError(path, f"{TABLE}.profile", t["profile"],
                                f"a CSV of x [m], dz [m] ({e.where}: {e.what})") from None
        irr = ContactWireIrregularity("profile", x=xs, dz=zs, source=str(f))
    else:
        if not psd:
            raise ScenarioError(path, TABLE, "(table)", "profile = \"file.csv\", or a PSD: wavelength_min, "
                                "wavelength_max [m] and rms [m] or level [m^2/(rad/m)] (slope, seed optional)")
        for f in ("wavelength_min", "wavelength_max"):
            if t[f] is None:
                raise ScenarioError(path, f"{TABLE}.{f}", None, "a value is required for a PSD (the band [m])")
        if not t["wavelength_min"] < t["wavelength_max"]:
            raise ScenarioError(path, f"{TABLE}.wavelength_max", t["wavelength_max"],
                                f"a wavelength above wavelength_min = {t['wavelength_min']:g} m")
        if t["rms"] is not None and t["level"] is not None:
            raise ScenarioError(path, f"{TABLE}.level", t["level"], "absent with rms: the amplitude is one or the other")
        if t["rms"] is None and t["level"] is None:
            raise ScenarioError(path, f"{TABLE}.rms", None, "rms [m] or level [m^2/(rad/m)]: the PSD's amplitude")
        irr = ContactWireIrregularity("psd", wavelength_min=t["wavelength_min"], wavelength_max=t["wavelength_max"],
                                      slope=t["slope"], level=t["level"], rms=t["rms"], seed=t["seed"],
                                      n_waves=t["n_waves"])
        if irr.period < length:
            k1, k2 = irr.band
            need = int(-(-length * (k2 - k1) // (2 * 3.141592653589793)))
            raise ScenarioError(path, f"{TABLE}.n_waves", t["n_waves"],
                                f"at least {need} for this band: the profile repeats after {irr.period:.4g} m, "
                                f"shorter than the {where} ({length:g} m)")
    for i, p in enumerate(raw.get("pantographs") or []):
        if isinstance(p, dict) and p.get("contact_damping", 0.0) not in (0, 0.0):
            raise ScenarioError(path, f"pantographs[{i}].contact_damping", p["contact_damping"],
                                "0 with [catenary.irregularity]: the deviation enters the contact spring; its "
                                "rate (speed times slope) is not in the contact damper")
    if irr.is_zero():
        return design
    out = replace(design, contact_irregularity=irr)
    from catenary_model.statics import form_find
    try:
        form_find(design)
    except (ValueError, ArithmeticError):
        return out                  # the design itself cannot be hung: the schema's check says so
    try:
        # on a line the profile runs along it (x from the line's first mast): hung over the line
        form_find(out if sections == 1 else LineDesign(out, sections).spans_design(0, sections * out.n_spans))
    except (ValueError, ArithmeticError) as e:
        what = (f"{TABLE}.profile", t["profile"]) if t["profile"] is not None else \
            ((f"{TABLE}.rms", t["rms"]) if t["rms"] is not None else (f"{TABLE}.level", t["level"]))
        raise ScenarioError(path, *what, f"a deviation the droppers can hold ({e}); a smaller amplitude or a "
                            "longer wavelength_min (the wire's kinks at the clamps are what the droppers carry)") \
            from None
    return out


def irregularity_data(c) -> dict:
    """The scenario-file form of a design's irregularity (the inverse of ``with_irregularity``;
    a measured profile by its absolute file name)."""
    irr = c.contact_irregularity
    if irr is None:
        return {}
    if irr.kind == "profile":
        return {"irregularity": {"profile": irr.source}}
    t = {"wavelength_min": irr.wavelength_min, "wavelength_max": irr.wavelength_max, "slope": irr.slope,
         "seed": irr.seed, "n_waves": irr.n_waves}
    t["rms" if irr.level is None else "level"] = irr.rms if irr.level is None else irr.level
    return {"irregularity": t}
