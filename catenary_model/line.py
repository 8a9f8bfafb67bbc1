"""A line of tensioning sections: ``[catenary]`` is one section, ``[line] sections = N``
repeats it (docs/physics.md, section 12).

The join between two sections is modelled as the simplest honest thing: an **ordinary
interior mast** for the wires (the contact wire and the messenger run on through it with the
same tension, mass and support as at any other mast; the mast has its steady arm), while the
messenger's EA tension increment is **one per section** (each section is anchored and
tensioned on its own, so a stretch of one section's messenger does not change the tension of
the next).  What it leaves out — the overlap span with two contact wires side by side, the
transfer of the contact between them, the out-of-running wire rising to its anchor, the
anchor's tensioning devices — is stated in docs/physics.md.

Everything a window needs is computed from the section alone (form-finding of the section,
its messenger length), so nothing here grows with the number of sections except the
support abscissae (8 bytes a span).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np

from .design import CatenaryDesign


@dataclass(frozen=True)
class LineDesign:
    """``sections`` identical tensioning sections, each the design ``section``, joined at
    ordinary masts (continuous wires, one EA term per section)."""
    section: CatenaryDesign
    sections: int = 1

    def __post_init__(self):
        if self.sections < 1:
            raise ValueError(f"a line has at least one section, got {self.sections}")
        enc = self.section.support_encumbrance
        if self.sections > 1 and enc is not None and enc[0] != enc[-1]:
            raise ValueError(f"support_encumbrance starts at {enc[0]!r} m and ends at {enc[-1]!r} m: on a line the "
                             "two are the same mast (a join), so they must be equal")
        if self.sections > 1 and self.section.steady_arms is not None:
            raise ValueError("steady_arms per support on a line: the join masts would have none of them; give one "
                             "steady arm for every support ([catenary.steady_arm] numbers)")

    @property
    def spans_per_section(self) -> int:
        return self.section.n_spans

    @property
    def n_spans(self) -> int:
        return self.sections * self.section.n_spans

    @property
    def length(self) -> float:
        return self.sections * self.section.length

    @cached_property
    def support_positions_array(self) -> np.ndarray:
        """Abscissae of every mast of the line, line ends included (n_spans + 1)."""
        L = np.tile(np.asarray(self.section.span_lengths, float), self.sections)
        return np.concatenate([[0.0], np.cumsum(L)])

    def support_positions(self) -> list[float]:
        return [float(v) for v in self.support_positions_array]

    def section_starts(self) -> np.ndarray:
        """Abscissae of the section ends (joins and the two line ends), sections + 1 values."""
        return self.support_positions_array[:: self.spans_per_section]

    @property
    def section_count(self) -> int:
        return self.sections

    def section_windows(self) -> list[tuple[float, float]]:
        """Each section's stretch of the line, mast to mast (its statistics are taken over it)."""
        s = self.section_starts()
        return [(float(s[k]), float(s[k + 1])) for k in range(self.sections)]

    def overlaps(self) -> list:
        """None (an empty list): the sections are joined at ordinary masts (``catenary_model.overlap``:
        joined by overlaps)."""
        return []

    def span_in_section(self, i: int) -> int:
        return i % self.spans_per_section

    def section_of_span(self, i: int) -> int:
        return i // self.spans_per_section

    def span_of(self, x: float) -> int:
        """Index of the span holding abscissa x (clamped to the line)."""
        s = int(np.searchsorted(self.support_positions_array, x, side="right")) - 1
        return min(max(s, 0), self.n_spans - 1)

    def span_type(self, i: int) -> int:
        """A span's design class: the first span of the section with the same length,
        droppers and pre-sag (so a window over identical spans has one design wherever
        it is)."""
        return self._span_types[self.span_in_section(i)]

    @cached_property
    def _span_types(self) -> tuple[int, ...]:
        s = self.section
        enc = s.encumbrances()
        keys = [(s.span_lengths[i], s.dropper_positions[i], s.contact_presag[i], enc[i], enc[i + 1])
                for i in range(s.n_spans)]
        return tuple(keys.index(k) for k in keys)

    def spans_design(self, first: int, stop: int) -> CatenaryDesign:
        """The design of spans ``first .. stop-1`` of the line as one anchored piece."""
        if not (0 <= first < stop <= self.n_spans):
            raise ValueError(f"spans {first}..{stop} are not inside the line's {self.n_spans} spans")
        s = self.section
        idx = [self.span_in_section(i) for i in range(first, stop)]
        # per support: span i's left support, and the right one of the last span (a join is
        # the same mast for both sections: their encumbrances are equal, __post_init__)
        enc = None if s.support_encumbrance is None else (
            tuple(s.support_encumbrance[i] for i in idx) + (s.support_encumbrance[idx[-1] + 1],))
        # a deviation profile is along the line: the piece sees it from its first mast on
        irr = s.contact_irregularity
        if irr is not None and first > 0:
            irr = replace(irr, offset=irr.offset + float(self.support_positions_array[first]))
        return replace(s, span_lengths=tuple(s.span_lengths[i] for i in idx),
                       dropper_positions=tuple(s.dropper_positions[i] for i in idx),
                       contact_presag=tuple(s.contact_presag[i] for i in idx), support_encumbrance=enc,
                       contact_irregularity=irr)

    @property
    def repeats(self) -> bool:
        """Whether the line is the same section after section (so are its windows): not with a
        deviation profile, which runs along the whole line."""
        return self.section.contact_irregularity is None

    def whole(self) -> CatenaryDesign:
        """The whole line as one design (only for a line of one section: then it is
        ``section`` itself; several sections need one EA term each, which a
        ``CatenaryDesign`` cannot say — use ``window.full_line_system``)."""
        if self.sections == 1:
            return self.section
        return self.spans_design(0, self.n_spans)
