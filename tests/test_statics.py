"""Verification of the form-finding statics (catenary_model.statics).

Exact checks where the string theory gives an exact answer (reaction balance, dropper loads
of a uniform span without pre-sag), approximate ones where it does not (parabolic messenger
sag with point loads).  docs/verification.md, "Statics", lists the measured numbers.
"""
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from catenary_model.design import Droppers, SteadyArm, Wire
from catenary_model.statics import dropper_schedule, form_find, total_weight
from scenarios.scenario import load_scenario

SCEN = Path(__file__).resolve().parents[1] / "scenarios"


@pytest.fixture(scope="module")
def design():
    """The EN 50318 catenary, 10 spans of 60 m (statics are cheap even at 0.25 m)."""
    return load_scenario(SCEN / "en50318_300.toml").catenary


def _variants(d):
    """Designs that exercise every load path of the statics."""
    masses = replace(d.droppers, mass=0.2, clamp_mass_messenger=0.15, clamp_mass_contact=0.1)
    return {
        "reference": d,
        "arm hangs on wire": replace(d, steady_arm=SteadyArm(1.5, 500.0, holds_design_height=False)),
        "dropper and clamp masses": replace(d, droppers=masses),
        "pre-sag": replace(d, contact_presag=tuple((0, .02, .035, .045, .05, .045, .035, .02, 0)
                                                   for _ in d.span_lengths)),
        "unequal spans + EI": replace(d, span_lengths=(60, 55, 65, 60, 50, 60, 62, 58, 60, 60),
                                      contact_wire=Wire(1.35, 20000.0, 0.0, 150.0)),
        "spring messenger support": replace(d, messenger_support=replace(d.messenger_support,
                                                                         stiffness=5e5)),
    }


@pytest.mark.parametrize("variant", ["reference", "arm hangs on wire", "dropper and clamp masses",
                                     "pre-sag", "unequal spans + EI", "spring messenger support"])
def test_reactions_balance_total_weight(design, variant):
    """Messenger-support + steady-arm + contact-anchor reactions = weight of everything."""
    d = _variants(design)[variant]
    st = form_find(d)
    W = total_weight(d)
    carried = (st.messenger_support_force.sum() + st.steady_arm_force.sum()
               + st.contact_anchor_force.sum())
    # 1e-9: a sum of ~2500 nodal loads of ~30 N each, round-off is ~1e-13 relative
    assert abs(carried - W) <= 1e-9 * W
    assert abs(st.total_weight - W) <= 1e-9 * W
    # the droppers carry the contact wire: their loads + anchors + arms = contact-side weight
    g = d.gravity
    n_d = len(st.dropper_force)
    contact_side = g * (d.contact_wire.linear_mass * d.length + n_d * d.droppers.clamp_mass_contact
                        + (d.n_spans - 1) * d.steady_arm.mass)
    hung = st.dropper_force.sum() + st.steady_arm_force.sum() + st.contact_anchor_force.sum()
    assert abs(hung - contact_side) <= 1e-9 * contact_side   # same round-off argument


@pytest.mark.parametrize("holds", [True, False])
def test_dropper_R0_is_contact_wire_weight_between_midpoints(design, holds):
    """Uniform span, no pre-sag, string: every segment between held points is symmetric, so each
    held point carries exactly half of each neighbouring segment's weight."""
    sa_mass = 1.0
    d = replace(design, steady_arm=SteadyArm(sa_mass, 0.0, holds_design_height=holds))
    st = form_find(d)
    w = d.contact_wire.linear_mass * d.gravity
    xs = st.dropper_x
    span = st.mesh.dropper_span
    supports = np.asarray(d.support_positions())
    for j in range(len(xs)):
        i = span[j]
        first = j == 0 or span[j - 1] != i
        last = j == len(xs) - 1 or span[j + 1] != i
        # neighbour on each side: the next dropper in the span; past the span's end dropper the
        # support (an anchor, or an arm holding the wire at design height), else the end
        # dropper of the next span, with the hanging arm's weight midway (split half-half)
        left = supports[i] if first and (holds or i == 0) else xs[j - 1]
        right = supports[i + 1] if last and (holds or i == d.n_spans - 1) else xs[j + 1]
        arms = 0 if holds else (first and i > 0) + (last and i < d.n_spans - 1)
        expected = w * (right - left) / 2 + arms * sa_mass * d.gravity / 2
        # 1e-9 relative: exact for a string (symmetric segments), only round-off remains
        assert st.dropper_force[j] == pytest.approx(expected, rel=1e-9), (j, holds)
    if holds:     # reference layout: 72.01 N next to a support, 84.43 N elsewhere
        assert st.dropper_force[0] == pytest.approx(w * (4.5 + 6.375) / 2, rel=1e-12)
        assert st.dropper_force[1] == pytest.approx(w * 6.375, rel=1e-12)
        # arm load: half of the 4.5 m segment on either side (4.5 m of wire) + the arm's weight
        assert st.steady_arm_force == pytest.approx(w * 4.5 + sa_mass * d.gravity, rel=1e-12)
    else:
        assert np.all(st.steady_arm_force == 0.0)
        # the wire sags a little at the unheld support: below design height
        assert np.all(st.contact_height[st.mesh.support_nodes[1:-1]] < 0.0)


def test_messenger_sag_parabola(design):
    """Messenger sag ≈ w L²/(8H), w = messenger + contact-wire weight per metre."""
    st = form_find(design)
    L = design.span_lengths[0]
    w = (design.messenger.linear_mass + design.contact_wire.linear_mass) * design.gravity
    parabola = w * L ** 2 / (8 * design.messenger.tension)
    # 2 %: the contact wire hangs from 9 point loads, not a uniform load, and the wire near the
    # supports is carried by the arms; for this layout the mid-span moment is almost identical
    assert st.messenger_sag == pytest.approx(parabola, rel=0.02)
    # the messenger is at the encumbrance at every mast and the lowest dropper is at mid-span
    assert st.messenger_height[st.mesh.support_nodes] == pytest.approx(design.encumbrance, abs=1e-12)
    assert np.argmin(st.dropper_length[:9]) == 4
    # symmetric span: dropper lengths symmetric about mid-span (1e-9 m: round-off of the solve)
    assert st.dropper_length[:9] == pytest.approx(st.dropper_length[:9][::-1], abs=1e-9)


def test_messenger_sag_scales_with_tension(design):
    """Halving H doubles the sag (linear string statics): a check of the messenger solve."""
    s1 = form_find(design).messenger_sag[4]
    s2 = form_find(replace(design, messenger=replace(design.messenger,
                                                     tension=design.messenger.tension / 2),
                           encumbrance=2.0)).messenger_sag[4]
    assert s2 == pytest.approx(2 * s1, rel=1e-9)      # exact for the linear string: round-off


def test_dropper_schedule_printable(design):
    st = form_find(design)
    text = dropper_schedule(st)
    lines = text.splitlines()
    assert len(lines) == 1 + len(st.dropper_x)
    assert "length" in lines[0] and "R0" in lines[0]
    first = lines[1].split()
    assert first[0] == "1" and first[1] == "1"
    assert float(first[2]) == pytest.approx(4.5)
    assert float(first[3]) == pytest.approx(st.dropper_length[0], abs=1e-4)   # printed to 0.1 mm
    assert float(first[4]) == pytest.approx(st.dropper_force[0], abs=0.01)    # printed to 0.01 N


def test_encumbrance_too_small_is_a_clear_error(design):
    bad = replace(design, encumbrance=0.5)          # sag is 0.67 m
    with pytest.raises(ValueError, match=r"encumbrance 0\.5 m is too small"):
        form_find(bad)


def test_presag_that_needs_compression_is_rejected(design):
    """A pre-sag profile the droppers would have to push up on is not a hanging design."""
    zig = tuple((0, 0.3, 0, 0.3, 0, 0.3, 0, 0.3, 0) for _ in design.span_lengths)
    with pytest.raises(ValueError, match="compression in the design state"):
        form_find(replace(design, contact_presag=zig))


def test_heavy_droppers_carry_more(design):
    """Dropper and clamp masses go to the messenger: the messenger reactions grow by exactly
    their weight, the dropper R0 by the contact-side clamp only."""
    base = form_find(design)
    dr = Droppers(stiffness=design.droppers.stiffness, kappa=design.droppers.kappa,
                  law=design.droppers.law, mass=0.2, clamp_mass_messenger=0.1, clamp_mass_contact=0.05)
    st = form_find(replace(design, droppers=dr))
    n = len(st.dropper_x)
    g = design.gravity
    dW = st.messenger_support_force.sum() - base.messenger_support_force.sum()
    dA = (st.steady_arm_force.sum() + st.contact_anchor_force.sum()
          - base.steady_arm_force.sum() - base.contact_anchor_force.sum())
    # 1e-9 relative: exact load bookkeeping, round-off only
    assert dW + dA == pytest.approx(n * g * 0.35, rel=1e-9)
    assert np.all(st.dropper_force > base.dropper_force)
