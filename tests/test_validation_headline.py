"""The EN 50318 headline, in the suite: ``catenary-cosim validate en50318 --mode cosim`` at 250
and 300 km/h — the FMUs through the master — puts every quantity inside the standard's range,
and equal to the numbers docs/validation.md quotes (those come from the monolithic reference;
the exact coupling reproduces it to 1e-6 N, far below the 0.05 N / 0.05 mm asked), so the
documentation cannot drift from the code.  That is a regression check; the independent
comparison is the droppers paper's Table 2 (PAPER_TABLE2, checked against
docs/reference-data.md §5.2 by tests/test_evaluation.py) at 300 km/h, within the tolerances
below."""
from __future__ import annotations

import json

from evaluation.en50318 import PAPER_TABLE2, QUANTITIES
from fmu_helpers import documented_validation_values
from scenarios import cli

LABELS = dict((label, key) for key, label in QUANTITIES)

# How far our 300 km/h run (κ = 1 %, continuous dropper law) may be from the paper's Table 2,
# and why (docs/validation.md §1, "What the table says"; measured: ours − paper).
#  * Fm, σ: measured −0.7, −0.5 N.  1 N: the paper rounds to 0.1 N, and the [open] model data
#    it does not give (contact-wire damping 0.5–3 %, the Rayleigh band) move σ by ±1 N
#    (docs/reference-data.md §3.4).  Fm ± 3σ: measured −2.0, +0.6 N; 3 N = 3 × σ's 1 N.
#  * loss of contact: 0 in both, exactly.
#  * uplift at a support: measured −2.9 mm (63.4 vs 66.3).  3.5 mm: the uplift of another pair
#    of spans of the same line differs by ±3.5 mm (docs/physics.md §11), and the paper's value is
#    itself 1.3 mm outside the standard's range.
#  * actual maximum / minimum: measured +14.4 N / +25.9 N — the paper's values are single filtered
#    samples of a code we do not have (its minimum is 6.7 N below the standard's range; ours is
#    inside), and the extremes are what the [open] steady-arm and filter choices move most.  The
#    bounds (18 N, 30 N) are the measured differences with ≈ 20 % margin: they document the gap
#    and fail if it grows, they do not claim agreement.
PAPER_TOLERANCE = {"mean_force_N": 1.0, "std_force_N": 1.0, "stat_max_N": 3.0, "stat_min_N": 3.0,
                   "loss_of_contact_percent": 0.0, "max_uplift_at_support_mm": 3.5,
                   "max_force_N": 18.0, "min_force_N": 30.0}


def test_cosim_validation_in_range_and_as_documented(capsys):
    rc = cli.main(["validate", "en50318", "--mode", "cosim", "--no-kappa0", "--json"])
    report = json.loads(capsys.readouterr().out)
    assert rc == 0 and report["all_in_range"]
    documented = documented_validation_values()
    for block in report["speeds"]:
        speed = block["speed_class_kmh"]
        for row in block["rows"]:
            key = LABELS[row["quantity"]]
            assert row["in_range"], (speed, key, row)
            assert row["low"] - 1e-9 <= row["ours"] <= row["high"] + 1e-9
            assert abs(row["ours"] - documented[speed][key]) <= 0.05, (speed, key, row["ours"], documented[speed][key])
            if speed == 300:
                assert abs(row["ours"] - PAPER_TABLE2[key]) <= PAPER_TOLERANCE[key], (key, row["ours"], PAPER_TABLE2[key])
