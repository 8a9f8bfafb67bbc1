"""``catenary-cosim elasticity SCENARIO [--span K] [--force F] [--step S] [--json] [--out DIR]``:
the static elasticity of the scenario's section along one span (catenary_model.elasticity):
the uplift per unit upward force [mm/N] at every element node of the span (or every ``--step``
m), its maximum, minimum and the non-uniformity (e_max − e_min)/(e_max + e_min) in %.

``--span K`` (1-based, default the middle span of the section, away from the anchors),
``--force F`` the static test force [N] (default 100 N: the droppers' slackening at that force
is in the result).  ``--out DIR`` writes elasticity.json, elasticity.csv and elasticity.png
into DIR, whole or not at all.  On a ``[line]`` the section of ``[catenary]`` is the one
assessed.  Bad options or scenario: exit 2 and one line, before any work; a static solve that
fails: exit 1 and one line.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

__all__ = ["add_parser", "elasticity_summary"]


def _number(text, option, kind, allowed, ok):
    from simulation.schema import ScenarioError
    try:
        v = kind(text)
    except (TypeError, ValueError):
        raise ScenarioError("", option, text, allowed) from None
    if not ok(v):
        raise ScenarioError("", option, text, allowed)
    return v


def elasticity_summary(sc, el, span: int) -> dict:
    """The JSON of the command (lengths in m, elasticities in mm/N)."""
    e_mm = el.elasticity * 1e3
    i_max, i_min = int(e_mm.argmax()), int(e_mm.argmin())
    sup = sc.catenary.support_positions()
    return {"scenario": sc.name, "span": span + 1, "span_start_m": sup[span], "span_end_m": sup[span + 1],
            "force_N": el.force, "stitch_wire": sc.catenary.stitch_wire is not None,
            "x_m": [float(v) for v in el.x], "elasticity_mm_per_N": [float(v) for v in e_mm],
            "slack_droppers": [int(v) for v in el.slack],
            "e_max_mm_per_N": float(e_mm[i_max]), "x_at_e_max_m": float(el.x[i_max]),
            "e_min_mm_per_N": float(e_mm[i_min]), "x_at_e_min_m": float(el.x[i_min]),
            "e_mean_mm_per_N": float(e_mm.mean()), "uniformity_percent": el.uniformity_percent}


def _table(summary: dict, dropper_x) -> str:
    s = summary
    lines = [f"Static elasticity of {s['scenario']}, span {s['span']} ({s['span_start_m']:.3f} .. "
             f"{s['span_end_m']:.3f} m), force {s['force_N']:g} N"
             + (", stitched" if s["stitch_wire"] else ""),
             f"  e_max      {s['e_max_mm_per_N']:.4f} mm/N at x = {s['x_at_e_max_m']:.3f} m",
             f"  e_min      {s['e_min_mm_per_N']:.4f} mm/N at x = {s['x_at_e_min_m']:.3f} m",
             f"  e_mean     {s['e_mean_mm_per_N']:.4f} mm/N over {len(s['x_m'])} points",
             f"  non-uniformity (e_max - e_min)/(e_max + e_min) = {s['uniformity_percent']:.2f} %",
             f"  most slack droppers at one point: {max(s['slack_droppers'])}",
             f"{'x [m]':>10} {'e [mm/N]':>9}  (supports, droppers and midspan)"]
    xs = s["x_m"]
    marks = {s["span_start_m"], s["span_end_m"], 0.5 * (s["span_start_m"] + s["span_end_m"]), *dropper_x}
    for x, e in zip(xs, s["elasticity_mm_per_N"]):
        if any(abs(x - m) < 1e-6 for m in marks):
            lines.append(f"{x:10.3f} {e:9.4f}")
    return "\n".join(lines)


def _plot(folder: Path, summary: dict, dropper_x) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    s = summary
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(s["x_m"], s["elasticity_mm_per_N"], "k-", lw=1.4, label=f"elasticity at {s['force_N']:g} N")
    for v, name in ((s["e_max_mm_per_N"], "e_max"), (s["e_min_mm_per_N"], "e_min")):
        ax.axhline(v, color="0.5", ls="--", lw=0.8)
        ax.annotate(f"{name} {v:.3f}", (s["x_m"][0], v), textcoords="offset points", xytext=(4, 3), fontsize=8)
    for x in dropper_x:
        ax.axvline(x, color="tab:blue", lw=0.5, alpha=0.5)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("static uplift per force [mm/N]")
    ax.set_title(f"{s['scenario']}: span {s['span']}, non-uniformity {s['uniformity_percent']:.1f} %"
                 + (" (stitched)" if s["stitch_wire"] else ""))
    ax.set_ylim(bottom=0.0)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower center", fontsize=8)
    fig.tight_layout()
    fig.savefig(folder / "elasticity.png", dpi=120)
    plt.close(fig)


def _write(folder: Path, summary: dict, dropper_x) -> None:
    (folder / "elasticity.json").write_text(json.dumps(summary, indent=2))
    rows = ["x_m,elasticity_mm_per_N,slack_droppers"] + [
        f"{x!r},{e!r},{k}" for x, e, k in zip(summary["x_m"], summary["elasticity_mm_per_N"], summary["slack_droppers"])]
    (folder / "elasticity.csv").write_text("\n".join(rows) + "\n")
    _plot(folder, summary, dropper_x)


def _command(args) -> int:
    from simulation.schema import ScenarioError

    from . import runner
    from .scenario import load_scenario, scenario_path
    out = runner.check_result_dir(Path(args.out)) if args.out else None
    force = _number(args.force, "--force", float, "a force in N, a number > 0 and at most 1e5",
                    lambda v: math.isfinite(v) and 0.0 < v <= 1e5)
    step = None if args.step is None else _number(args.step, "--step", float, "a distance in m, > 0 and at most 1000",
                                                  lambda v: math.isfinite(v) and 0.0 < v <= 1000.0)
    sc = load_scenario(scenario_path(args.scenario))
    n = sc.catenary.n_spans
    span = (n // 2 if args.span is None else
            _number(args.span, "--span", int, f"a span of the section, 1 to {n}", lambda v: 1 <= v <= n) - 1)
    if step is not None and step < sc.catenary.element_length / 100.0:
        raise ScenarioError("", "--step", args.step, f"at least 1/100 of the element length "
                            f"({sc.catenary.element_length / 100.0:g} m): finer than the mesh tells nothing more")
    from catenary_model.elasticity import elasticity, span_points
    from catenary_model.solver import SolverError
    from catenary_model.discretise import discretise
    from simulation.case import solver_options
    system = discretise(sc.catenary)          # (the moving-load kernel, a dynamic term, is not needed)
    try:
        el = elasticity(system, span_points(system, span, step), force, solver_options(sc))
    except SolverError as e:
        print(f"error: the static solve failed: {e}", file=sys.stderr)
        return 1
    summary = elasticity_summary(sc, el, span)
    sup = sc.catenary.support_positions()
    dropper_x = [float(x) for x in system.statics.dropper_x if sup[span] < x < sup[span + 1]]
    print(json.dumps(summary, indent=2) if args.json else _table(summary, dropper_x), flush=True)
    if out is not None:
        try:
            runner.write_folder(out, lambda d: _write(d, summary, dropper_x), "catenary-cosim elasticity")
        except (OSError, runner.OutputError) as e:
            print(f"error: writing the results to --out {str(out)!r} failed ({e}); its previous content is "
                  "unchanged", file=sys.stderr)
            return 1
    return 0


# what `catenary-cosim elasticity --help` says (the module docstring is for readers of the code)
DESCRIPTION = """\
The static elasticity of the scenario's catenary section along one span: the uplift per
unit upward force [mm/N] at every element node of the span (or every --step m), its maximum,
minimum and the non-uniformity (e_max - e_min)/(e_max + e_min) in %, with the droppers
allowed to slacken at the test force (docs/physics.md section 13).  On a [line] the section
of [catenary] is the one assessed.  With --out: elasticity.json, elasticity.csv and
elasticity.png, written whole or not at all.  A bad option or scenario: exit code 2 and one
line, before any work; a static solve that fails: exit code 1 and one line."""


def add_parser(subparsers) -> None:
    e = subparsers.add_parser("elasticity", help="static elasticity along a span (mm/N), its non-uniformity and a plot",
                              description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    from .cli import SCENARIO_HELP
    e.add_argument("scenario", help=SCENARIO_HELP)
    e.add_argument("--span", default=None, metavar="K", help="span of the section, 1-based (default: the middle one)")
    e.add_argument("--force", default="100", metavar="F", help="static upward test force [N] (default: %(default)s)")
    e.add_argument("--step", default=None, metavar="S", help="point spacing [m] (default: every element node)")
    e.add_argument("--json", action="store_true", help="print the result as JSON (lengths in m, elasticities in mm/N) instead of the table")
    e.add_argument("--out", default=None, metavar="DIR",
                   help="folder for elasticity.json, elasticity.csv and elasticity.png (default: none, only "
                        "the table is printed)")
    e.set_defaults(func=_command)
