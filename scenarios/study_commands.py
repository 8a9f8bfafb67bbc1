"""``catenary-cosim study kappa | algorithms | only-wire``: the droppers paper's studies.

Each command runs its study (``studies.kappa``, ``study_algorithms``,
``study_only_wire``) in a process pool (``--workers``, default 2), prints the tables and writes
``tables.md``, ``results.json`` and the PNG figures to ``--out`` (default ``out/study-<name>``).
The exit status is 1 if any run failed (the failure and its reason are in the tables).
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

from numerics.defaults import ALGORITHMS, DROPPER_LAWS as LAWS

from .scenario import load_scenario, scenario_path


def _common(p, name: str):
    p.add_argument("--out", default=f"out/study-{name}", metavar="DIR",
                   help="folder for tables.md, results.json and the figures, replaced whole "
                        "(default: %(default)s)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes of the local dask cluster, at most the machine's cores "
                        "unless --oversubscribe (default: 2, or 1 on a one-core machine)")
    p.add_argument("--oversubscribe", action="store_true",
                   help="allow --workers above the number of cores (up to 8 per core, within the memory budget)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run the cases on an existing dask cluster (tcp://host:8786) instead of a local "
                        "one (default: a local cluster of --workers processes)")
    p.add_argument("--scenario", default=None, metavar="SCENARIO",
                   help="scenario file or bundled name (default: paper_5span_300, the paper's Table 1 model)")
    p.add_argument("--law", action="append", choices=LAWS, default=None,
                   help="dropper law, docs/physics.md (repeatable; default: both)")
    p.add_argument("--spans", type=int, default=None, metavar="N",
                   help="number of spans, fewer for a quick look (default: the scenario's; paper_5span_300: 5)")
    p.add_argument("--element-length", type=float, default=None, metavar="L",
                   help="finite-element length of the cables [m] (default: the scenario's)")
    p.add_argument("--extra-time", type=float, default=None, metavar="T",
                   help="free vibration after the pantograph leaves the line [s] (default: the scenario's)")


def _kappas(values):
    return None if values is None else tuple(v / 100.0 for v in values)


def add_parsers(sub) -> None:
    st = sub.add_parser("study", help="reproduce the droppers paper's studies (Figs. 3-7)",
                        description="Reproduce the droppers paper's studies (docs/paper-reproduction.md): "
                                    "run the cases in parallel, print the tables, write tables.md, "
                                    "results.json and the figures to --out. Exit code 1 if any run failed.")
    ss = st.add_subparsers(dest="study", required=True, metavar="STUDY",
                           help="kappa, algorithms or only-wire (each has its own --help)")
    k = ss.add_parser("kappa", help="κ from 100 %% to 0 (Figs. 3, 4)")
    _common(k, "kappa")
    k.add_argument("--kappas", type=float, nargs="+", default=None, metavar="PERCENT",
                   help="dropper κ values [%%] (default: the paper's 100 80 60 40 20 10 1 0.1 0.01 0)")
    k.add_argument("--algorithm", choices=ALGORITHMS, default="MI",
                   help="dropper non-linearity solver (default: %(default)s, as in the paper)")
    k.add_argument("--time-step", type=float, default=1e-3, metavar="h",
                   help="Newmark time step [s] (default: %(default)s, as in the paper)")
    k.set_defaults(func=_kappa)
    a = ss.add_parser("algorithms", help="MI 1 ms / MI 0.1 ms / MK 1 ms (Figs. 5, 6)")
    _common(a, "algorithms")
    a.add_argument("--kappas", type=float, nargs="+", default=None, metavar="PERCENT",
                   help="dropper κ values [%%] (default: 1 0.1 0.01 0)")
    a.add_argument("--max-iterations", type=int, default=500, metavar="N",
                   help="most MI/MK iterations per time step before a run counts as not converged "
                        "(default: %(default)s)")
    a.add_argument("--time-step", type=float, default=1e-3, metavar="h",
                   help="Newmark time step h [s]; MI is also run at h/10 (default: %(default)s)")
    a.set_defaults(func=_algorithms)
    o = ss.add_parser("only-wire", help="the contact wire alone vs κ = 0 (Fig. 7)")
    _common(o, "only-wire")
    o.set_defaults(func=_only_wire)


def _scenario(args):
    """The study's scenario and options, through the gate before any work."""
    from simulation.schema import ScenarioError, check_field, check_scenario
    from .runner import check_result_dir
    check_result_dir(Path(args.out))
    from simulation.budget import check_workers, machine_cores
    if args.workers is None:
        args.workers = min(2, machine_cores())
    if args.workers < 1:
        raise ScenarioError("", "--workers", args.workers, "a whole number ≥ 1")
    why = None if args.scheduler is not None else check_workers(args.workers, args.oversubscribe)
    if why is not None:           # as for sweep: more workers than cores only share them
        raise ScenarioError("", "--workers", args.workers, why)
    if args.scheduler is not None:          # as for sweep: a bad address is one line before any work
        from sweeps.engine import check_scheduler_address
        why = check_scheduler_address(args.scheduler)
        if why is not None:
            raise ScenarioError("", "--scheduler", args.scheduler, why)
    for v in getattr(args, "kappas", None) or ():      # only-wire has no --kappas
        check_field("catenary.droppers.kappa", v / 100.0, f"option --kappas ({v:g} %)")
    for opt, fp in (("time_step", "run.time_step"), ("max_iterations", "run.max_iterations"),
                    ("spans", "catenary.n_spans"), ("element_length", "catenary.element_length"),
                    ("extra_time", "run.extra_time")):
        if getattr(args, opt, None) is not None:
            check_field(fp, getattr(args, opt), f"option --{opt.replace('_', '-')}")
    from studies.common import PAPER_SCENARIO, shortened
    sc = load_scenario(scenario_path(args.scenario or PAPER_SCENARIO))
    if args.spans or args.element_length or args.extra_time is not None:
        sc = shortened(sc, args.spans, args.element_length, args.extra_time)
        check_scenario(sc, "options --spans/--element-length/--extra-time", mode="monolithic")
    return sc


def _finish(args, name: str, text: str, results, wall: float, figures) -> int:
    from studies.common import results_json

    from .runner import OutputError, write_folder
    out = Path(args.out)
    failures = [r for r in results if not r.ok]
    text += f"\n\nStudy wall time {wall:.1f} s with {args.workers} worker(s)."
    if failures:
        text += "\n\nFAILED RUNS:\n" + "\n".join(f"- {r.case.label}: {r.error}" for r in failures)
    print(text, flush=True)
    names = []

    def write(folder: Path):
        (folder / "tables.md").write_text(text + "\n")
        (folder / "results.json").write_text(json.dumps({"study": name, "wall_time_s": wall,
                                                         "runs": results_json(results)}, indent=2))
        names.extend(["tables.md", "results.json"] + [Path(f).name for f in figures(folder)])
    try:
        write_folder(out, write, f"catenary-cosim study {name}")
    except (OSError, OutputError) as e:
        print(f"error: writing the study's results to --out {str(out)!r} failed ({e}); its previous "
              f"content is unchanged (the tables are above)", file=sys.stderr)
        return 1
    print("\nwrote " + ", ".join(str(out / n) for n in names))
    return 1 if failures else 0


def _kappa(args) -> int:
    from studies import kappa as sk
    from studies import plots as sp
    sc = _scenario(args)
    kappas = _kappas(args.kappas) or sk.KAPPAS
    laws = tuple(args.law or LAWS)
    study = sk.run_kappa_study(sc, kappas=kappas, laws=laws, algorithm=args.algorithm,
                               h=args.time_step, workers=args.workers, scheduler=args.scheduler)

    def figures(out):
        f3 = [k for k in sk.FIG3_KAPPAS if k in kappas]
        f4 = [k for k in sk.FIG4_KAPPAS if k in kappas]
        files = []
        if f3:
            files.append(sp.kappa_figure(study, f3, out / "paper_fig3_kappa_100_10.png",
                                         title="Fig. 3: κ from 100 % to 10 %"))
        if f4:
            files.append(sp.kappa_figure(study, f4, out / "paper_fig4_kappa_10_0.png", rows=("uplift", "force"),
                                         title="Fig. 4: κ from 10 % to 0"))
        return files
    return _finish(args, "kappa", sk.tables(study), study.results, study.wall_time_s, figures)


def _algorithms(args) -> int:
    from studies import algorithms as sa
    from studies import plots as sp
    sc = _scenario(args)
    kappas = _kappas(args.kappas) or sa.KAPPAS
    laws = tuple(args.law or LAWS)
    study = sa.run_algorithm_study(sc, kappas=kappas, laws=laws, h=args.time_step,
                                   max_iterations=args.max_iterations, workers=args.workers, scheduler=args.scheduler)

    def figures(out):
        return [sp.algorithms_fig5(study, out / "paper_fig5_mi_mk_1ms.png"),
                sp.algorithms_fig6(study, out / "paper_fig6_mk1_mi01.png")]
    return _finish(args, "algorithms", sa.tables(study), study.results, study.wall_time_s, figures)


def _only_wire(args) -> int:
    from studies import only_wire as so
    from studies import plots as sp
    sc = _scenario(args)
    laws = tuple(args.law or LAWS)
    study = so.run_only_wire_study(sc, laws=laws, workers=args.workers, scheduler=args.scheduler)

    def figures(out):
        return [sp.only_wire_fig7(study, out / "paper_fig7_only_wire.png")]
    return _finish(args, "only-wire", so.tables(study), study.results, study.wall_time_s, figures)


if __name__ == "__main__":  # pragma: no cover
    from .cli import main
    sys.exit(main(["study", *sys.argv[1:]]))
