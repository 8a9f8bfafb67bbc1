"""Design data of a catenary section (what a catenary designer specifies).

Plain frozen dataclasses; reading and range-checking of scenario files lives in
``scenarios.scenario`` so that every allowed range is stated in one place.
Lengths in m, masses in kg, forces in N, stiffnesses in N/m.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, Optional

from numerics import defaults as D

DropperLaw = Literal["continuous", "paper"]


@dataclass(frozen=True)
class Wire:
    """A tensioned wire: linear mass [kg/m], tension [N], axial EA [N], bending EI [N m²]."""
    linear_mass: float
    tension: float
    axial_stiffness: float = 0.0
    bending_stiffness: float = 0.0


@dataclass(frozen=True)
class Droppers:
    """Dropper properties, identical for all droppers (as in the paper).

    ``stiffness`` is the tensile k; a slack dropper keeps ``kappa * k`` (eq. (1)).
    The dropper's own mass is lumped half at each clamp in the dynamics.
    """
    stiffness: float = 100e3
    kappa: float = D.KAPPA
    law: DropperLaw = D.DROPPER_LAW
    mass: float = 0.0
    clamp_mass_messenger: float = 0.0
    clamp_mass_contact: float = 0.0


@dataclass(frozen=True)
class SteadyArm:
    """Registration (steady) arm at each interior support: lumped mass on the contact wire
    and a vertical spring to the mast.

    A steady arm registers the wire sideways; hinged at the mast it carries no vertical
    static load of its own (``holds_design_height = False``): its weight hangs on the contact
    wire, which then sags a little at the support between the two neighbouring droppers.
    With ``holds_design_height = True`` the arm is preloaded to hold the wire at its design
    height 0 there (a support point of the contact-wire statics)."""
    mass: float
    stiffness: float
    holds_design_height: bool = False


@dataclass(frozen=True)
class MessengerSupport:
    """Messenger support at each interior mast: rigid (stiffness None) or a vertical spring.
    The messenger slides on it horizontally, so the tension is common to all spans."""
    stiffness: Optional[float] = None


@dataclass(frozen=True)
class StitchWire:
    """A stitch wire at every interior support (stitched high-speed catenaries, e.g. Re 330).

    A tensioned cable of ``length`` [m] hung from two clamps on the messenger, ``length``/2
    either side of the support; it passes under the support free (not held by the mast), and
    the droppers within its reach (strictly between its clamps) hang from it instead of the
    messenger.  Between the clamps the messenger carries ``messenger.tension − tension``
    (horizontal equilibrium of each clamp: the messenger slides on its support).
    ``clamp_mass`` [kg] is each of its two clamps on the messenger."""
    length: float
    tension: float
    linear_mass: float
    clamp_mass: float = 0.0


@dataclass(frozen=True)
class Damping:
    """Rayleigh damping C = alpha M + beta K per wire, fitted to the damping ratios at the
    two frequencies of ``band_hz``."""
    messenger_ratio: float = 0.005
    contact_ratio: float = 0.005
    band_hz: tuple[float, float] = (1.0, 20.0)


def rayleigh(ratio: float, band_hz: tuple[float, float]) -> tuple[float, float]:
    """(alpha, beta) of C = alpha M + beta K with the damping ratio ``ratio`` at both
    frequencies of ``band_hz`` [Hz]."""
    w1, w2 = 2 * math.pi * band_hz[0], 2 * math.pi * band_hz[1]
    return 2 * ratio * w1 * w2 / (w1 + w2), 2 * ratio / (w1 + w2)


@dataclass(frozen=True)
class CatenaryDesign:
    """One tensioning section: spans between masts, anchored at both ends.

    ``dropper_positions[i]`` are the dropper abscissae in span i measured from the span's
    left support; ``contact_presag[i]`` the contact-wire pre-sag (downward, m) at each of
    those droppers.  The contact wire is at its design height 0 at every support, the
    messenger at ``encumbrance``.

    Span by span (issue 22): ``support_encumbrance`` gives the system height at every support
    (section ends included, n_spans + 1 values; None: ``encumbrance`` everywhere) and
    ``steady_arms`` one steady arm per interior support (None: ``steady_arm`` everywhere);
    ``stitch_wire`` a stitch wire at every interior support (None: none).
    ``contact_irregularity`` the built contact wire's vertical deviation dz(x) (issue 22 item 5).
    """
    span_lengths: tuple[float, ...]
    encumbrance: float
    dropper_positions: tuple[tuple[float, ...], ...]
    contact_presag: tuple[tuple[float, ...], ...]
    messenger: Wire
    contact_wire: Wire
    droppers: Droppers
    steady_arm: SteadyArm
    messenger_support: MessengerSupport = field(default_factory=MessengerSupport)
    damping: Damping = field(default_factory=Damping)
    element_length: float = 0.25
    gravity: float = 9.81
    messenger_ea_coupling: bool = True
    # the compliance under the contact point that linear elements miss (docs/physics.md §8):
    # True the static string deflection a b/(T l), False none, "moving-load" the causal kernel of
    # the missing moving-load compliance (catenary_model.moving_contact; needs the run's speed and step)
    local_deflection: bool | str = True
    # wire mass matrix: μ·consistent + (1 − μ)·lumped; 1/2 = their mean (catenary_model.wires)
    consistent_mass_fraction: float = 0.5
    support_encumbrance: Optional[tuple[float, ...]] = None
    steady_arms: Optional[tuple[SteadyArm, ...]] = None
    stitch_wire: Optional[StitchWire] = None
    # the contact wire's built deviation from its design height (catenary_model.irregularity
    # .ContactWireIrregularity; None: none, the design as drawn)
    contact_irregularity: Optional[object] = None

    def __post_init__(self):
        # a per-support list that no longer fits the spans (e.g. a design cut into fewer spans
        # with dataclasses.replace) would silently misplace heights and arms
        n = len(self.span_lengths)
        if self.support_encumbrance is not None and len(self.support_encumbrance) != n + 1:
            raise ValueError(f"support_encumbrance has {len(self.support_encumbrance)} values for {n} spans "
                             f"(one per support: {n + 1})")
        if self.steady_arms is not None and len(self.steady_arms) != n - 1:
            raise ValueError(f"steady_arms has {len(self.steady_arms)} arms for {n} spans "
                             f"(one per interior support: {n - 1})")

    @property
    def n_spans(self) -> int:
        return len(self.span_lengths)

    @property
    def length(self) -> float:
        return float(sum(self.span_lengths))

    def encumbrances(self) -> tuple[float, ...]:
        """System height at every support (section ends included)."""
        if self.support_encumbrance is None:
            return (self.encumbrance,) * (self.n_spans + 1)
        return tuple(self.support_encumbrance)

    def interior_steady_arms(self) -> tuple[SteadyArm, ...]:
        """The steady arm of every interior support, in order along the section."""
        if self.steady_arms is None:
            return (self.steady_arm,) * (self.n_spans - 1)
        return tuple(self.steady_arms)

    def support_positions(self) -> list[float]:
        """Abscissae of all masts, section ends included."""
        xs = [0.0]
        for L in self.span_lengths:
            xs.append(xs[-1] + L)
        return xs
