"""The house rules that keep the layout readable: the import graph between the top-level
packages has no cycle and points one way (scripts/package_graph.py draws it), and no file of
the project refers to a path outside the repository."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from fmu_helpers import load_script

ROOT = Path(__file__).resolve().parents[1]
package_graph = load_script("package_graph")


def test_package_graph_has_no_cycle_and_models_stay_below():
    g = package_graph.edges()
    order = [p for layer in package_graph.layers(g) for p in layer]   # raises on a cycle
    assert order[0] == "numerics" and g["numerics"] == set()
    # the physical models know nothing of FMUs, co-simulation, runs or files
    for model in ("catenary_model", "pantograph_model"):
        assert g[model] <= {"numerics", "pantograph_model"}, (model, g[model])
    assert "cosim" not in g["fmu_builder"] and "simulation" not in g["cosim"]
    assert "scenarios" not in set().union(*(d for p, d in g.items() if p != "scenarios"))


def test_no_file_points_outside_the_repository():
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    bad = []
    for f in files:
        p = ROOT / f
        if p.suffix in (".png", ".fmu", ".zip") or not p.is_file() or f == "tests/test_layout.py":
            continue
        text = p.read_text(errors="replace")
        for needle in ("/work/", "../shared", "shared/reference"):
            if needle in text:
                bad.append(f"{f}: {needle}")
    assert not bad, bad
