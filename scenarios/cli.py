"""catenary-cosim: command-line interface (mirrors simulation.run, the runner and the studies).

Every input is checked before any work: a bad value ends with exit code 2 and one line naming
where it came from (file and field, or option), the value and what is allowed.
"""
from __future__ import annotations

import argparse
import json
import re
import signal
import sys
from pathlib import Path

from numerics import defaults as D

from .scenario import ScenarioError, load_scenario, scenario_path

HERE = Path(__file__).resolve().parent

# command-line option → scenario field it overrides (checked by the same rules as the file)
RUN_OVERRIDES = {"kappa": "catenary.droppers.kappa", "law": "catenary.droppers.law",
                 "algorithm": "run.algorithm", "time_step": "run.time_step",
                 "coupling": "cosim.coupling", "communication_step": "cosim.communication_step",
                 "fmi": "cosim.fmi_version"}


def _overrides(args, table=RUN_OVERRIDES) -> dict:
    return {fp: (getattr(args, opt), f"option --{opt.replace('_', '-')}")
            for opt, fp in table.items() if getattr(args, opt, None) is not None}


def _gate(args, mode: str) -> dict:
    """The resource budget of the gate: --max-memory or the default."""
    if getattr(args, "max_memory", None) is None:
        return {"mode": mode}
    from simulation.budget import parse_size
    try:
        limit = parse_size(args.max_memory)
    except ValueError as e:
        raise ScenarioError("", "--max-memory", args.max_memory, str(e)) from None
    return {"mode": mode, "max_memory": limit, "memory_origin": "--max-memory"}


def _run(args) -> int:
    from . import runner
    out = runner.check_result_dir(Path(args.out)) if args.out else None
    sc = load_scenario(scenario_path(args.scenario), _overrides(args), **_gate(args, args.mode))
    try:
        r, summary = runner.run_scenario(sc, args.mode, progress=not args.json)
    except RuntimeError as e:             # not converged, an FMU error: exit 1, one line
        if not runner.run_failure(e):
            raise
        print(runner.failure_line(sc, args.mode, e), file=sys.stderr)
        return 1
    bad = runner.not_finite(r, summary)
    if bad is not None:                   # garbage is not a result: no table, nothing written
        print(runner.not_finite_line(sc, args.mode, bad), file=sys.stderr)
        return 1
    print(json.dumps(summary, indent=2) if args.json else runner.statistics_table(summary), flush=True)
    return runner.save_run(out, sc, r, summary) if out is not None else 0


def _validate(args) -> int:
    from evaluation.en50318 import validation_rows, validation_table
    from simulation.case import with_overrides

    from . import runner
    all_ok = True
    report = []
    for name in ("en50318_250", "en50318_300"):
        sc = load_scenario(HERE / f"{name}.toml", _overrides(args, {"law": "catenary.droppers.law"}),
                           **_gate(args, args.mode))
        speed = sc.evaluation.speed_class_kmh
        summaries = []
        for kappa in (sc.catenary.droppers.kappa, 0.0):
            s = with_overrides(sc, kappa=kappa)
            try:
                r, summary = runner.run_scenario(s, args.mode, progress=not args.json)
            except RuntimeError as e:     # not converged, an FMU error: exit 1, one line
                if not runner.run_failure(e):
                    raise
                print(runner.failure_line(s, f"{args.mode}, κ = {kappa:g}", e), file=sys.stderr)
                return 1
            bad = runner.not_finite(r, summary)
            if bad is not None:
                print(runner.not_finite_line(s, f"{args.mode}, κ = {kappa:g}", bad), file=sys.stderr)
                return 1
            summaries.append(summary)
            if args.no_kappa0:
                summaries.append(None)
                break
        rows = validation_rows(summaries[0], speed, summaries[1])
        all_ok &= all(r[5] for r in rows)
        if args.json:
            report.append({"speed_class_kmh": speed, "kappa": sc.catenary.droppers.kappa, "rows": [
                dict(zip(("quantity", "ours", "low", "high", "paper_table2", "in_range", "ours_kappa0"), r))
                for r in rows]})
            continue
        print(validation_table(rows, speed, sc.catenary.droppers.kappa))
        print()
    if args.json:
        print(json.dumps({"all_in_range": bool(all_ok), "speeds": report}, indent=2))
    else:
        print("all quantities inside the EN 50318 ranges" if all_ok else "SOME QUANTITIES OUTSIDE THE EN 50318 RANGES")
    return 0 if all_ok else 1


def _schedule(args) -> int:
    from catenary_model.statics import dropper_schedule, form_find
    sc = load_scenario(scenario_path(args.scenario))
    st = form_find(sc.catenary)
    print(f"Dropper schedule of {sc.name}")
    print(dropper_schedule(st))
    print("messenger sag per span [m]: " + ", ".join(f"{s:.4f}" for s in st.messenger_sag))
    print("steady-arm loads [N]: " + ", ".join(f"{s:.1f}" for s in st.steady_arm_force))
    print("messenger support reactions [N]: " + ", ".join(f"{s:.1f}" for s in st.messenger_support_force))
    print(f"total weight carried [N]: {st.total_weight:.2f}")
    return 0


def _build(args) -> int:
    from fmu_builder.cache import build_fmus, build_line_fmus
    from simulation.case import is_line, line_design, line_window, section_system, solver_options

    from fmu_builder.build import BuildError
    from fmu_builder.platforms import resolve_platforms

    from .runner import check_output_dir
    check_output_dir(Path(args.out))
    try:
        resolve_platforms(args.platforms)
    except BuildError as e:
        raise ScenarioError("", "--platforms", args.platforms, str(e)) from None
    sc = load_scenario(scenario_path(args.scenario))
    versions = [args.fmi] if args.fmi else [2, 3]
    window, system = None, None
    if is_line(sc):          # a line: its moving window (or, without [moving_window], the whole line)
        from catenary_model.window import full_line_system
        window = line_window(sc)
        if sc.moving_window is None or window.covers_line:
            system, window = full_line_system(line_design(sc)), None
    else:
        system = section_system(sc)
    try:
        for v in versions:
            out = Path(args.out) if args.fmi else Path(args.out) / f"fmi{v}"
            paths = build_line_fmus(window, solver_options(sc), out, v, platforms=args.platforms) if window \
                else build_fmus(system, solver_options(sc), out, v, platforms=args.platforms)
            for p in paths:
                print(p)
    except BuildError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


def _export_ssp(args) -> int:
    import importlib.util
    import math
    missing = [m for m in ("pyssp_standard", "lxml") if importlib.util.find_spec(m) is None]
    if missing:
        print(f"error: export-ssp needs the 'interop' extra ({', '.join(missing)} not installed): "
              f"python3 -m pip install -e \".[interop]\"", file=sys.stderr)
        return 2
    if args.t_end is not None and not (math.isfinite(args.t_end) and args.t_end > 0):
        raise ScenarioError("", "--t-end", args.t_end, "a stop time > 0 s")
    out = Path(args.output)
    if out.is_dir() or (out.parent.exists() and not out.parent.is_dir()):
        raise ScenarioError("", "--output", str(out), "a file path for the .ssp package (not a folder)")
    from .runner import check_output_file
    check_output_file(out, "--output")
    from simulation.ssp_export import export_ssp
    sc = load_scenario(scenario_path(args.scenario), _overrides(args, {"communication_step": "cosim.communication_step"}))
    out = export_ssp(sc, args.output, args.fmi, args.t_end, None,
                     warn=lambda m: print(f"warning: {m}", file=sys.stderr))
    print(out)
    return 0


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("catenary-cosim")
    except PackageNotFoundError:
        return "(not installed)"


class OneLineParser(argparse.ArgumentParser):
    """argparse with the project's rule for bad input: one line on stderr, exit code 2 (argparse
    prints the usage and the message, 4-9 lines); --help is unchanged.  Every subcommand's
    parser is of this class (``add_subparsers(parser_class=...)``)."""

    def error(self, message):
        line = _one_line(message)
        self.exit(2, f"error: {line}\n" if line.startswith(("option ", "argument ")) else f"error: {self.prog}: {line}\n")


_ARGUMENT_ERROR = re.compile(r"argument (?P<arg>.+?): (?:invalid choice: (?P<choice>.+) \(choose from (?P<choices>.*)\)"
                             r"|invalid (?P<type>\S+) value: (?P<value>.+))", re.S)
_TYPE_WORDS = {"float": "a number", "int": "an integer"}


def _one_line(message: str, limit: int = 200) -> str:
    """argparse's message as the line ``option --x = 'v' is not allowed: ...`` for a value it
    refused (a choice, a type), else ``argument ...: <argparse's message>`` folded to one line;
    an echoed value is cut at ``limit`` characters."""
    def short(v):
        return v if len(v) <= limit else v[:limit] + f"… ({len(v)} characters)"
    m = _ARGUMENT_ERROR.fullmatch(message)
    if m is None:
        return short(" ".join(message.split()))
    name = m["arg"].split("/")[-1]
    where = f"option {name}" if name.startswith("-") else f"argument {name}"
    if m["choice"] is not None:
        return f"{where} = {short(m['choice'])} is not allowed: one of {m['choices']}"
    return f"{where} = {short(m['value'])} is not allowed: {_TYPE_WORDS.get(m['type'], 'a ' + m['type'] + ' value')}"


class _VersionAction(argparse.Action):
    """--version, looked up only when asked (importlib.metadata costs a run ≈ 20–90 ms)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0,
                         help=help or "show the program's version number and exit")

    def __call__(self, parser, namespace, values, option_string=None):
        print(f"{parser.prog} {_version()}")
        parser.exit()


def main(argv=None) -> int:
    ap = OneLineParser(prog="catenary-cosim", description=__doc__)
    sub = ap.add_subparsers(dest="command", required=True, parser_class=OneLineParser)
    r = sub.add_parser("run", help="run a scenario and print the EN 50318 statistics")
    r.add_argument("scenario")
    r.add_argument("--mode", choices=D.MODES, default="cosim")
    r.add_argument("--out", help="directory for summary.json, timeseries.csv and plots")
    r.add_argument("--json", action="store_true", help="print summary.json instead of the table")
    r.add_argument("--fmi", type=int, choices=D.FMI_VERSIONS, default=None)
    r.add_argument("--coupling", choices=D.COUPLINGS, default=None)
    r.add_argument("--communication-step", type=float, default=None)
    r.add_argument("--kappa", type=float, default=None, help="override the dropper κ (0..1)")
    r.add_argument("--law", choices=D.DROPPER_LAWS, default=None)
    r.add_argument("--algorithm", choices=D.ALGORITHMS, default=None)
    r.add_argument("--time-step", type=float, default=None)
    r.add_argument("--max-memory", default=None, metavar="SIZE",
                   help="refuse runs estimated above SIZE (e.g. 8G; default: half of the machine's memory)")
    r.set_defaults(func=_run)
    v = sub.add_parser("validate", help="EN 50318 validation at 250 and 300 km/h")
    v.add_argument("model", choices=["en50318"])
    v.add_argument("--mode", choices=D.MODES, default="monolithic")
    v.add_argument("--law", choices=D.DROPPER_LAWS, default=None)
    v.add_argument("--no-kappa0", action="store_true", help="skip the κ = 0 comparison column")
    v.add_argument("--json", action="store_true", help="print the rows as JSON (full precision)")
    v.add_argument("--max-memory", default=None, metavar="SIZE", help="as for run")
    v.set_defaults(func=_validate)
    s = sub.add_parser("schedule", help="print the dropper schedule from the form-finding")
    s.add_argument("scenario")
    s.set_defaults(func=_schedule)
    b = sub.add_parser("build-fmus", help="compile catenary.fmu and pantograph.fmu")
    b.add_argument("--scenario", default="en50318_300")
    b.add_argument("--fmi", type=int, choices=D.FMI_VERSIONS, default=None)
    b.add_argument("--out", default="build/fmus")
    b.add_argument("--platforms", default=None, metavar="LIST",
                   help="binaries to include: 'host' (default), 'all', or a comma-separated list of "
                        "x86_64-linux, aarch64-linux, x86_64-windows, x86_64-darwin, aarch64-darwin "
                        "(docs/platforms.md)")
    b.set_defaults(func=_build)
    e = sub.add_parser("export-ssp", help="write the scenario's co-simulation system as an SSP 1.0 package")
    e.add_argument("scenario")
    e.add_argument("-o", "--output", default="system.ssp", help="package to write (default: system.ssp)")
    e.add_argument("--fmi", type=int, choices=D.FMI_VERSIONS, default=2,
                   help="FMI version of the packaged FMUs (default 2; libcosim runs FMI 2 only)")
    e.add_argument("--t-end", type=float, default=None, help="stop time of the default experiment [s]")
    e.add_argument("--communication-step", type=float, default=None, help="fixed communication step [s]")
    e.set_defaults(func=_export_ssp)
    from . import study_commands
    study_commands.add_parsers(sub)
    from .evaluate import add_parser as add_evaluate_parser
    add_evaluate_parser(sub)
    from .elasticity_command import add_parser as add_elasticity_parser
    add_elasticity_parser(sub)
    from sweeps.cli import add_parser as add_sweep_parser
    add_sweep_parser(sub)
    ap.add_argument("--version", action=_VersionAction)
    args = ap.parse_args(argv)
    from .runner import OutputError
    previous = _on_sigterm()
    try:
        D.check_cache_folder()      # every command builds or reads the cache: its folder first, before work
        return args.func(args)
    except (ScenarioError, OutputError, D.CacheFolderError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted (SIGINT): stopped; no result was written, an --out folder keeps its previous content",
              file=sys.stderr)
        return 130
    except Terminated:
        print("terminated (SIGTERM): stopped; no result was written, an --out folder keeps its previous content",
              file=sys.stderr)
        return 143
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


class Terminated(BaseException):
    """SIGTERM, raised where the program is so that every clean-up runs (as for Ctrl-C)."""


def _on_sigterm():
    """SIGTERM ends the command like Ctrl-C does (temporary folders removed, exit 143); only in
    the main thread (signal handlers cannot be set elsewhere)."""
    import threading
    if threading.current_thread() is not threading.main_thread():
        return None

    def handler(signum, frame):
        raise Terminated()
    return signal.signal(signal.SIGTERM, handler)


if __name__ == "__main__":
    sys.exit(main())
