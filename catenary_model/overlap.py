"""A line of tensioning sections joined by **overlaps** (issue 22 item 4; docs/physics.md §15).

At an overlap the last ``spans`` spans of section k and the first ``spans`` spans of
section k + 1 are the same spans between the same masts: there the two contact wires (and
their messengers) run side by side, each a wire of its own section, anchored at its own end
of the overlap (fixed in the dynamics, as every section end):

```
 section k   ══════════════════════════╲___________ ... rises to its anchor at the overlap's last mast
 section k+1           anchor ...______╱══════════════════════════════
                 |  overlap span 1  |  span 2  ×  |  span 3  |
                 m0                 m1      crossing          m3
```

* Each wire's design height is 0 where it is in running and rises out of running beyond the
  **crossing point** to ``rise`` at its anchor: ``H(x) = rise ((x − x_c)/(x_a − x_c))²``
  (zero height and zero slope at the crossing, so the head passes from one wire to the other
  without a step; a straight ramp would put a kink in the wire that a dropper next to it
  could not hold — its static tension would be negative).  The form-finding cuts the
  droppers to it (``statics.form_find`` takes it as the built height, as a deviation).
* The sections share no DOF: a mast of the overlap carries both wires' steady arms and both
  messengers, each on its own support, and the messengers' EA terms are one per section.
  The line's system is block diagonal, one block per section (``overlap_system``); what
  couples the sections is the pantograph, in unilateral contact with **each** wire under it
  (a contact spring per wire, ``monolithic.contact_step``).
* Messenger heights at the masts are the section's own (its encumbrance); a real overlap also
  raises the out-of-running messenger to its anchor — left out, and said so in docs/physics.md.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from .design import CatenaryDesign

# [open] defaults of the overlap's geometry (docs/physics.md §15 says why these)
OVERLAP_SPANS = 3           # three-span overlaps: the usual form on high-speed lines
CROSSING = 0.5              # the crossing point in the middle of the overlap
RISE = 0.5                  # [m] out-of-running wire at its anchor, above the working height


@dataclass(frozen=True)
class OverlapGeometry:
    """``spans`` (2 or 3) side by side; the wires cross at ``crossing`` × the overlap's length
    from its first mast; each out-of-running wire is ``rise`` [m] above the working height at
    its anchor."""
    spans: int = OVERLAP_SPANS
    crossing: float = CROSSING
    rise: float = RISE

    def __post_init__(self):
        if self.spans not in (2, 3):
            raise ValueError(f"an overlap has 2 or 3 spans, got {self.spans!r}")
        if not 0.0 < self.crossing < 1.0:
            raise ValueError(f"crossing = {self.crossing!r}: a fraction of the overlap's length in (0, 1)")
        if not 0.0 < self.rise <= 2.0:
            raise ValueError(f"rise = {self.rise!r} m: in (0, 2] m")


@dataclass(frozen=True)
class WireRise:
    """A section's contact-wire height along it (x from its first mast): out of running before
    ``start`` = (x_anchor, x_crossing) and after ``end`` = (x_crossing, x_anchor), 0 between,
    plus the built deviation ``base`` (an irregularity, or None).  What ``statics.form_find``
    takes as the height at every point that holds the wire."""
    rise: float
    start: tuple[float, float] | None = None
    end: tuple[float, float] | None = None
    base: object | None = None

    def heights(self, x) -> np.ndarray:
        x = np.asarray(x, float)
        h = np.zeros(x.shape) if self.base is None else np.array(self.base.heights(x), float)
        if self.start is not None:
            xa, xc = self.start
            s = np.clip((xc - x) / (xc - xa), 0.0, None)
            h = h + self.rise * s * s
        if self.end is not None:
            xc, xa = self.end
            s = np.clip((x - xc) / (xa - xc), 0.0, None)
            h = h + self.rise * s * s
        return h


@dataclass(frozen=True)
class Overlap:
    """Where an overlap is on the line [m]: its first and last mast and the crossing point;
    ``left`` the section whose wire leaves (``left + 1`` the one whose wire comes in)."""
    left: int
    start: float
    end: float
    crossing: float


@dataclass(frozen=True)
class OverlapLine:
    """Tensioning sections (each a ``CatenaryDesign``, designs may differ) joined by overlaps
    of ``geometry``: section k + 1 begins ``geometry.spans`` spans before section k ends."""
    sections: tuple[CatenaryDesign, ...]
    geometry: OverlapGeometry = field(default_factory=OverlapGeometry)

    def __post_init__(self):
        n, secs = self.geometry.spans, self.sections
        if len(secs) < 2:
            raise ValueError("a line with overlaps has at least two sections")
        for k, s in enumerate(secs):
            inner = (k > 0) + (k < len(secs) - 1)
            need = inner * n + 1
            if s.n_spans < need:
                raise ValueError(f"section {k + 1} has {s.n_spans} spans: with {n}-span overlaps at "
                                 f"{'both ends' if inner == 2 else 'one end'} it needs at least {need} "
                                 "(a span of its own, so that no more than two wires run side by side)")
        for k in range(len(secs) - 1):
            a, b = secs[k].span_lengths[-n:], secs[k + 1].span_lengths[:n]
            if a != b:
                raise ValueError(f"overlap {k + 1}: section {k + 1} ends with spans {list(a)} m and section "
                                 f"{k + 2} begins with {list(b)} m; they are the same spans between the same "
                                 "masts, so their lengths must be equal")
        d0 = secs[0].droppers
        for k, s in enumerate(secs[1:], 2):
            if (s.droppers.kappa, s.droppers.law) != (d0.kappa, d0.law):
                raise ValueError(f"section {k}: the slack-dropper kappa and law must be the whole line's "
                                 f"(section 1: kappa {d0.kappa!r}, law {d0.law!r}; section {k}: "
                                 f"kappa {s.droppers.kappa!r}, law {s.droppers.law!r})")

    # -- where things are on the line ------------------------------------------------------
    @cached_property
    def first_spans(self) -> tuple[int, ...]:
        """Line index of each section's first span."""
        out, s = [], 0
        for sec in self.sections:
            out.append(s)
            s += sec.n_spans - self.geometry.spans
        return tuple(out)

    @property
    def n_spans(self) -> int:
        return self.first_spans[-1] + self.sections[-1].n_spans

    @property
    def section_count(self) -> int:
        return len(self.sections)

    @cached_property
    def support_positions_array(self) -> np.ndarray:
        """Every mast of the line (an overlap's masts once), ends included."""
        L = []
        for k, sec in enumerate(self.sections):
            L.extend(sec.span_lengths if k == 0 else sec.span_lengths[self.geometry.spans:])
        return np.concatenate([[0.0], np.cumsum(L)])

    def support_positions(self) -> list[float]:
        return [float(v) for v in self.support_positions_array]

    @property
    def length(self) -> float:
        return float(self.support_positions_array[-1])

    def section_x0(self, k: int) -> float:
        return float(self.support_positions_array[self.first_spans[k]])

    def overlaps(self) -> list[Overlap]:
        n, out = self.geometry.spans, []
        sup = self.support_positions_array
        for k in range(len(self.sections) - 1):
            i0 = self.first_spans[k + 1]
            a, b = float(sup[i0]), float(sup[i0 + n])
            out.append(Overlap(k, a, b, a + self.geometry.crossing * (b - a)))
        return out

    def section_windows(self) -> list[tuple[float, float]]:
        """Where each section's wire is in running: from the crossing before it to the one after
        (the line's ends at the ends): the stretch its statistics are taken over."""
        cuts = [0.0] + [o.crossing for o in self.overlaps()] + [self.length]
        return list(zip(cuts[:-1], cuts[1:]))

    # -- the sections as built -----------------------------------------------------------
    def section_design(self, k: int) -> CatenaryDesign:
        """Section k with its wire's rise out of running in its overlaps (x from its first mast)
        and the line's deviation profile from where it starts."""
        s = self.sections[k]
        x0 = self.section_x0(k)
        ov = self.overlaps()
        start = end = None
        if k > 0:
            o = ov[k - 1]
            start = (o.start - x0, o.crossing - x0)
        if k < len(self.sections) - 1:
            o = ov[k]
            end = (o.crossing - x0, o.end - x0)
        base = s.contact_irregularity
        if base is not None and x0 > 0.0:
            base = replace(base, offset=base.offset + x0)
        return replace(s, contact_irregularity=WireRise(self.geometry.rise, start, end, base))


def line_of_sections(section: CatenaryDesign, count: int, geometry: OverlapGeometry) -> OverlapLine:
    """``count`` copies of one section design joined by overlaps (``[line] sections = N``)."""
    return OverlapLine(tuple([section] * count), geometry)

