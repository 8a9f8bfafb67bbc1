"""Compare two summary.json of a line scenario (e.g. monolithic against cosim): the largest
difference over every per-section number, the maximum support uplift, the evaluation
window's statistics of the first pantograph, and the run's counters.

    python scripts/compare_line_summaries.py A/summary.json B/summary.json
"""
from __future__ import annotations

import json
import sys


def _walk(x, y, path, out):
    if isinstance(x, dict):
        for k in x:
            if isinstance(y, dict) and k in y:
                _walk(x[k], y[k], f"{path}.{k}", out)
    elif isinstance(x, list) and isinstance(y, list) and len(x) == len(y):
        for i, (u, v) in enumerate(zip(x, y)):
            _walk(u, v, f"{path}[{i}]", out)
    elif isinstance(x, (int, float)) and isinstance(y, (int, float)) and not isinstance(x, bool):
        out.append((abs(x - y), path))


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    a, b = (json.load(open(p)) for p in argv)
    out: list = []
    _walk(a["line"]["per_section"], b["line"]["per_section"], "per_section", out)
    worst = max(out)
    print(f"per-section numbers: {len(out)}, largest |difference| {worst[0]:.3g} at {worst[1]}")
    print(f"max_uplift_at_support_mm: |difference| {abs(a['max_uplift_at_support_mm'] - b['max_uplift_at_support_mm']):.3g}")
    pa, pb = a["pantographs"][0], b["pantographs"][0]
    for k in ("mean_force_N", "std_force_N", "max_force_N", "min_force_N"):
        if k in pa and k in pb:
            print(f"window {k}: {pa[k]:.9g} / {pb[k]:.9g}, |difference| {abs(pa[k] - pb[k]):.3g}")
    for k in ("wall_time_s", "mean_coupling_iterations", "mean_iterations_per_step"):
        print(f"{k}: {a.get(k)} / {b.get(k)}")
    mw_a, mw_b = a["line"].get("moving_window"), b["line"].get("moving_window")   # a cosim run's only
    if mw_a is None or mw_b is None:
        print("moving window:", "none in " + " and ".join(n for n, mw in (("A", mw_a), ("B", mw_b)) if mw is None))
    else:
        print("moving window:", "same" if mw_a == mw_b else "different",
              {k: v for k, v in mw_b.items() if not isinstance(v, (list, dict))})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
