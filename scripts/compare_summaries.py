"""Compare the summary.json of every bundled scenario (both modes) between two folders, all
keys but the wall time, to the last digit: the refactoring check of the layout.  A top-level
key only AFTER has (a new block, e.g. ``discretisation``) is listed as new, not as a change:
it adds to the results and changes none of them.

    python scripts/compare_summaries.py --write DIR      # run every bundled scenario into DIR
    python scripts/compare_summaries.py BEFORE AFTER     # compare two such folders
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODES = ("cosim", "monolithic")
VOLATILE = {"wall_time_s"}


def write(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    sys.path.insert(0, str(ROOT))
    from scenarios.scenario import load_scenario
    from simulation.case import is_line
    for f in sorted((ROOT / "scenarios").glob("*.toml")):
        if is_line(load_scenario(f)):
            # a long line (issue 12): monolithic only and minutes long; its summary is kept in
            # benchmarks/results/<name>/ (benchmarks/README.md, "Moving window")
            print(f"{f.stem}: skipped (a line of sections)", flush=True)
            continue
        for mode in MODES:
            r = subprocess.run([sys.executable, "-m", "scenarios", "run", str(f), "--mode", mode, "--json"],
                               cwd=ROOT, capture_output=True, text=True, check=True)
            (out / f"{f.stem}.{mode}.json").write_text(r.stdout)
            print(f"{f.stem} {mode}", flush=True)


def compare(a: Path, b: Path) -> int:
    bad = 0
    for fa in sorted(a.glob("*.json")):
        fb = b / fa.name
        if not fb.exists():
            print(f"{fa.name}: missing in {b}")
            bad += 1
            continue
        da, db = json.loads(fa.read_text()), json.loads(fb.read_text())
        for d in (da, db):
            for k in VOLATILE:
                d.pop(k, None)
        new = sorted(set(db) - set(da))
        for k in new:
            db.pop(k)
        same = da == db
        bad += not same
        print(f"{fa.name}: {'identical' if same else 'DIFFERENT'}"
              + (f" (new in {b.name}: {', '.join(new)})" if new else ""))
        if not same:
            for k in sorted(set(da) | set(db)):
                if da.get(k) != db.get(k):
                    print(f"    {k}: {da.get(k)!r} → {db.get(k)!r}")
    return 1 if bad else 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dirs", nargs="*", type=Path)
    ap.add_argument("--write", type=Path)
    a = ap.parse_args()
    if a.write:
        write(a.write)
        return 0
    if len(a.dirs) != 2:
        ap.error("give BEFORE and AFTER folders, or --write DIR")
    return compare(*a.dirs)


if __name__ == "__main__":
    sys.exit(main())
