"""The side-by-side table of docs/validation.md from two ``validate en50318 --json`` results
(continuous and paper dropper law), so that it is computed, never typed in.

    python -m scenarios validate en50318 --mode monolithic --json > cont.json
    python -m scenarios validate en50318 --mode monolithic --law paper --json > paper.json
    python scripts/validation_side_by_side.py cont.json paper.json
"""
from __future__ import annotations

import argparse
import json
import sys

NAMES = ["Fm [N]", "σ [N]", "Fm+3σ [N]", "Fm−3σ [N]", "max [N]", "min [N]", "loss of contact [%]",
         "uplift at support [mm]"]


def _cell(v, lo, hi):
    star = "" if v is None or lo <= round(v, 1) <= hi else "*"
    return "–" if v is None else f"{v:.1f}{star}"


def table(cont: dict, paper: dict) -> str:
    by = {(law, s["speed_class_kmh"]): s["rows"] for law, d in (("c", cont), ("p", paper)) for s in d["speeds"]}
    head = ("| quantity | EN 250 | cont. κ=1 % | cont. κ=0 | paper-law κ=1 % | paper-law κ=0 | EN 300 | cont. κ=1 % "
            "| cont. κ=0 | paper-law κ=1 % | paper-law κ=0 | **paper Table 2** (300, κ=1 %) |")
    out = [head, "|" + "---|" * 12]
    for i, name in enumerate(NAMES):
        cells = [name]
        for v in (250, 300):
            c, p = by[("c", v)][i], by[("p", v)][i]
            lo, hi = c["low"], c["high"]
            cells += [f"{lo:g}–{hi:g}" if lo != hi else f"{lo:g}", _cell(c["ours"], lo, hi), _cell(c["ours_kappa0"], lo, hi),
                      _cell(p["ours"], lo, hi), _cell(p["ours_kappa0"], lo, hi)]
        t2 = by[("c", 300)][i]["paper_table2"]
        cells.append(_cell(t2, by[("c", 300)][i]["low"], by[("c", 300)][i]["high"]))
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n\n\\* outside the EN 50318 range.\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("continuous", help="validate --json with the continuous law")
    ap.add_argument("paper", help="validate --json with --law paper")
    a = ap.parse_args(argv)
    with open(a.continuous) as f1, open(a.paper) as f2:
        sys.stdout.write(table(json.load(f1), json.load(f2)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
