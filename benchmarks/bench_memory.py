"""Peak memory of whole runs against the budget's estimate (issue 25, item 3).

    python benchmarks/bench_memory.py [--cases NAME,NAME] [--out benchmarks/results/memory.json]
    python benchmarks/bench_memory.py --line-lengths 2,6,12 [--mode cosim]

Each case is ``python -m scenarios run <scenario> --mode M --out <tmp>`` (summary, timeseries.csv
and the plots: everything a run does) in a child process; its peak resident set is the
child's own ``ru_maxrss`` (``os.wait4`` in a small forking launcher, so the
child does not inherit this process's high-water mark), compared with ``simulation.budget.estimate``.
The cases vary what the estimate has terms for: both modes, very slow runs (long
recordings, streamed to disk above ``numerics.run_result.STREAM_MIN_STEPS``), a pantograph
far before the section, two pantographs, fine elements, lines with and without the moving
window.  ``--line-lengths`` runs the 10-span section and one moving-window line of that many 20-span
sections each: peak memory against simulated time (it must stay flat) and over the
section's (at most 3 window integrators held: fmu_src/catenary/window.h).  The FMU cache is warmed first
(one run of each case's scenario, not counted: the build is not the run).
"""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.results_file import command, write_result  # noqa: E402

S = ROOT / "scenarios"
# sections of 20 spans (the 1000-span line is 50 of them), through the FMUs with the
# compliance coupling (2 coupling iterations a step instead of 4: benchmarks/README.md)
LINE20 = {"catenary.n_spans": 20, "line.sections": 3, "cosim.coupling": '"compliance"'}

# name: (scenario file, field → value, mode[, environment])
CASES = {
    "section_cosim": ("en50318_300.toml", {}, "cosim"),
    "section_monolithic": ("en50318_300.toml", {}, "monolithic"),
    "dual_cosim": ("en50318_300_dual.toml", {}, "cosim"),
    "dual_monolithic": ("en50318_300_dual.toml", {}, "monolithic"),
    "slow_30kmh_cosim": ("en50318_300.toml", {"run.speed_kmh": 30.0}, "cosim"),
    "slow_10kmh_cosim": ("en50318_300.toml", {"run.speed_kmh": 10.0}, "cosim"),
    "slow_1kmh_cosim": ("en50318_300.toml", {"run.speed_kmh": 1.0}, "cosim"),
    "slow_20kmh_monolithic": ("en50318_300.toml", {"run.speed_kmh": 20.0, "catenary.n_spans": 4}, "monolithic"),
    # the same recorded to disk (the threshold lowered: the streamed path of the Python solver)
    "streamed_20kmh_monolithic": ("en50318_300.toml", {"run.speed_kmh": 20.0, "catenary.n_spans": 4}, "monolithic",
                                  {"CATENARY_COSIM_STREAM_STEPS": "1000"}),
    "far_start_cosim": ("en50318_300.toml", {"pantographs.start_position": -1.0e5}, "cosim"),
    "fine_0.1m_cosim": ("en50318_300.toml", {"catenary.element_length": 0.1, "run.time_step": 5e-4,
                                             "cosim.communication_step": 5e-4}, "cosim"),
    "fine_0.1m_monolithic": ("en50318_300.toml", {"catenary.element_length": 0.1, "catenary.n_spans": 4,
                                                  "run.time_step": 5e-4}, "monolithic"),
    "paper_5span_monolithic": ("paper_5span_300.toml", {}, "monolithic"),
    "line_window_cosim": ("en50318_300_line30km.toml", LINE20, "cosim"),
    "line_window_monolithic": ("en50318_300_line30km.toml", {**LINE20, "line.sections": 2}, "monolithic"),
    "line_full_cosim": ("en50318_300_line30km.toml", {"line.sections": 2, "moving_window": None,
                                                       "cosim.coupling": '"compliance"'}, "cosim"),
}
QUICK = ("section_cosim", "dual_cosim", "far_start_cosim", "slow_30kmh_cosim")


def variant(text: str, fields: dict) -> str:
    """The scenario text with ``table.key = value`` set (every [[table]] entry; ``table = None``
    removes the table)."""
    for path, value in fields.items():
        if value is None:
            text = re.sub(rf"(?ms)^\[{re.escape(path)}\]\n.*?(?=^\[|\Z)", "", text)
            continue
        table, key = path.rsplit(".", 1)
        lit = repr(float(value)) if isinstance(value, float) else str(value)
        head = re.compile(rf"(?m)^\[\[?{re.escape(table)}\]\]?\s*$")
        out, pos, found = [], 0, False
        for m in head.finditer(text):
            nxt = re.search(r"(?m)^\[", text[m.end():])
            end = m.end() + (nxt.start() if nxt else len(text) - m.end())
            body = text[m.end():end]
            new, n = re.subn(rf"(?m)^{re.escape(key)}\s*=.*$", f"{key} = {lit}", body)
            if not n:
                new = f"\n{key} = {lit}" + body
            out.append(text[pos:m.end()] + new)
            pos, found = end, True
        if not found:
            raise KeyError(f"no table [{table}] in the scenario")
        text = "".join(out) + text[pos:]
    return text


def scenario_file(name: str, folder: Path) -> Path:
    base, fields = CASES[name][:2]
    f = folder / f"{name}.toml"
    text = variant((S / base).read_text(), fields)
    f.write_text(re.sub(r'(?m)^name = ".*"$', f'name = "{name}"', text, count=1))
    return f


# A process forked from this one starts with this process's RSS high-water mark (Linux keeps
# the pre-exec mark in ru_maxrss), so a small launcher forks the run and reports the run's own
# peak: the child's ru_maxrss then starts from the launcher's few MiB, not from ours.
LAUNCH = """
import os, sys
pid = os.fork()
if pid == 0:
    os.execv(sys.argv[2], sys.argv[2:])
_, status, ru = os.wait4(pid, 0)
open(sys.argv[1], "w").write(str(ru.ru_maxrss))
sys.exit(os.waitstatus_to_exitcode(status))
"""


def peak_of_command(argv: list[str], report: Path, **kw) -> tuple[int, subprocess.CompletedProcess]:
    """(peak RSS bytes of the command's own process, its CompletedProcess) through LAUNCH."""
    p = subprocess.run([sys.executable, "-c", LAUNCH, str(report), *argv], **kw)
    return (int(report.read_text()) * 1024 if report.exists() else 0), p


def peak_of_run(scenario: Path, mode: str, out: Path, env=None) -> tuple[int, float, int]:
    """(peak RSS bytes, wall s, exit code) of ``scenarios run`` in a child process."""
    t0 = time.perf_counter()
    peak, p = peak_of_command([sys.executable, "-m", "scenarios", "run", str(scenario), "--mode", mode,
                               "--out", str(out), "--json"], out.parent / f"{out.name}.maxrss", cwd=ROOT,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
    if p.returncode:
        err = p.stderr.decode(errors="replace")
        raise RuntimeError(f"{scenario.name} {mode}: exit {p.returncode}: {err.strip()[-500:]}")
    return peak, time.perf_counter() - t0, p.returncode


def estimate_of(scenario: Path, mode: str) -> dict:
    from scenarios.scenario import load_scenario
    from simulation.budget import estimate
    return estimate(load_scenario(scenario), mode)


def measure(names, folder: Path, warm: bool = True, out: Path | None = None) -> list[dict]:
    """Each case's estimate and measured peak; with ``out`` the result file is rewritten after
    every case (a long series stopped half-way keeps what it measured)."""
    rows = []
    for name in names:
        f = scenario_file(name, folder)
        mode = CASES[name][2]
        if warm and mode == "cosim":        # the FMU build is not the run: cache it first
            subprocess.run([sys.executable, "-m", "scenarios", "run", str(f), "--mode", mode, "--json"],
                           cwd=ROOT, capture_output=True, check=False, timeout=3600)
        env = CASES[name][3] if len(CASES[name]) > 3 else {}
        saved = dict(os.environ)
        os.environ.update(env)               # the estimate sees what the run sees
        try:
            e = estimate_of(f, mode)
        finally:
            os.environ.clear()
            os.environ.update(saved)
        try:
            peak, wall, _ = peak_of_run(f, mode, folder / f"out_{name}", env={**os.environ, **env})
        except RuntimeError as exc:          # reported, and the other cases still measured
            print(f"{name}: FAILED {exc}", flush=True)
            rows.append({"case": name, "mode": mode, "error": str(exc)})
            continue
        rows.append({"case": name, "mode": mode, "fields": dict(CASES[name][1]), "environment": env,
                     "output_steps": int(e["output_steps"]), "n_dof": int(e["n_dof"]),
                     "estimate_MiB": round(e["bytes"] / 2 ** 20, 1), "peak_MiB": round(peak / 2 ** 20, 1),
                     "peak_over_estimate": round(peak / e["bytes"], 3), "wall_s": round(wall, 1),
                     "terms_MiB": {k: round(v / 2 ** 20, 1) for k, v in e["terms"].items()}})
        print(f"{name:<24} {mode:<10} steps {rows[-1]['output_steps']:>9}  estimate {rows[-1]['estimate_MiB']:>7.1f} MiB"
              f"  peak {rows[-1]['peak_MiB']:>7.1f} MiB  peak/estimate {rows[-1]['peak_over_estimate']:.2f}"
              f"  ({wall:.0f} s)", flush=True)
        if out is not None:
            write_result(out, {"command": command("bench_memory.py"), "cases": rows})
    return rows


def line_lengths(sections: list[int], mode: str, folder: Path, out: Path | None = None) -> list[dict]:
    """The 10-span section (en50318_300) and one moving-window line of 20-span sections per
    entry: peak against simulated time, and each line's peak over the section's (issue 25:
    a long line in the memory of a 10-span section, ≤ 1.5 ×)."""
    rows = measure([f"section_{mode}"], folder)
    for n in sections:
        CASES[f"line_{n}x20"] = ("en50318_300_line30km.toml", {**LINE20, "line.sections": n}, mode)
        rows += measure([f"line_{n}x20"], folder)
        if "peak_MiB" in rows[0] and "peak_MiB" in rows[-1]:
            rows[-1]["peak_over_section"] = round(rows[-1]["peak_MiB"] / rows[0]["peak_MiB"], 3)
            print(f"{'':<24} peak / 10-span section {rows[-1]['peak_over_section']:.2f}", flush=True)
        if out is not None:
            write_result(out, {"command": command("bench_memory.py"), "cases": rows})
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated case names (default: all)")
    ap.add_argument("--line-lengths", default=None, help="comma-separated numbers of 20-span sections")
    ap.add_argument("--mode", default="cosim", help="mode of the --line-lengths runs")
    ap.add_argument("--out", type=Path, default=None, help="result JSON (default: none)")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-memory-") as tmp:
        if a.line_lengths:
            rows = line_lengths([int(v) for v in a.line_lengths.split(",")], a.mode, Path(tmp), a.out)
        else:
            rows = measure([c for c in a.cases.split(",") if c], Path(tmp), out=a.out)
    if a.out:
        write_result(a.out, {"command": command("bench_memory.py"), "cases": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
